"""RL environments: a stable-baselines3 VecEnv on the NumPy twin, and gymnasium environments on SUMO.

:class:`TwinVecEnv` makes every agent of B twin rings one entry of the VecEnv, so one batched policy call acts
for all of them (parameter sharing for followers and multi-RV Wu). All rings run episodes of the same length in
lockstep and reset together, so every entry ends its episode at the same step, as SB3 expects of time limits
(``TimeLimit.truncated`` and ``terminal_observation`` in the infos).

The gymnasium classes run one SUMO ring, one class per setting: :class:`SafetyLeaderEnv`,
:class:`EfficiencyLeaderEnv` and :class:`WuEnv` (at 5 %) with one agent, any other one-agent setting in
:class:`SingleAgentEnv`; :class:`FollowerEnv` and
:class:`SharedRingEnv` (any shared setting at any penetration; Wu's is :class:`WuSharedEnv`) with several agents
sharing one policy, which :class:`AgentsVecEnv` turns into one VecEnv entry each. Use them in ``SubprocVecEnv``
(:func:`sumo_vec_env`), never several in one process (libsumo).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from carl_lib.config import Config
from carl_lib.parallel import worker_modules
from carl_lib.rl.policies import Policy, load_policy
from carl_lib.rl.policy_file import spaces
from carl_lib.rl.ring_task import RingTask
from carl_lib.rl.settings import get_setting, registering_modules
from carl_lib.sim.ring import rv_count


class _AgentEntries(VecEnv):
    """Every agent of several rings one VecEnv entry. All rings run episodes of the same length and reset
    together, so the bookkeeping (returns, time-limit infos, terminal observations) is shared here."""

    def __init__(self, n_entries: int, obs_space: gym.spaces.Box, act_space: gym.spaces.Box) -> None:
        self.render_mode = None
        super().__init__(n_entries, obs_space, act_space)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(self.num_envs)
        self._length = 0

    def _reset_all(self) -> np.ndarray:
        """Observations (num_envs, obs_dim) of a new episode."""
        raise NotImplementedError

    def _step_all(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, np.ndarray | None]:
        """One step: observations (of the next episode when it ended), rewards, ended, terminal observations."""
        raise NotImplementedError

    def reset(self) -> np.ndarray:
        self._returns[:] = 0.0
        self._length = 0
        return self._reset_all().astype(np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(self.num_envs)

    def step_wait(self):
        obs, rewards, done, terminal = self._step_all(self._actions)
        rewards = np.asarray(rewards, dtype=np.float32)
        self._returns += rewards
        self._length += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done:
            for i, info in enumerate(infos):
                info.update(
                    {
                        "terminal_observation": terminal[i].astype(np.float32),
                        "TimeLimit.truncated": True,
                        "episode": {"r": float(self._returns[i]), "l": self._length, "t": 0.0},
                    }
                )
            self._returns[:] = 0.0
            self._length = 0
        return obs.astype(np.float32), rewards, np.full(self.num_envs, done), infos

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        return [getattr(self, method_name)(*args, **kwargs)] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class TwinVecEnv(_AgentEntries):
    """All agents of ``cfg.rl.n_rings`` twin rings of one setting as one SB3 VecEnv."""

    def __init__(
        self,
        cfg: Config,
        setting: str,
        penetration: float,
        seed: int = 0,
        classifier=None,
        leader_policy: Policy | None = None,
        n_rings: int | None = None,
    ) -> None:
        self.task = RingTask(
            cfg, setting, penetration, n_rings or cfg.rl.n_rings, "twin", seed, classifier, leader_policy
        )
        super().__init__(self.task.n_agents, *spaces(cfg.rv.accel_bound_mps2, self.task.obs_dim))

    def _reset_all(self) -> np.ndarray:
        return self.task.reset()

    def _step_all(self, actions):
        obs, rewards, done = self.task.step(actions)
        return (self.task.reset() if done else obs), rewards, done, (obs if done else None)

    def close(self) -> None:
        self.task.close()

    def seed(self, seed: int | None = None):
        if seed is not None:
            self.task.seed = seed
            self.task.episode = 0
        return [seed] * self.num_envs


class AgentsVecEnv(_AgentEntries):
    """The agents of a VecEnv of shared-policy environments (:class:`FollowerEnv`, :class:`WuSharedEnv`; e.g. SUMO
    rings in a ``SubprocVecEnv``) as one entry each, so that one policy acts for all of them."""

    def __init__(self, venv: VecEnv) -> None:
        self.venv = venv
        self.n_agents, obs_dim = venv.observation_space.shape
        super().__init__(venv.num_envs * self.n_agents, *spaces(float(venv.action_space.high[0]), obs_dim))

    def _flat(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs).reshape(self.num_envs, -1)

    def _reset_all(self) -> np.ndarray:
        return self._flat(self.venv.reset())

    def _step_all(self, actions):
        obs, _, dones, infos = self.venv.step(actions.reshape(self.venv.num_envs, self.n_agents))
        if dones.any() != dones.all():
            raise RuntimeError("shared-policy rings must end their episodes together")
        rewards = np.concatenate([info["agent_rewards"] for info in infos])
        terminal = self._flat([info["terminal_observation"] for info in infos]) if dones.all() else None
        return self._flat(obs), rewards, bool(dones.all()), terminal

    def close(self) -> None:
        self.venv.close()

    def seed(self, seed: int | None = None):
        self.venv.seed(seed)
        return [seed] * self.num_envs


class _SumoRingEnv(gym.Env):
    """One SUMO ring of a setting. With ``shared`` its agents share one policy: observation (n_agents, obs_dim),
    one action per agent, the agents' mean reward, and each agent's own in ``info["agent_rewards"]`` (what
    :class:`AgentsVecEnv` trains on); else it has exactly one agent and plain shapes."""

    metadata = {"render_modes": []}
    setting = ""
    shared = False

    def __init__(
        self, cfg: Config, penetration: float, seed: int = 0, classifier=None, leader_policy: Policy | None = None
    ) -> None:
        super().__init__()
        self.task = RingTask(cfg, self.setting, penetration, 1, "libsumo", seed, classifier, leader_policy)
        if not self.shared and self.task.n_agents != 1:
            raise ValueError(f"{type(self).__name__} has one agent; got {self.task.n_agents}")
        n_agents = self.task.n_agents if self.shared else None
        self.observation_space, self.action_space = spaces(cfg.rv.accel_bound_mps2, self.task.obs_dim, n_agents)

    def _shaped(self, obs: np.ndarray) -> np.ndarray:
        return (obs if self.shared else obs[0]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.seed, self.task.episode = seed, 0
        return self._shaped(self.task.reset()), {}

    def step(self, action):
        obs, rewards, done = self.task.step(np.asarray(action, dtype=float).reshape(self.task.n_agents))
        info = {"agent_rewards": rewards} if self.shared else {}
        return self._shaped(obs), float(rewards.mean()), False, bool(done), info

    def close(self) -> None:
        self.task.close()


class _SumoSingleAgentEnv(_SumoRingEnv):
    """One SUMO ring, one agent, at 5 %."""

    def __init__(self, cfg: Config, classifier=None, seed: int = 0) -> None:
        super().__init__(cfg, 0.05, seed, classifier)


class SafetyLeaderEnv(_SumoSingleAgentEnv):
    """The safety RV at 5 %: [v, dp, dv] ⊕ congestion stage; 0.15 mean speed - 4 |a| + Forming penalty."""

    setting = "safety"


class EfficiencyLeaderEnv(_SumoSingleAgentEnv):
    """The efficiency RV at 5 %: [v, dp, dv] ⊕ congestion stage; 0.75 v - 2 |a| + Congested / Leaving terms."""

    setting = "efficiency"


class WuEnv(_SumoSingleAgentEnv):
    """Wu et al.'s RV at 5 %: [v, dv, gap]; 0.2 mean speed - 4 |a|."""

    setting = "wu"


class FollowerEnv(_SumoRingEnv):
    """The platoon's followers above 5 % behind a frozen leader (``leader_policy``, which observes the congestion
    stage through ``classifier``): each sees the platoon's relative positions and speeds and earns
    lambda4 dp + lambda5 dv + lambda6 |a| + lambda7 to its immediate leader."""

    setting = "follower"
    shared = True

    def __init__(self, cfg: Config, penetration: float, leader_policy: Policy, classifier=None, seed: int = 0) -> None:
        super().__init__(cfg, penetration, seed, classifier, leader_policy)


class SharedRingEnv(_SumoRingEnv):
    """The RVs of any shared-policy setting without a frozen leader: each observes and earns as ``setting`` says
    (a new shared setting trains on its own reward, not on Wu's)."""

    shared = True

    def __init__(self, cfg: Config, setting: str, penetration: float, seed: int = 0, classifier=None) -> None:
        self.setting = setting
        super().__init__(cfg, penetration, seed, classifier)


class WuSharedEnv(SharedRingEnv):
    """Wu et al.'s RVs at any penetration: each sees [v, dv, gap]; all share 0.2 mean speed - 4 mean |a|."""

    def __init__(self, cfg: Config, penetration: float, seed: int = 0) -> None:
        super().__init__(cfg, "wu", penetration, seed)


class SingleAgentEnv(_SumoRingEnv):
    """One SUMO ring of any one-agent setting (the classes above are the paper's, by name)."""

    def __init__(self, cfg: Config, setting: str, penetration: float, seed: int = 0, classifier=None) -> None:
        self.setting = setting
        super().__init__(cfg, penetration, seed, classifier)


SUMO_ENVS = {"safety": SafetyLeaderEnv, "efficiency": EfficiencyLeaderEnv, "wu": WuEnv}
"""The paper's one-agent settings' envs; any other one-agent setting runs in :class:`SingleAgentEnv`."""


def _make_sumo_env(
    cfg_dict: dict,
    setting: str,
    penetration: float,
    classifier_path: str | None,
    leader_path: str | None,
    seed: int,
    modules: tuple[str, ...] = (),
):
    from carl_lib.config import from_dict
    from carl_lib.congestion.classifier import StageClassifier
    from carl_lib.parallel import import_modules

    import_modules(modules)  # a plugin's setting: this spawned process learns it as its parent did

    cfg = from_dict(cfg_dict)
    classifier = StageClassifier.load(classifier_path) if classifier_path else None
    if get_setting(setting).needs_leader:
        return FollowerEnv(cfg, penetration, load_policy(leader_path, cfg.rv.accel_bound_mps2), classifier, seed)
    if _shared(cfg, setting, penetration):
        return SharedRingEnv(cfg, setting, penetration, seed, classifier)
    if setting in SUMO_ENVS:
        return SUMO_ENVS[setting](cfg, classifier, seed)
    return SingleAgentEnv(cfg, setting, penetration, seed, classifier)


def _shared(cfg: Config, setting: str, penetration: float) -> bool:
    return get_setting(setting).shared(rv_count(cfg.ring.n_vehicles, penetration))


def sumo_vec_env(
    cfg: Config,
    setting: str,
    penetration: float,
    seed: int = 0,
    classifier_path: str | None = None,
    leader_path: str | None = None,
) -> VecEnv:
    """``cfg.rl.n_rings`` SUMO rings of a setting in subprocesses (one libsumo each), every agent one entry.

    The one-agent settings (leaders, Wu at 5 %) give a ``SubprocVecEnv`` of their gymnasium envs; the shared-policy
    ones (followers, needing ``leader_path``, and Wu above 5 %) wrap theirs in :class:`AgentsVecEnv`.
    """
    import functools

    from stable_baselines3.common.vec_env import SubprocVecEnv

    if get_setting(setting).needs_leader and not leader_path:
        raise ValueError("the follower setting needs the frozen leader's policy file (leader_path)")
    modules = worker_modules(registering_modules([setting]))
    make = [
        functools.partial(
            _make_sumo_env, cfg.to_dict(), setting, penetration, classifier_path, leader_path, seed + k, modules
        )
        for k in range(cfg.rl.n_rings)
    ]
    venv = SubprocVecEnv(make, start_method="spawn")
    return AgentsVecEnv(venv) if _shared(cfg, setting, penetration) else venv
