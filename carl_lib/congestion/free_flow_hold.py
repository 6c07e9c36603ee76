"""The original's test-time "free-flow hold" of a CARL leader (facts §2.7, §2.8).

At test, the original's environments overrode the leader's action: early after warm-up, while the classifier said
"Free flow", they took a speed estimate (a factor times the mean speed of the zone's vehicles, the RV included, its
running maximum), and from then on set the action to 0 whenever the leader drove at least that fast. In FLOW's runs
of the authors' efficiency leader it decided 93 % of the steps before the shocks (flow_reference README). The paper
describes no such rule, so the paper profile runs without it (``rl.free_flow_hold_factor: 0``).
"""

from __future__ import annotations

import numpy as np

from carl_lib.config import Config
from carl_lib.congestion.zones import FREE_FLOW


def zone_mean_speed(x: np.ndarray, v: np.ndarray, rv: int, length_m: float, zone_m: float) -> np.ndarray:
    """Mean speed of RV column ``rv`` and the vehicles in (0, zone_m] ahead of it, per ring (B,)."""
    ahead = np.mod(x - x[:, [rv]], length_m)
    in_zone = (ahead > 0.0) & (ahead <= zone_m)
    in_zone[:, rv] = True
    return (v * in_zone).sum(axis=1) / in_zone.sum(axis=1)


class FreeFlowHold:
    """The hold of one rollout's leader (or of B rings' leaders), called once per step after warm-up.

    Parameters
    ----------
    factor : float
        Share of the zone's mean speed taken as the estimate; 0 turns the hold off.
    window_steps : int
        Steps after warm-up over which the estimate is taken.
    hold_in_window : bool
        Hold already while the estimate is taken (the leader alone, facts §2.7), or only after (a platoon's
        leader, facts §2.8).
    """

    def __init__(self, factor: float, window_steps: int, hold_in_window: bool) -> None:
        if not 0.0 <= factor <= 1.0:
            raise ValueError(f"a free-flow hold factor lies in [0, 1], got {factor}")
        self.factor, self.window_steps, self.hold_in_window = factor, window_steps, hold_in_window
        self.estimate: np.ndarray | float = 0.0
        self.steps = 0
        self.held = 0
        """Rings x steps whose action the hold set to 0."""

    @classmethod
    def of(cls, cfg: Config, with_followers: bool) -> FreeFlowHold | None:
        """The profile's hold for a leader with or without followers; None when the profile has none."""
        rl = cfg.rl
        if with_followers:
            factor, steps = rl.platoon_hold_factor, rl.platoon_hold_steps
        else:
            factor, steps = rl.free_flow_hold_factor, rl.free_flow_hold_steps
        return cls(factor, steps, hold_in_window=not with_followers) if factor else None

    def __call__(self, action: np.ndarray, speed: np.ndarray, stage: np.ndarray, zone_speed: np.ndarray) -> np.ndarray:
        """The leaders' actions (B,) after the hold, given their speeds, stages and zone mean speeds (B,)."""
        in_window = self.steps < self.window_steps
        self.steps += 1
        if in_window:
            taken = np.where(np.asarray(stage) == FREE_FLOW, self.factor * np.asarray(zone_speed), 0.0)
            self.estimate = np.maximum(self.estimate, taken)
        holding = (self.estimate > 0.0) & (np.asarray(speed) >= self.estimate)
        if in_window and not self.hold_in_window:
            holding = np.zeros_like(holding)
        self.held += int(np.sum(holding))
        return np.where(holding, 0.0, action)
