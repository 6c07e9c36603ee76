"""Trained policies driving RVs in evaluation rollouts (in SUMO, through the rollout engine).

Methods: ``wu`` (Wu et al.'s policy of that penetration on every RV), ``ours_safety`` and ``ours_efficiency``
(the leader of that kind at the platoon's front; above 5 %, the follower policy trained behind it on the others).
Table II's "Ours" row takes TTC and DRAC from ``ours_safety`` and fuel economy and throughput from
``ours_efficiency``, as the paper's table does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from carl_lib.config import REPO_ROOT, Config
from carl_lib.ring import RingState, rv_count
from carl_lib.rl import settings as S
from carl_lib.rl.training import load_policy, pct

RL_METHODS = ("wu", "ours_safety", "ours_efficiency")
PRETRAINED_DIR = REPO_ROOT / "carl_lib" / "pretrained"


def policy_files(cfg: Config, method: str, penetration: float) -> dict[str, Path]:
    """The files ``method`` drives its RVs with at ``penetration``, by role, from where the profile points."""
    if method not in RL_METHODS:
        raise ValueError(f"unknown RL method {method!r}; RL methods: {list(RL_METHODS)}")
    policy_dir = Path(cfg.rl.policy_dir or PRETRAINED_DIR)
    if method == "wu":
        return {"policy": policy_dir / f"wu_{pct(penetration)}.zip"}
    kind = method.split("_", 1)[1]
    files = {"classifier": Path(cfg.rl.classifier_path or PRETRAINED_DIR / "classifier.npz"),
             "leader": policy_dir / f"{kind}_leader.zip"}
    if rv_count(cfg.ring.n_vehicles, penetration) > 1:
        files["followers"] = policy_dir / f"{kind}_follower_{pct(penetration)}.zip"
    return files


class PolicyDriver:
    """RV accelerations from ring state with the trained policies of one method and penetration (the files of
    :func:`policy_files`)."""

    def __init__(self, cfg: Config, method: str, penetration: float) -> None:
        from carl_lib.artifacts import require
        from carl_lib.classifier import StageClassifier

        files = policy_files(cfg, method, penetration)
        self.cfg, self.method = cfg, method
        n = cfg.ring.n_vehicles
        self.n_rv = rv_count(n, penetration)
        if method == "wu":
            self.columns = S.agent_columns("wu", n, self.n_rv)
            self.policy = load_policy(files["policy"])
            return
        self.classifier = StageClassifier.load(require(files["classifier"], "notebook 05_congestion_classifier"))
        self.leader = load_policy(files["leader"])
        self.followers = load_policy(files["followers"]) if "followers" in files else None

    def __call__(self, state: RingState) -> np.ndarray:
        x, v = state.travelled[None, :], state.speed[None, :]
        if self.method == "wu":
            return self.policy(S.wu_observation(x, v, self.columns, self.cfg)[0])
        stage = S.leader_stage(x, v, self.classifier, self.cfg)
        accel = np.zeros(self.n_rv)
        accel[-1] = self.leader(S.leader_observation(x, v, stage, self.cfg))[0]
        if self.followers is not None:
            accel[:-1] = self.followers(S.follower_observation(x, v, self.n_rv, self.cfg)[0])
        return accel


def with_trained_policies(cfg: Config, profile: str) -> tuple[Config, dict]:
    """``cfg`` pointing at notebook 06's policies and notebook 05's classifier of ``profile`` when they exist,
    else at the pretrained ones shipped in ``carl_lib/pretrained``."""
    from carl_lib.artifacts import artifacts_root

    policies = artifacts_root() / profile / "06_rv_training" / "policies"
    classifier = artifacts_root() / profile / "05_congestion_classifier" / "classifier.npz"
    use_policies = policies if policies.is_dir() and any(policies.glob("*.zip")) else PRETRAINED_DIR
    use_classifier = classifier if classifier.is_file() else PRETRAINED_DIR / "classifier.npz"
    note = {"policies": str(use_policies), "classifier": str(use_classifier),
            "pretrained": use_policies == PRETRAINED_DIR}
    return cfg.replace(rl={"policy_dir": str(use_policies), "classifier_path": str(use_classifier)}), note
