"""Observations in the authors' conventions, as pure functions of ring state arrays.

Ring convention of this library: ``x`` (unwrapped front-bumper positions, m, increasing in the direction of
travel) and ``v`` (m/s) have shape (B, N) for B rings of N vehicles; vehicle i follows vehicle i + 1 (mod N).
The HVs come first and the RVs form one platoon at the end, columns N - n_rv .. N - 1; the front RV (platoon
leader, or the only RV at 5 %) is column N - 1 and follows vehicle 0. ``L`` is the ring length, a scalar or
one value per ring (B,). Defaults of the normalisers are the authors' values (params/paper_vs_code.md §2.6-2.8,
§5).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "STAGES",
    "follower_columns",
    "follower_observation",
    "follower_order",
    "leader_observation",
    "wu_observation",
    "zone_matrix",
    "zone_occupied",
]

# Classifier stage ids, in the order of its six outputs.
STAGES = ("Leaving", "Forming", "Free flow", "Congested", "Undefined", "No vehicle")


def _state(x: np.ndarray, v: np.ndarray, L: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Float arrays (B, N) and the ring length as a (B, 1) or (1, 1) column for broadcasting."""
    x = np.asarray(x, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if x.ndim != 2 or v.shape != x.shape:
        raise ValueError(f"x and v must both have shape (B, N); got {x.shape} and {v.shape}")
    length = np.asarray(L, dtype=np.float64).reshape(-1, 1)
    if length.shape[0] not in (1, x.shape[0]):
        raise ValueError(f"L must be a scalar or have shape ({x.shape[0]},), got {np.shape(L)}")
    return x, v, length


def _ahead(x: np.ndarray, col: int, length: np.ndarray) -> np.ndarray:
    """Distance (B, N) from column ``col`` forward to every vehicle, in [0, L)."""
    return np.mod(x - x[:, [col]], length)


def _in_zone(x: np.ndarray, col: int, length: np.ndarray, zone_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Mask (B, N) of the vehicles in (0, zone_m] ahead of ``col`` (itself excluded), and the distances."""
    d = _ahead(x, col, length)
    inside = (d > 0.0) & (d <= zone_m)
    inside[:, col] = False
    return inside, d


def zone_occupied(x: np.ndarray, rv_col: int, L: float | np.ndarray, zone_m: float = 50.0) -> np.ndarray:
    """Whether any vehicle lies in (0, zone_m] ahead of ``rv_col``, per ring (B,) bool."""
    x, _, length = _state(x, x, L)
    inside, _ = _in_zone(x, int(rv_col) % x.shape[1], length, zone_m)
    return inside.any(axis=1)


def zone_matrix(
    x: np.ndarray,
    v: np.ndarray,
    rv_col: int,
    L: float | np.ndarray,
    zone_m: float = 50.0,
    max_rows: int = 10,
    speed_scale: float = 10.0,
) -> np.ndarray:
    """The classifier's input: the RV and the vehicles in its zone ahead, flattened row-major.

    Parameters
    ----------
    x, v
        Positions and speeds (B, N).
    rv_col
        Column of the RV.
    L
        Ring length.
    zone_m
        Zone length Z; the shipped classifier was trained on Z = 50 m inputs.
    max_rows
        Rows of the matrix, the RV included; vehicles beyond ``max_rows - 1`` are dropped.
    speed_scale
        Divisor of the (absolute) speeds.

    Returns
    -------
    ndarray
        (B, 2 * max_rows) ``[p0, v0, p1, v1, ...]``: row 0 is ``(0, v_rv / speed_scale)``, then each vehicle
        with ``(x_j - x_rv) mod L`` in (0, Z], nearest first, as ``(distance / Z, v_j / speed_scale)``; unused
        rows are -1.
    """
    x, v, length = _state(x, v, L)
    n_rings, n_veh = x.shape
    rv = int(rv_col) % n_veh
    inside, d = _in_zone(x, rv, length, zone_m)
    key = np.where(inside, d, np.inf)
    k = min(max_rows - 1, n_veh - 1)
    order = np.argsort(key, axis=1, kind="stable")[:, :k]
    dist = np.take_along_axis(key, order, axis=1)
    speed = np.take_along_axis(v, order, axis=1)
    ok = np.isfinite(dist)
    out = np.full((n_rings, max_rows, 2), -1.0)
    out[:, 0, 0] = 0.0
    out[:, 0, 1] = v[:, rv] / speed_scale
    out[:, 1 : 1 + k, 0] = np.where(ok, dist / zone_m, -1.0)
    out[:, 1 : 1 + k, 1] = np.where(ok, speed / speed_scale, -1.0)
    return out.reshape(n_rings, 2 * max_rows)


def leader_observation(
    x: np.ndarray,
    v: np.ndarray,
    stage: np.ndarray,
    L: float | np.ndarray,
    zone_has_vehicle: np.ndarray | None = None,
    *,
    zone_m: float = 50.0,
    speed_scale: float = 15.0,
    distance_scale: float = 260.0,
    n_stages: int = 6,
) -> np.ndarray:
    """The 5 % RV's / platoon leader's observation (column N - 1, its leader column 0).

    Parameters
    ----------
    x, v
        Positions and speeds (B, N).
    stage
        Classifier stage id per ring (B,), in [0, n_stages).
    L
        Ring length.
    zone_has_vehicle
        Per ring (B,): whether the zone ahead holds a vehicle besides the RV; from ``zone_m`` if None.
    zone_m, speed_scale, distance_scale, n_stages
        The authors' zone (50 m in the Table-era code), 15 m/s, 260 m and six stages.

    Returns
    -------
    ndarray
        (B, 3 + n_stages): ``[v_rv / 15, (v_lead - v_rv) / 15, ((x_lead - x_rv) mod L) / 260]`` (centre to
        centre) then one-hot(stage). With an empty zone the first three entries are -1; the one-hot stays.
    """
    x, v, length = _state(x, v, L)
    n_rings, n_veh = x.shape
    rv, lead = n_veh - 1, 0
    stage = np.broadcast_to(np.asarray(stage), (n_rings,))
    if not np.issubdtype(stage.dtype, np.integer) or stage.min() < 0 or stage.max() >= n_stages:
        raise ValueError(f"stage must hold integers in [0, {n_stages}), got {stage}")
    if zone_has_vehicle is None:
        zone_has_vehicle = _in_zone(x, rv, length, zone_m)[0].any(axis=1)
    has = np.broadcast_to(np.asarray(zone_has_vehicle, dtype=bool), (n_rings,))
    own = np.stack(
        [
            v[:, rv] / speed_scale,
            (v[:, lead] - v[:, rv]) / speed_scale,
            np.mod(x[:, lead] - x[:, rv], length[:, 0]) / distance_scale,
        ],
        axis=1,
    )
    own = np.where(has[:, None], own, -1.0)
    return np.concatenate([own, np.eye(n_stages)[stage]], axis=1)


def follower_order(n_rv: int) -> list[str]:
    """Ids in the order a follower observes them: ``rl_leader``, then the followers sorted as strings.

    At 60 % (13 RVs): ``rl_leader, rl_0, rl_1, rl_10, rl_11, rl_2, ..., rl_9``.
    """
    if n_rv < 2:
        raise ValueError(f"a platoon with followers needs n_rv >= 2, got {n_rv}")
    return ["rl_leader"] + sorted(f"rl_{k}" for k in range(n_rv - 1))


def follower_columns(n_veh: int, n_rv: int) -> np.ndarray:
    """Ring columns of :func:`follower_order`: ``rl_leader`` is N - 1 and ``rl_k`` is N - n_rv + k."""
    if not 2 <= n_rv <= n_veh:
        raise ValueError(f"need 2 <= n_rv <= N, got n_rv={n_rv}, N={n_veh}")
    return np.array(
        [n_veh - 1 if name == "rl_leader" else n_veh - n_rv + int(name[3:]) for name in follower_order(n_rv)]
    )


def follower_observation(
    x: np.ndarray,
    v: np.ndarray,
    n_rv: int,
    L: float | np.ndarray,
    *,
    speed_scale: float = 10.0,
    position_scale: float | None = None,
) -> np.ndarray:
    """Every follower's view of the whole platoon.

    Parameters
    ----------
    x, v
        Positions and speeds (B, N).
    n_rv
        RVs in the platoon, leader included (4, 9, 13 at 20/40/60 %).
    L
        Ring length.
    speed_scale
        Divisor of speed differences (10 m/s).
    position_scale
        Divisor of distances; the authors used the current ring length, which None means.

    Returns
    -------
    ndarray
        (B, n_rv - 1, 2 * n_rv). Row k is follower ``rl_k`` (column N - n_rv + k, ``rl_0`` at the back); for
        each j of :func:`follower_order` it holds ``((x_j - x_self) mod L) / L`` and ``(v_j - v_self) / 10``,
        itself included as (0, 0).
    """
    x, v, length = _state(x, v, L)
    n_rings, n_veh = x.shape
    seen = follower_columns(n_veh, n_rv)
    selves = n_veh - n_rv + np.arange(n_rv - 1)
    ring = length[:, :, None]
    scale = ring if position_scale is None else position_scale
    dx = np.mod(x[:, None, seen] - x[:, selves, None], ring) / scale
    dv = (v[:, None, seen] - v[:, selves, None]) / speed_scale
    return np.stack([dx, dv], axis=-1).reshape(n_rings, n_rv - 1, 2 * n_rv)


def wu_observation(
    x: np.ndarray,
    v: np.ndarray,
    cols: int | Sequence[int],
    L: float | np.ndarray,
    gap_norm_m: float = 260.0,
    *,
    speed_scale: float = 15.0,
    vehicle_length_m: float = 5.0,
) -> np.ndarray:
    """Wu et al.'s observation of each RV in ``cols``, about its own leader (column + 1 mod N).

    Parameters
    ----------
    x, v
        Positions and speeds (B, N).
    cols
        RV column, or a sequence of them.
    L
        Ring length.
    gap_norm_m
        Divisor of the gap: 260 at test (270 in training).
    speed_scale
        15 m/s.
    vehicle_length_m
        Subtracted from the front-to-front distance to give the bumper-to-bumper gap the multi-agent env
        observed. The one-RV env (``wu_p05``) observed the front-to-front distance: pass 0 for it.

    Returns
    -------
    ndarray
        ``[v / 15, (v_lead - v) / 15, gap / gap_norm_m]``: (B, 3) for one column, (B, len(cols), 3) else.
    """
    x, v, length = _state(x, v, L)
    n_veh = x.shape[1]
    single = np.ndim(cols) == 0
    own = np.atleast_1d(np.asarray(cols, dtype=int)) % n_veh
    lead = (own + 1) % n_veh
    gap = np.mod(x[:, lead] - x[:, own], length) - vehicle_length_m
    obs = np.stack([v[:, own] / speed_scale, (v[:, lead] - v[:, own]) / speed_scale, gap / gap_norm_m], axis=-1)
    return obs[:, 0] if single else obs
