"""How long each notebook took, run after run: ``runs/<profile>/timings.json``, so that a slowdown is seen the day
it lands (``make bench`` prints the latest run beside the one before)."""

from __future__ import annotations

import time
from pathlib import Path

from carl_lib.artifacts import git_commit, read_json, write_json

KEPT_RUNS = 20
"""Runs a timings file remembers (the oldest go first)."""
SLOWER = 1.2
"""A notebook this many times slower than in the run before is marked."""


def timings_path(out_dir: Path) -> Path:
    return Path(out_dir) / "timings.json"


def start_run(out_dir: Path) -> dict:
    """A new run's record (commit, start time), appended to the file as its notebooks finish."""
    return {
        "id": time.time_ns(),
        "commit": git_commit(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "notebooks": {},
    }


def record(out_dir: Path, run: dict, notebook: str, seconds: float) -> None:
    """Add one notebook's wall time to ``run`` and write the file (the run is the file's latest)."""
    path = timings_path(out_dir)
    runs = read_runs(path)
    run["notebooks"][notebook] = round(float(seconds), 1)
    if runs and runs[-1].get("id") == run["id"]:
        runs[-1] = run
    else:
        runs.append(run)
    write_json(path, {"runs": runs[-KEPT_RUNS:]})


def read_runs(path: Path) -> list[dict]:
    """The recorded runs, oldest first; an unreadable file counts as none (timings are advice, not results)."""
    try:
        runs = read_json(Path(path))["runs"]
        return [r for r in runs if isinstance(r, dict) and isinstance(r.get("notebooks"), dict)]
    except (OSError, ValueError, KeyError, TypeError):
        return []


def comparison(path: Path) -> list[str]:
    """Lines: each notebook of the latest run beside its time in the run before, marked when :data:`SLOWER`."""
    runs = read_runs(path)
    if not runs:
        return [f"no notebook timings in {path}: run the notebooks first (make reproduce)"]
    latest = runs[-1]
    before = next((r for r in reversed(runs[:-1]) if set(r["notebooks"]) & set(latest["notebooks"])), None)
    lines = [f"notebook times of the run at {latest['started']} (commit {(latest['commit'] or '?')[:12]})"]
    for name, seconds in sorted(latest["notebooks"].items()):
        previous = before["notebooks"].get(name) if before else None
        if previous:
            ratio = seconds / previous
            mark = "  SLOWER" if ratio > SLOWER else ""
            lines.append(f"  {name}: {seconds:.1f} s, before {previous:.1f} s ({ratio:.2f}x){mark}")
        else:
            lines.append(f"  {name}: {seconds:.1f} s")
    return lines
