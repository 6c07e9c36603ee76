"""Bilateral control module (Horn 2013): balances the gaps ahead and behind."""

from __future__ import annotations

import numpy as np

from carl_lib.config import BCMParams
from carl_lib.controllers.neighbourhood import Neighbourhood


def bcm(nb: Neighbourhood, p: BCMParams, memory: None = None, dt: float = 0.1) -> tuple[np.ndarray, None]:
    """a = k_d (s_lead - s_follow) + k_v ((v_l - v) - (v - v_f)) + k_c (v_des - v)."""
    v = nb.speed
    accel = (
        p.k_d * (nb.gap - nb.follower_gap)
        + p.k_v * ((nb.leader_speed - v) - (v - nb.follower_speed))
        + p.k_c * (p.desired_speed_mps - v)
    )
    return accel, memory
