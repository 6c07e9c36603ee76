"""The authors' own policies as methods of the rollout engine, from the converted files shipped in the suite."""

import json
from pathlib import Path

import numpy as np
import pytest

import carl_lib.rl  # noqa: F401  (registers the RL methods)
from carl_lib.__main__ import main
from carl_lib.authors import drivers
from carl_lib.authors.convert import convert_all
from carl_lib.config import load_profile
from carl_lib.evaluation.methods import get_method
from carl_lib.evaluation.rollout import simulate

SHARED = Path(__file__).resolve().parent / "data" / "carl_original"  # the authors' raw files (MIT), shipped


def test_the_converted_models_ship_with_the_suite_and_their_licence():
    files = {p.name for p in drivers.AUTHORS_DIR.iterdir()}
    assert {"LICENSE", "provenance.json", "classifier.npz", "bc_model.npz", "curves.json", "wu_p05.npz"} <= files
    assert len([f for f in files if f.startswith(("wu_p", "ours_"))]) == 12
    assert "MIT" in (drivers.AUTHORS_DIR / "LICENSE").read_text()
    prov = json.loads((drivers.AUTHORS_DIR / "provenance.json").read_text())
    assert prov["source_commit"] == "08d82ae29c3f02a10161cea5067c38b7e0fde40c"
    assert prov["files"]["ours_efficiency_leader.npz"]["timesteps_total"] == 4_520_000


def test_the_shipped_files_are_what_the_converter_makes(tmp_path):
    convert_all(SHARED, tmp_path)
    for path in sorted(tmp_path.iterdir()):
        assert path.read_bytes() == (drivers.AUTHORS_DIR / path.name).read_bytes(), path.name


def test_methods_read_the_authors_files():
    cfg = load_profile("smoke")
    assert get_method("wu_authors").files(cfg, 0.4)["policy"].name == "wu_p40.npz"
    files = get_method("ours_authors_safety").files(cfg, 0.6)
    assert {k: p.name for k, p in files.items()} == {
        "classifier": "classifier.npz",
        "leader": "ours_safety_leader.npz",
        "followers": "ours_safety_followers_p60.npz",
    }
    with pytest.raises(drivers.AuthorsPolicyMissing, match="trained for penetrations"):
        get_method("wu_authors").files(cfg, 0.3)


def test_authors_wu_at_5_percent_stabilises_a_twin_ring():
    """Their Wu policy, mean actions, no perturbations: the ring settles near 5 m/s (the paper: 4.88 while
    stabilising)."""
    cfg = load_profile("original").replace(
        rollout={"total_steps": 6000, "window_start_step": 5000, "window_end_step": 6000}
    )
    rec = simulate(cfg, "wu_authors", 0.05, 0, perturb=False, backend="twin")
    last = rec.speed[rec.rows(5000, 6000)]
    assert last.mean() >= 4.5
    assert last.std(axis=1).mean() < 0.5  # the wave is gone: speeds nearly equal across vehicles


def test_sampled_actions_follow_the_rollout_seed():
    cfg = load_profile("smoke").replace(rl={"evaluation_actions": "sample"})
    a = simulate(cfg, "ours_authors_efficiency", 0.2, 3, perturb=False, backend="twin")
    b = simulate(cfg, "ours_authors_efficiency", 0.2, 3, perturb=False, backend="twin")
    c = simulate(
        cfg.replace(rl={"evaluation_actions": "mean"}), "ours_authors_efficiency", 0.2, 3, perturb=False, backend="twin"
    )
    assert np.array_equal(a.speed, b.speed) and not np.array_equal(a.speed, c.speed)


@pytest.mark.sumo
def test_rollout_cli_runs_the_authors_methods(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path / "artifacts"))  # no notebook products of this machine
    for method in ("wu_authors", "ours_authors_safety", "ours_authors_efficiency"):
        code = main(
            [
                "rollout",
                "--method",
                method,
                "--penetration",
                "0.2",
                "--seeds",
                "0",
                "--profile",
                "smoke",
                "--out",
                str(tmp_path),
                "--workers",
                "1",
            ]
        )
        assert code == 0
        metrics = json.loads((tmp_path / method / "p20" / "seed_0" / "metrics.json").read_text())
        assert metrics["n_rv"] == 4 and metrics["collisions"] == 0 and metrics["mean_speed_mps"] > 0
        assert set(metrics["inputs"]) >= set(get_method(method).files(load_profile("smoke"), 0.2))  # by role


def test_their_platoon_leader_sees_a_55_m_zone_and_no_empty_zone_entries_as_their_code_ran_it():
    """Facts §2.8: ahead of followers their leader's code built its own classifier input on a hard-coded 55 m zone
    and observed [v, dv, gap] whatever the zone held; alone (5 %), the zone held only the RV gives -1 entries."""
    cfg = load_profile("smoke").replace(ring={"n_vehicles": 22, "length_m": 260.0})
    x = np.linspace(0.0, 200.0, 22)[None, :]  # spacing 9.5 m; the platoon leader (column 21) 60 m behind column 0
    x[0, 0] = 260.0  # column 0 (the leader's leader) 60 m ahead of column 21, beyond 50 and 55 m
    v = np.full((1, 22), 3.0)
    stage = np.array([2])
    alone = drivers.AuthorsCarlDriver(cfg, "efficiency", 0.2, np.random.default_rng(0))
    coded = drivers.AuthorsCarlDriver(
        cfg.replace(authors={"platoon_leader": "trained_agent"}), "efficiency", 0.2, np.random.default_rng(0)
    )
    assert (alone.zone_m, coded.zone_m) == (cfg.authors.zone_m, drivers.TRAINED_AGENT_ZONE_M)
    assert (alone.leader_observation(x, v, stage)[0, :3] == -1.0).all()
    np.testing.assert_allclose(coded.leader_observation(x, v, stage)[0, :3], [0.2, 0.0, 60.0 / 260.0])
    # at 5 % there are no followers: the key changes nothing
    lone = drivers.AuthorsCarlDriver(
        cfg.replace(authors={"platoon_leader": "trained_agent"}), "efficiency", 0.05, np.random.default_rng(0)
    )
    assert lone.zone_m == cfg.authors.zone_m and not lone.as_trained_agent
