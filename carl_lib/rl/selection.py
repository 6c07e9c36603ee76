"""Training sweeps: several training seeds per policy, the one kept chosen by its return on held-out episodes.

The original authors picked their checkpoints by hand. Here, with ``rl.training_seeds`` above 1, every policy trains
once per seed (``seed``, ``seed + 1``, ...), each candidate into ``<out>/seeds/seed_<s>/``, each as one task of
the engine (worker processes or Ray). Every candidate then drives ``rl.validation_episodes`` training episodes on
twin rings whose seed no training run uses, deterministically (the Gaussian's mean); the candidate with the
highest mean return per agent becomes ``<out>/<name>.zip``, and its record says which seed won and what every
candidate scored. Followers train behind the chosen leader.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from carl_lib.config import Config
from carl_lib.rl.policies import Policy, load_policy
from carl_lib.rl.ring_task import RingTask

VALIDATION_SEED = 2**31 - 1
"""The RingTask seed of the validation episodes: training runs use small seeds, so these episodes are held out."""


def candidate_seeds(seed: int, n: int, stride: int = 1) -> list[int]:
    """The training seeds of a sweep of ``n`` candidates, ``stride`` apart: ``seed`` itself first, so that one seed
    is no sweep. (SUMO training rings are seeded ``seed + ring``: there the stride is the ring count, so that no
    two candidates share a ring's episodes.)"""
    if n < 1:
        raise ValueError(f"rl.training_seeds must be at least 1, got {n}")
    return [seed + k * stride for k in range(n)]


def candidate_dir(out: Path, seed: int) -> Path:
    return Path(out) / "seeds" / f"seed_{seed}"


def validation_return(
    cfg: Config,
    setting: str,
    penetration: float,
    policy: Policy,
    *,
    episodes: int,
    classifier=None,
    leader_policy: Policy | None = None,
) -> float:
    """Mean return per agent and episode of ``policy`` over ``episodes`` held-out training episodes, each on
    ``rl.n_rings`` twin rings (no perturbations, as in training). ``policy`` maps our observations to actions,
    or drives whole rings in its own conventions (``act_on_rings``: the authors' leaders), so theirs can be scored
    the same way."""
    from carl_lib.rl.reward_audit import policy_actions

    if episodes < 1:
        raise ValueError(f"rl.validation_episodes must be at least 1, got {episodes}")
    task = RingTask(cfg, setting, penetration, cfg.rl.n_rings, "twin", VALIDATION_SEED, classifier, leader_policy)
    returns = []
    try:
        for _ in range(episodes):
            obs, total, done = task.reset(), np.zeros(task.n_agents), False
            while not done:
                obs, reward, done = task.step(policy_actions(policy, task, obs))
                total += reward
            returns.append(total.mean())
    finally:
        task.close()
    return float(np.mean(returns))


def choose(returns: dict[int, float]) -> int:
    """The seed with the highest validation return (the lowest such seed on a tie)."""
    best = max(returns.values())
    return min(s for s, r in returns.items() if r == best)


def keep_chosen(out: Path, name: str, candidates: dict[int, dict]) -> dict:
    """Copy the best candidate's policy to ``<out>/<name>.zip`` and its record to ``<out>/<name>/record.json``,
    with ``selection`` (the seeds, their validation returns, the chosen one); the wall time is the whole sweep's."""
    returns = {s: r["validation_return"] for s, r in candidates.items()}
    chosen = choose(returns)
    shutil.copy(candidate_dir(out, chosen) / f"{name}.zip", Path(out) / f"{name}.zip")
    record = {k: v for k, v in candidates[chosen].items() if k not in ("validation_return", "loaded")}
    record["wall_s"] = sum(r["wall_s"] for r in candidates.values())
    record["selection"] = {
        "rule": "highest mean validation return per agent",
        "chosen_seed": chosen,
        "validation_returns": {str(s): r for s, r in sorted(returns.items())},
        "validation_seed": VALIDATION_SEED,
    }
    folder = Path(out) / name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "record.json").write_text(json.dumps(record))  # a later one-seed run sees which seed this is
    return dict(record, loaded=all(r.get("loaded") for r in candidates.values()))


def score_candidate(cfg: Config, record: dict, policy_path: Path, classifier=None, leader: Policy | None = None):
    """``record`` with the validation return of the policy at ``policy_path`` (a follower's behind ``leader``)."""
    score = validation_return(
        cfg,
        record["setting"],
        record["penetration"],
        load_policy(policy_path, cfg.rv.accel_bound_mps2),
        episodes=cfg.rl.validation_episodes,
        classifier=classifier,
        leader_policy=leader,
    )
    return dict(record, validation_return=score)
