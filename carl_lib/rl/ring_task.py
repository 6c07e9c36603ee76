"""B rings of one RL setting, on SUMO (B = 1) or the NumPy twin, with the agents' actions applied each step.

An episode runs the ring's warm-up inside :meth:`RingTask.reset` (RVs drive IDM, as in the original), then
``rl.horizon_steps`` agent steps; training runs without perturbations (as the original). Observations and
rewards come from :mod:`carl_lib.rl.settings`; vehicle dynamics from the same
:class:`~carl_lib.sim.control.FleetController` every other ring run uses.
"""

from __future__ import annotations

import numpy as np

from carl_lib.config import Config, RLConfig, choices
from carl_lib.rl import settings as S
from carl_lib.rl.policies import Policy
from carl_lib.sim.control import FleetController
from carl_lib.sim.ring import make_fleet, neighbourhood, rv_columns, rv_count
from carl_lib.sim.twin_ring import TwinRing, stack_fleets


class RingTask:
    """The agents of ``n_rings`` rings of one setting.

    Parameters
    ----------
    cfg : Config
    setting : str
        A name in :data:`carl_lib.rl.settings.SETTINGS`.
    penetration : float
        RV share (safety and efficiency: 5 %, one RV).
    n_rings : int
        Rings stepped together (the twin); SUMO holds one.
    backend : {"twin", "libsumo"}
    seed : int
    classifier : object with ``predict(X) -> stages``, optional
        The congestion-stage classifier (notebook 05); required by the safety and efficiency settings.
    leader_policy : Policy, optional
        Drives the platoon's front RV in the follower setting (frozen); required there.
    """

    def __init__(
        self,
        cfg: Config,
        setting: str,
        penetration: float,
        n_rings: int = 1,
        backend: str = "twin",
        seed: int = 0,
        classifier=None,
        leader_policy: Policy | None = None,
    ) -> None:
        n = cfg.ring.n_vehicles
        self.n_rv = rv_count(n, penetration)
        self.spec = S.get_setting(setting)
        self.dispersed = self.spec.family == "wu" and cfg.rv.wu_placement == "dispersed"
        self.rv_columns = rv_columns(n, self.n_rv, self.dispersed)
        """Ring columns of the RVs, in fleet order (the order of their accelerations)."""
        self.columns = S.wu_columns(cfg, self.n_rv) if self.dispersed else S.agent_columns(setting, n, self.n_rv)
        if self.spec.needs_classifier and classifier is None:
            raise ValueError(f"the {setting} setting needs the congestion classifier (run notebook 05)")
        if self.spec.needs_leader and leader_policy is None:
            raise ValueError(f"the {setting} setting needs the frozen leader's policy")
        if cfg.rl.reward_accel not in choices(RLConfig, "reward_accel"):
            raise ValueError(f"rl.reward_accel must be 'action' or 'applied', got {cfg.rl.reward_accel!r}")
        if backend != "twin" and n_rings != 1:
            raise ValueError("SUMO runs one ring per process; use the twin for several")
        self.cfg, self.setting, self.n_rings, self.backend = cfg, setting, n_rings, backend
        self.base_cfg = cfg
        """The profile; with ``rl.ring_length_range_m`` each episode's ``cfg`` has its own ring length."""
        self.classifier, self.leader_policy = classifier, leader_policy
        self.n_agents = n_rings * len(self.columns)
        self.obs_dim = self.spec.obs_size(self.n_rv)
        self.seed = seed
        self.episode = 0
        self.sim = None

    # -- ring access ----------------------------------------------------------------------------------------------
    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Unwrapped positions and speeds, (n_rings, N) each."""
        n = self.cfg.ring.n_vehicles
        return self.state.travelled.reshape(self.n_rings, n), self.state.speed.reshape(self.n_rings, n)

    def _new_sim(self):
        fleet = make_fleet(
            self.cfg.ring.n_vehicles,
            self.n_rv / self.cfg.ring.n_vehicles,
            "rl",
            rl=True,
            leads_followers=self.spec.needs_leader,
            wu_type=self.spec.family == "wu",
            dispersed=self.dispersed,
        )
        if self.backend == "twin":
            return TwinRing(self.cfg.ring, self.n_rings, fuel=False), stack_fleets([fleet] * self.n_rings)
        from carl_lib.sim.sumo_ring import SumoRing

        total = self.cfg.ring.warmup_steps + self.cfg.rl.horizon_steps + 1
        return SumoRing(self.cfg.ring, fleet, backend=self.backend, max_steps=total), fleet

    def close(self) -> None:
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    # -- episode --------------------------------------------------------------------------------------------------
    def _episode_config(self):
        span = self.base_cfg.rl.ring_length_range_m
        if not span:
            return self.base_cfg
        lo, hi = span
        rng = np.random.default_rng([self.base_cfg.seed, self.seed, self.episode, 1])  # apart from the IDM noise
        return self.base_cfg.replace(ring={"length_m": float(rng.integers(int(lo), int(hi) + 1))})

    def reset(self) -> np.ndarray:
        """Start an episode: place the fleet, run the warm-up, return the agents' observations."""
        self.close()
        self.cfg = self._episode_config()
        self.sim, fleet = self._new_sim()
        rng = np.random.default_rng([self.cfg.seed, self.seed, self.episode])
        self.episode += 1
        self.controller = FleetController(self.cfg, fleet, rng)
        self.state = self.sim.reset()
        for step in range(self.cfg.ring.warmup_steps):
            accel, _ = self.controller.accelerations(step, neighbourhood(self.state, self.cfg.ring, self.n_rings))
            self.state = self.sim.step(accel)
        self.t = 0
        self.stage = self._stage()
        return self.observe()

    def _stage(self) -> np.ndarray | None:
        if not self.spec.observes_stage:
            return None
        return S.leader_stage(*self.arrays(), self.classifier, self.cfg)

    def view(self) -> S.RingView:
        """The rings now, as the setting's observation and reward read them."""
        return S.RingView(*self.arrays(), self.n_rv, self.columns, self.stage, self.cfg)

    def observe(self) -> np.ndarray:
        """Observations of every agent, (n_agents, obs_dim), ring by ring."""
        return self.spec.observe(self.view()).reshape(-1, self.obs_dim)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Apply one acceleration per agent; returns observations, rewards and whether the episode ended."""
        n, bound = self.cfg.ring.n_vehicles, self.cfg.rv.accel_bound_mps2
        x, v = self.arrays()
        rv_accel = np.zeros((self.n_rings, self.n_rv))
        cols = np.searchsorted(self.rv_columns, self.columns)
        rv_accel[:, cols] = np.asarray(actions, dtype=float).reshape(self.n_rings, len(self.columns))
        if self.spec.needs_leader:
            stage = S.leader_stage(x, v, self.classifier, self.cfg)
            rv_accel[:, -1] = np.asarray(self.leader_policy(S.leader_observation(x, v, stage, self.cfg))).reshape(-1)
        rv_accel = np.clip(rv_accel, -bound, bound)
        step = self.cfg.ring.warmup_steps + self.t
        accel, _ = self.controller.accelerations(
            step, neighbourhood(self.state, self.cfg.ring, self.n_rings), rv_accel=rv_accel.ravel()
        )
        self.state = self.sim.step(accel)
        self.t += 1
        self.stage = self._stage()
        if self.cfg.rl.reward_accel == "applied":
            charged = accel.reshape(self.n_rings, n)
        else:  # the action a_t itself (clipped to the bound), as the paper's R(s_t, a_t)
            charged = np.zeros((self.n_rings, n))
            charged[:, self.rv_columns] = rv_accel
        reward = self.spec.reward(self.view(), charged).ravel()
        return self.observe(), reward.astype(np.float32), self.t >= self.cfg.rl.horizon_steps
