"""SUMO's own IDM speed for the next step: the cap of SUMO's speed mode 25, and SUMO's driver in warm-up.

In the original runs every vehicle had a SUMO vType with carFollowModel IDM (accel 2.6, decel 4.5, tau 1, delta
4) and speed mode 25: SUMO caps each commanded speed at the speed its car-following model would drive next, which
for IDM is the IDM's own next speed, not a collision bound. RVs that the RL environment left alone during warm-up
were driven by that model outright (facts §1). This is SUMO 1.28's rule (``MSCFModel_IDM::_v``, Euler update),
restated: the gap starts at the bumper-to-bumper distance (SUMO's gap plus the minGap it subtracted), the desired
gap is max(0, v tau + v dv / (2 sqrt(a b))) + minGap, and the step is split into round(dt / 0.25) sub-steps (one at
dt = 0.1 s), each moving the gap by the closing distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SUMO_NUMERICAL_EPS = 0.001
"""SUMO's floor for the gap and the desired speed in the IDM (``NUMERICAL_EPS``)."""
IDM_STEPPING_S = 0.25
"""SUMO's default internal stepping of its IDM (``stepping``): sub-steps per step = max(1, int(dt / 0.25 + 0.5))."""


@dataclass(frozen=True)
class SumoIDMType:
    """The car-following parameters of one SUMO vType with carFollowModel IDM."""

    accel_mps2: float = 2.6
    decel_mps2: float = 4.5
    tau_s: float = 1.0
    min_gap_m: float = 0.1
    delta: float = 4.0


def sumo_idm_speed(
    gap: np.ndarray,
    speed: np.ndarray,
    leader_speed: np.ndarray,
    vtype: SumoIDMType,
    desired_speed: float,
    dt: float,
    min_gap_m: np.ndarray | float | None = None,
) -> np.ndarray:
    """The speed SUMO's IDM drives at the next step, for bumper-to-bumper ``gap`` to a leader at ``leader_speed``.

    ``min_gap_m`` (per vehicle, optional) replaces the vType's minGap, e.g. for RVs of a type with another one.
    """
    min_gap = vtype.min_gap_m if min_gap_m is None else min_gap_m
    iterations = max(1, int(dt / IDM_STEPPING_S + 0.5))
    two_sqrt_ab = 2.0 * np.sqrt(vtype.accel_mps2 * vtype.decel_mps2)
    v = np.asarray(speed, dtype=float)
    g = np.asarray(gap, dtype=float)
    v_lead = np.asarray(leader_speed, dtype=float)
    for _ in range(iterations):
        desired_gap = np.maximum(0.0, v * vtype.tau_s + v * (v - v_lead) / two_sqrt_ab) + min_gap
        g = np.maximum(SUMO_NUMERICAL_EPS, g)
        free = (v / max(SUMO_NUMERICAL_EPS, desired_speed)) ** vtype.delta
        accel = vtype.accel_mps2 * (1.0 - free - (desired_gap * desired_gap) / (g * g))
        v = np.maximum(0.0, v + accel * dt / iterations)
        g = g - np.maximum(0.0, (v - v_lead) * dt / iterations)
    return np.maximum(0.0, v)
