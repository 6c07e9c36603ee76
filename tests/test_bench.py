"""The benchmark's own measuring tools (the benchmark itself is `make bench`, never a timed test)."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from carl_lib.i24.bench import measure, tree_rss_mb
from carl_lib.i24.synthetic import SyntheticDay, write_day

needs_proc = pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="reads Linux's /proc")


@needs_proc
def test_tree_memory_adds_the_descendants():
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; x = b'x' * (200 << 20); print(flush=True); time.sleep(30)"],
        stdout=subprocess.PIPE,
    )
    try:
        holder.stdout.readline()  # its 200 MB are written
        child = tree_rss_mb(holder.pid)
        assert child >= 200
        assert tree_rss_mb(os.getpid()) >= child + 10  # this process holds the interpreter and pytest
    finally:
        holder.kill()
        holder.wait()
    assert tree_rss_mb(holder.pid) is None  # gone: nothing to read


@needs_proc
@pytest.mark.sumo  # the stand-in day is simulated
def test_the_filter_benchmark_reports_time_counts_and_memory(tmp_path):
    day = SyntheticDay(minutes=0.2, warmup_s=30.0, road_length_m=600.0, bottleneck_length_m=100.0, demand_vph=3000)
    write_day(tmp_path / "day.json", day, 1)
    start = time.perf_counter()
    r = measure(tmp_path / "day.json", tmp_path / "samples.parquet")
    assert 0 < r["seconds"] < r["wall_s"] <= time.perf_counter() - start
    assert r["samples"] > 0 and (tmp_path / "samples.parquet").exists()
    assert r["peak_rss_mb"] >= r["own_mb"] > 50  # an interpreter with numpy and pyarrow


def test_the_goals_table_says_which_goal_is_met(tmp_path, monkeypatch):
    import carl_lib.notebooks as notebooks
    from carl_lib import timings
    from carl_lib.bench import goals_table

    monkeypatch.setattr(notebooks, "RUNS_DIR", tmp_path)
    every = sorted(p.stem for p in notebooks.NOTEBOOKS_DIR.glob("[0-9][0-9]_*.ipynb"))
    run = timings.start_run(tmp_path / "paper")
    for name in every:
        timings.record(tmp_path / "paper", run, name, 60.0)  # 1 min each
    partial = timings.start_run(tmp_path / "smoke")
    timings.record(tmp_path / "smoke", partial, every[0], 1.0)  # a run of one notebook is no end-to-end time
    lines = goals_table({"twin_grid": 101.0, "twin_cell": 12.0})
    text = "\n".join(lines)
    assert f"paper profile end to end (the run of every notebook at {run['started']}): {len(every):.2f} min" in text
    assert "smoke profile end to end (no run of every notebook recorded): not measured" in text
    assert "classical Table II grid: 101.00x (goal: >= 100x) met" in text
    assert "one 10-seed cell in one process: 12.00x (goal: >= 100x) NOT MET" in text
    assert "one 10-seed cell, command line: not measured (goal: >= 30x)" in text
    assert f"paper profile end to end (the run of every notebook at {run['started']}): {len(every):.2f} min " in text
    assert "(goal: <= 20 min) met" in text  # eight notebooks of a minute each
