"""RL environments: a stable-baselines3 VecEnv on the NumPy twin, and gymnasium environments on SUMO.

:class:`TwinVecEnv` makes every agent of B twin rings one entry of the VecEnv, so one batched policy call acts
for all of them (parameter sharing for followers and multi-RV Wu). All rings run episodes of the same length in
lockstep and reset together, so every entry ends its episode at the same step, as SB3 expects of time limits
(``TimeLimit.truncated`` and ``terminal_observation`` in the infos).

The gymnasium classes run one SUMO ring with one agent: :class:`SafetyLeaderEnv`, :class:`EfficiencyLeaderEnv`
and :class:`WuEnv` (at 5 %). Use them in ``SubprocVecEnv``, never several in one process (libsumo).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from carl_lib.config import Config
from carl_lib.rl.ring_task import Policy, RingTask


def spaces(cfg: Config, obs_dim: int) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    bound = cfg.rv.accel_bound_mps2
    obs = gym.spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
    return obs, gym.spaces.Box(-bound, bound, shape=(1,), dtype=np.float32)


class TwinVecEnv(VecEnv):
    """All agents of ``cfg.rl.n_rings`` twin rings of one setting as one SB3 VecEnv."""

    def __init__(self, cfg: Config, setting: str, penetration: float, seed: int = 0, classifier=None,
                 leader_policy: Policy | None = None, n_rings: int | None = None) -> None:
        self.task = RingTask(cfg, setting, penetration, n_rings or cfg.rl.n_rings, "twin", seed, classifier,
                             leader_policy)
        obs_space, act_space = spaces(cfg, self.task.obs_dim)
        self.render_mode = None
        super().__init__(self.task.n_agents, obs_space, act_space)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(self.num_envs)

    def reset(self) -> np.ndarray:
        self._returns[:] = 0.0
        return self.task.reset().astype(np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(self.num_envs)

    def step_wait(self):
        obs, rewards, done = self.task.step(self._actions)
        obs = obs.astype(np.float32)
        self._returns += rewards
        dones = np.full(self.num_envs, done)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done:
            for i, info in enumerate(infos):
                info.update({"terminal_observation": obs[i], "TimeLimit.truncated": True,
                             "episode": {"r": float(self._returns[i]), "l": self.task.t, "t": 0.0}})
            obs = self.reset()
        return obs, rewards, dones, infos

    def close(self) -> None:
        self.task.close()

    def seed(self, seed: int | None = None):
        if seed is not None:
            self.task.seed = seed
            self.task.episode = 0
        return [seed] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        return [getattr(self, method_name)(*args, **kwargs)] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class _SumoSingleAgentEnv(gym.Env):
    """One SUMO ring, one agent."""

    metadata = {"render_modes": []}
    setting = ""
    penetration = 0.05

    def __init__(self, cfg: Config, classifier=None, seed: int = 0) -> None:
        super().__init__()
        self.task = RingTask(cfg, self.setting, self.penetration, 1, "libsumo", seed, classifier)
        if self.task.n_agents != 1:
            raise ValueError(f"{type(self).__name__} has one agent; got {self.task.n_agents}")
        self.observation_space, self.action_space = spaces(cfg, self.task.obs_dim)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.seed, self.task.episode = seed, 0
        return self.task.reset()[0].astype(np.float32), {}

    def step(self, action):
        obs, reward, done = self.task.step(np.asarray(action, dtype=float).reshape(1))
        return obs[0].astype(np.float32), float(reward[0]), False, bool(done), {}

    def close(self) -> None:
        self.task.close()


class SafetyLeaderEnv(_SumoSingleAgentEnv):
    """The safety RV at 5 %: [v, dp, dv] ⊕ congestion stage; 0.15 mean speed - 4 |a| + Forming penalty."""

    setting = "safety"


class EfficiencyLeaderEnv(_SumoSingleAgentEnv):
    """The efficiency RV at 5 %: [v, dp, dv] ⊕ congestion stage; 0.75 v - 2 |a| + Congested / Leaving terms."""

    setting = "efficiency"


class WuEnv(_SumoSingleAgentEnv):
    """Wu et al.'s RV at 5 %: [v, dv, gap]; 0.2 mean speed - 4 |a|."""

    setting = "wu"


SUMO_ENVS = {"safety": SafetyLeaderEnv, "efficiency": EfficiencyLeaderEnv, "wu": WuEnv}


def _make_sumo_env(cfg_dict: dict, setting: str, classifier_path: str | None, seed: int):
    from carl_lib.classifier import StageClassifier
    from carl_lib.config import from_dict

    classifier = StageClassifier.load(classifier_path) if classifier_path else None
    return SUMO_ENVS[setting](from_dict(cfg_dict), classifier, seed)


def sumo_vec_env(cfg: Config, setting: str, penetration: float, seed: int = 0, classifier_path: str | None = None):
    """``cfg.rl.n_rings`` SUMO environments of a one-agent setting in subprocesses (one libsumo each)."""
    import functools

    from stable_baselines3.common.vec_env import SubprocVecEnv

    if setting not in SUMO_ENVS or (setting == "wu" and penetration > 0.05):
        raise ValueError(f"SUMO training covers the one-agent settings {list(SUMO_ENVS)} at 5 %; use the twin for "
                         f"{setting} at {penetration:.0%}")
    return SubprocVecEnv([functools.partial(_make_sumo_env, cfg.to_dict(), setting, classifier_path, seed + k)
                          for k in range(cfg.rl.n_rings)], start_method="spawn")
