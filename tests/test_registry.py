"""The method registry, the settings registry, the products module and the logic notebooks call into."""

import json

import numpy as np
import pandas as pd
import pytest

import carl_lib.rl  # noqa: F401  (registers the RL methods)
from carl_lib import products
from carl_lib.artifacts import pct
from carl_lib.config import ConfigError, from_dict, load_profile
from carl_lib.evaluation.methods import MethodSpec, UnknownMethodError, available, get_method, registering_modules
from carl_lib.models.imitation import training_sets
from carl_lib.reporting.fig4 import aggregate
from carl_lib.rl.settings import SETTINGS, SettingError, get_setting
from carl_lib.rl.training import budgets, paper_policies
from carl_lib.sim.control import FleetController
from carl_lib.sim.ring import RingState, make_fleet, neighbourhood

CFG = load_profile("smoke")


@pytest.mark.parametrize(
    "section, key, bad",
    [("rl", "efficiency_speed", "owm"), ("metrics", "baseline_safety_scope", "frist"), ("failsafe", "scope", "al")],
)
def test_choice_keys_name_the_allowed_values(section, key, bad):
    with pytest.raises(ConfigError, match=rf"config.{section}.{key} must be one of \[.*\], got '{bad}'"):
        from_dict({"base": "paper", section: {key: bad}})


def test_every_controller_is_a_method_and_rl_methods_have_drivers():
    assert {"idm", "fs", "piws", "bcm", "lacc", "wu", "ours_safety", "ours_efficiency"} <= set(available())
    assert get_method("fs").controller == "fs" and get_method("fs").driver is None
    wu = get_method("wu")
    assert wu.controller is None and wu.family == "rl" and wu.module == "carl_lib.rl.methods"
    assert set(wu.files(CFG, 0.2)) == {"policy"} and wu.files(CFG, 0.2)["policy"].name == "wu_p20.zip"
    assert set(get_method("ours_safety").files(CFG, 0.05)) == {"classifier", "leader"}
    assert set(get_method("ours_safety").files(CFG, 0.4)) == {"classifier", "leader", "followers"}
    assert registering_modules(["wu", "ours_safety"]) == ["carl_lib.rl.methods"]


def test_unknown_method_lists_the_registered_ones():
    with pytest.raises(UnknownMethodError, match=r"unknown method 'xyz'; registered: \[.*'fs'.*'wu'"):
        get_method("xyz")


def test_a_method_is_a_controller_or_a_driver_never_both():
    with pytest.raises(ValueError, match="exactly one"):
        MethodSpec("both", controller="fs", driver=lambda cfg, p, rng: None)
    with pytest.raises(ValueError, match="exactly one"):
        MethodSpec("neither")


def test_fleet_without_a_controller_needs_its_rv_accelerations():
    fleet = make_fleet(22, 0.2, "wu")  # no controller: a policy drives it
    ctrl = FleetController(CFG, fleet, np.random.default_rng(0))
    state = RingState(0, np.arange(22) * 260 / 22, np.zeros(22), np.zeros(22))
    nb = neighbourhood(state, CFG.ring)
    with pytest.raises(RuntimeError, match="has no controller"):
        ctrl.accelerations(CFG.ring.warmup_steps, nb)
    accel, _ = ctrl.accelerations(CFG.ring.warmup_steps, nb, rv_accel=np.full(4, 0.5))
    assert np.allclose(accel[-4:], 0.5)  # from rest with 6.8 m gaps the safe-speed cap allows 0.5 m/s^2


def test_settings_say_what_they_need():
    assert set(SETTINGS) == {"safety", "efficiency", "follower", "wu"}
    assert get_setting("safety").needs_classifier and not get_setting("wu").needs_classifier
    assert get_setting("follower").needs_leader and get_setting("follower").needs_classifier
    assert get_setting("wu").shared(4) and not get_setting("wu").shared(1)
    assert get_setting("follower").obs_size(9) == 18 and get_setting("efficiency").obs_size(1) == 9
    with pytest.raises(SettingError, match="unknown RL setting 'fast'"):
        get_setting("fast")


def test_a_setting_registers_once_with_a_budget_the_profile_has(monkeypatch):
    import dataclasses

    from carl_lib.rl import settings as S

    monkeypatch.setitem(S.SETTINGS, "toy", None)  # undone after the test, with the registration below
    del S.SETTINGS["toy"]
    wu = get_setting("wu")
    with pytest.raises(SettingError, match="budget must be one of .*timesteps_wu.*got 'timesteps_toy'"):
        S.register_setting(dataclasses.replace(wu, name="toy", budget="timesteps_toy"))
    with pytest.raises(SettingError, match="'wu' is registered already \\(by carl_lib.rl.settings\\)"):
        S.register_setting(dataclasses.replace(wu))  # the same setting, from another module
    toy = S.register_setting(dataclasses.replace(wu, name="toy", budget="timesteps_follower"))
    assert S.register_setting(toy) == toy  # the same module again: a re-import, not a clash
    assert toy.module == __name__ and S.registering_modules(["toy", "wu"]) == [__name__]
    assert budgets(CFG)["toy"] == CFG.rl.timesteps_follower  # its budget key, without a line in training


def test_budgets_and_paper_policies():
    b = budgets(CFG)
    assert b == {
        "wu": CFG.rl.timesteps_wu,
        "safety": CFG.rl.timesteps_leader,
        "efficiency": CFG.rl.timesteps_leader,
        "follower": CFG.rl.timesteps_follower,
    }
    names = [s.name for s in paper_policies()]
    assert len(names) == 12 and "safety_follower_p60" in names and "wu_p05" in names
    assert {s.leader for s in paper_policies() if s.setting == "follower"} == {"safety_leader", "efficiency_leader"}


def test_products_name_every_notebooks_files(tmp_path, monkeypatch):
    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path))
    assert products.path("smoke", "classifier") == tmp_path / "smoke" / "05_congestion_classifier" / "classifier.npz"
    assert products.path("smoke", "samples").name == "samples.parquet"
    with pytest.raises(KeyError, match="unknown product"):
        products.path("smoke", "nothing")
    with pytest.raises(FileNotFoundError, match="run notebook 05_congestion_classifier"):
        products.require("smoke", "classifier")
    assert products.figure_dirs("smoke", products.RESULTS) == [tmp_path / "smoke" / "07_results"]  # never figures/
    assert products.published_dirs("original", products.CLASSIFIER) == []  # the original profile publishes 07 only
    assert pct(0.05) == "p05" and pct(0.6) == "p60"


def test_fig4_aggregate_averages_runs():
    cfg = CFG
    f = cfg.fig4
    steps = np.arange(0, f.total_steps + 1, 10)

    def run(method, level):
        spread = np.where(steps >= f.warmup_steps + 100, 0.05, 1.0)
        return {
            "method": method,
            "speed_series": {
                "step": steps.tolist(),
                "mean_mps": (level + 0 * steps).tolist(),
                "std_mps": spread.tolist(),
            },
        }

    curves, table = aggregate([run("wu", 3.0), run("wu", 5.0)], cfg, methods=("wu",))
    assert np.allclose(curves["wu"]["mean_mps"], 4.0) and np.allclose(curves["wu"]["std_mps"], 1.0)
    assert np.allclose(curves["wu"]["t_s"], steps * cfg.ring.step_s)
    assert table.loc["wu", "stabilised_s"] == pytest.approx((f.warmup_steps + 100) * cfg.ring.step_s)
    assert table.loc["wu", "speed_perturbed_mps"] == pytest.approx(4.0)


def test_bc_training_sets_split_by_headway():
    samples = pd.DataFrame({"space_gap_m": [2.0, 9.9, 10.0, 40.0], "accel_mps2": 0.0})
    sets = training_sets(samples, CFG.imitation)
    assert len(sets["all"]) == 4 and list(sets["close"].space_gap_m) == [2.0, 9.9, 10.0]


def test_publish_pretrained_copies_and_records(tmp_path):
    src = tmp_path / "policies"
    src.mkdir()
    (src / "wu_p05.zip").write_bytes(b"policy")
    (tmp_path / "classifier.npz").write_bytes(b"classifier")
    from carl_lib.rl.policies import publish_pretrained

    out = tmp_path / "pretrained"
    prov = publish_pretrained(["wu_p05"], src, tmp_path / "classifier.npz", {"wu_p05": {"timesteps": 5}}, "paper", out)
    assert (out / "wu_p05.zip").read_bytes() == b"policy" and (out / "classifier.npz").read_bytes() == b"classifier"
    assert json.loads(prov.read_text())["policies"] == {"wu_p05": {"timesteps": 5}}


def test_the_profiles_that_ship_policies_ship_them_where_notebook_07_looks(tmp_path, monkeypatch):
    assert products.pretrained_dir("paper") == products.PRETRAINED_DIR
    assert products.pretrained_dir("original") == products.PRETRAINED_DIR / "original"
    assert products.pretrained_dir("smoke") is None  # a smoke run never overwrites shipped policies
    from carl_lib.config import resolve
    from carl_lib.stages.training import with_trained_policies

    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path))  # no local notebook 06 run: the shipped ones
    _, note = with_trained_policies(resolve("original"), "original")
    assert note["policies"] == str(products.PRETRAINED_DIR / "original")
    with pytest.warns(UserWarning, match="profile smoke has no trained policies of its own .it trains with other"):
        _, note = with_trained_policies(resolve("smoke"), "smoke")  # never the paper's in its name: it trains otherwise
    assert note["policies"] == str(products.path("smoke", "policies")) and "untrained" in note


def test_a_profile_derived_from_another_uses_the_policies_its_training_values_made(tmp_path, monkeypatch):
    """``base: original`` with one evaluation key changed rolls out the original profile's policies (the same
    training digests); a training key changed leaves it without policies until it trains them, and says so."""
    from carl_lib.artifacts import MissingArtifactError
    from carl_lib.config import load_profile
    from carl_lib.evaluation.rollout import simulate
    from carl_lib.stages.training import with_trained_policies

    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path / "artifacts"))  # no notebook 06 run of its own
    variant = tmp_path / "variant.yaml"
    variant.write_text("profile: variant\nconfig:\n  base: original\n  rollout:\n    n_seeds: 3\n")
    cfg, note = with_trained_policies(load_profile(str(variant)), "variant")
    assert note["policies"] == str(products.PRETRAINED_DIR / "original") and note["paper_profile_policies"] == []
    assert cfg.rl.classifier_path == str(products.PRETRAINED_DIR / "original" / "classifier.npz")
    paperlike = tmp_path / "paperlike.yaml"
    paperlike.write_text("profile: paperlike\nconfig:\n  base: paper\n  rollout:\n    n_seeds: 3\n")
    _, note = with_trained_policies(load_profile(str(paperlike)), "paperlike")
    assert note["policies"] == str(products.PRETRAINED_DIR)
    variant.write_text("profile: variant\nconfig:\n  base: original\n  ring:\n    warmup_steps: 2000\n")
    with pytest.warns(UserWarning, match=r"other ring.warmup_steps than original\): its CARL and Wu methods need"):
        cfg, note = with_trained_policies(load_profile(str(variant)), "variant")
    with pytest.raises(MissingArtifactError, match="notebook 0[56]"):  # said again where a policy is needed
        simulate(cfg, "ours_efficiency", 0.2, 0, backend="twin")


def test_a_rerun_that_stops_half_way_passes_nothing_on(tmp_path, monkeypatch):
    """Notebook 01 completed once; a rerun rewrites its samples, then fails before its last cell: notebook 02
    must not read the new samples beside the old summary."""
    from carl_lib.artifacts import write_summary

    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path))
    folder = products.output_dir("smoke", products.FILTER)
    products.path("smoke", "samples").write_bytes(b"167,499 samples")
    write_summary(folder, {"n_samples": 167499})
    assert products.require("smoke", "samples").read_bytes() == b"167,499 samples"
    assert set(products.summary("smoke", products.FILTER)["products"]) == {"samples.parquet"}
    products.path("smoke", "samples").write_bytes(b"0 samples")  # a rerun's first cells, then a failure
    with pytest.raises(products.IncompleteRunError, match="rerun notebook 01_car_following_filter"):
        products.require("smoke", "samples")
    products.output_dir("smoke", products.FILTER)  # a rerun starts: the old summary goes
    with pytest.raises(products.IncompleteRunError, match="has no complete run"):
        products.require("smoke", "samples")
    with pytest.raises(products.IncompleteRunError):  # an optional input left by an unfinished run is an error
        products.complete("smoke", "samples")
    products.path("smoke", "samples").unlink()
    assert products.complete("smoke", "samples") is None  # never made: simply absent


def test_methods_follow_the_registries_one_rule():
    """A method re-registered by its own module replaces itself; one of another module, or a controller's name,
    is refused; the grid's workers import the registering module."""
    from carl_lib.evaluation.methods import METHODS, register

    def driver(cfg, penetration, rng):
        return lambda state: np.zeros(1)

    spec = MethodSpec("a test method", driver=driver, family="rl")
    try:
        register("test_method", spec, module="tests.a_plugin")
        register("test_method", spec, module="tests.a_plugin")  # a re-import
        assert registering_modules(["test_method"]) == ["tests.a_plugin"]
        with pytest.raises(ValueError, match="'test_method' is registered already \\(by tests.a_plugin\\)"):
            register("test_method", spec, module="tests.another_plugin")
    finally:
        METHODS.pop("test_method", None)
    with pytest.raises(ValueError, match="the controller 'fs'"):
        register("fs", spec)
