"""What a car-following controller sees of the vehicles it drives: the controllers' input, built by the ring
(:func:`carl_lib.sim.ring.neighbourhood`) so that the controllers need nothing of the simulator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Neighbourhood:
    """What a car-following controller sees, one entry per vehicle (or per controlled vehicle)."""

    speed: np.ndarray
    gap: np.ndarray
    """Bumper-to-bumper distance to the leader (m)."""
    leader_speed: np.ndarray
    follower_gap: np.ndarray
    """The follower's gap to this vehicle (m)."""
    follower_speed: np.ndarray

    def subset(self, index: np.ndarray) -> Neighbourhood:
        return Neighbourhood(
            self.speed[index],
            self.gap[index],
            self.leader_speed[index],
            self.follower_gap[index],
            self.follower_speed[index],
        )
