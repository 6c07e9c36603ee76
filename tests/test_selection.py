"""Training sweeps: several seeds per policy, the candidate with the best held-out return kept and recorded."""

import json

import numpy as np
import pytest

from carl_lib.artifacts import file_digest
from carl_lib.config import ConfigError, load_profile
from carl_lib.rl.selection import VALIDATION_SEED, candidate_dir, candidate_seeds, choose, validation_return
from carl_lib.rl.training import PolicySpec, train_all

CFG = load_profile("smoke").replace(
    ring={"warmup_steps": 100},
    rl={"horizon_steps": 40, "n_rings": 2, "n_steps": 32, "batch_size": 32, "checkpoint_every": 64},
)


def test_one_seed_is_no_sweep_and_seeds_count_up_from_the_profiles():
    assert candidate_seeds(7, 1) == [7]
    assert candidate_seeds(7, 3) == [7, 8, 9]
    assert candidate_seeds(7, 3, stride=8) == [7, 15, 23]  # SUMO rings are seeded seed + ring: none shared
    with pytest.raises(ValueError, match="at least 1"):
        candidate_seeds(0, 0)
    with pytest.raises(ConfigError, match="rl.training_seeds must be at least 1"):
        CFG.replace(rl={"training_seeds": 0})


def test_the_highest_return_wins_and_a_tie_goes_to_the_lowest_seed():
    assert choose({0: -3.0, 1: 2.5, 2: 1.0}) == 1
    assert choose({4: 1.0, 2: 1.0, 3: 0.5}) == 2


def test_validation_return_sums_the_rewards_of_held_out_episodes():
    from carl_lib.rl.ring_task import RingTask

    def stand_still(obs):
        return np.full(len(obs), -3.0)

    score = validation_return(CFG, "wu", 0.05, stand_still, episodes=1)
    task = RingTask(CFG, "wu", 0.05, CFG.rl.n_rings, "twin", VALIDATION_SEED)  # the same episode by hand
    obs, total, done = task.reset(), np.zeros(task.n_agents), False
    while not done:
        obs, reward, done = task.step(stand_still(obs))
        total += reward
    task.close()
    assert score == total.mean()
    assert validation_return(CFG, "wu", 0.05, stand_still, episodes=1) == score  # deterministic
    other = validation_return(CFG, "wu", 0.05, lambda obs: np.zeros(len(obs)), episodes=1)
    assert other != score  # the score depends on the policy


def test_a_sweep_keeps_the_best_candidate_and_followers_train_behind_it(tmp_path, some_classifier):
    from carl_lib.congestion.classifier import StageClassifier  # noqa: F401  (the worker loads it from a file)

    classifier_path = some_classifier.save(tmp_path / "classifier.npz")
    cfg = CFG.replace(rl={"training_seeds": 2, "validation_episodes": 1})
    specs = [
        PolicySpec("efficiency_leader", "efficiency", 0.05),
        PolicySpec("f_p20", "follower", 0.2, "efficiency_leader"),
    ]
    out = tmp_path / "policies"
    records = train_all(
        cfg, specs, out, {"efficiency": 64, "follower": 64}, classifier_path=str(classifier_path), workers=2
    )
    for name, record in records.items():
        picked = record["selection"]
        returns = {int(s): r for s, r in picked["validation_returns"].items()}
        assert sorted(returns) == [0, 1] and picked["chosen_seed"] == choose(returns)
        assert record["seed"] == picked["chosen_seed"]
        chosen_zip = candidate_dir(out, picked["chosen_seed"]) / f"{name}.zip"
        assert (out / f"{name}.zip").read_bytes() == chosen_zip.read_bytes()
    assert len(set(records["efficiency_leader"]["selection"]["validation_returns"].values())) == 2  # seeds differ
    # both follower candidates drove behind the leader kept, not behind their own seed's leader
    kept_leader = file_digest(out / "efficiency_leader.zip")
    for seed in (0, 1):
        record = json.loads((candidate_dir(out, seed) / "f_p20" / "record.json").read_text())
        assert record["leader_sha256"] == kept_leader
    again = train_all(cfg, specs, out, {"efficiency": 64, "follower": 64}, classifier_path=str(classifier_path))
    assert all(r["loaded"] for r in again.values())  # a finished sweep resumes to nothing
    assert {n: r["selection"] for n, r in again.items()} == {n: r["selection"] for n, r in records.items()}
    kept = json.loads((out / "efficiency_leader" / "record.json").read_text())
    assert kept["seed"] == records["efficiency_leader"]["selection"]["chosen_seed"] and "selection" in kept
    # a one-seed run after the sweep loads the kept policy only if it is seed 0's, else trains seed 0
    single = train_all(CFG, specs[:1], out, {"efficiency": 64}, classifier_path=str(classifier_path))[
        "efficiency_leader"
    ]
    assert single["seed"] == 0 and single["loaded"] == (kept["seed"] == 0)


def test_the_train_command_runs_a_sweep_and_refuses_unknown_policies(tmp_path):
    import os
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "carl_lib", "train", "--profile", "smoke", "--out", str(tmp_path)]
    env = dict(os.environ, CARL_ARTIFACTS=str(tmp_path / "artifacts"))  # no notebook run of this machine's
    done = subprocess.run(
        [*cmd, "--policy", "wu_p05", "--training-seeds", "2", "--timesteps", "64", "--workers", "2"],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    assert "validation returns" in done.stdout and (tmp_path / "wu_p05.zip").is_file()
    assert sorted(p.name for p in (tmp_path / "seeds").iterdir()) == ["seed_0", "seed_1"]
    bad = subprocess.run([*cmd, "--policy", "wu_p07"], capture_output=True, text=True, timeout=120, env=env)
    assert bad.returncode != 0 and "unknown policy ['wu_p07']" in bad.stderr


def test_the_authors_leader_is_scored_by_the_same_rule(some_classifier):
    from carl_lib.authors.drivers import efficiency

    theirs = efficiency(CFG, 0.05, np.random.default_rng(0))
    score = validation_return(CFG, "efficiency", 0.05, theirs, episodes=1, classifier=some_classifier)
    assert np.isfinite(score)
    assert score == validation_return(CFG, "efficiency", 0.05, theirs, episodes=1, classifier=some_classifier)
