"""The rollout grid: methods x penetrations x seeds, in local worker processes or Ray tasks, resumable: one rollout
per task on SUMO, up to ``TWIN_BATCH_RINGS`` of one method's rollouts per task on the twin. A grid on the twin also
runs a sample of its rollouts in SUMO, its standing check (:func:`run_grids`), and stops if the two differ.

Each rollout lands in ``<out>/<method>/p<percent>/seed_<k>/`` (the exact percent: ``p20``, ``p20.5``) by one
directory rename once it is complete, so a grid that was interrupted resumes by skipping the rollouts whose files
are as they were written and were made with the same parameters and input files (a rollout made with other
parameters, or with a model or policy since retrained, or a twin rollout of another ``twin_schema``, is redone).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Iterable
from concurrent.futures import as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from carl_lib.artifacts import read_json
from carl_lib.config import Config
from carl_lib.evaluation.methods import get_method, registering_modules
from carl_lib.evaluation.metric_registry import modules as metric_modules
from carl_lib.limits import MAX_GRID_TASKS, MAX_RECORDING_BYTES, MAX_SEEDS, recording_bytes
from carl_lib.parallel import worker_pool
from carl_lib.sim.ring import check_ring, starting_ring


@dataclass(frozen=True)
class Task:
    method: str
    penetration: float
    seed: int

    def folder(self, out: Path) -> Path:
        return Path(out) / self.method / penetration_tag(self.penetration) / f"seed_{self.seed}"


def penetration_tag(penetration: float) -> str:
    """A rollout folder's name for its exact penetration: 0.05 -> ``p05``, 0.2 -> ``p20``, 0.205 -> ``p20.5``, so
    that two penetrations (and so two RV counts) never share a folder."""
    kept = round(penetration * 100, 6)
    if not math.isfinite(penetration) or abs(kept - penetration * 100) > 1e-9:
        raise ValueError(
            f"penetration {penetration!r} has more digits than a rollout folder's name keeps (a millionth of a "
            f"percent): give it as {kept / 100:g}, so that it never lands in that penetration's folder"
        )
    percent = f"{kept:.6f}".rstrip("0").rstrip(".")
    whole, _, fraction = percent.partition(".")
    return f"p{int(whole):02d}" + (f".{fraction}" if fraction else "")


def parse_seeds(text: str) -> list[int]:
    """ "0-9" -> 0..9, "3" -> [3], "0,2,5-6" -> [0, 2, 5, 6]; an empty range, or more than :data:`MAX_SEEDS`
    seeds, is an error (said before any list is built)."""
    seeds: list[int] = []
    if len(str(text)) > 1000:
        raise ValueError(
            f"seeds {str(text)[:40]!r}... are {len(str(text))} characters, more than 1000: give ranges (N-M)"
        )
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            lo, hi = (int(x) for x in part.split("-", 1)) if "-" in part[1:] else (int(part), int(part))
            if hi < lo or lo < 0:
                raise ValueError
        except ValueError:
            raise ValueError(
                f"bad seed range {part[:40]!r}: use N, N-M with 0 <= N <= M, or a comma list of them"
            ) from None
        if len(seeds) + hi - lo + 1 > MAX_SEEDS:
            raise ValueError(f"seeds {str(text)[:40]!r} ask for more than {MAX_SEEDS:,} seeds, the most one run takes")
        seeds.extend(range(lo, hi + 1))
    if not seeds:
        raise ValueError(f"seed range {text!r} holds no seeds")
    return seeds


def grid_tasks(methods: Iterable[str], penetrations: Iterable[float], seeds: Iterable[int]) -> list[Task]:
    """All tasks; ``idm`` is the 100 % HV baseline and runs once per seed at penetration 0."""
    seeds, penetrations, methods = list(seeds), list(penetrations), list(methods)
    if len(methods) * max(1, len(penetrations)) * len(seeds) > MAX_GRID_TASKS:
        raise ValueError(
            f"{len(methods)} methods x {len(penetrations)} penetrations x {len(seeds)} seeds is more than "
            f"{MAX_GRID_TASKS:,} rollouts, the most one grid holds: split it"
        )
    tasks = []
    for method in methods:
        get_method(method)
        for p in [0.0] if method == "idm" else penetrations:
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"penetration must lie in [0, 1], got {p}")
            tasks.extend(Task(method, p, s) for s in seeds)
    return tasks


def is_done(task: Task, out: Path, identity: dict | None = None) -> bool:
    """The rollout exists whole and, when ``identity`` (:func:`~carl_lib.evaluation.rollout.rollout_identity`) is
    given, was made with it; else it is redone. Whole: its metrics and trajectory still have the digests recorded
    when they were written; a file that is missing, unreadable or changed since is named in a warning."""
    from carl_lib.artifacts import file_digest, relative_paths
    from carl_lib.evaluation.rollout import DIGESTS

    folder = task.folder(out)
    path = folder / "metrics.json"
    if not path.is_file():
        return False
    if not (folder / DIGESTS).is_file():
        warnings.warn(f"{folder} has no {DIGESTS} (written before rollouts recorded them); redone", stacklevel=2)
        return False
    try:
        recorded = read_json(folder / DIGESTS)
        if not (isinstance(recorded, dict) and all(isinstance(v, str) for v in recorded.values())):
            raise ValueError("not a mapping of file names to digests")
    except (OSError, ValueError) as err:
        warnings.warn(f"{folder / DIGESTS} is unreadable ({err}); the rollout is redone", stacklevel=2)
        return False
    for name in ("metrics.json", *recorded):
        if name not in recorded or not (folder / name).is_file() or file_digest(folder / name) != recorded[name]:
            warnings.warn(
                f"{folder / name} is missing or changed since it was written; the rollout is redone", stacklevel=2
            )
            return False
    return identity is None or read_json(path).get("identity") == relative_paths(identity)


class TaskCollisionError(ValueError):
    """Two tasks of one grid would write the same folder."""


def check_folders(tasks: list[Task], out: Path) -> None:
    """Refuse tasks that would share a rollout folder (penetrations that round to the same percent)."""
    seen: dict[Path, Task] = {}
    for t in tasks:
        other = seen.setdefault(t.folder(out), t)
        if other != t:
            raise TaskCollisionError(
                f"{t} and {other} would both write {t.folder(out)}: use penetrations that differ by 1e-8 or more"
            )


def _run_tasks(cfg_dict: dict, tasks: list[Task], out: str) -> tuple[list[Task], float]:
    from carl_lib.config import from_dict
    from carl_lib.evaluation.rollout import run_rollouts

    warnings.filterwarnings("ignore", message="no behavioural-cloning model")
    start = time.perf_counter()
    method = tasks[0].method
    if any(t.method != method for t in tasks):
        raise ValueError("a batch holds the rollouts of one method")
    folders = [t.folder(Path(out)) for t in tasks]
    run_rollouts(from_dict(cfg_dict), method, [t.penetration for t in tasks], [t.seed for t in tasks], folders)
    return tasks, time.perf_counter() - start


TWIN_BATCH_RINGS = 40
"""Rings one twin task steps at most: Table II's four penetrations x ten seeds of one method. A step costs
little more for 40 rings than for 10 (NumPy's per-call cost dominates), while each ring records every step
(about 16 MB on the paper's 17,500 steps), so the cap bounds a worker's memory near 0.7 GB."""


def batch_rings(cfg: Config) -> int:
    """Rings one twin task may step: ``TWIN_BATCH_RINGS``, fewer when their recordings together would take more
    than :data:`carl_lib.limits.MAX_RECORDING_BYTES` (rings of many vehicles or steps; the rollouts are the same
    in any batch)."""
    r = cfg.rollout
    window = None if r.trajectory == "full" else r.window_end_step - r.window_start_step
    ring = recording_bytes(cfg.ring.n_vehicles, r.total_steps, window)
    return max(1, min(TWIN_BATCH_RINGS, MAX_RECORDING_BYTES // ring))


def batches(tasks: list[Task], backend: str, workers: int, rings: int | None = None) -> list[list[Task]]:
    """What one worker runs at a time: one rollout on SUMO; on the twin, the rollouts of one method (all its
    penetrations and seeds as rings side by side in one process), in pieces of at most ``rings`` (default
    ``TWIN_BATCH_RINGS``; see :func:`batch_rings`), and in more pieces when there are fewer methods than workers,
    to keep every core busy."""
    if backend != "twin":
        return [[t] for t in tasks]
    rings = TWIN_BATCH_RINGS if rings is None else rings
    groups: dict[str, list[Task]] = {}
    for t in tasks:
        groups.setdefault(t.method, []).append(t)
    spread = -(-workers // len(groups)) if groups else 1
    out = []
    for group in groups.values():
        pieces = max(spread, -(-len(group) // rings))
        size = -(-len(group) // pieces)
        out.extend(group[i : i + size] for i in range(0, len(group), size))
    return out


def check_writable(out: Path) -> None:
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise PermissionError(f"cannot write rollouts to {out}: {err}") from None


def run_grid(
    cfg: Config,
    tasks: list[Task],
    out: Path,
    workers: int | None = None,
    progress: bool = True,
    address: str | None = None,
) -> dict:
    """Run the tasks that are not done yet in ``workers`` worker processes (``cfg.engine``: local processes, or Ray
    tasks, on the cluster at ``address`` if given): one rollout per task on SUMO, up to ``TWIN_BATCH_RINGS`` of one
    method's rollouts per task on the twin. On a cluster ``out`` must be a folder every node sees.

    Returns timing: wall seconds, rollouts run and skipped, simulated steps per second of wall time.
    """
    return run_grids([Grid(cfg, tasks, out)], workers, progress, address)[0]


@dataclass(frozen=True)
class Grid:
    """One grid's profile, tasks and folder: :func:`run_grids` runs several in one pool."""

    cfg: Config
    tasks: list[Task]
    out: Path


def _todo(grid: Grid) -> list[Task]:
    """The grid's tasks that are not done yet, after checking that its folder, tasks and rings are sound."""
    from carl_lib.evaluation.rollout import rollout_identity

    check_writable(grid.out)
    check_folders(grid.tasks, grid.out)
    for family in {get_method(t.method).family for t in grid.tasks}:  # here, once, not in every worker
        check_ring(starting_ring(grid.cfg.ring, family))
    # the parameters and file digests once per method and penetration, the seed per task
    keys = {(t.method, t.penetration) for t in grid.tasks}
    base = {key: rollout_identity(grid.cfg, *key, 0) for key in keys}
    return [t for t in grid.tasks if not is_done(t, grid.out, {**base[(t.method, t.penetration)], "seed": t.seed})]


def run_grids(
    grids: list[Grid], workers: int | None = None, progress: bool = True, address: str | None = None
) -> list[dict]:
    """:func:`run_grid` of several grids (each its own profile and folder) in one pool, and the standing checks of
    those on the twin beside them, so that no worker waits for one grid's last rollout before the next grid's
    start; returns each grid's timing, in order (its wall time: until its own last rollout). Every grid's standing
    check must agree with its twin rollouts, else :class:`TwinDriftError` names every rollout that differs.
    A grid's wall time and steps per second count from the pool's start, so a later grid's include the wait."""
    grids = [Grid(g.cfg, g.tasks, Path(g.out).resolve()) for g in grids]  # workers elsewhere (Ray) resolve nothing
    if not grids:
        return []
    if len({g.out for g in grids}) < len(grids):  # two grids' workers would write the same rollout folders at once
        raise ValueError(f"grids run together need folders of their own, got {[str(g.out) for g in grids]}")
    engines = {g.cfg.engine for g in grids}
    if len(engines) > 1:
        raise ValueError(f"grids run together share one engine, got {sorted(engines)}")
    checks = _standing_check_grids(grids)
    every = grids + list(checks.values())
    todo = [_todo(g) for g in every]
    requested = workers or grids[0].cfg.rollout.workers
    jobs = [
        (k, job)
        for k, (g, t) in enumerate(zip(every, todo))
        for job in batches(t, g.cfg.rollout.backend, requested, batch_rings(g.cfg))
    ]
    workers = max(1, min(requested, len(jobs) or 1))
    start = time.perf_counter()
    finished = [start] * len(every)
    durations: list[list[float]] = [[] for _ in every]
    if jobs:
        _run_jobs(every, todo, jobs, workers, engines.pop(), address, progress, finished, durations)
    timings = []
    for k, g in enumerate(grids):
        wall = finished[k] - start
        steps = len(todo[k]) * (g.cfg.rollout.total_steps + 1)
        timings.append(
            {
                "wall_s": wall,
                "rollouts_run": len(todo[k]),
                "rollouts_skipped": len(g.tasks) - len(todo[k]),
                "workers": workers,
                "steps_per_s": steps / wall if todo[k] else float("nan"),
                "rollout_mean_s": sum(durations[k]) / len(durations[k]) if durations[k] else float("nan"),
            }
        )
    _check_against_sumo(grids, checks, timings)
    return timings


def _standing_check_grids(grids: list[Grid]) -> dict[int, Grid]:
    """Grid index -> its standing check's grid: a sample of a twin grid's tasks again in SUMO."""
    checks = {}
    for i, g in enumerate(grids):
        if g.cfg.rollout.backend == "twin" and g.cfg.rollout.sumo_check_seeds:
            sample = check_sample(g.tasks, g.cfg.rollout.sumo_check_seeds)
            checks[i] = Grid(g.cfg.replace(rollout={"backend": "libsumo"}), sample, g.out / SUMO_CHECK)
    return checks


def _run_jobs(every, todo, jobs, workers: int, engine: str, address, progress: bool, finished, durations) -> None:
    """Every job in one pool of ``workers``, recording each grid's last finish and its rollouts' durations; a
    local worker that dies (killed, out of memory) breaks the pool: its unfinished rollouts run once more."""
    from carl_lib.progress import progress_bar as tqdm

    bar = tqdm(total=sum(map(len, todo)), desc="rollouts", disable=not progress)
    # spawned workers, one libsumo each, that import the modules registering the methods (e.g. carl_lib.rl's)
    # and the metrics they record
    methods = {t.method for ts in todo for t in ts}
    modules = sorted(set(registering_modules(methods)) | set(metric_modules()))
    dicts = [g.cfg.to_dict() for g in every]
    remaining = list(jobs)
    for attempt in (1, 2):
        try:
            with worker_pool(engine, workers, modules, address) as pool:
                futures = {pool.submit(_run_tasks, dicts[k], job, str(every[k].out)): (k, job) for k, job in remaining}
                for fut in as_completed(futures):
                    done, seconds = fut.result()
                    k, job = futures[fut]
                    remaining.remove((k, job))
                    durations[k].extend([seconds / len(done)] * len(done))
                    finished[k] = time.perf_counter()
                    bar.update(len(done))
            break
        except BrokenProcessPool:
            named = ", ".join(f"{t.method} {t.penetration:g} seed {t.seed}" for _, job in remaining for t in job)
            if attempt == 2:
                raise RuntimeError(
                    f"a worker process died twice, running {named[:400]}: see its log above, or run these "
                    "rollouts alone (python -m carl_lib rollout --workers 1) to find the one that fails"
                ) from None
            warnings.warn(f"a worker process died; its pool's unfinished rollouts run once more: {named[:400]}")
    bar.close()


def _check_against_sumo(grids: list[Grid], checks: dict[int, Grid], timings: list[dict]) -> None:
    """Each standing check against its twin grid, noted in the grid's timing; :class:`TwinDriftError` naming every
    metric that differs."""
    drift, drifted = [], []
    for i, check in checks.items():
        found = compare_with_sumo(check.tasks, grids[i].out, check.out)
        if found:
            drift.extend(found)
            drifted.append(str(check.out))
        timings[i]["sumo_check"] = {"compared": len(check.tasks), "folder": str(check.out)}
    if drift:
        folders = ", ".join(drifted)
        raise TwinDriftError(
            f"the twin no longer runs as SUMO does on {len(drift)} metric(s) of the standing check ({folders}); "
            "run these methods with rollout.backend: libsumo until the twin is mended:\n  " + "\n  ".join(drift)
        )


SUMO_CHECK = "_sumo_check"
"""The folder, inside a twin grid's, of its standing check's SUMO rollouts."""


class TwinDriftError(RuntimeError):
    """A twin rollout's metrics differ from SUMO's for the same rollout."""


def check_sample(tasks: list[Task], n_seeds: int) -> list[Task]:
    """The standing check's sample: the ``n_seeds`` lowest seeds of every method and penetration of ``tasks``."""
    cells: dict[tuple[str, float], list[Task]] = {}
    for t in tasks:
        cells.setdefault((t.method, t.penetration), []).append(t)
    return [t for cell in cells.values() for t in sorted(cell, key=lambda t: t.seed)[:n_seeds]]


def twin_differences(twin: dict, sumo: dict) -> list[str]:
    """The metrics (and collision counts) of one rollout on which the twin and SUMO disagree beyond each metric's
    ``twin_tolerance``."""
    from carl_lib.evaluation.metric_registry import METRICS

    found = []
    for name, metric in METRICS.items():
        a, b = twin[name], sumo[name]  # None: not finite (metrics.json writes an infinite TTC so), or NaN
        if a == b:
            continue
        if a is None or b is None or not abs(a - b) <= metric.twin_tolerance * max(abs(a), abs(b)):
            found.append(f"{name}: twin {a!r}, SUMO {b!r}")
    if twin["collisions"] != sumo["collisions"]:
        found.append(f"collisions: twin {twin['collisions']}, SUMO {sumo['collisions']}")
    return found


def compare_with_sumo(sample: list[Task], twin_out: Path, sumo_out: Path) -> list[str]:
    """Every metric on which a twin rollout of ``sample`` differs from its SUMO rollout, named by rollout."""
    drift = []
    for t, twin, sumo in zip(sample, load_metrics(sample, twin_out), load_metrics(sample, sumo_out)):
        drift += [f"{t.method} {t.penetration:g} seed {t.seed}: {d}" for d in twin_differences(twin, sumo)]
    return drift


def load_metrics(tasks: list[Task], out: Path) -> list[dict]:
    """metrics.json of every task, in task order."""
    return [read_json(t.folder(out) / "metrics.json") for t in tasks]
