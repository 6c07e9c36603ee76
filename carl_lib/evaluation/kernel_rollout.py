"""A classical rollout on the twin through the compiled kernel (:mod:`carl_lib.sim.twin_kernel`), and the NumPy
loop it replaces, which stays the reference (``CARL_KERNELS=numpy`` runs it).

Both fill the same :class:`StepArrays` from the same prepared rollout (fleet controller, ring, recording range),
so a rollout's bytes do not depend on which one ran: ``tests/test_twin_kernel.py`` holds them equal on every
controller the kernel knows. RL methods (a policy drives the RVs), SUMO's backends and controllers registered from
outside the library run the NumPy loop.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from carl_lib.sim.control import FleetController
from carl_lib.sim.ring import RingState, neighbourhood

KERNELS_SWITCH = "CARL_KERNELS"
"""``numpy`` runs the NumPy reference instead of the compiled kernels (same bytes, slower)."""


@dataclass
class StepArrays:
    """What a rollout's loop records (see :class:`carl_lib.evaluation.rollout.Recording`)."""

    rec: dict[str, np.ndarray]
    perturbed: np.ndarray
    summary_speed: np.ndarray
    start_travelled: np.ndarray
    collisions: np.ndarray


def compiled_wanted() -> bool:
    """Whether the compiled kernels run where they can (the default) or the NumPy reference everywhere."""
    value = os.environ.get(KERNELS_SWITCH, "compiled")
    if value not in ("compiled", "numpy"):
        raise ValueError(f"{KERNELS_SWITCH}={value!r}: use 'compiled' (the default) or 'numpy'")
    return value == "compiled"


def kernel_code(controller: FleetController, has_driver: bool = False) -> int | None:
    """The kernel's code for the RVs' controller (0: no RVs; ``GIVEN``: a driver's, e.g. a policy's), by its
    function: a controller registered under another name with a library function runs on the kernel too; None:
    one the kernel does not know."""
    from carl_lib.controllers import CONTROLLERS, bcm, follower_stopper, lacc, piws
    from carl_lib.sim import twin_kernel as k

    if not len(controller.rv_index):
        return 0
    if has_driver:
        return k.GIVEN
    library = {follower_stopper: "fs", piws: "piws", bcm: "bcm", lacc: "lacc"}
    codes = {"fs": k.FOLLOWER_STOPPER, "piws": k.PI_WITH_SATURATION, "bcm": k.BCM, "lacc": k.LACC}
    spec = controller.spec
    name = library.get(spec.accel) if spec else None
    if name is None or spec.init_memory is not CONTROLLERS[name].init_memory:  # memory the kernel does not know
        return None
    return codes[name]


def kernel_runs(controller: FleetController, sim, has_driver: bool) -> bool:
    """Whether the kernel can run this rollout on ``sim``: the twin keeping SUMO's arc positions, RVs (if any)
    driven by a controller it knows or by a driver (a policy)."""
    from carl_lib.sim.twin_kernel import MODELS, SCOPES
    from carl_lib.sim.twin_ring import TwinRing

    fs = controller.cfg.failsafe
    return (
        isinstance(sim, TwinRing)
        and sim.sumo_positions
        and sim.fuel  # the kernel always computes it
        and kernel_code(controller, has_driver) is not None
        and fs.scope in SCOPES
        and fs.model in MODELS
    )


def empty_arrays(shape: tuple[int, int], n_summary: int, n_rings: int) -> StepArrays:
    rec = {k: np.zeros(shape) for k in ("travelled", "speed", "gap", "leader_speed", "fuel_mg_per_s")}
    return StepArrays(
        rec,
        np.zeros(shape, dtype=bool),
        np.zeros((n_summary, shape[1])),
        np.zeros(shape[1]),
        np.zeros(n_rings, dtype=int),
    )


def reference_loop(sim, controller, drivers, driver_accel, ring, steps: tuple[int, int, int, int], out: StepArrays):
    """The NumPy loop: ``steps`` = total, record_from, first and last detail steps, ``summary_every``; fills
    ``out``."""
    total, record_from, first, every = steps
    n_rings = controller.n_rings
    n = ring.n_vehicles
    rec, shape = out.rec, out.perturbed.shape
    state = sim.reset()
    for step in range(total + 1):
        nb = neighbourhood(state, ring, n_rings)
        out.collisions += (nb.gap.reshape(n_rings, n) < 0).sum(axis=1)
        if step < total:
            rv_accel = driver_accel(drivers, state, n_rings) if drivers and step >= ring.warmup_steps else None
            accel, active = controller.accelerations(step, nb, rv_accel=rv_accel)
        if step == record_from:
            out.start_travelled[:] = state.travelled
        if step >= record_from and (step - record_from) % every == 0:
            out.summary_speed[(step - record_from) // every] = state.speed
        r = step - first
        if 0 <= r < shape[0]:
            rec["travelled"][r] = state.travelled
            rec["speed"][r] = state.speed
            rec["gap"][r] = nb.gap
            rec["leader_speed"][r] = nb.leader_speed
            rec["fuel_mg_per_s"][r] = state.fuel_mg_per_s
            if step < total:
                out.perturbed[r] = active
        if step < total:
            state = sim.step(accel)


def kernel_loop(
    twin,
    controller: FleetController,
    noise_block: int,
    steps: tuple[int, int, int, int],
    out: StepArrays,
    drivers=None,
    driver_accel=None,
):
    """The same rollout through :func:`carl_lib.sim.twin_kernel.advance`, ``noise_block`` steps of noise at a time
    (the reference's blocks, so the same numbers), ``drivers`` (policies, one per ring) asked for the RVs'
    accelerations at every step after warm-up as the reference asks them (``driver_accel``); fills ``out``."""
    from carl_lib.sim.twin_kernel import MODELS, SCOPES, advance, constants

    total, record_from, first, every = steps
    cfg, ring = controller.cfg, twin.ring
    n_rings, n = controller.n_rings, ring.n_vehicles
    n_all = n_rings * n
    last = first + out.perturbed.shape[0] - 1
    start = twin.reset()
    state = np.vstack([start.travelled, start.speed, start.fuel_mg_per_s, twin._lane_pos]).astype(float)
    edge = np.asarray(twin._edge, dtype=np.int64).copy()
    geometry = np.array(
        [
            n_rings,
            n,
            ring.length_m,
            ring.vehicle_length_m,
            ring.step_s,
            ring.speed_limit_mps,
            twin._lane_length,
            ring.warmup_steps,
            total,
            record_from,
            first,
            last,
            cfg.perturbation.close_headway_m,
            cfg.rv.accel_bound_mps2,
            every,
        ],
        dtype=float,
    )
    p = cfg.idm
    idm_p = np.array([p.a, p.b, p.T, p.delta, p.s0, p.v0], dtype=float)
    fs = cfg.failsafe
    v = controller.vtype
    failsafe = np.array([SCOPES[fs.scope], MODELS[fs.model], v.accel_mps2, v.decel_mps2, v.tau_s, v.delta], float)
    code = kernel_code(controller, bool(drivers))
    ctrl_p, history_steps = controller_parameters(code, controller.params)
    n_rv = len(controller.rv_index)
    memory, history = np.zeros((n_rv, 2)), np.zeros((n_rv, history_steps))
    table = controller._table if controller._table is not None else np.empty((0, n_all))
    table_start = controller._window_start
    bc_accel, close, rv_given = np.zeros(n_all), np.zeros(n_all, dtype=bool), np.zeros(n_rv)
    sumo_warmup = np.zeros(n_all, dtype=bool)
    sumo_warmup[controller.sumo_warmup_index] = True
    bc_calls, flags = np.zeros(n_rings, dtype=np.int64), np.zeros(3, dtype=np.int64)
    collisions = np.zeros(n_rings, dtype=np.int64)
    gap, v_lead = np.empty(n_all), np.empty(n_all)
    dummy_noise = np.zeros((1, n_all))
    models, bound = constants(), cfg.rv.accel_bound_mps2
    min_gap, rv_index = controller.min_gap.astype(float), controller.rv_index.astype(np.int64)  # once, not per call
    for lo in range(0, total + 1, noise_block):
        hi = min(lo + noise_block, total + 1)
        noise = controller.draw_noise(n_all, noise_block) if lo < total else dummy_noise
        at, ready = lo, -1
        while at < hi:
            stop = advance(
                at,
                hi,
                lo,
                models,
                geometry,
                idm_p,
                noise,
                table,
                table_start,
                bc_accel,
                rv_given,
                ready,
                controller.bc_model is not None,
                controller.fleet.is_rv,
                min_gap,
                sumo_warmup,
                rv_index,
                code,
                ctrl_p,
                memory,
                history,
                failsafe,
                state,
                edge,
                twin._offsets,
                *(out.rec[k] for k in ("travelled", "speed", "gap", "leader_speed", "fuel_mg_per_s")),
                out.perturbed,
                out.summary_speed,
                out.start_travelled,
                collisions,
                bc_calls,
                flags,
                gap,
                v_lead,
                close,
            )
            if stop < hi:  # what the kernel asks for at this step: the BC model's and the policies' accelerations
                if close.any():  # ring by ring, as the reference calls the model
                    _bc_accelerations(controller.bc_model, close, gap, state[1], v_lead, n, bc_accel)
                if drivers and stop >= ring.warmup_steps:
                    now = RingState(stop, state[0].copy(), state[1].copy(), state[2].copy())
                    # clipped here as the reference clips it: in the policy's precision (float32 for one ring)
                    rv_given[:] = np.clip(driver_accel(drivers, now, n_rings), -bound, bound)
                ready = stop
            at = stop
    out.collisions += collisions
    controller.bc_calls_per_ring += bc_calls
    if flags[2]:
        controller.warn_no_bc_model()


def _bc_accelerations(bc_model, close, gap, speed, v_lead, n, bc_accel) -> None:
    per_ring = close.reshape(-1, n)
    for b in np.flatnonzero(per_ring.any(axis=1)):
        mask = np.zeros_like(close)
        mask[b * n : (b + 1) * n] = per_ring[b]
        bc_accel[mask] = np.asarray(bc_model(gap[mask], speed[mask], v_lead[mask]))


def controller_parameters(code: int, params) -> tuple[np.ndarray, int]:
    """The kernel's parameter vector of controller ``code`` and its history length (PIWS; 1 otherwise)."""
    from carl_lib.sim import twin_kernel as k

    if code == k.FOLLOWER_STOPPER:
        values = [*params.dx0_m, *params.d_mps2, params.desired_speed_mps, float(params.third_branch_uses_ego_speed)]
    elif code == k.PI_WITH_SATURATION:
        values = [params.history_steps, params.v_catch_mps, params.g_lower_m, params.g_upper_m, params.gamma_m]
        values.append(params.max_accel_mps2)
    elif code == k.BCM:
        values = [params.k_d, params.k_v, params.k_c, params.desired_speed_mps]
    elif code == k.LACC:
        values = [params.k1, params.k2, params.h_s, params.tau_s, params.command_delay_steps]
    else:
        values = []
    history = int(params.history_steps) if code == k.PI_WITH_SATURATION else 1
    return np.array(values, dtype=float), history
