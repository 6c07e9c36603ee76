"""The twin's classical rollout step as one compiled kernel: neighbourhood, IDM with noise, perturbations, the RV
controller, the failsafe cap, SUMO's arc positions, HBEFA3 fuel and the recording, over all rings at once.

It computes exactly what the NumPy reference computes (:class:`~carl_lib.sim.control.FleetController` driving a
:class:`~carl_lib.sim.twin_ring.TwinRing` with ``sumo_positions``, as :func:`~carl_lib.evaluation.rollout.
simulate_batch` records it), bit for bit: every formula is the reference's, term by term in its order, no
``fastmath`` (no FMA contraction, no reassociation), NumPy's own rules for ``maximum``, ``minimum``, ``mod`` and
``power`` and its error model (a division by zero gives inf or NaN, as in NumPy, not an exception),
NumPy's pairwise summation where the reference takes a mean. ``tests/test_twin_kernel.py`` holds them equal on
every controller, the fuel model and whole rollouts. The code is compiled for numba's ``generic`` CPU without
Intel's SVML (:mod:`carl_lib.numeric_platform` pins both), so it does not depend on the CPU either.

What stays in Python: drawing the noise (NumPy's generators, a block of steps at a time, as the reference does),
the behavioural-cloning model (a matrix product whose bits are the BLAS's): the kernel stops at a step that needs
it, the caller fills in the model's accelerations and calls again from that step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FOLLOWER_STOPPER, PI_WITH_SATURATION, BCM, LACC, GIVEN = 1, 2, 3, 4, 5
"""The RV controllers the kernel drives, by code (0: none, a ring without RVs); ``GIVEN``: the caller gives the RVs'
accelerations at every step after warm-up (a policy's), as :func:`advance` asks for them."""
SCOPES = {"all": 0, "hv": 1, "none": 2}
MODELS = {"krauss": 0, "sumo_idm": 1}

C0, C1, C2, C3, C4, C5, SLOPE, AT_FULL, COAST_MIN, COAST_FULL, MASS_TERM, OFFSET, SPEED_TERM = range(13)
SUMO_EPS, SUMO_STEPPING, IDM_MIN_GAP = 13, 14, 15
"""Places in :func:`constants`' vector."""


def constants() -> np.ndarray:
    """The models' constants, read from the modules that define them at every call: numba caches a compiled
    function by its own file, so a constant it took from another module would outlive an edit of that module."""
    from carl_lib.controllers.idm import MIN_GAP_M
    from carl_lib.sim import fuel
    from carl_lib.sim.sumo_idm import IDM_STEPPING_S, SUMO_NUMERICAL_EPS

    values = [*fuel.PC_G_EU4_FUEL, fuel._SLOPE, fuel._AT_FULL_SPEED, fuel.COASTING_MIN_SPEED_MPS]
    values += [fuel.COASTING_FULL_SPEED_MPS, fuel._MASS_TERM, fuel._OFFSET, fuel._SPEED_TERM]
    return np.array([*values, SUMO_NUMERICAL_EPS, IDM_STEPPING_S, MIN_GAP_M], dtype=float)


@njit(cache=True, error_model="numpy")
def np_max(a, b):
    """NumPy's maximum of two floats: NaN propagates, a tie keeps the first."""
    return a if (a >= b or a != a) else b


@njit(cache=True, error_model="numpy")
def np_min(a, b):
    """NumPy's minimum of two floats: NaN propagates, a tie keeps the first."""
    return a if (a <= b or a != a) else b


@njit(cache=True, error_model="numpy")
def np_power(x, e):
    """NumPy's ``array ** e`` for a scalar ``e``: its fast paths (a square, a square root, ...), else libm's pow."""
    if e == 2.0:
        return x * x
    if e == 0.5:
        return math.sqrt(x)
    if e == 1.0:
        return x
    if e == -1.0:
        return 1.0 / x
    if e == 0.0:
        return 1.0
    return x**e


@njit(cache=True, error_model="numpy")
def np_mod(a, b):
    """NumPy's floating remainder: the sign of the divisor, a zero remainder signed as it."""
    m = np.fmod(a, b)
    if b == 0.0:
        return m
    if m != 0.0:
        if (b < 0.0) != (m < 0.0):
            m += b
    else:
        m = math.copysign(0.0, b)
    return m


@njit(cache=True, error_model="numpy")
def _block_sum(a, lo, n):
    """NumPy's sum of up to 128 numbers: in order below 8, else 8 accumulators added as a tree, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True, error_model="numpy")
def pairwise_sum(a, lo, n):
    """NumPy's pairwise summation of ``a[lo:lo + n]``: blocks of up to 128 (:func:`_block_sum`), longer runs split
    in halves (the first a multiple of 8) and their sums added. NumPy recurses; this walks the same tree with a
    stack (numba caches no recursive function)."""
    starts = np.empty(64, dtype=np.int64)
    sizes = np.empty(64, dtype=np.int64)
    left = np.empty(64)  # a node's left half's sum, once known
    has_left = np.zeros(64, dtype=np.bool_)
    top = 0
    starts[0], sizes[0], has_left[0] = lo, n, False
    while True:
        m = sizes[top]
        if m > 128:  # descend into the left half
            half = m // 2
            half -= half % 8
            top += 1
            starts[top], sizes[top], has_left[top] = starts[top - 1], half, False
            continue
        total = _block_sum(a, starts[top], m)
        top -= 1
        while top >= 0 and has_left[top]:  # both halves done: the node's sum goes up
            total = left[top] + total
            top -= 1
        if top < 0:
            return total
        left[top], has_left[top] = total, True  # the left half done: now the right one
        half = sizes[top] // 2
        half -= half % 8
        top += 1
        starts[top], sizes[top], has_left[top] = starts[top - 1] + half, sizes[top - 1] - half, False


@njit(cache=True, error_model="numpy")
def fuel_mg_per_s(v, a, c):
    """:func:`carl_lib.sim.fuel.hbefa3_fuel_mg_per_s` of one vehicle; ``c``: :func:`constants`."""
    rate = np_max(
        (c[C0] + c[C1] * a * v + c[C2] * a * a * v + c[C3] * v + c[C4] * v * v + c[C5] * v * v * v) / 3.6, 0.0
    )
    if v < c[COAST_FULL]:
        threshold = v / c[COAST_FULL] * c[AT_FULL]
    else:
        threshold = np_min(0.0, c[SLOPE] * v + c[MASS_TERM] + c[OFFSET] - c[SPEED_TERM])
    if v > c[COAST_MIN] and a < threshold:
        return 0.0
    return rate


@njit(cache=True, error_model="numpy")
def idm_accel(v, gap, v_lead, a, b, T, delta, s0, v0, c):
    """:func:`carl_lib.controllers.idm.idm` of one vehicle, noise-free."""
    s = np_max(gap, c[IDM_MIN_GAP])
    s_star = s0 + np_max(0.0, v * T + v * (v - v_lead) / (2.0 * math.sqrt(a * b)))
    q = s_star / s
    return a * (1.0 - np_power(v / v0, delta) - q * q)


@njit(cache=True, error_model="numpy")
def sumo_idm_speed(gap, v, v_lead, accel, decel, tau, min_gap, delta, desired_speed, dt, c):
    """:func:`carl_lib.sim.sumo_idm.sumo_idm_speed` of one vehicle."""
    eps = c[SUMO_EPS]
    iterations = max(1, int(dt / c[SUMO_STEPPING] + 0.5))
    two_sqrt_ab = 2.0 * math.sqrt(accel * decel)
    g = gap
    for _ in range(iterations):
        desired_gap = np_max(0.0, v * tau + v * (v - v_lead) / two_sqrt_ab) + min_gap
        g = np_max(eps, g)
        free = np_power(v / np_max(eps, desired_speed), delta)
        acc = accel * (1.0 - free - (desired_gap * desired_gap) / (g * g))
        v = np_max(0.0, v + acc * dt / iterations)
        g = g - np_max(0.0, (v - v_lead) * dt / iterations)
    return np_max(0.0, v)


@njit(cache=True, error_model="numpy")
def sumo_vtype_speed(gap, v, v_lead, min_gap, failsafe, v_max, dt, c):
    """SUMO's IDM speed with the failsafe's vType (``failsafe``: scope, model, accel, decel, tau, delta), towards
    the speed limit: the speed-mode-25 cap, and the RL RVs' driver in warm-up."""
    return sumo_idm_speed(gap, v, v_lead, failsafe[2], failsafe[3], failsafe[4], min_gap, failsafe[5], v_max, dt, c)


@njit(cache=True, error_model="numpy")
def krauss_safe_speed(gap, v_lead, decel, reaction_s):
    """:func:`carl_lib.sim.control.safe_speed` of one vehicle."""
    bt = decel * reaction_s
    return -bt + math.sqrt(bt * bt + v_lead * v_lead + 2.0 * decel * np_max(gap, 0.0))


@njit(cache=True, error_model="numpy")
def follower_stopper(v, gap, v_lead, p, dt):
    """:func:`carl_lib.controllers.follower_stopper.follower_stopper` of one RV; ``p`` = dx0 (3), d (3), U, third
    branch on the ego speed (1/0)."""
    dv_minus = np_min(v_lead - v, 0.0)
    sq = dv_minus * dv_minus
    x1 = p[0] + sq / (2.0 * p[3])
    x2 = p[1] + sq / (2.0 * p[4])
    x3 = p[2] + sq / (2.0 * p[5])
    u = p[6]
    target = np_min(np_max(v_lead, 0.0), u)
    third = v if p[7] != 0.0 else target
    if gap <= x1:
        v_cmd = 0.0
    elif gap <= x2:
        v_cmd = target * (gap - x1) / (x2 - x1)
    elif gap <= x3:
        v_cmd = target + (u - third) * (gap - x2) / (x3 - x2)
    else:
        v_cmd = u
    return (v_cmd - v) / dt


@njit(cache=True, error_model="numpy")
def bcm(v, gap, v_lead, follower_gap, v_follow, p):
    """:func:`carl_lib.controllers.bcm.bcm` of one RV; ``p`` = k_d, k_v, k_c, desired speed."""
    return p[0] * (gap - follower_gap) + p[1] * ((v_lead - v) - (v - v_follow)) + p[2] * (p[3] - v)


@njit(cache=True, error_model="numpy")
def clip01(x):
    """np.clip(x, 0, 1)."""
    return np_min(np_max(x, 0.0), 1.0)


@njit(cache=True, error_model="numpy")
def piws(j, v, gap, v_lead, p, history, count, command, dt):
    """:func:`carl_lib.controllers.piws.piws` of RV ``j`` at call ``count`` (its history row already holds this
    step's speed); ``p`` = history steps, v_catch, g_lower, g_upper, gamma, max accel. Returns (accel, command)."""
    h = history.shape[1]
    m = min(count, h)
    big_u = pairwise_sum(history[j], 0, m) / m
    v_target = big_u + p[1] * clip01((gap - p[2]) / (p[3] - p[2]))
    dx_s = np_max(2.0 * (v_lead - v), 4.0)
    alpha = clip01((gap - dx_s) / p[4])
    beta = 1.0 - 0.5 * alpha
    new_command = beta * (alpha * v_target + (1.0 - alpha) * v_lead) + (1.0 - beta) * command
    return np_min((new_command - v) / dt, p[5]), new_command


@njit(cache=True, error_model="numpy")
def lacc(v, gap, v_lead, p, last_accel, last_command, dt):
    """:func:`carl_lib.controllers.lacc.lacc` of one RV; ``p`` = k1, k2, h, tau, command delay steps. Returns
    (accel, command)."""
    command = p[0] * (gap - p[2] * v) + p[1] * (v_lead - v)
    driving = last_command if p[4] == 1.0 else command
    return (1.0 - dt / p[3]) * last_accel + (dt / p[3]) * driving, command


@njit(cache=True, error_model="numpy")
def advance(
    lo,
    hi,
    noise_base,
    c,
    geometry,
    idm_p,
    noise,
    table,
    table_start,
    bc_accel,
    rv_given,
    ready_step,
    has_bc,
    is_rv,
    min_gap,
    sumo_warmup,
    rv_index,
    controller,
    ctrl_p,
    memory,
    history,
    failsafe,
    state,
    edge,
    offsets,
    rec_x,
    rec_v,
    rec_gap,
    rec_v_lead,
    rec_fuel,
    perturbed_rec,
    summary_speed,
    start_travelled,
    collisions,
    bc_calls,
    flags,
    gap,
    v_lead,
    close_out,
):
    """Run steps ``lo`` .. ``hi - 1`` of the rollout (noise row k is step noise_base + k's); returns the step it
    stopped at: ``hi``, or a step that needs what only the caller computes: the BC model's accelerations of the
    close-headway perturbed vehicles (``close_out`` marks them, ``gap`` and ``v_lead`` hold the step's
    neighbourhood) into ``bc_accel``, and with controller ``GIVEN`` after warm-up the RVs' accelerations, clipped
    to the RV bound, into ``rv_given``; the caller fills them and calls again from that step with ``ready_step``
    set to it.

    ``c``: the models' constants (:func:`constants`); ``geometry``: rings, vehicles per ring, L, vehicle length,
    dt, speed limit, arc length, warm-up steps, total steps, record_from, first and last detail steps, the close
    headway, the RV bound, summary every. ``state`` rows: travelled, speed, fuel, lane position, and ``edge`` each
    vehicle's arc (updated in place); ``flags``: controller active, its calls so far, a close-headway perturbation
    met without a BC model; ``rec_*`` the recorded rows of travelled, speed, gap, leader speed and fuel;
    ``sumo_warmup`` marks the RVs SUMO's IDM drives in warm-up (with the failsafe's vType).
    """
    n_rings = int(geometry[0])
    n = int(geometry[1])
    length = geometry[2]
    veh_len = geometry[3]
    dt = geometry[4]
    v_max = geometry[5]
    lane_length = geometry[6]
    warmup = int(geometry[7])
    total = int(geometry[8])
    record_from = int(geometry[9])
    first = int(geometry[10])
    last = int(geometry[11])
    close_headway = geometry[12]
    bound = geometry[13]
    every = int(geometry[14])
    n_all = n_rings * n
    n_rv = rv_index.shape[0]
    x = state[0]
    v = state[1]
    fuel = state[2]
    lane_pos = state[3]
    accel = np.empty(n_all)
    active = np.zeros(n_all, dtype=np.bool_)
    half = length / 2.0
    scope = int(failsafe[0])
    model = int(failsafe[1])
    for step in range(lo, hi):
        for b in range(n_rings):
            o = b * n
            for j in range(n):
                i = o + j
                if j + 1 < n:
                    gap[i] = x[i + 1] - x[i] - veh_len
                    v_lead[i] = v[i + 1]
                else:
                    gap[i] = x[o] + length - x[i] - veh_len
                    v_lead[i] = v[o]
        row = step - table_start
        perturbing = step < total and 0 <= row < table.shape[0]
        wants_driver = controller == GIVEN and n_rv > 0 and warmup <= step < total
        if (wants_driver or (perturbing and has_bc)) and ready_step != step:
            needs = wants_driver
            for i in range(n_all):
                close_out[i] = perturbing and has_bc and table[row, i] == table[row, i] and gap[i] <= close_headway
                needs = needs or close_out[i]
            if needs:
                return step
        for b in range(n_rings):
            for j in range(n):
                if gap[b * n + j] < 0.0:
                    collisions[b] += 1
        if step < total:
            k = step - noise_base
            for i in range(n_all):
                accel[i] = idm_accel(
                    v[i], gap[i], v_lead[i], idm_p[0], idm_p[1], idm_p[2], idm_p[3], idm_p[4], idm_p[5], c
                )
                accel[i] = accel[i] + noise[k, i]
                active[i] = False
            if perturbing:
                for i in range(n_all):
                    intensity = table[row, i]
                    if intensity == intensity:
                        active[i] = True
                        accel[i] = intensity + noise[k, i]
                        if gap[i] <= close_headway:
                            if has_bc:
                                accel[i] = bc_accel[i] + noise[k, i]
                                bc_calls[i // n] += 1
                            else:
                                flags[2] = 1
            if n_rv and step >= warmup and controller == GIVEN:
                for r in range(n_rv):
                    accel[rv_index[r]] = rv_given[r]  # clipped by the caller, in the policy's own precision
            elif n_rv and step >= warmup and controller != 0:
                if flags[0] == 0:
                    flags[0] = 1
                    memory[:, :] = 0.0
                    history[:, :] = 0.0
                    flags[1] = 0
                if controller == PI_WITH_SATURATION:
                    h = history.shape[1]
                    slot = flags[1] % h
                    for r in range(n_rv):
                        history[r, slot] = v[rv_index[r]]
                    flags[1] += 1
                for r in range(n_rv):
                    i = rv_index[r]
                    f = i - 1 if i % n else i + n - 1  # the follower, one back in its ring
                    if controller == FOLLOWER_STOPPER:
                        a_rv = follower_stopper(v[i], gap[i], v_lead[i], ctrl_p, dt)
                    elif controller == PI_WITH_SATURATION:
                        a_rv, memory[r, 1] = piws(
                            r, v[i], gap[i], v_lead[i], ctrl_p, history, flags[1], memory[r, 1], dt
                        )
                    elif controller == BCM:
                        a_rv = bcm(v[i], gap[i], v_lead[i], gap[f], v[f], ctrl_p)
                    else:
                        a_rv, memory[r, 1] = lacc(v[i], gap[i], v_lead[i], ctrl_p, memory[r, 0], memory[r, 1], dt)
                        memory[r, 0] = a_rv
                    accel[i] = np_min(np_max(a_rv, -bound), bound)
            if step < warmup:
                for i in range(n_all):
                    if sumo_warmup[i]:
                        speed = sumo_vtype_speed(gap[i], v[i], v_lead[i], min_gap[i], failsafe, v_max, dt, c)
                        accel[i] = (speed - v[i]) / dt
            if scope != 2:
                for i in range(n_all):
                    if scope == 1 and is_rv[i]:
                        continue
                    if model == 1:
                        cap_v = sumo_vtype_speed(gap[i], v[i], v_lead[i], min_gap[i], failsafe, v_max, dt, c)
                    else:
                        cap_v = krauss_safe_speed(gap[i] - min_gap[i], v_lead[i], failsafe[3], dt)
                    accel[i] = np_min(accel[i], (cap_v - v[i]) / dt)
        if step == record_from:
            start_travelled[:] = x
        if step >= record_from and (step - record_from) % every == 0:
            summary_speed[(step - record_from) // every, :] = v
        r_row = step - first
        if 0 <= r_row < last + 1 - first:
            rec_x[r_row] = x
            rec_v[r_row] = v
            rec_gap[r_row] = gap
            rec_v_lead[r_row] = v_lead
            rec_fuel[r_row] = fuel
            if step < total:
                perturbed_rec[r_row] = active
        if step < total:
            for i in range(n_all):
                v_next = np_min(np_max(0.0, v[i] + accel[i] * dt), v_max)
                pos = lane_pos[i] + v_next * dt
                if pos > lane_length:  # onto the next arc, as SUMO moves a vehicle on
                    lane_pos[i] = pos - lane_length
                    edge[i] = (edge[i] + 1) % 4
                else:
                    lane_pos[i] = pos
                ring_pos = offsets[edge[i]] + lane_pos[i]
                before = np_mod(x[i], length)
                x[i] = x[i] + (half - np_mod(half - (ring_pos - before), length))
                fuel[i] = fuel_mg_per_s(v_next, (v_next - v[i]) / dt, c)
                v[i] = v_next
    return hi
