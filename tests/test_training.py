"""PPO training on the twin: checkpoints resume, a frozen leader stays frozen, trained policies drive rollouts."""

import json

import numpy as np
import pytest

from carl_lib.config import load_profile
from carl_lib.rl.policies import frozen
from carl_lib.rl.training import PolicySpec, entropy_coefficient, paper_policies, train

CFG = load_profile("smoke").replace(
    ring={"warmup_steps": 100},
    rl={"horizon_steps": 40, "n_rings": 2, "n_steps": 32, "batch_size": 32, "checkpoint_every": 64},
)


def test_the_papers_twelve_policies():
    from carl_lib.rl.policies import all_policy_names

    specs = paper_policies()
    assert len(specs) == 12
    assert all_policy_names() == [s.name for s in specs]  # the names spelled apart from training stay in step
    assert {s.leader for s in specs if s.setting == "follower"} == {"safety_leader", "efficiency_leader"}


def test_entropy_coefficient_follows_the_schedule_knots():
    paper = load_profile("paper")  # 0.1 at 0, 0.02 at 100k, 0.01 from 500k
    expected = {0: 0.1, 50_000: 0.06, 100_000: 0.02, 300_000: 0.015, 500_000: 0.01, 4_000_000: 0.01}
    for t, value in expected.items():
        assert entropy_coefficient(paper, t) == pytest.approx(value)
    with pytest.raises(ValueError, match="rising timesteps"):
        entropy_coefficient(paper.replace(rl={"ent_coef_schedule": [[0, 0.1], [0, 0.01]]}), 10)


def test_training_applies_the_entropy_schedule(tmp_path):
    from stable_baselines3 import PPO

    cfg = CFG.replace(rl={"ent_coef_schedule": [[0, 0.5], [128, 0.1]]})
    train(cfg, PolicySpec("wu_p05", "wu", 0.05), tmp_path, timesteps=192, progress=False)
    model = PPO.load(tmp_path / "wu_p05.zip", device="cpu")
    assert model.ent_coef == pytest.approx(entropy_coefficient(cfg, 128))  # set at the last rollout's start


def test_an_interrupted_run_starts_over_and_ends_in_the_uninterrupted_bytes(tmp_path):
    spec = PolicySpec("wu_p05", "wu", 0.05)
    whole = train(CFG, spec, tmp_path / "whole", timesteps=256, progress=False)
    assert whole["timesteps"] == 256 and not whole["loaded"] and whole["restarted_after"] is None
    out = tmp_path / "interrupted"
    train(CFG, spec, out, timesteps=256, progress=False)
    folder = out / "wu_p05"
    for name in ("record.json", "checkpoints/ckpt_192_steps.zip", "checkpoints/ckpt_256_steps.zip"):
        (folder / name).unlink()  # as if stopped after the checkpoint at 128 steps
    (out / "wu_p05.zip").unlink()
    with pytest.warns(UserWarning, match="interrupted run .*ckpt_128_steps.zip.* starts over"):
        again = train(CFG, spec, out, timesteps=256, progress=False)
    assert again["restarted_after"] == "ckpt_128_steps.zip" and again["timesteps"] == 256
    assert (out / "wu_p05.zip").read_bytes() == (tmp_path / "whole" / "wu_p05.zip").read_bytes()
    assert again["curve"] == whole["curve"]
    assert train(CFG, spec, out, timesteps=256, progress=False)["loaded"]  # trained to this budget already
    (folder / "record.json").unlink()
    bigger = train(CFG, spec, out, timesteps=320, progress=False)
    assert bigger["restarted_after"] is None and bigger["timesteps"] == 320  # another budget: a fresh run


def test_a_shorter_run_saved_on_the_way_is_the_shorter_run_itself(tmp_path):
    cfg = CFG.replace(rl={"ent_coef_schedule": [[0, 0.5], [320, 0.1]]})  # every rollout its own entropy coefficient
    spec = PolicySpec("wu_p05", "wu", 0.05)
    alone = train(cfg, spec, tmp_path / "alone", timesteps=128, progress=False)
    run = train(cfg, spec, tmp_path / "long", timesteps=320, progress=False, snapshot=(128, tmp_path / "short"))
    short = run["snapshot"]
    assert run["timesteps"] == 320 and not short["loaded"] and short["timesteps"] == alone["timesteps"] == 128
    assert (tmp_path / "short" / "wu_p05.zip").read_bytes() == (tmp_path / "alone" / "wu_p05.zip").read_bytes()
    assert short["curve"] == alone["curve"] and short["trained_within"] == str(tmp_path / "long" / "wu_p05")
    longer = json.loads((tmp_path / "long" / "wu_p05" / "record.json").read_text())
    assert longer["timesteps"] == 320 and len(longer["curve"]) > len(short["curve"])
    whole = train(cfg, spec, tmp_path / "whole", timesteps=320, progress=False)  # and the longer run is its own
    assert (tmp_path / "long" / "wu_p05.zip").read_bytes() == (tmp_path / "whole" / "wu_p05.zip").read_bytes()
    assert longer["curve"] == json.loads(json.dumps(whole["curve"]))
    again = train(cfg, spec, tmp_path / "long", timesteps=320, progress=False, snapshot=(128, tmp_path / "short"))
    assert again["loaded"] and again["snapshot"]["loaded"] and again["snapshot"]["timesteps"] == 128  # both there
    with pytest.raises(ValueError, match="beyond the run"):
        train(cfg, spec, tmp_path / "x", timesteps=128, progress=False, snapshot=(320, tmp_path / "y"))


def test_with_one_of_a_run_and_its_snapshot_there_only_the_other_trains(tmp_path):
    spec = PolicySpec("wu_p05", "wu", 0.05)
    train(CFG, spec, tmp_path / "long", timesteps=320, progress=False)  # the longer run alone, before
    got = train(CFG, spec, tmp_path / "long", timesteps=320, progress=False, snapshot=(128, tmp_path / "short"))
    assert got["loaded"] and not got["snapshot"]["loaded"] and got["snapshot"]["timesteps"] == 128
    assert "trained_within" not in got["snapshot"]  # trained on its own, not a second longer run
    (tmp_path / "long" / "wu_p05.zip").unlink()
    again = train(CFG, spec, tmp_path / "long", timesteps=320, progress=False, snapshot=(128, tmp_path / "short"))
    assert not again["loaded"] and again["snapshot"]["loaded"]
    with pytest.raises(ValueError, match="another folder"):
        train(CFG, spec, tmp_path / "long", timesteps=320, progress=False, snapshot=(128, tmp_path / "long"))


def test_train_all_trains_a_policy_wanted_at_two_budgets_once_and_each_then_loads(tmp_path):
    from carl_lib.rl.training import train_all

    spec = PolicySpec("wu_p05", "wu", 0.05)
    alone = {n: train(CFG, spec, tmp_path / f"alone{n}", timesteps=n, progress=False) for n in (128, 320)}
    for here, there in ((128, 320), (320, 128)):  # the parity's budget above ours (the paper's), below (original's)
        out, other = tmp_path / f"ours{here}", tmp_path / f"parity{there}"
        records = train_all(CFG, [spec], out, {"wu": here}, workers=1, elsewhere={"wu_p05": (there, other)})
        assert records["wu_p05"]["timesteps"] == here and not records["wu_p05"]["loaded"]
        assert records["wu_p05"]["curve"] == alone[here]["curve"]
        for folder, n in ((out, here), (other, there)):
            assert (folder / "wu_p05.zip").read_bytes() == (tmp_path / f"alone{n}" / "wu_p05.zip").read_bytes()
        saved_on_the_way = out if here < there else other  # one run only: the smaller has no run of its own
        record = json.loads((saved_on_the_way / "wu_p05" / "record.json").read_text())
        assert record["trained_within"] == str((other if here < there else out) / "wu_p05")
        assert not (saved_on_the_way / "wu_p05" / "tb").exists()
        parity = train_all(CFG, [spec], other, {"wu": there}, workers=1)  # as notebook 06's parity cell
        assert parity["wu_p05"]["loaded"] and parity["wu_p05"]["timesteps"] == there


def test_shipped_provenance_holds_what_notebook_06_records(tmp_path):
    """The paper's committed provenance has the fields notebook 06 keeps of a training record (less the volatile
    ones), no more, no fewer: else make reproduce rewrites it and leaves the checkout dirty."""
    from carl_lib.rl.policies import PRETRAINED_DIR, SUMMARY_RECORD_KEYS, VOLATILE_RECORD_KEYS

    record = train(CFG, PolicySpec("wu_p05", "wu", 0.05), tmp_path, timesteps=64, progress=False)
    kept = {k for k in SUMMARY_RECORD_KEYS if k in record} - set(VOLATILE_RECORD_KEYS)
    shipped = json.loads((PRETRAINED_DIR / "provenance.json").read_text())["policies"]
    assert len(shipped) == 12 and all(set(entry) - {"selection"} == kept for entry in shipped.values()), kept


def test_followers_behind_a_retrained_leader_are_retrained(tmp_path, some_classifier):
    leader, follower = PolicySpec("wu_p05", "wu", 0.05), PolicySpec("f_p20", "follower", 0.2, "wu_p05")
    from stable_baselines3 import PPO

    def behind():  # the Wu policy as a leader: it sees the first three entries of the leader observation
        policy = frozen(PPO.load(tmp_path / "wu_p05.zip", device="cpu"))
        return lambda obs: policy(obs[:, :3])

    train(CFG, leader, tmp_path, timesteps=64, progress=False)
    kw = dict(timesteps=64, leader_policy=behind(), classifier=some_classifier, progress=False)
    first = train(CFG, follower, tmp_path, **kw)
    assert train(CFG, follower, tmp_path, **kw)["loaded"]
    (tmp_path / "wu_p05" / "record.json").unlink()
    train(CFG, leader, tmp_path, timesteps=128, progress=False)  # the leader changes
    second = train(CFG, follower, tmp_path, **dict(kw, leader_policy=behind()))
    assert not second["loaded"] and second["restarted_after"] is None
    assert second["leader_sha256"] != first["leader_sha256"]


def test_frozen_leader_is_frozen_while_followers_train(tmp_path, some_classifier):
    from stable_baselines3 import PPO

    leader_spec = PolicySpec("wu_p05", "wu", 0.05)
    train(CFG, leader_spec, tmp_path, timesteps=64, progress=False)
    leader_model = PPO.load(tmp_path / "wu_p05.zip", device="cpu")
    before = [p.detach().clone() for p in leader_model.policy.parameters()]
    calls = []

    def leader(obs):
        calls.append(len(obs))
        return frozen(leader_model)(obs[:, :3] * 0)  # any fixed function of the observation

    train(
        CFG,
        PolicySpec("safety_follower_p20", "follower", 0.2, "wu_p05"),
        tmp_path,
        timesteps=64,
        leader_policy=leader,
        classifier=some_classifier,
        progress=False,
    )
    after = list(leader_model.policy.parameters())
    assert calls and all((a == b).all() for a, b in zip(before, after))


@pytest.mark.sumo
def test_trained_policies_drive_sumo_rollouts(tmp_path):
    from carl_lib.congestion.classifier import StageClassifier
    from carl_lib.evaluation.rollout import simulate

    rng = np.random.default_rng(0)
    clf = StageClassifier([rng.normal(size=(20, 6))], [np.zeros(6)], np.zeros(20), np.ones(20), {})
    clf.save(tmp_path / "classifier.npz")
    for spec in (PolicySpec("wu_p20", "wu", 0.2), PolicySpec("safety_leader", "safety", 0.05)):
        train(CFG, spec, tmp_path, timesteps=64, classifier=clf, progress=False)
    cfg = CFG.replace(
        rl={"policy_dir": str(tmp_path), "classifier_path": str(tmp_path / "classifier.npz")},
        rollout={"total_steps": 300, "window_start_step": 150, "window_end_step": 300},
        perturbation={"start_step": 150, "end_step": 300},
    )
    for method, pen in (("wu", 0.2), ("ours_safety", 0.05)):
        rec = simulate(cfg, method, pen, 0)
        rv = rec.fleet.is_rv
        assert rec.collisions == 0 and np.isfinite(rec.speed[:, rv]).all()
    with pytest.raises(FileNotFoundError, match=r"run notebook 06 \(the RV training\)"):
        simulate(cfg, "ours_efficiency", 0.05, 0)
    assert json.loads((tmp_path / "wu_p20" / "record.json").read_text())["backend"] == "twin"


@pytest.mark.sumo
def test_libsumo_backend_trains_one_agent_settings_in_subprocesses(tmp_path):
    cfg = CFG.replace(rl={"backend": "libsumo", "n_rings": 2})
    record = train(cfg, PolicySpec("wu_p05", "wu", 0.05), tmp_path, timesteps=64, progress=False)
    assert record["backend"] == "libsumo" and record["timesteps"] >= 64
    with pytest.raises(FileNotFoundError, match="run training of wu_p05 first"):
        train(
            cfg, PolicySpec("follower_p20", "follower", 0.2, "wu_p05"), tmp_path / "empty", timesteps=64, progress=False
        )


@pytest.mark.sumo
def test_libsumo_backend_trains_shared_policy_settings_in_subprocesses(tmp_path):
    """Followers behind a frozen leader, and Wu above 5 %, train on SUMO rings: every agent one VecEnv entry."""
    from carl_lib.congestion.classifier import StageClassifier

    rng = np.random.default_rng(0)
    clf = StageClassifier([rng.normal(size=(20, 6))], [np.zeros(6)], np.zeros(20), np.ones(20), {})
    train(CFG, PolicySpec("safety_leader", "safety", 0.05), tmp_path, timesteps=64, classifier=clf, progress=False)
    cfg = CFG.replace(rl={"backend": "libsumo", "n_rings": 2})
    follower = train(
        cfg,
        PolicySpec("safety_follower_p20", "follower", 0.2, "safety_leader"),
        tmp_path,
        timesteps=64,
        classifier=clf,
        progress=False,
    )
    wu = train(cfg, PolicySpec("wu_p20", "wu", 0.2), tmp_path, timesteps=64, progress=False)
    assert follower["backend"] == wu["backend"] == "libsumo"
    assert follower["timesteps"] >= 64 and wu["timesteps"] >= 64
    assert follower["curve"] is not None


def test_the_same_training_gives_the_same_bytes(tmp_path):
    spec = PolicySpec("wu_p05", "wu", 0.05)
    for run in ("a", "b"):
        train(CFG, spec, tmp_path / run, timesteps=128, progress=False)
    first, second = ((tmp_path / run / "wu_p05.zip").read_bytes() for run in ("a", "b"))
    assert first == second  # no clock, host or wall time in the saved policy
    import re
    import zipfile

    data = zipfile.ZipFile(tmp_path / "a" / "wu_p05.zip").read("data")
    assert not re.search(rb" at 0x[0-9a-f]+", data)  # nor a memory address, which differs from process to process


def test_the_learning_rate_schedule_is_applied(tmp_path):
    from stable_baselines3 import PPO

    cfg = CFG.replace(rl={"lr_schedule": [[0, 1e-3], [128, 1e-4]]})
    train(cfg, PolicySpec("wu_p05", "wu", 0.05), tmp_path, timesteps=192, progress=False)
    model = PPO.load(tmp_path / "wu_p05.zip", device="cpu")
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)  # the value from 128 steps on


@pytest.mark.parametrize("name", ["wu_p05", "efficiency_leader", "safety_follower_p60"])
def test_a_frozen_policy_acts_as_sb3s_predict_bit_for_bit(name):
    import torch
    from stable_baselines3 import PPO

    from carl_lib.products import PRETRAINED_DIR

    model = PPO.load(PRETRAINED_DIR / f"{name}.zip", device="cpu")
    obs = np.random.default_rng(0).normal(0, 3, size=(50, *model.observation_space.shape)).astype(np.float32)
    expected = model.predict(obs, deterministic=True)[0].reshape(-1)
    np.testing.assert_array_equal(frozen(model)(obs), expected)
    one = model.predict(obs[0], deterministic=True)[0].reshape(-1)  # one observation, not a batch
    np.testing.assert_array_equal(frozen(model)(obs[0]), one)
    with torch.no_grad():  # a head pushed beyond the action bounds: both clip
        model.policy.action_net.bias += 10.0
    clipped = frozen(model)(obs)
    np.testing.assert_array_equal(clipped, model.predict(obs, deterministic=True)[0].reshape(-1))
    assert (clipped == model.action_space.high[0]).any()


def test_a_profile_ships_its_own_policies_and_borrows_the_rest_as_pairs(tmp_path, monkeypatch):
    """A shipping profile with only some policies of its own (here: Wu 5 % and the efficiency leader) borrows the
    rest from the paper profile's, followers with the leader they trained behind."""
    import carl_lib.products as products
    import carl_lib.rl.policies as policies
    import carl_lib.stages.training as stage
    from carl_lib.rl.policies import all_policy_names, policy_files
    from carl_lib.stages.training import with_trained_policies

    shipped = tmp_path / "pretrained"  # a copy of the shipped folder: the paper's twelve, two of the original's
    (shipped / "original").mkdir(parents=True)
    for name in [*all_policy_names(), "classifier"]:
        suffix = ".npz" if name == "classifier" else ".zip"
        (shipped / f"{name}{suffix}").symlink_to(products.PRETRAINED_DIR / f"{name}{suffix}")
    for name in ("wu_p05.zip", "efficiency_leader.zip", "classifier.npz"):
        (shipped / "original" / name).symlink_to(products.PRETRAINED_DIR / name)
    for module in (products, policies, stage):
        monkeypatch.setattr(module, "PRETRAINED_DIR", shipped)
    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path / "artifacts"))  # no notebook 06 run: the shipped policies
    own = shipped / "original"
    cfg, note = with_trained_policies(load_profile("original"), "original")
    assert note["policies"] == str(own) and note["pretrained"]
    assert "wu_p05" not in note["paper_profile_policies"] and "wu_p20" in note["paper_profile_policies"]
    assert policy_files(cfg, "wu", 0.05)["policy"] == own / "wu_p05.zip"
    assert policy_files(cfg, "wu", 0.2)["policy"] == shipped / "wu_p20.zip"
    assert policy_files(cfg, "efficiency", 0.05)["leader"] == own / "efficiency_leader.zip"
    platoon = policy_files(cfg, "efficiency", 0.2)  # borrowed followers drive behind the leader they trained with
    assert platoon["followers"] == shipped / "efficiency_follower_p20.zip"
    assert platoon["leader"] == shipped / "efficiency_leader.zip"
    assert "efficiency_leader (above 5 %, with the paper's followers)" in note["paper_profile_policies"]
    paper_cfg, paper_note = with_trained_policies(load_profile("paper"), "paper")
    assert paper_note["policies"] == str(shipped) and paper_note["paper_profile_policies"] == []
    assert policy_files(paper_cfg, "wu", 0.05)["policy"] == shipped / "wu_p05.zip"


def test_a_profiles_own_followers_without_their_leader_are_refused(tmp_path, monkeypatch):
    import carl_lib.rl.policies as P

    monkeypatch.setattr(P, "PRETRAINED_DIR", tmp_path)
    own = tmp_path / "mine"
    own.mkdir()
    (own / "efficiency_follower_p20.zip").write_bytes(b"")  # its own followers, the leader only the paper's
    (tmp_path / "efficiency_leader.zip").write_bytes(b"")
    cfg = load_profile("paper").replace(rl={"policy_dir": str(own)})
    with pytest.raises(FileNotFoundError, match="no leader of its own"):
        P.policy_files(cfg, "efficiency", 0.2)
    (own / "efficiency_leader.zip").write_bytes(b"")
    assert P.policy_files(cfg, "efficiency", 0.2)["leader"] == own / "efficiency_leader.zip"


@pytest.mark.parametrize("profile", ["paper", "original"])
def test_each_shipping_profile_ships_all_twelve_policies_trained_to_its_budgets(profile):
    """``carl_lib/pretrained`` (paper) and ``carl_lib/pretrained/original``: the twelve policies and the
    classifier they trained with, each policy trained at least to its setting's budget in the profile, loading
    as a policy that acts."""
    import json

    from carl_lib import products
    from carl_lib.congestion.classifier import StageClassifier
    from carl_lib.rl.policies import all_policy_names, load_policy
    from carl_lib.rl.settings import get_setting
    from carl_lib.rl.training import budgets
    from carl_lib.sim.ring import rv_count

    cfg = load_profile(profile)
    folder = products.pretrained_dir(profile)
    provenance = json.loads((folder / "provenance.json").read_text())
    assert provenance["profile"] == profile and sorted(provenance["policies"]) == sorted(all_policy_names())
    StageClassifier.load(folder / "classifier.npz")
    for name, record in provenance["policies"].items():
        assert record["timesteps"] >= budgets(cfg)[record["setting"]], name
        policy = load_policy(folder / f"{name}.zip", cfg.rv.accel_bound_mps2)
        setting = get_setting(record["setting"])
        size = setting.obs_size(rv_count(cfg.ring.n_vehicles, record["penetration"]))
        assert np.isfinite(policy(np.zeros((2, size), dtype=np.float32))).all(), name
