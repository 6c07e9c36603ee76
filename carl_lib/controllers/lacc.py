"""Linear adaptive cruise control with a constant time headway (Rajamani 2011)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carl_lib.config import LACCParams
from carl_lib.controllers.neighbourhood import Neighbourhood


@dataclass
class LACCMemory:
    """The actuator's last acceleration and last command, one entry per controlled vehicle."""

    accel: np.ndarray
    command: np.ndarray


def lacc_memory(n: int) -> LACCMemory:
    return LACCMemory(accel=np.zeros(n), command=np.zeros(n))


def lacc(nb: Neighbourhood, p: LACCParams, memory: LACCMemory, dt: float = 0.1) -> tuple[np.ndarray, LACCMemory]:
    """a_t = (1 - dt / tau) a_{t-1} + (dt / tau) a_cmd, with a_cmd = k1 (s - h v) + k2 (v_l - v).

    With ``command_delay_steps`` = 1 the command of step t-1 drives a_t (the paper's formula); with 0 the current
    one does (the original code).
    """
    command = p.k1 * (nb.gap - p.h_s * nb.speed) + p.k2 * (nb.leader_speed - nb.speed)
    driving = memory.command if p.command_delay_steps == 1 else command
    accel = (1.0 - dt / p.tau_s) * memory.accel + (dt / p.tau_s) * driving
    return accel, LACCMemory(accel=accel, command=command)
