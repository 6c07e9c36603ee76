"""RL settings: rewards and observations on hand-made states; environments against SB3's and gymnasium's rules."""

import numpy as np
import pytest

from carl_lib.config import load_profile
from carl_lib.congestion.classifier import StageClassifier
from carl_lib.congestion.zones import CONGESTED, FORMING, FREE_FLOW, LEAVING
from carl_lib.rl import settings as S
from carl_lib.rl.envs import (
    AgentsVecEnv,
    EfficiencyLeaderEnv,
    FollowerEnv,
    SafetyLeaderEnv,
    TwinVecEnv,
    WuEnv,
    WuSharedEnv,
)

CFG = load_profile("smoke").replace(ring={"warmup_steps": 200}, rl={"horizon_steps": 60, "n_rings": 3})


def random_classifier(seed=0):
    rng = np.random.default_rng(seed)
    return StageClassifier([rng.normal(size=(20, 6))], [np.zeros(6)], np.zeros(20), np.ones(20), {})


def test_efficiency_reward_matches_the_papers_box():
    stage = np.array([CONGESTED, LEAVING, FREE_FLOW, CONGESTED])
    accel = np.array([0.5, -0.5, 0.5, 0.05])
    r = S.efficiency_reward(np.full(4, 5.0), np.full(4, 4.0), accel, stage, CFG)
    # 0.75 * 5 - 2 |a|, then min(-1, -10 |a|) if Congested and a > 0, -10 |a| if Leaving and a < 0
    np.testing.assert_allclose(r, [3.75 - 1 - 5, 3.75 - 1 - 5, 3.75 - 1, 3.75 - 0.1 - 1])
    original = CFG.replace(rl={"efficiency_speed": "mean", "efficiency_speed_weight": 1.0})
    assert (
        S.efficiency_reward(np.array([5.0]), np.array([4.0]), np.array([0.0]), np.array([FREE_FLOW]), original)[0]
        == 4.0
    )


def test_safety_reward_matches_the_papers_box_and_the_original_variant():
    stage = np.array([FORMING, FORMING, FORMING, FREE_FLOW])
    accel = np.array([0.2, 0.5, -0.5, 0.5])
    r = S.safety_reward(np.full(4, 4.0), accel, stage, CFG)
    np.testing.assert_allclose(r, [0.6 - 0.8 - 1, 0.6 - 2 - 2.5, 0.6 - 2 - 2.5, 0.6 - 2])
    original = CFG.replace(rl={"safety_forming_needs_nonneg_accel": True})
    assert S.safety_reward(np.array([4.0]), np.array([-0.5]), np.array([FORMING]), original)[0] == pytest.approx(-1.4)


def ring_arrays(spacing=10.0, speeds=None):
    x = (np.arange(22) * spacing)[None, :]
    v = np.full((1, 22), 5.0) if speeds is None else speeds[None, :]
    return x.astype(float), v


def test_follower_reward_and_observation():
    speeds = np.full(22, 5.0)
    speeds[19] = 6.0
    x, v = ring_arrays(10.0, speeds)
    cfg = CFG.replace(ring={"length_m": 220.0})
    r = S.follower_reward(x, v, np.full((1, 3), 0.5), 4, cfg)  # followers 18, 19, 20 behind leader 21
    # follower 18: dp 10, dv = 6 - 5 = 1 -> -2*10 + 4*1 - 4*0.5 + 10; follower 19: dv = -1
    np.testing.assert_allclose(r[0], [-20 + 4 - 2 + 10, -20 - 4 - 2 + 10, -20 + 0 - 2 + 10])
    obs = S.follower_observation(x, v, 4, cfg)
    assert obs.shape == (1, 3, 8)
    np.testing.assert_allclose(obs[0, 0, :2], [30 / 220, 0.0])  # follower 18 sees the leader 30 m ahead first
    np.testing.assert_allclose(obs[0, 0, 4:6], [10 / 220, 0.1])  # then follower 19, 10 m ahead, 1 m/s faster
    original = cfg.replace(rl={"follower_abs_relative_speed": True})
    assert S.follower_reward(x, v, np.zeros((1, 3)), 4, original)[0, 1] == pytest.approx(-20 - 4 + 10)


def test_wu_and_leader_observations_and_reward():
    x, v = ring_arrays(10.0)
    cfg = CFG.replace(ring={"length_m": 220.0})
    wu = S.wu_observation(x, v, np.array([21]), cfg)
    np.testing.assert_allclose(wu[0, 0], [5 / 15, 0.0, (10 - 5) / 220])
    assert S.wu_reward(v, np.array([[0.5, -0.5]]), cfg)[0] == pytest.approx(0.2 * 5 - 4 * 0.5)
    lead = S.leader_observation(x, v, np.array([FORMING]), cfg)
    np.testing.assert_allclose(lead[0], [5 / 15, 10 / 260, 0.0, 0, 1, 0, 0, 0, 0])


def test_bad_settings_are_refused():
    with pytest.raises(S.SettingError, match="unknown RL setting"):
        S.agent_columns("fast", 22, 1)
    with pytest.raises(S.SettingError, match="trained alone"):
        S.agent_columns("safety", 22, 4)
    with pytest.raises(ValueError, match="needs the congestion classifier"):
        TwinVecEnv(CFG, "safety", 0.05)


@pytest.mark.parametrize(
    "setting, penetration, agents_per_ring",
    [("safety", 0.05, 1), ("efficiency", 0.05, 1), ("wu", 0.2, 4), ("follower", 0.4, 8)],
)
def test_twin_vec_env_api_and_episode_boundaries(setting, penetration, agents_per_ring):
    from stable_baselines3.common.vec_env import VecCheckNan

    env = VecCheckNan(
        TwinVecEnv(CFG, setting, penetration, classifier=random_classifier(), leader_policy=lambda o: np.zeros(len(o))),
        raise_exception=True,
    )
    assert env.num_envs == 3 * agents_per_ring
    obs = env.reset()
    assert obs.shape == (env.num_envs, env.observation_space.shape[0]) and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    for t in range(1, CFG.rl.horizon_steps + 1):
        obs, rewards, dones, infos = env.step(rng.uniform(-3, 3, size=(env.num_envs, 1)))
        assert rewards.shape == (env.num_envs,) and np.isfinite(rewards).all()
        if t < CFG.rl.horizon_steps:
            assert not dones.any()
    assert dones.all()  # lockstep: every agent ends its episode at the horizon
    assert all(i["TimeLimit.truncated"] and i["terminal_observation"].shape == obs.shape[1:] for i in infos)
    assert env.unwrapped.task.t == 0  # auto-reset: obs is the first of the next episode
    assert not np.array_equal(infos[0]["terminal_observation"], obs[0])


def test_sumo_environments_pass_check_env():
    from gymnasium.utils.env_checker import check_env

    for cls in (SafetyLeaderEnv, EfficiencyLeaderEnv, WuEnv):
        env = cls(CFG, random_classifier())
        check_env(env, skip_render_check=True)
        env.close()
    for env in (FollowerEnv(CFG, 0.4, lambda o: np.full(len(o), 0.3), random_classifier()), WuSharedEnv(CFG, 0.2)):
        check_env(env, skip_render_check=True)
        assert env.observation_space.shape[0] == env.action_space.shape[0] == env.task.n_agents > 1
        env.close()


def test_a_new_shared_setting_trains_on_its_own_reward_in_sumo(monkeypatch):
    """Every shared-policy setting gets a SUMO env of its own setting: a toy copy of Wu's that pays double earns
    twice Wu's reward for the same actions (the SUMO path once sent any shared setting to Wu's env)."""
    import dataclasses

    from carl_lib.rl.envs import _make_sumo_env

    wu = S.get_setting("wu")
    toy = dataclasses.replace(wu, name="toy_shared", reward=lambda view, charged: 2 * wu.reward(view, charged))
    monkeypatch.setitem(S.SETTINGS, "toy_shared", toy)
    rewards = {}
    for setting in ("wu", "toy_shared"):
        env = _make_sumo_env(CFG.to_dict(), setting, 0.2, None, None, 0)
        assert env.task.spec is S.get_setting(setting)
        env.reset(seed=0)
        rewards[setting] = [env.step(np.full(env.task.n_agents, 0.2))[1] for _ in range(3)]
        env.close()
    assert rewards["wu"] != [0.0] * 3
    np.testing.assert_allclose(rewards["toy_shared"], 2 * np.asarray(rewards["wu"]), rtol=1e-12)


def test_sumo_followers_match_the_twin_entry_by_entry():
    """The SUMO follower ring through AgentsVecEnv gives the twin's observations, rewards and episode ends."""
    from stable_baselines3.common.vec_env import DummyVecEnv  # one SUMO env in this process: allowed

    clf = random_classifier(1)

    def leader(o):  # a fixed function of the leader's own observation
        return np.clip(o[:, 2] * 5.0, -1.0, 1.0)

    sumo = AgentsVecEnv(DummyVecEnv([lambda: FollowerEnv(CFG, 0.2, leader, clf, seed=4)]))
    twin = TwinVecEnv(CFG, "follower", 0.2, seed=4, classifier=clf, leader_policy=leader, n_rings=1)
    assert sumo.num_envs == twin.num_envs == 3 and sumo.observation_space == twin.observation_space
    sumo.seed(4)
    np.testing.assert_allclose(sumo.reset(), twin.reset(), atol=1e-5)
    actions = np.random.default_rng(2).uniform(-3, 3, size=(CFG.rl.horizon_steps, 3, 1))
    for a in actions:
        (o1, r1, d1, i1), (o2, r2, d2, i2) = sumo.step(a), twin.step(a)
        np.testing.assert_allclose(o1, o2, atol=1e-4)
        np.testing.assert_allclose(r1, r2, rtol=1e-4, atol=1e-3)
        assert (d1 == d2).all()
    assert d1.all() and i1[0]["TimeLimit.truncated"]
    np.testing.assert_allclose(i1[2]["terminal_observation"], i2[2]["terminal_observation"], atol=1e-4)
    assert i1[0]["episode"]["l"] == CFG.rl.horizon_steps
    np.testing.assert_allclose([i["episode"]["r"] for i in i1], [i["episode"]["r"] for i in i2], rtol=1e-4)
    sumo.close()


def test_same_seed_same_training_for_a_tiny_budget():
    import torch
    from stable_baselines3 import PPO

    def train(seed):
        torch.set_num_threads(1)
        env = TwinVecEnv(CFG, "wu", 0.05, seed=seed)
        model = PPO("MlpPolicy", env, n_steps=20, batch_size=30, n_epochs=1, seed=seed, device="cpu")
        model.learn(total_timesteps=120)
        return [p.detach().clone() for p in model.policy.parameters()]

    a, b = train(3), train(3)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    c = train(4)
    assert not all(torch.equal(x, y) for x, y in zip(a, c))


def test_twin_task_matches_sumo_task():
    from carl_lib.rl.ring_task import RingTask

    actions = np.random.default_rng(5).uniform(-3, 3, size=CFG.rl.horizon_steps)
    runs = []
    for backend in ("twin", "libsumo"):
        task = RingTask(CFG, "wu", 0.05, 1, backend, seed=2)
        obs = [task.reset()]
        for a in actions:
            obs.append(task.step(np.array([a]))[0])
        task.close()
        runs.append(np.array(obs))
    np.testing.assert_allclose(runs[0], runs[1], atol=1e-5)


def test_rewards_charge_the_action_not_what_the_safe_speed_cap_made_of_it():
    """Full throttle costs 4 |3| every step although the safe-speed cap holds the RV behind its leader."""
    from carl_lib.rl.ring_task import RingTask

    def run(reward_accel):
        cfg = CFG.replace(rl={"reward_accel": reward_accel, "horizon_steps": 200})
        task = RingTask(cfg, "wu", 0.05, 1, "twin", seed=0)
        task.reset()
        rewards, expected = [], []
        for _ in range(cfg.rl.horizon_steps):
            _, r, _ = task.step(np.array([3.0]))
            rewards.append(r[0])
            expected.append(0.2 * task.arrays()[1].mean() - 4 * 3.0)
        return np.array(rewards), np.array(expected)

    rewards, expected = run("action")
    np.testing.assert_allclose(rewards, expected, rtol=1e-5)
    applied, full_throttle = run("applied")
    assert (applied > full_throttle + 1.0).any()  # once capped, the applied acceleration is far below 3
    with pytest.raises(ValueError, match="reward_accel must be"):
        RingTask(CFG.replace(rl={"reward_accel": "both"}), "wu", 0.05, 1, "twin")
