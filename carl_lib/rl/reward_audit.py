"""What a leader reward pays for simple reference behaviours, to see whether it invites a degenerate policy.

The paper's safety reward adds at least -1 for every step the classifier says Forming, whatever the RV does; an
RV that stays more than the sensing zone behind its leader sees "No vehicle" and is never charged. Episode returns
of reference behaviours in the training setting (twin rings, no perturbations), set beside a trained policy's,
show which behaviour the reward prefers.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from carl_lib.config import Config
from carl_lib.congestion.zones import LABELS
from carl_lib.controllers.idm import idm
from carl_lib.controllers.neighbourhood import Neighbourhood
from carl_lib.rl.policies import Policy
from carl_lib.rl.ring_task import RingTask


def idm_policy(cfg: Config) -> Policy:
    """The RV driving the HVs' IDM (noise-free), computed from the leader observation [v, dp, dv] ⊕ stage."""
    rl = cfg.rl

    def act(obs: np.ndarray) -> np.ndarray:
        v = obs[:, 0] * rl.speed_norm_mps
        gap = obs[:, 1] * rl.position_norm_m - cfg.ring.vehicle_length_m
        nb = Neighbourhood(v, gap, v + obs[:, 2] * rl.speed_norm_mps, np.zeros_like(v), np.zeros_like(v))
        return idm(nb, cfg.idm)[0]

    return act


CRUISE_GAIN_PER_S = 0.2
"""Speed-error gain of the cruising reference (1/s): gentle, so that its own accelerations cost little."""
CRUISE_MAX_ACCEL_MPS2 = 0.3


def cruise_policy(cfg: Config, target_mps: float) -> Policy:
    """The RV easing towards ``target_mps`` and holding it, whatever the traffic ahead (the safe-speed cap aside)."""

    def act(obs: np.ndarray) -> np.ndarray:
        error = target_mps - obs[:, 0] * cfg.rl.speed_norm_mps
        return np.clip(CRUISE_GAIN_PER_S * error, -CRUISE_MAX_ACCEL_MPS2, CRUISE_MAX_ACCEL_MPS2)

    return act


def hold_speed(obs: np.ndarray) -> np.ndarray:
    """No acceleration: the RV keeps the speed it had at the end of the warm-up (the safe-speed cap aside)."""
    return np.zeros(len(obs))


def reference_policies(cfg: Config) -> dict[str, Policy]:
    """IDM, no acceleration at all, and a smooth cruise at FollowerStopper's desired speed U."""
    u = cfg.follower_stopper.desired_speed_mps
    return {
        "RV drives IDM": idm_policy(cfg),
        "RV holds its speed": hold_speed,
        f"RV cruises at U = {u:g} m/s": cruise_policy(cfg, u),
    }


def policy_actions(policy, task: RingTask, obs: np.ndarray) -> np.ndarray:
    """The policy's actions: from our observation, or, for a driver of whole rings in its own conventions (the
    authors' policies, ``act_on_rings``), from the ring state; the leader RV is the last column."""
    if hasattr(policy, "act_on_rings"):
        return policy.act_on_rings(*task.arrays())[:, -1]
    return policy(obs.astype(np.float32))


def audit(
    cfg: Config, setting: str, policies: dict[str, Policy], classifier, n_rings: int = 8, seed: int = 0
) -> pd.DataFrame:
    """One training episode per policy on ``n_rings`` twin rings (the same seed for all): mean return, speeds,
    the RV's mean gap, and the share of steps in each congestion stage (as this replication's classifier sees
    them). A policy is a function of our observation, or a driver of whole rings (``act_on_rings``)."""
    rows = []
    for name, policy in policies.items():
        task = RingTask(cfg, setting, 0.05, n_rings, "twin", seed, classifier)
        obs, total = task.reset(), np.zeros(n_rings)
        speeds, rv_speeds, gaps, stages = [], [], [], []
        done = False
        while not done:
            obs, reward, done = task.step(policy_actions(policy, task, obs))
            v = task.arrays()[1]
            total += reward
            speeds.append(v.mean())
            rv_speeds.append(v[:, -1].mean())
            gaps.append((obs[:, 1] * cfg.rl.position_norm_m - cfg.ring.vehicle_length_m).mean())
            stages.append(task.stage)
        share = np.bincount(np.concatenate(stages), minlength=len(LABELS)) / (len(stages) * n_rings)
        rows.append(
            {
                "policy": name,
                "return": float(total.mean()),
                "mean_speed_mps": float(np.mean(speeds)),
                "rv_speed_mps": float(np.mean(rv_speeds)),
                "rv_gap_m": float(np.mean(gaps)),
                **{f"share_{label}": float(s) for label, s in zip(LABELS, share)},
            }
        )
        task.close()
    return pd.DataFrame(rows).set_index("policy")
