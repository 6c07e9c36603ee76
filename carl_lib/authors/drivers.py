"""The authors' trained policies driving RVs in our ring, in their own observation conventions.

Methods (registered by :mod:`carl_lib.rl.methods`): ``wu_authors`` (their Wu et al. policy of the penetration on
every RV), ``ours_authors_safety`` and ``ours_authors_efficiency`` (their leader of that kind at the platoon's
front and, above 5 %, their follower policy trained behind it). The leader sees their own classifier on its own
input layout (absolute speeds / 10, zone ``authors.zone_m``); followers see the platoon in the original's
lexicographic id order. Actions are the Gaussian's mean or a draw from it (``rl.evaluation_actions``), clipped to
[-1, 1] as RLlib did; the fleet then clips to the profile's ``rv.accel_bound_mps2``.

The original's test-time "free-flow hold" of the leader (:mod:`carl_lib.congestion.free_flow_hold`) applies when the
profile asks for it, and so does Wu's dispersed placement above 5 % (``rv.wu_placement``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from carl_lib.artifacts import PRETRAINED_DIR, pct
from carl_lib.authors import observations as O
from carl_lib.authors.networks import AuthorsPolicy
from carl_lib.config import Config
from carl_lib.congestion.classifier import StageClassifier
from carl_lib.congestion.free_flow_hold import FreeFlowHold, zone_mean_speed
from carl_lib.sim.ring import RingState, rv_columns, rv_count

AUTHORS_DIR = PRETRAINED_DIR / "authors"
"""The converted copies of the authors' models (``python -m carl_lib import-authors`` makes them)."""
TRAINED_AGENT_ZONE_M = 55.0
"""The zone their platoon leader's code hard-coded (facts §2.8), whatever the environment was given."""

PENETRATIONS = (0.05, 0.2, 0.4, 0.6)
"""The penetrations the authors trained policies for."""


class AuthorsPolicyMissing(FileNotFoundError):
    """No converted authors' policy for a method and penetration."""


class AuthorsClassifier(StageClassifier):
    """Their congestion classifier (ReLU MLP, argmax of the logits), as converted: its record is under ``meta``."""

    meta_key = "meta"
    made_by = "python -m carl_lib import-authors"


def models_dir(cfg: Config) -> Path:
    return Path(cfg.authors.models_dir or AUTHORS_DIR)


def _tag(cfg: Config, penetration: float) -> str:
    n = cfg.ring.n_vehicles
    for p in PENETRATIONS:
        if rv_count(n, p) == rv_count(n, penetration):
            return pct(p)
    raise AuthorsPolicyMissing(
        f"no authors' policy for {rv_count(n, penetration)} RVs of {n}: they trained for penetrations "
        f"{list(PENETRATIONS)} ({[rv_count(n, p) for p in PENETRATIONS]} RVs)"
    )


def policy_files(cfg: Config, kind: str, penetration: float) -> dict[str, Path]:
    """The converted files of the authors' ``kind`` ("wu", "safety" or "efficiency") at ``penetration``."""
    folder = models_dir(cfg)
    tag = _tag(cfg, penetration)
    if kind == "wu":
        return {"policy": folder / f"wu_{tag}.npz"}
    files = {"classifier": folder / "classifier.npz", "leader": folder / f"ours_{kind}_leader.npz"}
    if rv_count(cfg.ring.n_vehicles, penetration) > 1:
        files["followers"] = folder / f"ours_{kind}_followers_{tag}.npz"
    return files


def _load(path: Path) -> AuthorsPolicy:
    if not path.is_file():
        raise AuthorsPolicyMissing(f"{path} is missing: run python -m carl_lib import-authors <copy of carl_original>")
    return AuthorsPolicy.load(path)


class AuthorsWuDriver:
    """The authors' Wu et al. policy on every RV: [v / 15, dv / 15, distance / 260]."""

    def __init__(self, cfg: Config, penetration: float, rng: np.random.Generator) -> None:
        n = cfg.ring.n_vehicles
        self.cfg, self.rng = cfg, rng
        self.columns = rv_columns(n, rv_count(n, penetration), dispersed=cfg.rv.wu_placement == "dispersed")
        self.policy = _load(policy_files(cfg, "wu", penetration)["policy"])
        # the one-RV env observed the front-to-front distance, the multi-agent one the bumper gap (facts §2.6)
        single = self.policy.meta.get("obs_layout") == "wu_single"
        self.vehicle_length = 0.0 if single else cfg.ring.vehicle_length_m

    def __call__(self, state: RingState) -> np.ndarray:
        x, v = state.travelled[None, :], state.speed[None, :]
        obs = O.wu_observation(
            x,
            v,
            self.columns,
            self.cfg.ring.length_m,
            self.cfg.authors.wu_gap_norm_m,
            vehicle_length_m=self.vehicle_length,
        )[0]
        return self.policy.act(obs, self.cfg.rl.evaluation_actions, self.rng)


class AuthorsCarlDriver:
    """The authors' CARL leader of ``kind`` with their classifier, and their followers behind it."""

    def __init__(self, cfg: Config, kind: str, penetration: float, rng: np.random.Generator) -> None:
        files = policy_files(cfg, kind, penetration)
        self.cfg, self.rng = cfg, rng
        self.n_rv = rv_count(cfg.ring.n_vehicles, penetration)
        if not files["classifier"].is_file():
            raise AuthorsPolicyMissing(f"{files['classifier']} is missing: run python -m carl_lib import-authors")
        self.classifier = AuthorsClassifier.load(files["classifier"])  # a SavedMLP, not a policy: its own loader
        self.leader = _load(files["leader"])
        self.followers = _load(files["followers"]) if "followers" in files else None
        self.hold = FreeFlowHold.of(cfg, kind, with_followers=self.followers is not None)
        self.as_trained_agent = self.followers is not None and cfg.authors.platoon_leader == "trained_agent"
        self.zone_m = TRAINED_AGENT_ZONE_M if self.as_trained_agent else cfg.authors.zone_m

    def stage(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.classifier.predict(O.zone_matrix(x, v, x.shape[1] - 1, self.cfg.ring.length_m, self.zone_m))

    def leader_observation(self, x: np.ndarray, v: np.ndarray, stage: np.ndarray) -> np.ndarray:
        always = np.ones(len(x), bool) if self.as_trained_agent else None  # their platoon code had no -1 rule
        obs = O.leader_observation(x, v, stage, self.cfg.ring.length_m, always, zone_m=self.zone_m)
        if self.cfg.authors.leader_obs_order == "paper":  # [v, dp, dv] as the paper writes it, not as they ran
            obs[:, [1, 2]] = obs[:, [2, 1]]
        return obs

    def act_on_rings(self, x: np.ndarray, v: np.ndarray, stage: np.ndarray | None = None) -> np.ndarray:
        """Accelerations (B, n_rv) of the platoons of B rings (positions and speeds (B, N))."""
        mode = self.cfg.rl.evaluation_actions
        stage = self.stage(x, v) if stage is None else stage
        accel = np.zeros((len(x), self.n_rv))
        accel[:, -1] = self.leader.act(self.leader_observation(x, v, stage), mode, self.rng)
        if self.followers is not None:
            obs = O.follower_observation(x, v, self.n_rv, self.cfg.ring.length_m)
            accel[:, :-1] = self.followers.act(obs.reshape(-1, obs.shape[-1]), mode, self.rng).reshape(len(x), -1)
        return accel

    def __call__(self, state: RingState) -> np.ndarray:
        """One rollout's step: the actions, then the profile's test-time hold of the leader."""
        x, v = state.travelled[None, :], state.speed[None, :]
        stage = self.stage(x, v)
        accel = self.act_on_rings(x, v, stage)[0]
        if self.hold is not None:
            zone_speed = zone_mean_speed(x, v, x.shape[1] - 1, self.cfg.ring.length_m, self.zone_m)
            accel[-1] = self.hold(accel[-1:], v[:, -1], stage, zone_speed)[0]
        return accel


def authors_name(policy: str) -> str:
    """The authors' policy of the role of one of ours: ``safety_follower_p20`` -> ``ours_safety_followers_p20``."""
    if policy.startswith("wu_"):
        return policy
    return "ours_" + policy.replace("_follower_", "_followers_")


def learning_curves(cfg: Config | None = None) -> dict[str, dict[str, list[float]]]:
    """The authors' training curves by their policy name: ``timesteps_total`` and ``episode_reward_mean`` per
    RLlib iteration (from their ``progress.csv``)."""
    import json

    folder = models_dir(cfg) if cfg is not None else AUTHORS_DIR
    return json.loads((folder / "curves.json").read_text())


def wu(cfg: Config, penetration: float, rng: np.random.Generator) -> AuthorsWuDriver:
    return AuthorsWuDriver(cfg, penetration, rng)


def safety(cfg: Config, penetration: float, rng: np.random.Generator) -> AuthorsCarlDriver:
    return AuthorsCarlDriver(cfg, "safety", penetration, rng)


def efficiency(cfg: Config, penetration: float, rng: np.random.Generator) -> AuthorsCarlDriver:
    return AuthorsCarlDriver(cfg, "efficiency", penetration, rng)
