"""Reader + filter throughput and peak memory on a generated day file of a given size."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from carl_lib.i24.synthetic import SyntheticDay, write_day


def tiled_day(path: Path, target_mb: float, base_minutes: float = 10.0, seed: int = 0, min_copies: int = 1) -> dict:
    """A stand-in day of at least ``target_mb`` and ``min_copies`` copies: one simulated stretch repeated later in
    time with new ids, every field of its documents kept."""
    base = path.with_name(path.stem + "_base.json")
    write_day(base, SyntheticDay(minutes=base_minutes), seed)
    docs = json.loads(base.read_text())
    period = base_minutes * 60.0 + 60.0
    written, copies, n_docs = 0, 0, 0
    with open(path, "w") as f:
        f.write("[")
        while written < target_mb * 1e6 or copies < min_copies:
            for doc in docs:
                out = dict(doc)
                shift = copies * period
                out["_id"] = {"$oid": f"{copies:04x}" + doc["_id"]["$oid"][4:]}
                out["timestamp"] = [round(t + shift, 7) for t in doc["timestamp"]]
                out["first_timestamp"] = doc["first_timestamp"] + shift
                out["last_timestamp"] = doc["last_timestamp"] + shift
                text = ("" if n_docs == 0 else ",\n") + json.dumps(out)
                f.write(text)
                written += len(text)
                n_docs += 1
            copies += 1
        f.write("]\n")
    base.unlink()
    return {"documents": n_docs, "bytes": path.stat().st_size, "copies": copies}


_CHILD = """
import json, resource, sys, time
from carl_lib.config import load_profile
from carl_lib.i24.cf_filter import filter_day
start = time.perf_counter()
counts = filter_day(sys.argv[1], sys.argv[2], load_profile("paper").i24, progress=False)
own_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
worker_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
print(json.dumps({"seconds": time.perf_counter() - start, "own_mb": own_mb, "worker_mb": worker_mb, **counts}))
"""

MEMORY_POLL_S = 0.05
"""How often :func:`measure` samples the resident memory of the filter's processes."""


def tree_rss_mb(pid: int) -> float | None:
    """Resident memory of a process and all its descendants together, MB; None without Linux's /proc."""
    proc = Path("/proc")
    if not (proc / str(pid)).is_dir():
        return None
    children: dict[int, list[int]] = {}
    for stat in proc.glob("[0-9]*/stat"):
        try:
            parent = int(stat.read_text().rsplit(")", 1)[1].split()[1])  # the name in parentheses may hold spaces
        except (OSError, IndexError, ValueError):
            continue  # the process ended meanwhile
        children.setdefault(parent, []).append(int(stat.parent.name))
    total, todo = 0, [pid]
    while todo:
        member = todo.pop()
        try:
            total += int((proc / str(member) / "statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, IndexError, ValueError):
            pass
        todo.extend(children.get(member, []))
    return total / 2**20


def parse_seconds(day: Path) -> float:
    """Seconds ijson's C backend alone takes to parse every document of ``day`` (the speed a filter can reach)."""
    import ijson

    start = time.perf_counter()
    with open(day, "rb") as f:
        for _ in ijson.items(f, "item", use_float=True):
            pass
    return time.perf_counter() - start


def measure(day: Path, out: Path) -> dict:
    """Filter ``day`` in a child process; seconds, counts and peak resident memory (MB): ``peak_rss_mb`` of the
    filter's processes together (sampled every ``MEMORY_POLL_S`` where Linux's /proc can be read, and never less
    than either one's own peak), ``own_mb`` and ``worker_mb`` each one's own peak."""
    start = time.perf_counter()
    cmd = [sys.executable, "-c", _CHILD, str(day), str(out)]
    sampled = 0.0
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as child:
        try:
            while True:
                try:  # reads the pipes while it waits: a chatty child never blocks on a full pipe
                    stdout, stderr = child.communicate(timeout=MEMORY_POLL_S)
                    break
                except subprocess.TimeoutExpired:
                    sampled = max(sampled, tree_rss_mb(child.pid) or 0.0)
        except BaseException:
            child.kill()
            raise
    if child.returncode:
        raise subprocess.CalledProcessError(child.returncode, cmd, stdout, stderr)
    result = json.loads(stdout.strip().splitlines()[-1])
    # sampling can miss a short peak: never report less than one process's own
    result["peak_rss_mb"] = max(sampled, result["own_mb"], result["worker_mb"])
    result["wall_s"] = time.perf_counter() - start
    return result
