"""FollowerStopper (Stern et al. 2018): a command speed that opens a gap before braking."""

from __future__ import annotations

import numpy as np

from carl_lib.config import FollowerStopperParams
from carl_lib.controllers.neighbourhood import Neighbourhood


def follower_stopper(
    nb: Neighbourhood, p: FollowerStopperParams, memory: None = None, dt: float = 0.1
) -> tuple[np.ndarray, None]:
    """Acceleration (v_cmd - v_ego) / dt towards the paper's piecewise command speed.

    Thresholds dx_k = dx_k^0 + dv_-^2 / (2 d_k) with dv_- = min(v_lead - v_ego, 0); v = min(max(v_lead, 0), U).
    """
    v_ego = nb.speed
    dx = nb.gap
    dv_minus = np.minimum(nb.leader_speed - v_ego, 0.0)
    x1, x2, x3 = (x0 + dv_minus**2 / (2.0 * d) for x0, d in zip(p.dx0_m, p.d_mps2))
    U = p.desired_speed_mps
    v = np.minimum(np.maximum(nb.leader_speed, 0.0), U)
    v_third = v_ego if p.third_branch_uses_ego_speed else v
    # the first region that holds (np.select's rule, as nested wheres: the same values, a fraction of the cost)
    v_cmd = np.where(
        dx <= x1,
        0.0,
        np.where(dx <= x2, v * (dx - x1) / (x2 - x1), np.where(dx <= x3, v + (U - v_third) * (dx - x2) / (x3 - x2), U)),
    )
    return (v_cmd - v_ego) / dt, memory
