"""The original's test-time "free-flow hold" of a CARL leader (facts §2.7, §2.8).

At test, the original's environments overrode the leader's action: early after warm-up, while the classifier said
"Free flow", they took a speed estimate (a factor times the mean speed of the zone's vehicles, the RV included, its
running maximum), and set the action to 0 whenever the leader drove at least that fast. In FLOW's runs of the
authors' efficiency leader it decided 93 % of the steps before the shocks (``hold_frac`` in
``tests/data/flow_reference/flow_windows.json``). The original's notebook enables it for efficiency tests only; the
code of its last commit, as FLOW ran it, holds the safety leader too (``rl.hold_safety_leaders``). The paper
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
    """The hold of one rollout's leader (or of B rings' leaders), called once per step from the end of warm-up.

    The two variants differ as the original's two environments did:

    - a leader alone (facts §2.7): the estimate is taken on the steps strictly between the end of warm-up and
      ``window_steps`` after it (so the first action after warm-up is never held), and the action is held whenever
      an estimate exists and the leader is at least that fast;
    - a platoon's leader (facts §2.8): the estimate is taken on the first ``window_steps`` steps, and from the step
      after the next one on the action is held whenever the leader is at least that fast, even if no estimate was
      ever taken (an estimate of 0 holds it for good, as in the original).

    Parameters
    ----------
    factor : float
        Share of the zone's mean speed taken as the estimate; 0 turns the hold off.
    window_steps : int
        Steps after warm-up over which the estimate is taken.
    platoon : bool
        The platoon leader's variant instead of the lone leader's.
    """

    def __init__(self, factor: float, window_steps: int, platoon: bool) -> None:
        if not 0.0 <= factor <= 1.0:
            raise ValueError(f"a free-flow hold factor lies in [0, 1], got {factor}")
        self.factor, self.window_steps, self.platoon = factor, window_steps, platoon
        self.estimate: np.ndarray | float = 0.0
        self.steps = 0
        self.held = 0
        """Rings x steps whose action the hold set to 0."""
        self.held_calls: list[int] = []
        """Calls (steps after warm-up) on which it set some ring's action to 0."""

    @classmethod
    def of(cls, cfg: Config, kind: str, with_followers: bool) -> FreeFlowHold | None:
        """The profile's hold for a leader of ``kind`` ("safety" or "efficiency") with or without followers; None
        when the profile has none for it."""
        rl = cfg.rl
        if kind == "safety" and not rl.hold_safety_leaders:
            return None
        if with_followers:
            factor, steps = rl.platoon_hold_factor, rl.platoon_hold_steps
        else:
            factor, steps = rl.free_flow_hold_factor, rl.free_flow_hold_steps
        return cls(factor, steps, platoon=with_followers) if factor else None

    def _estimate(self, stage: np.ndarray, zone_speed: np.ndarray) -> None:
        taken = np.where(np.asarray(stage) == FREE_FLOW, self.factor * np.asarray(zone_speed), 0.0)
        self.estimate = np.maximum(self.estimate, taken)

    def __call__(self, action: np.ndarray, speed: np.ndarray, stage: np.ndarray, zone_speed: np.ndarray) -> np.ndarray:
        """The leaders' actions (B,) after the hold, given their speeds, stages and zone mean speeds (B,)."""
        step = self.steps
        self.steps += 1
        first = 0 if self.platoon else 1  # the lone leader's estimate skips the step warm-up ends on
        if first <= step < self.window_steps:
            self._estimate(stage, zone_speed)
        fast = np.asarray(speed) >= self.estimate
        if self.platoon:
            holding = fast & (step > self.window_steps)
        else:
            holding = fast & (self.estimate > 0.0)
        self.held += int(np.sum(holding))
        if np.any(holding):
            self.held_calls.append(step)
        return np.where(holding, 0.0, action)
