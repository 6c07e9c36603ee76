"""Proportional-integral controller with saturation (Stern et al. 2018)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carl_lib.config import PIWSParams
from carl_lib.controllers.neighbourhood import Neighbourhood


@dataclass
class PIWSMemory:
    """A rolling window of each vehicle's own speeds (whose mean is U) and the last command speed."""

    history: np.ndarray
    """Shape (n, history_steps); slot ``count % history_steps`` is written next."""
    count: int
    command: np.ndarray


def piws_memory(n: int, p: PIWSParams) -> PIWSMemory:
    return PIWSMemory(history=np.zeros((n, p.history_steps)), count=0, command=np.zeros(n))


def piws(nb: Neighbourhood, p: PIWSParams, memory: PIWSMemory, dt: float = 0.1) -> tuple[np.ndarray, PIWSMemory]:
    """Blend of target and leader speed, smoothed by beta; accel = min((v_cmd - v) / dt, max_accel).

    U is the mean of the last ``history_steps`` own speeds, the current one included.
    """
    history = memory.history.copy()
    history[:, memory.count % p.history_steps] = nb.speed
    count = memory.count + 1
    U = history[:, : min(count, p.history_steps)].mean(axis=1)
    v_target = U + p.v_catch_mps * np.clip((nb.gap - p.g_lower_m) / (p.g_upper_m - p.g_lower_m), 0.0, 1.0)
    dx_s = np.maximum(2.0 * (nb.leader_speed - nb.speed), 4.0)
    alpha = np.clip((nb.gap - dx_s) / p.gamma_m, 0.0, 1.0)
    beta = 1.0 - 0.5 * alpha
    command = beta * (alpha * v_target + (1.0 - alpha) * nb.leader_speed) + (1.0 - beta) * memory.command
    accel = np.minimum((command - nb.speed) / dt, p.max_accel_mps2)
    return accel, PIWSMemory(history=history, count=count, command=command)
