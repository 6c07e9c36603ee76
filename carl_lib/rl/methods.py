"""The RL methods of the rollout engine: trained policies driving RVs in evaluation rollouts (in SUMO).

Methods: ``wu`` (Wu et al.'s policy of that penetration on every RV), ``ours_safety`` and ``ours_efficiency``
(the leader of that kind at the platoon's front; above 5 %, the follower policy trained behind it on the others).
Table II's "Ours" row takes TTC and DRAC from ``ours_safety`` and fuel economy and throughput from
``ours_efficiency``, as the paper's table does. ``wu_authors``, ``ours_authors_safety`` and
``ours_authors_efficiency`` are the same methods driven by the original authors' own trained policies
(:mod:`carl_lib.authors.drivers`). Importing :mod:`carl_lib.rl` registers them in
:mod:`carl_lib.evaluation.methods`.
"""

from __future__ import annotations

import numpy as np

from carl_lib.artifacts import require
from carl_lib.authors import drivers as authors
from carl_lib.config import Config
from carl_lib.congestion.classifier import StageClassifier
from carl_lib.congestion.free_flow_hold import FreeFlowHold, zone_mean_speed
from carl_lib.evaluation.methods import MERGED_ROWS, METHODS, MergedRow, MethodSpec, register, register_merged_row
from carl_lib.rl import settings as S
from carl_lib.rl.policies import load_policy, policy_files
from carl_lib.sim.ring import RingState, rv_count


class WuDriver:
    """Wu et al.'s policy of the penetration on every RV."""

    def __init__(self, cfg: Config, penetration: float, rng: np.random.Generator | None = None) -> None:
        self.cfg = cfg
        n_rv = rv_count(cfg.ring.n_vehicles, penetration)
        self.columns = S.wu_columns(cfg, n_rv)
        obs_dim = S.get_setting("wu").obs_size(n_rv)
        self.policy = load_policy(policy_files(cfg, "wu", penetration)["policy"], cfg.rv.accel_bound_mps2, obs_dim)

    def __call__(self, state: RingState) -> np.ndarray:
        x, v = state.travelled[None, :], state.speed[None, :]
        return self.policy(S.wu_observation(x, v, self.columns, self.cfg)[0])


class CarlDriver:
    """A CARL leader of ``kind`` ("safety" or "efficiency") at the platoon's front, its followers behind it."""

    def __init__(self, cfg: Config, kind: str, penetration: float) -> None:
        files = policy_files(cfg, kind, penetration)
        self.cfg = cfg
        self.n_rv = rv_count(cfg.ring.n_vehicles, penetration)
        classifier = require(files["classifier"], "notebook 05 (the congestion classifier)")
        self.classifier = StageClassifier.load(classifier)
        bound = cfg.rv.accel_bound_mps2
        self.leader = load_policy(files["leader"], bound, S.get_setting(kind).obs_size(1))
        followers = S.get_setting("follower").obs_size(self.n_rv)
        self.followers = load_policy(files["followers"], bound, followers) if "followers" in files else None
        self.hold = FreeFlowHold.of(cfg, kind, with_followers=self.followers is not None)

    def __call__(self, state: RingState) -> np.ndarray:
        x, v = state.travelled[None, :], state.speed[None, :]
        stage = S.leader_stage(x, v, self.classifier, self.cfg)
        accel = np.zeros(self.n_rv)
        accel[-1] = self.leader(S.leader_observation(x, v, stage, self.cfg))[0]
        if self.hold is not None:
            zone_speed = zone_mean_speed(x, v, x.shape[1] - 1, self.cfg.ring.length_m, self.cfg.congestion.zone_m)
            accel[-1] = self.hold(accel[-1:], v[:, -1], stage, zone_speed)[0]
        if self.followers is not None:
            accel[:-1] = self.followers(S.follower_observation(x, v, self.n_rv, self.cfg)[0])
        return accel


def _safety(cfg: Config, penetration: float, rng: np.random.Generator) -> CarlDriver:
    return CarlDriver(cfg, "safety", penetration)


def _efficiency(cfg: Config, penetration: float, rng: np.random.Generator) -> CarlDriver:
    return CarlDriver(cfg, "efficiency", penetration)


# Okabe and Ito's colour-blind-safe hues (the controllers' are the same palette's), a line style each; the authors'
# policies drawn as the method they stand for. Registered in Fig. 4's order; Table II puts each merged row before
# its members, the safety RV first.
_WU = {"colour": "#CC79A7", "line_style": "--", "wu_type": True, "setting": "wu"}
_EFFICIENCY = {"colour": "#D55E00", "line_style": "-.", "leads_followers": True, "setting": "efficiency"}
_SAFETY = {"colour": "#56B4E9", "line_style": (0, (1, 1)), "leads_followers": True, "setting": "safety"}
RL_METHODS = {
    "wu": MethodSpec(
        "Wu et al.'s RL policy",
        driver=WuDriver,
        family="rl",
        label="Wu",
        input_files=lambda cfg, p: policy_files(cfg, "wu", p),
        **_WU,
    ),
    "ours_efficiency": MethodSpec(
        "CARL efficiency RV: leader and followers",
        driver=_efficiency,
        family="rl",
        label="Ours (efficiency RV)",
        merged_row="ours",
        merged_role="efficiency",
        input_files=lambda cfg, p: policy_files(cfg, "efficiency", p),
        **_EFFICIENCY,
    ),
    "ours_safety": MethodSpec(
        "CARL safety RV: leader and followers",
        driver=_safety,
        family="rl",
        label="Ours (safety RV)",
        merged_row="ours",
        merged_role="safety",
        input_files=lambda cfg, p: policy_files(cfg, "safety", p),
        **_SAFETY,
    ),
    "wu_authors": MethodSpec(
        "the authors' Wu et al. policy",
        driver=authors.wu,
        family="rl",
        label="Wu, authors' policy",
        authors_of="wu",
        input_files=lambda cfg, p: authors.policy_files(cfg, "wu", p),
        **_WU,
    ),
    "ours_authors_efficiency": MethodSpec(
        "the authors' CARL efficiency leader and followers",
        driver=authors.efficiency,
        family="rl",
        label="Ours, authors' efficiency RV",
        merged_row="ours_authors",
        merged_role="efficiency",
        authors_of="ours_efficiency",
        input_files=lambda cfg, p: authors.policy_files(cfg, "efficiency", p),
        **_EFFICIENCY,
    ),
    "ours_authors_safety": MethodSpec(
        "the authors' CARL safety leader and followers",
        driver=authors.safety,
        family="rl",
        label="Ours, authors' safety RV",
        merged_row="ours_authors",
        merged_role="safety",
        authors_of="ours_safety",
        input_files=lambda cfg, p: authors.policy_files(cfg, "safety", p),
        **_SAFETY,
    ),
}
MERGED = {"ours": MergedRow("Ours"), "ours_authors": MergedRow("Ours, authors' policies", authors_of="ours")}
"""The paper's "Ours" row (TTC and DRAC of the safety RV, fuel economy and throughput of the efficiency RV), and the
same of the authors' policies."""

for _name, _row in MERGED.items():
    if _name not in MERGED_ROWS:
        register_merged_row(_name, _row, module=__name__)
for _name, _spec in RL_METHODS.items():
    if _name not in METHODS:  # importing twice (e.g. a reload) must not fail
        register(_name, _spec, module=__name__)
