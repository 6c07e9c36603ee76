"""The RL settings of the paper as pure functions of ring arrays: who the agents are, what they observe, what
they earn. SUMO environments and the twin VecEnv both call these, so no observation or reward exists twice.

Arrays are per ring, shape (B, N) (B rings side by side); the fleet is the paper's: HVs first, then the RVs as
one platoon at the end, the front RV (index N - 1) following HV 0.

Settings
--------
``safety`` / ``efficiency``: the leader RV at 5 % (one RV). Observation [v, dp, dv] / norms ⊕ one-hot congestion
stage (paper order; dp centre to centre). Rewards of the paper's algorithm box.
``follower``: above 5 %, each follower RV of the platoon is an agent behind a frozen leader; it observes the
platoon (relative positions / L and relative speeds / 10 of the leader and every follower) and earns
lambda4 dp + lambda5 dv + lambda6 |a| + lambda7 with respect to its immediate leader.
``wu``: Wu et al.'s RVs, each an agent with local observation [v, dv, gap]; all share 0.2 mean speed - 4 mean |a|.

Each setting is a :class:`Setting`, registered with :func:`register_setting` into :data:`SETTINGS`: who its agents
are, what they observe and earn, what it needs (the classifier, a frozen leader) and which ``rl`` key holds its
training budget. Adding a setting is its functions plus one registration; training, the twin VecEnv and the SUMO
envs take it up by name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np

from carl_lib.config import Config, RLConfig
from carl_lib.congestion.zones import CONGESTED, FORMING, LEAVING, UNDEFINED, zone_inputs
from carl_lib.registry import add, modules_of
from carl_lib.sim.ring import rv_columns


class SettingError(ValueError):
    """A setting name or penetration that does not fit."""


def centre_distance(x: np.ndarray, i: np.ndarray | int, j: np.ndarray | int, length: float) -> np.ndarray:
    """Distance from vehicle i forward to vehicle j along the ring, (B, ...) for unwrapped positions x (B, N).

    A single i with several j gives (B, len(j)); i and j of the same shape pair up elementwise.
    """
    xi = x[:, i]
    if np.ndim(i) == 0 and np.ndim(j) > 0:
        xi = xi[:, None]
    return np.mod(x[:, j] - xi, length)


def stage_inputs(x: np.ndarray, v: np.ndarray, rv: int, cfg: Config) -> np.ndarray:
    """Congestion-classifier inputs of RV column ``rv`` in every ring, (B, 2 * max_rows)."""
    n = x.shape[1]
    ahead_cols = (rv + 1 + np.arange(min(cfg.congestion.max_rows - 1, n - 1))) % n
    ahead = centre_distance(x, rv, ahead_cols, cfg.ring.length_m)
    return zone_inputs(ahead, v[:, ahead_cols], v[:, rv], cfg.congestion)


def leader_stage(x: np.ndarray, v: np.ndarray, classifier, cfg: Config) -> np.ndarray:
    """The congestion stage the classifier sees for the leader RV (column N - 1) of every ring, (B,);
    Undefined in every ring when there is no classifier."""
    if classifier is None:
        return np.full(len(x), UNDEFINED)
    return np.asarray(classifier.predict(stage_inputs(x, v, x.shape[1] - 1, cfg)))


def leader_observation(x: np.ndarray, v: np.ndarray, stage: np.ndarray, cfg: Config) -> np.ndarray:
    """[v / 15, dp / 260, dv / 15] ⊕ one-hot(stage) of the RV in column N - 1 of every ring, (B, 9)."""
    rl, n = cfg.rl, x.shape[1]
    rv = n - 1
    dp = centre_distance(x, rv, 0, cfg.ring.length_m)
    obs = np.zeros((len(x), 9))
    obs[:, 0] = v[:, rv] / rl.speed_norm_mps
    obs[:, 1] = dp / rl.position_norm_m
    obs[:, 2] = (v[:, 0] - v[:, rv]) / rl.speed_norm_mps
    obs[np.arange(len(x)), 3 + stage] = 1.0
    return obs


def efficiency_reward(own_speed, mean_speed, accel, stage, cfg: Config) -> np.ndarray:
    """Paper: 0.75 v - 2 |a|; + min(-1, lambda1 |a|) if Congested and a > 0; + lambda2 |a| if Leaving and a < 0."""
    rl = cfg.rl
    speed = own_speed if rl.efficiency_speed == "own" else mean_speed
    r = rl.efficiency_speed_weight * speed - rl.efficiency_accel_weight * np.abs(accel)
    r = r + np.where((stage == CONGESTED) & (accel > 0), np.minimum(-1.0, rl.lambda1 * np.abs(accel)), 0.0)
    return r + np.where((stage == LEAVING) & (accel < 0), rl.lambda2 * np.abs(accel), 0.0)


def safety_reward(mean_speed, accel, stage, cfg: Config) -> np.ndarray:
    """Paper: 0.15 mean speed - 4 |a|; + min(-1, lambda3 |a|) while Forming (the original: only if a >= 0)."""
    rl = cfg.rl
    r = rl.safety_speed_weight * mean_speed - rl.safety_accel_weight * np.abs(accel)
    forming = stage == FORMING
    if rl.safety_forming_needs_nonneg_accel:
        forming = forming & (accel >= 0)
    return r + np.where(forming, np.minimum(-1.0, rl.lambda3 * np.abs(accel)), 0.0)


def follower_observation(x: np.ndarray, v: np.ndarray, n_rv: int, cfg: Config) -> np.ndarray:
    """Each follower's view of the platoon, (B, n_followers, 2 n_rv): for the leader, then every follower in
    platoon order, ((x_j - x_self) mod L) / L and (v_j - v_self) / 10."""
    n = x.shape[1]
    platoon = np.r_[n - 1, np.arange(n - n_rv, n - 1)]
    followers = np.arange(n - n_rv, n - 1)
    rel_x = np.mod(x[:, None, platoon] - x[:, followers, None], cfg.ring.length_m) / cfg.ring.length_m
    rel_v = (v[:, None, platoon] - v[:, followers, None]) / cfg.rl.follower_speed_norm_mps
    out = np.empty((len(x), len(followers), 2 * len(platoon)))
    out[..., 0::2], out[..., 1::2] = rel_x, rel_v
    return out


def follower_reward(x: np.ndarray, v: np.ndarray, accel: np.ndarray, n_rv: int, cfg: Config) -> np.ndarray:
    """lambda4 dp + lambda5 dv + lambda6 |a| + lambda7 per follower, (B, n_followers), with dp the centre-to-centre
    distance (m) and dv = v_leader - v_self to the immediate leader (the original: -4 |dv|)."""
    rl, n = cfg.rl, x.shape[1]
    followers = np.arange(n - n_rv, n - 1)
    dp = centre_distance(x, followers, followers + 1, cfg.ring.length_m)
    dv = v[:, followers + 1] - v[:, followers]
    speed_term = -abs(rl.lambda5) * np.abs(dv) if rl.follower_abs_relative_speed else rl.lambda5 * dv
    return rl.lambda4 * dp + speed_term + rl.lambda6 * np.abs(accel) + rl.lambda7


def wu_observation(x: np.ndarray, v: np.ndarray, columns: np.ndarray, cfg: Config) -> np.ndarray:
    """[v / 15, dv / 15, gap / norm] of each Wu RV, (B, n_rv, 3); norm is ``rl.wu_gap_norm_m``, or L if 0."""
    L = cfg.ring.length_m
    lead = (columns + 1) % x.shape[1]
    gap = centre_distance(x, columns, lead, L) - cfg.ring.vehicle_length_m
    speed = cfg.rl.speed_norm_mps
    return np.stack(
        [v[:, columns] / speed, (v[:, lead] - v[:, columns]) / speed, gap / (cfg.rl.wu_gap_norm_m or L)], axis=-1
    )


def wu_reward(v: np.ndarray, accel: np.ndarray, cfg: Config) -> np.ndarray:
    """0.2 mean speed of all vehicles - 4 mean |a| of the RVs, shared by a ring's RVs, (B,)."""
    return cfg.rl.wu_speed_weight * v.mean(axis=1) - cfg.rl.wu_accel_weight * np.abs(accel).mean(axis=1)


# -- the settings as objects ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RingView:
    """What a setting's observation and reward read of B rings at one step."""

    x: np.ndarray
    """Unwrapped positions (B, N)."""
    v: np.ndarray
    """Speeds (B, N)."""
    n_rv: int
    columns: np.ndarray
    """Ring columns of the agents."""
    stage: np.ndarray | None
    """Congestion stage of the leader RV (B,), for the settings that observe it."""
    cfg: Config


@dataclass(frozen=True)
class Setting:
    """One RL setting of the paper (or of Wu et al.)."""

    name: str
    agents: Callable[[int, int], np.ndarray]
    """(n_vehicles, n_rv) -> ring columns of the agents; raises :class:`SettingError` when the fleet does not fit."""
    obs_size: Callable[[int], int]
    """n_rv -> observation size of one agent."""
    observe: Callable[[RingView], np.ndarray]
    """Observations (B, n_agents, obs_size)."""
    reward: Callable[[RingView, np.ndarray], np.ndarray]
    """(view after the step, the charged accelerations (B, N)) -> rewards (B, n_agents)."""
    family: str
    """"ours" or "wu": which network and PPO values it trains with."""
    budget: str
    """The ``rl`` key of its training timesteps (``timesteps_leader``, ...)."""
    observes_stage: bool = False
    """Observes the leader's congestion stage, so needs the classifier."""
    needs_leader: bool = False
    """Trains behind a frozen leader policy (which observes the stage: the classifier too)."""
    shared: Callable[[int], bool] = lambda n_rv: False
    """n_rv -> several agents per ring sharing one policy."""
    module: str = ""
    """The module that registered it, which training's worker processes and the SUMO envs' subprocesses import
    (set by :func:`register_setting`)."""

    @property
    def needs_classifier(self) -> bool:
        return self.observes_stage or self.needs_leader


def _leader_only(name: str) -> Callable[[int, int], np.ndarray]:
    def agents(n_vehicles: int, n_rv: int) -> np.ndarray:
        if n_rv != 1:
            raise SettingError(f"the {name} leader is trained alone (5 %, one RV); got {n_rv} RVs")
        return np.array([n_vehicles - 1])

    return agents


def _followers(n_vehicles: int, n_rv: int) -> np.ndarray:
    if n_rv < 2:
        raise SettingError("the follower setting needs a platoon of at least two RVs")
    return np.arange(n_vehicles - n_rv, n_vehicles - 1)


def _every_rv(n_vehicles: int, n_rv: int) -> np.ndarray:
    return np.arange(n_vehicles - n_rv, n_vehicles)


def _observe_leader(view: RingView) -> np.ndarray:
    return leader_observation(view.x, view.v, view.stage, view.cfg)[:, None, :]


def _efficiency(view: RingView, charged: np.ndarray) -> np.ndarray:
    v = view.v
    return efficiency_reward(v[:, -1], v.mean(axis=1), charged[:, -1], view.stage, view.cfg)[:, None]


def _safety(view: RingView, charged: np.ndarray) -> np.ndarray:
    return safety_reward(view.v.mean(axis=1), charged[:, -1], view.stage, view.cfg)[:, None]


def _follower(view: RingView, charged: np.ndarray) -> np.ndarray:
    return follower_reward(view.x, view.v, charged[:, view.columns], view.n_rv, view.cfg)


def _wu(view: RingView, charged: np.ndarray) -> np.ndarray:
    shared = wu_reward(view.v, charged[:, view.columns], view.cfg)
    return np.repeat(shared[:, None], len(view.columns), axis=1)


SETTINGS: dict[str, Setting] = {}
"""The registered settings by name (:func:`register_setting`)."""

BUDGET_KEYS = tuple(f.name for f in fields(RLConfig) if f.name.startswith("timesteps_"))
"""The ``rl`` keys a setting's budget may name."""


def register_setting(setting: Setting, module: str | None = None) -> Setting:
    """Make ``setting`` known by its name to training, the twin VecEnv and the SUMO envs, as registered by
    ``module`` (default: the caller's module, which worker processes import); refuses a name another module
    registered and a budget that is no ``rl.timesteps_*`` key. The same module registering it again (a re-import)
    replaces it."""
    if setting.budget not in BUDGET_KEYS:
        known = list(BUDGET_KEYS)
        raise SettingError(f"setting {setting.name!r}: budget must be one of {known}, got {setting.budget!r}")
    return add(SETTINGS, setting.name, setting, module, "an RL setting", SettingError)


def registering_modules(names) -> list[str]:
    """The modules outside this one that registered the settings ``names`` (worker processes import them)."""
    return modules_of((get_setting(n) for n in names), __name__)


register_setting(
    Setting(
        "safety",
        _leader_only("safety"),
        lambda n_rv: 9,
        _observe_leader,
        _safety,
        "ours",
        "timesteps_leader",
        observes_stage=True,
    )
)
register_setting(
    Setting(
        "efficiency",
        _leader_only("efficiency"),
        lambda n_rv: 9,
        _observe_leader,
        _efficiency,
        "ours",
        "timesteps_leader",
        observes_stage=True,
    )
)
register_setting(
    Setting(
        "follower",
        _followers,
        lambda n_rv: 2 * n_rv,
        lambda view: follower_observation(view.x, view.v, view.n_rv, view.cfg),
        _follower,
        "ours",
        "timesteps_follower",
        needs_leader=True,
        shared=lambda n_rv: True,
    )
)
register_setting(
    Setting(
        "wu",
        _every_rv,
        lambda n_rv: 3,
        lambda view: wu_observation(view.x, view.v, view.columns, view.cfg),
        _wu,
        "wu",
        "timesteps_wu",
        shared=lambda n_rv: n_rv > 1,
    )
)


def get_setting(name: str) -> Setting:
    """The setting ``name``, or an error listing the settings."""
    try:
        return SETTINGS[name]
    except KeyError:
        raise SettingError(f"unknown RL setting {name!r}; settings: {list(SETTINGS)}") from None


def wu_columns(cfg: Config, n_rv: int) -> np.ndarray:
    """Ring columns of Wu et al.'s RVs: the platoon of every setting, or dispersed (``rv.wu_placement``)."""
    n = cfg.ring.n_vehicles
    agent_columns("wu", n, n_rv)  # refuses a ring without RVs
    return rv_columns(n, n_rv, dispersed=cfg.rv.wu_placement == "dispersed")


def agent_columns(setting: str, n_vehicles: int, n_rv: int) -> np.ndarray:
    """Ring-local indices of the vehicles a policy of ``setting`` drives."""
    spec = get_setting(setting)
    if n_rv < 1:
        raise SettingError("an RL setting needs at least one RV")
    return spec.agents(n_vehicles, n_rv)
