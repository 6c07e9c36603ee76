"""One evaluation rollout: warm-up, RVs switch on, perturbations, metric window (facts §1 "Timing").

:func:`simulate` runs the ring and returns the recorded arrays (:func:`simulate_batch`: one method's rollouts at
any penetrations, one per seed, side by side on the twin); :func:`rollout_metrics` turns them into every
registered metric (:mod:`carl_lib.evaluation.metric_registry`: the paper's four and more); :func:`write_rollout`
stores ``trajectory.parquet`` and ``metrics.json`` atomically (:func:`run_rollouts` a batch of them).
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from carl_lib import numeric_platform
from carl_lib.artifacts import file_digest, provenance, publish_dir, relative_paths, write_json
from carl_lib.config import REPO_ROOT, ROLLOUT_READS, Config, RolloutConfig, choices
from carl_lib.evaluation.kernel_rollout import compiled_wanted, empty_arrays, kernel_loop, kernel_runs, reference_loop
from carl_lib.evaluation.methods import get_method
from carl_lib.evaluation.metric_registry import MetricWindow, compute_all
from carl_lib.evaluation.metric_registry import versions as metric_versions
from carl_lib.parallel import deferred_stop
from carl_lib.perturbation.sampler import CloseHeadwayModel, PerturbationSchedule, for_family, sample_schedule
from carl_lib.sim.control import FleetController
from carl_lib.sim.ring import Fleet, RingState, make_fleet, rv_count, starting_ring
from carl_lib.sim.sumo_ring import SumoRing
from carl_lib.sim.twin_ring import stack_fleets

ROLLOUT_BACKENDS = choices(RolloutConfig, "backend")
REFERENCE_BACKEND = "libsumo"


class RolloutConfigError(ValueError):
    """A rollout's steps or windows do not fit together."""


@dataclass
class Recording:
    """Arrays of shape (recorded steps, vehicles); row r is the state after ``steps[r]`` steps."""

    steps: np.ndarray
    travelled: np.ndarray
    speed: np.ndarray
    gap: np.ndarray
    leader_speed: np.ndarray
    fuel_mg_per_s: np.ndarray
    perturbed: np.ndarray
    """Whether a perturbation drove the vehicle's acceleration out of this row's state."""
    fleet: Fleet
    schedule: PerturbationSchedule | None
    collisions: int
    """Steps x vehicles with a negative gap (overlaps)."""
    bc_calls: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    summary_steps: np.ndarray | None = None
    """The steps of ``summary_speed``: every ``SUMMARY_EVERY``-th from the first recorded one, over the whole run
    even where the arrays above cover only part of it (None: the arrays' own rows)."""
    summary_speed: np.ndarray | None = None
    start_travelled: np.ndarray | None = None
    """Each vehicle's distance travelled at the first recorded step, from which ``odometer_m`` counts (None: the
    arrays' first row)."""

    def rows(self, start_step: int, end_step: int) -> slice:
        lo, hi = np.searchsorted(self.steps, [start_step, end_step])
        if self.steps[lo] != start_step or hi - lo != end_step - start_step:
            raise RolloutConfigError(f"steps [{start_step}, {end_step}) were not recorded")
        return slice(lo, hi)


def check_rollout(cfg: Config, perturb: bool = True) -> None:
    r, p = cfg.rollout, cfg.perturbation
    if not 0 < r.window_start_step < r.window_end_step <= r.total_steps:
        raise RolloutConfigError(
            f"metric window [{r.window_start_step}, {r.window_end_step}) must lie inside (0, {r.total_steps}]"
        )
    if perturb and not 0 <= p.start_step < p.end_step <= r.total_steps:
        raise RolloutConfigError(
            f"perturbation window [{p.start_step}, {p.end_step}) must lie inside [0, {r.total_steps}]"
        )


NOISE_BLOCK_STEPS = 500
"""Steps of IDM noise a rollout draws at once: its noise generators draw nothing else, so a block is the same
stream as step by step, at a fraction of the calls."""


def rollout_rngs(cfg: Config, seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """Independent generators for the IDM noise, the perturbation schedule and the RV driver (e.g. sampled policy
    actions) of rollout ``seed``. Spawned children do not depend on how many are spawned, so adding one leaves the
    others' streams unchanged."""
    return tuple(np.random.default_rng(s) for s in np.random.SeedSequence([cfg.seed, seed]).spawn(3))


def simulate(
    cfg: Config,
    method: str,
    penetration: float,
    seed: int,
    bc_model: CloseHeadwayModel | None = None,
    perturb: bool = True,
    record_from: int = 0,
    backend: str | None = None,
) -> Recording:
    """Run one rollout of ``cfg.rollout.total_steps`` steps and record every step from ``record_from``; without
    ``bc_model``, the profile's (:func:`profile_bc_model`)."""
    bc_model = bc_model if bc_model is not None else profile_bc_model(cfg, perturb)
    return simulate_batch(cfg, method, penetration, [seed], bc_model, perturb, record_from, backend)[0]


def profile_bc_model(cfg: Config, perturb: bool = True):
    """The behavioural-cloning model the profile names (``perturbation.bc_model_path``) when its rings are
    perturbed, else None."""
    if not (perturb and cfg.perturbation.bc_model_path):
        return None
    from carl_lib.models.imitation import BCModel

    return BCModel.load(bc_model_file(cfg))


def per_seed(penetration: float | Sequence[float], seeds: Sequence[int]) -> list[float]:
    """One penetration per seed, from one for all of them or a sequence of one each."""
    shares = [penetration] * len(seeds) if np.ndim(penetration) == 0 else list(penetration)
    if len(shares) != len(seeds):
        raise ValueError(f"{len(shares)} penetrations for {len(seeds)} seeds: give one, or one per seed")
    return shares


def simulate_batch(
    cfg: Config,
    method: str,
    penetration: float | Sequence[float],
    seeds: list[int],
    bc_model: CloseHeadwayModel | None = None,
    perturb: bool = True,
    record_from: int = 0,
    backend: str | None = None,
    detail: tuple[int, int] | None = None,
) -> list[Recording]:
    """Rollouts of one method for several seeds, one per seed, at one penetration or at one per seed.

    Every vehicle's state is recorded from step ``record_from`` on, or only over the steps ``detail`` (first and
    last, both included) when given; the speeds for :func:`speed_series` always from ``record_from`` on, every
    ``SUMMARY_EVERY`` steps, so that a rollout that needs only its metric window keeps a fifth of the rows.

    SUMO runs one ring per process, so ``libsumo`` and ``traci`` take one seed; the twin steps all of them as
    rings side by side, whatever their penetrations. Each ring draws its noise, perturbations and RV driver's
    randomness from its own seed's generators (and the BC model is called ring by ring), so a seed's rollout is the
    one it would be alone, bit for bit. ``backend`` defaults to ``cfg.rollout.backend``.
    """
    check_rollout(cfg, perturb)
    backend = backend or cfg.rollout.backend
    if backend not in ROLLOUT_BACKENDS and backend != "traci":
        raise ValueError(f"backend must be one of {ROLLOUT_BACKENDS} (or 'traci'), got {backend!r}")
    if backend != "twin" and len(seeds) != 1:
        raise ValueError(f"the {backend} backend runs one ring per process: pass one seed, not {len(seeds)}")
    total = cfg.rollout.total_steps
    first, last = detail or (record_from, total)
    if not record_from <= first <= last <= total:
        raise ValueError(f"detail {detail} must lie within the recorded steps [{record_from}, {total}]")
    batch = _Batch.of(cfg, method, per_seed(penetration, seeds), seeds, bc_model, perturb)
    summary_steps = np.arange(record_from, total + 1, SUMMARY_EVERY)
    out = empty_arrays((last + 1 - first, batch.n_rings * batch.ring.n_vehicles), len(summary_steps), batch.n_rings)
    steps = (total, record_from, first, SUMMARY_EVERY)
    with make_backend(batch.ring, batch.fleets[0], backend, total + 1, batch.n_rings) as sim:
        if compiled_wanted() and kernel_runs(batch.controller, sim, bool(batch.drivers)):
            kernel_loop(sim, batch.controller, NOISE_BLOCK_STEPS, steps, out, batch.drivers, _driver_accel)
        else:
            reference_loop(sim, batch.controller, batch.drivers, _driver_accel, batch.ring, steps, out)
    return batch.recordings(out, np.arange(first, last + 1), summary_steps, backend)


@dataclass
class _Batch:
    """What one batch of rings starts from: its ring, each ring's fleet, streams and perturbations, the fleet's
    controller and the RV drivers (policies) of a driven method."""

    ring: Any
    fleets: list[Fleet]
    schedules: list
    controller: FleetController
    drivers: list | None
    bc_model: CloseHeadwayModel | None

    @property
    def n_rings(self) -> int:
        return len(self.fleets)

    @classmethod
    def of(cls, cfg: Config, method: str, shares: list[float], seeds: list[int], bc_model, perturb: bool):
        spec = get_method(method)
        ring = starting_ring(cfg.ring, spec.family)
        n = ring.n_vehicles
        roles = {"rl": spec.family == "rl", "leads_followers": spec.leads_followers, "wu_type": spec.wu_type}
        roles["dispersed"] = spec.wu_type and cfg.rv.wu_placement == "dispersed"
        fleet_of = {p: make_fleet(n, p, method, spec.controller, **roles) for p in dict.fromkeys(shares)}
        fleets = [fleet_of[p] for p in shares]
        rngs = [rollout_rngs(cfg, seed) for seed in seeds]
        perturbation = for_family(cfg.perturbation, spec.family)
        schedules = [
            sample_schedule(perturbation, np.flatnonzero(~f.is_rv), n, ring.step_s, r[1]) if perturb else None
            for f, r in zip(fleets, rngs)
        ]
        batch_fleet = fleets[0] if len(seeds) == 1 else stack_fleets(fleets)
        controller = FleetController(
            cfg, batch_fleet, [r[0] for r in rngs], schedules, bc_model, noise_block=NOISE_BLOCK_STEPS
        )
        drivers = [spec.driver(cfg, p, r[2]) for p, r in zip(shares, rngs)] if spec.driver else None
        return cls(ring, fleets, schedules, controller, drivers, bc_model)

    def recordings(self, out, steps: np.ndarray, summary_steps: np.ndarray, backend: str) -> list[Recording]:
        """One :class:`Recording` per ring from the batch's arrays (``out`` of :func:`empty_arrays`)."""
        n = self.ring.n_vehicles
        recordings = []
        for b, fleet in enumerate(self.fleets):
            cols = slice(b * n, (b + 1) * n)
            hold = _hold_info(self.drivers, b, self.ring.warmup_steps)
            recordings.append(
                Recording(
                    steps=steps,
                    perturbed=out.perturbed[:, cols],
                    fleet=fleet,
                    schedule=self.schedules[b],
                    collisions=int(out.collisions[b]),
                    bc_calls=int(self.controller.bc_calls_per_ring[b]),
                    info={"bc_model": self.bc_model is not None, "backend": backend, **hold},
                    **{k: v[:, cols] for k, v in out.rec.items()},
                    summary_steps=summary_steps,
                    summary_speed=out.summary_speed[:, cols],
                    start_travelled=out.start_travelled[cols],
                )
            )
        return recordings


def _hold_info(drivers: list | None, ring: int, warmup_steps: int) -> dict:
    """The steps on which a leader's test-time free-flow hold set its action to 0 (``held_steps``), if it has one."""
    hold = getattr(drivers[ring], "hold", None) if drivers else None
    return {"held_steps": warmup_steps + np.asarray(hold.held_calls, dtype=int)} if hold is not None else {}


def _driver_accel(drivers: list, state: RingState, n_rings: int) -> np.ndarray:
    """The RV accelerations of every ring's driver (policies), in fleet order."""
    if n_rings == 1:
        return drivers[0](state)
    n = len(state.speed) // n_rings
    parts = []
    for b, driver in enumerate(drivers):
        cols = slice(b * n, (b + 1) * n)
        ring_state = RingState(state.step, state.travelled[cols], state.speed[cols], state.fuel_mg_per_s[cols])
        parts.append(np.asarray(driver(ring_state), dtype=float))
    return np.concatenate(parts)


def make_backend(ring, fleet: Fleet, backend: str, max_steps: int, n_rings: int = 1):
    """SUMO through libsumo or TraCI (one ring), or the NumPy twin (``n_rings`` side by side)."""
    if backend == "twin":
        from carl_lib.sim.twin_ring import TwinRing

        return TwinRing(ring, n_rings, sumo_positions=True)  # rollouts equal to SUMO's
    return SumoRing(ring, fleet, backend=backend, max_steps=max_steps)


def safety_vehicles(cfg: Config, fleet: Fleet) -> np.ndarray:
    """RVs; for the 100 % HV baseline every vehicle (paper) or vehicle 0 only (the original)."""
    if fleet.n_rv:
        return np.flatnonzero(fleet.is_rv)
    if cfg.metrics.baseline_safety_scope == "first":
        return np.array([0])
    return np.arange(len(fleet.ids))


def rollout_metrics(cfg: Config, rec: Recording) -> dict[str, Any]:
    """Every registered metric over the metric window (:mod:`carl_lib.evaluation.metric_registry`: worst-case TTC
    and DRAC of the safety vehicles, fuel economy and throughput of all vehicles, ...), and what the window was."""
    w = rec.rows(cfg.rollout.window_start_step, cfg.rollout.window_end_step)
    ring = cfg.ring
    who = safety_vehicles(cfg, rec.fleet)
    window = MetricWindow(
        cfg, rec.gap[w], rec.speed[w], rec.leader_speed[w], rec.travelled[w], rec.fuel_mg_per_s[w], who
    )
    n_perturbations = 0 if rec.schedule is None else len(rec.schedule)
    return {
        **compute_all(window),
        "window": {
            "start_step": cfg.rollout.window_start_step,
            "end_step": cfg.rollout.window_end_step,
            "start_s": cfg.rollout.window_start_step * ring.step_s,
            "end_s": cfg.rollout.window_end_step * ring.step_s,
        },
        "safety_vehicles": [rec.fleet.ids[i] for i in who],
        "collisions": rec.collisions,
        "n_rv": rec.fleet.n_rv,
        "n_perturbations": n_perturbations,
        "bc_model_used": rec.info.get("bc_model", False),
        "bc_model_calls": rec.bc_calls,
        "speed_series": speed_series(rec),
    }


SUMMARY_EVERY = 10
"""Steps between two rows of a rollout's speed series (1 s at 0.1 s steps)."""


def speed_series(rec: Recording) -> dict:
    """Mean and std across vehicles of the speed, every ``SUMMARY_EVERY`` steps from the first recorded one."""
    if rec.summary_speed is not None:
        steps, speed = rec.summary_steps, rec.summary_speed
    else:
        steps, speed = rec.steps[::SUMMARY_EVERY], rec.speed[::SUMMARY_EVERY]
    return {
        "step": steps.tolist(),
        "mean_mps": speed.mean(axis=1).round(4).tolist(),
        "std_mps": speed.std(axis=1, ddof=1).round(4).tolist(),
    }


def arrow_column(values: np.ndarray):
    """A NumPy array (float64, int32, int8 or bool) as an Arrow array of the same values, built from its buffer:
    ``pa.array`` asks pandas whether its input is a pandas object and so loads pandas (0.2 s a process)."""
    import pyarrow as pa

    values = np.ascontiguousarray(values).ravel()
    if values.dtype == bool:
        data = pa.py_buffer(np.packbits(values, bitorder="little"))  # Arrow's booleans: bits, least significant first
        return pa.Array.from_buffers(pa.bool_(), len(values), [None, data])
    kinds = {np.dtype(np.float64): pa.float64(), np.dtype(np.int32): pa.int32(), np.dtype(np.int8): pa.int8()}
    return pa.Array.from_buffers(kinds[values.dtype], len(values), [None, pa.py_buffer(values)])


def dictionary_column(codes: np.ndarray, labels: list[str]):
    """The strings ``labels[codes]`` dictionary-encoded as arrow's ``dictionary_encode`` would give them (each
    distinct string once, in order of first appearance), without a Python string per row."""
    import pyarrow as pa

    codes = np.asarray(codes).ravel()
    distinct = list(dict.fromkeys(labels))  # labels may repeat (the IDM baseline's controller is "idm" twice)
    canonical = np.array([distinct.index(label) for label in labels])[codes]
    hits = [canonical == k for k in range(len(distinct))]  # few distinct strings: one pass each
    first = {k: int(hit.argmax()) for k, hit in enumerate(hits) if hit.any()}
    order = sorted(first, key=first.get)
    position = np.empty(len(distinct), dtype=np.int32)
    position[order] = np.arange(len(order), dtype=np.int32)
    texts = [distinct[i].encode() for i in order]  # Arrow's strings: UTF-8 bytes and their 32-bit offsets
    offsets = np.cumsum([0, *map(len, texts)]).astype(np.int32)
    strings = pa.Array.from_buffers(
        pa.string(), len(texts), [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(texts))]
    )
    return pa.DictionaryArray.from_arrays(arrow_column(position[canonical]), strings)


def trajectory_table(cfg: Config, rec: Recording, rows: slice | None = None):
    """One row per vehicle per step, with the columns of ``trajectory.parquet``. Every column describes the same
    step: ``accel_mps2`` is the realised acceleration into the row's state, and ``perturbed`` says whether a
    perturbation set it (the transition from the previous row)."""
    import pyarrow as pa

    rows = rows or slice(None)
    start = rec.travelled[0] if rec.start_travelled is None else rec.start_travelled
    steps = rec.steps[rows]
    n_t, n_v = len(steps), len(rec.fleet.ids)
    ring = cfg.ring
    speed = rec.speed[rows]
    first = rows.start in (None, 0)
    prev_speed = np.vstack([speed[:1], speed[:-1]]) if first else rec.speed[rows.start - 1 : rows.stop - 1]
    accel = (speed - prev_speed) / ring.step_s
    into_perturbed = (
        np.vstack([np.zeros((1, n_v), dtype=bool), rec.perturbed[rows][:-1]])
        if first
        else rec.perturbed[rows.start - 1 : rows.stop - 1]
    )
    ids = list(rec.fleet.ids)
    vehicle = np.tile(np.arange(n_v), n_t)
    is_rv = np.broadcast_to(rec.fleet.is_rv, (n_t, n_v))
    rv_on = (steps[:, None] >= ring.warmup_steps) & is_rv
    leader = np.roll(np.arange(n_v), -1)
    columns = {
        "step": arrow_column(np.repeat(steps, n_v).astype(np.int32)),
        "time_s": arrow_column(np.repeat(steps * ring.step_s, n_v)),
        "vehicle_id": dictionary_column(vehicle, ids),
        "kind": dictionary_column(is_rv.astype(np.int8), ["hv", "rv"]),
        "controller": dictionary_column(rv_on.astype(np.int8), ["idm", rec.fleet.method]),
        "ring_pos_m": arrow_column(np.mod(rec.travelled[rows], ring.length_m).ravel()),
        "odometer_m": arrow_column((rec.travelled[rows] - start).ravel()),
        "speed_mps": arrow_column(speed.ravel()),
        "accel_mps2": arrow_column(accel.ravel()),
        "gap_m": arrow_column(rec.gap[rows].ravel()),
        "leader_id": dictionary_column(leader[vehicle], ids),
        "leader_speed_mps": arrow_column(rec.leader_speed[rows].ravel()),
        "fuel_mg_per_s": arrow_column(rec.fuel_mg_per_s[rows].ravel()),
        "perturbed": arrow_column(into_perturbed.ravel()),
    }
    # from arrays, not from a dict: pa.table(dict) asks pandas whether the dict is a frame, loading it
    return pa.Table.from_arrays(list(columns.values()), names=list(columns))


def bc_model_file(cfg: Config) -> Path:
    """The profile's behavioural-cloning model; a relative path is taken from the repository's root."""
    return REPO_ROOT / cfg.perturbation.bc_model_path


def input_digests(cfg: Config, method: str, penetration: float) -> dict[str, str]:
    """SHA-256 of the files a rollout reads besides its parameters (the BC model; an RL method's policies and
    classifier), by role: a retrained model makes the rollouts made with the old one stale, wherever it lies."""
    files = dict(get_method(method).files(cfg, penetration))
    if cfg.perturbation.bc_model_path:
        files["bc_model"] = bc_model_file(cfg)
    return {role: file_digest(p) for role, p in sorted(files.items()) if p.is_file()}


ROLLOUT_SCHEMA = 2
"""Version of ``metrics.json``: raise it when a rollout's metrics change, so that older rollouts are redone."""

TWIN_SCHEMA = 3
"""Version of the twin's rollouts (2: positions kept on arcs as SUMO keeps them, rollouts equal to SUMO's; 3: fuel
cut off at SUMO's own coasting threshold): twin rollouts of another version are redone, SUMO's are not touched."""


def rollout_identity(cfg: Config, method: str, penetration: float, seed: int) -> dict:
    """Everything that decides a rollout's result: the task, the parameters it reads and the digests of the files
    it reads. A rollout on disk with another identity is redone; workers, seed counts or method lists are not
    part of it."""
    params = ROLLOUT_READS.of(cfg.identity())
    if "plugins" in params:  # a plugin controller's section moves its own rollouts, no other method's
        params["plugins"] = {k: v for k, v in params["plugins"].items() if k == method}
        if not params["plugins"]:
            del params["plugins"]
    backend = params["rollout"].get("backend")
    if backend == REFERENCE_BACKEND:
        del params["rollout"]["backend"]  # SUMO rollouts made before backends were a choice stay valid
    return json.loads(
        json.dumps(
            {
                "schema": ROLLOUT_SCHEMA,
                "metrics": metric_versions(),  # a metric added or changed: the rollouts are redone
                **({"twin_schema": TWIN_SCHEMA} if backend == "twin" else {}),
                "numeric_platform": numeric_platform.describe()["id"],  # other kernels, other bits
                "method": method,
                "penetration": penetration,
                "n_rv": rv_count(cfg.ring.n_vehicles, penetration),
                "seed": seed,
                "parameters": params,
                "inputs": input_digests(cfg, method, penetration),
            }
        )
    )


ROLLOUT_FILES = ("metrics.json", "trajectory.parquet")
DIGESTS = "digests.json"
"""A rollout folder's record of its files' SHA-256 as written: a resumed grid counts the rollout done only if its
files still have them."""


def write_rollout(
    cfg: Config,
    rec: Recording,
    method: str,
    penetration: float,
    seed: int,
    out_dir: Path,
    made_with: dict | None = None,
) -> dict:
    """Write ``trajectory.parquet`` and ``metrics.json`` into ``out_dir`` in one atomic directory rename.
    ``made_with``: the :func:`~carl_lib.artifacts.provenance` to record (a batch looks it up once)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    result = rollout_metrics(cfg, rec)
    result.update(
        relative_paths(
            {
                "method": method,
                "penetration": penetration,
                "seed": seed,
                "parameters": {k: v for k, v in cfg.to_dict().items() if k != "engine"},  # engine: where, not what
                "inputs": input_digests(cfg, method, penetration),
                "identity": rollout_identity(cfg, method, penetration, seed),
                "provenance": made_with or provenance(),
            }
        )  # paths relative to the repository or the artifacts root: a rollout's bytes do not name the checkout
    )
    with deferred_stop(), tempfile.TemporaryDirectory(dir=out_dir.parent, prefix=f".{out_dir.name}.") as tmp:
        tmp_dir = Path(tmp) / "rollout"
        tmp_dir.mkdir()
        scope = cfg.rollout.trajectory
        if scope != "none":
            in_window = scope in ("window", "rv_window")
            rows = rec.rows(cfg.rollout.window_start_step, cfg.rollout.window_end_step) if in_window else None
            table = trajectory_table(cfg, rec, rows)
            if scope == "rv_window":  # the driving checks' rows only
                table = table.filter(arrow_column(np.tile(rec.fleet.is_rv, table.num_rows // len(rec.fleet.ids))))
            # dictionaries for the string columns only (the numbers' cost time and space); the floats' bytes split
            # by significance, which LZ4 packs smaller than zstd packs them whole and in four fifths of its time
            strings = [f.name for f in table.schema if pa.types.is_dictionary(f.type)]
            floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
            pq.write_table(
                table,
                tmp_dir / "trajectory.parquet",
                compression="lz4",
                use_dictionary=strings,
                use_byte_stream_split=floats,
            )
        write_json(tmp_dir / "metrics.json", result)
        write_json(
            tmp_dir / DIGESTS,
            {name: file_digest(tmp_dir / name) for name in ROLLOUT_FILES if (tmp_dir / name).exists()},
        )
        publish_dir(tmp_dir, out_dir)
    return result


def run_rollout(
    cfg: Config, method: str, penetration: float, seed: int, out_dir: Path, bc_model: CloseHeadwayModel | None = None
) -> dict:
    """Simulate and write one rollout; returns its metrics. Only a trajectory limited to the metric window is
    recorded from the window on; otherwise every step is, so that ``speed_series`` covers the whole run (Fig. 4
    needs the stabilisation before the perturbations)."""
    return run_rollouts(cfg, method, penetration, [seed], [out_dir], bc_model)[0]


def run_rollouts(
    cfg: Config,
    method: str,
    penetration: float | Sequence[float],
    seeds: list[int],
    out_dirs: list[Path],
    bc_model: CloseHeadwayModel | None = None,
) -> list[dict]:
    """:func:`run_rollout` for several seeds of one method, at one penetration or at one per seed, on
    ``cfg.rollout.backend`` (the twin runs them at once)."""
    shares = per_seed(penetration, seeds)
    bc_model = bc_model if bc_model is not None else profile_bc_model(cfg)
    r = cfg.rollout
    record_from = r.window_start_step - 1 if r.trajectory == "window" else 0
    # every vehicle's state over the metric window only (and the step before it, for the first accelerations),
    # unless the whole trajectory is asked for; the speed series covers the whole run in any case
    detail = None if r.trajectory == "full" else (r.window_start_step - 1, r.window_end_step)
    recs = simulate_batch(
        cfg, method, shares, seeds, bc_model, record_from=record_from, backend=r.backend, detail=detail
    )
    made_with = provenance()
    return [
        write_rollout(cfg, rec, method, p, seed, out, made_with)
        for rec, p, seed, out in zip(recs, shares, seeds, out_dirs)
    ]
