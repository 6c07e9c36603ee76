"""The README's "Extending the suite" made true: a controller, a metric, an RL setting, a trajectory source and a pair
of RL methods merged into one row, each one definition and one registration in ``tests/toy_plugins.py``, run through
a rollout grid (in worker processes), Table II, Fig. 4, the attribution, a training run and the car-following filter
with nothing else changed."""

import dataclasses
import importlib
import sys

import numpy as np
import pytest

from carl_lib.config import load_profile
from carl_lib.config.loader import PLUGIN_SECTIONS
from carl_lib.controllers import CONTROLLERS
from carl_lib.evaluation.methods import MERGED_ROWS, METHODS
from carl_lib.evaluation.metric_registry import METRICS
from carl_lib.i24.sources import SOURCES
from carl_lib.rl.settings import SETTINGS

pytestmark = pytest.mark.sumo

CFG = load_profile("smoke").replace(
    ring={"warmup_steps": 300},
    perturbation={"start_step": 400, "end_step": 600},
    rollout={"total_steps": 700, "window_start_step": 400, "window_end_step": 600, "trajectory": "none"},
    rl={"horizon_steps": 40, "n_rings": 2, "n_steps": 32, "batch_size": 32, "checkpoint_every": 64},
)


@pytest.fixture
def toy():
    """The plugins registered for one test; every registry as it was afterwards."""
    registries = (CONTROLLERS, METRICS, SETTINGS, SOURCES, PLUGIN_SECTIONS, METHODS, MERGED_ROWS)
    saved = [dict(r) for r in registries]
    sys.modules.pop("toy_plugins", None)
    yield importlib.import_module("toy_plugins")
    for registry, before in zip(registries, saved):
        registry.clear()
        registry.update(before)
    sys.modules.pop("toy_plugins", None)


def test_a_new_controller_and_metric_reach_a_rollout_grid_and_table_ii(toy, tmp_path):
    from carl_lib.evaluation.grid import Task, load_metrics, run_grid
    from carl_lib.evaluation.rollout import rollout_metrics, simulate
    from carl_lib.reporting import tables

    rec = simulate(CFG, "toy_hold", 0.05, 0)
    window = rec.rows(CFG.rollout.window_start_step, CFG.rollout.window_end_step)
    here = rollout_metrics(CFG, rec)
    assert here["top_speed_mps"] == rec.speed[window].max()
    rv_speed = rec.speed[window][:, rec.fleet.is_rv]
    assert np.abs(rv_speed - toy.HOLD_MPS).min() < 0.05  # the controller drove the RV

    tasks = [Task("toy_hold", 0.05, 0), Task("idm", 0.0, 0)]
    run_grid(CFG, tasks, tmp_path / "grid", workers=2, progress=False)  # spawned workers import toy_plugins
    metrics = load_metrics(tasks, tmp_path / "grid")
    assert metrics[0]["top_speed_mps"] == here["top_speed_mps"]  # a worker's rollout is this one
    results = [{**m, "method": t.method, "penetration": t.penetration} for t, m in zip(tasks, metrics)]
    table = tables.aggregate(results)
    assert table.set_index("method").loc["toy_hold", "top_speed_mps_mean"] == here["top_speed_mps"]
    paths = tables.export(table, tmp_path / "t")
    md, tex = paths[1].read_text(), paths[2].read_text()
    assert "Top speed (m/s)" in md.splitlines()[0] and "| Hold 5 m/s |" in md  # its label, its row
    from carl_lib.controllers import classic_controllers
    from carl_lib.stages.attribution import SWITCHES

    assert classic_controllers()[-1] == "toy_hold"  # ranked against CARL in the claims
    assert SWITCHES["RV acceleration bound"].moves("toy_hold")  # moved by the attribution's RV switches
    assert r"\begin{tabular}{llccccc}" in tex and r"\multicolumn{3}{c}{Efficiency}" in tex
    assert r"Top speed (m/s) $\downarrow$" in tex and r"\cmidrule(lr){5-7}" in tex


def test_a_new_rl_method_pair_reaches_table_ii_its_merged_row_fig4_and_the_attribution(toy, tmp_path):
    """Registered from a test module alone: each method its own Table II row and label, the pair's merged row
    (Safety columns of the safety role, the rest of the efficiency role) right before them, drawn in Fig. 4 in its
    colour and line style, moved and measured by the attribution's RL switches."""
    from carl_lib.evaluation.grid import grid_tasks, load_metrics, run_grid
    from carl_lib.reporting import fig4, tables
    from carl_lib.stages.attribution import SWITCHES, attribute, switched

    cfg = CFG.replace(rollout={"backend": "twin", "n_seeds": 2})
    pair = ["toy_calm_safety", "toy_calm_efficiency"]
    tasks = grid_tasks(["idm", *pair], [0.05], range(2))
    run_grid(cfg, tasks, tmp_path / "grid", workers=2, progress=False)  # spawned workers import toy_plugins
    results = [
        {**m, "method": t.method, "penetration": t.penetration}
        for t, m in zip(tasks, load_metrics(tasks, tmp_path / "grid"))
    ]
    table = tables.merge_ours(tables.aggregate(results)).set_index("method")
    order = list(table.index)
    assert order[-3:] == ["toy_calm", "toy_calm_safety", "toy_calm_efficiency"]
    for metric in tables.columns():  # the merged row: the Safety group of one, the rest of the other
        source = "toy_calm_safety" if metric in tables.safety_metrics() else "toy_calm_efficiency"
        assert table.loc["toy_calm", f"{metric}_mean"] == table.loc[source, f"{metric}_mean"]
    shown = tables.display_table(table.reset_index())
    assert list(shown["RV type"])[-3:] == ["Calm pair", "Calm (safety)", "Calm (efficiency)"]

    assert fig4.fig4_methods()[-2:] == pair  # after the library's, in registration order
    short = cfg.replace(fig4={"warmup_steps": 300, "perturbation_start_step": 400, "perturbation_end_step": 600})
    curves, runs = fig4.aggregate(results, short, methods=pair)
    figure = fig4.draw(curves, runs, {}, short)
    drawn = {line.get_label(): (line.get_color(), line.get_linestyle()) for line in figure.axes[0].get_lines()}
    assert drawn["Calm (safety)"] == ("#999999", ":") and drawn["Calm (efficiency)"] == ("#555555", "--")

    assert all(SWITCHES[name].moves(m) for name in ("RV acceleration bound", "bunched start") for m in pair)
    assert not SWITCHES["Wu's RVs dispersed"].moves(pair[0]) and not SWITCHES["LACC gains and lag"].moves(pair[0])
    # towards a profile with another RV bound, a bunched start and Wu's RVs dispersed: the pair's rows move under
    # the first two (RL switches) and not under the third (Wu's RVs only)
    other = cfg.replace(rv={"accel_bound_mps2": 0.5, "wu_placement": "dispersed"}, ring={"bunching_m": 50.0})
    names = ("RV acceleration bound", "bunched start", "Wu's RVs dispersed")
    assert all(switched(cfg, other, SWITCHES[name]) != cfg for name in names)  # each switch changes something
    switches = {name: SWITCHES[name] for name in names}
    records = attribute(cfg, other, ["idm", *pair], [0.05], range(1), tmp_path / "attr", workers=1, switches=switches)
    assert {(r["switch"], r["method"]) for r in records} == {(n, m) for n in names[:2] for m in pair}
    assert all(np.isfinite(r["base"]) and np.isfinite(r["switched"]) for r in records)


def test_a_new_controllers_own_parameters_come_from_the_profile_checked_at_load(toy, tmp_path):
    """``plugins.toy_hold`` in a profile is the controller's own section: validated like any section, part of
    its rollouts' identity, and what the controller drives by, in the grid's worker processes too."""
    from carl_lib.config import ConfigError, from_dict
    from carl_lib.evaluation.grid import Task, load_metrics, run_grid
    from carl_lib.evaluation.rollout import rollout_identity, rollout_metrics, simulate

    faster = CFG.replace(plugins={"toy_hold": {"speed_mps": 3.0}})
    assert faster.plugins["toy_hold"] == toy.HoldParams(3.0) and CFG.plugins == {}
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['speed'\] in config.plugins.toy_hold"):
        CFG.replace(plugins={"toy_hold": {"speed": 7.0}})
    with pytest.raises(ConfigError, match=r"config.plugins.toy_hold.speed_mps must be a number"):
        CFG.replace(plugins={"toy_hold": {"speed_mps": "fast"}})
    with pytest.raises(ConfigError, match="config.plugins.toy_hopd: no plugin of that name registered"):
        from_dict({"base": "smoke", "plugins": {"toy_hopd": {}}})
    assert rollout_identity(faster, "toy_hold", 0.05, 0) != rollout_identity(CFG, "toy_hold", 0.05, 0)
    assert rollout_identity(faster, "fs", 0.05, 0) == rollout_identity(CFG, "fs", 0.05, 0)  # its own rollouts only
    window = slice(CFG.rollout.window_start_step, CFG.rollout.window_end_step)
    rec = simulate(faster, "toy_hold", 0.05, 0)
    rv = rec.speed[window][:, rec.fleet.is_rv]
    assert np.abs(rv - 3.0).min() < 0.05 and rv.max() < toy.HOLD_MPS - 0.5  # the profile's speed
    tasks = [Task("toy_hold", 0.05, 0)]
    run_grid(faster, tasks, tmp_path, workers=1, progress=False)  # its worker validates the section as it loads
    worker = load_metrics(tasks, tmp_path)[0]
    assert worker["mean_speed_mps"] == rollout_metrics(faster, rec)["mean_speed_mps"]  # the same 3 m/s rollout
    assert worker["identity"]["parameters"]["plugins"] == {"toy_hold": {"speed_mps": 3.0}}


def test_a_controller_whose_name_is_refused_leaves_no_parameter_section(toy):
    from carl_lib.config import ConfigError, from_dict
    from carl_lib.controllers import ControllerSpec, register

    with pytest.raises(ValueError, match="'fs' is registered already"):
        register("fs", ControllerSpec(toy.hold_speed, parameters=toy.HoldParams), module="another_plugin")
    assert "fs" not in PLUGIN_SECTIONS and CONTROLLERS["fs"].parameters is None
    with pytest.raises(ConfigError, match="config.plugins.fs: no plugin of that name"):
        from_dict({"base": "smoke", "plugins": {"fs": {}}})


def test_a_rollout_made_before_a_metric_existed_is_redone(toy, tmp_path):
    from carl_lib.evaluation.grid import Task, load_metrics, run_grid

    tasks = [Task("idm", 0.0, 0)]
    metric = METRICS.pop("top_speed_mps")
    PLUGIN_SECTIONS.pop("toy_hold")  # so that its workers import no plugin module: the metric is unknown there too
    run_grid(CFG, tasks, tmp_path, workers=1, progress=False)
    assert "top_speed_mps" not in load_metrics(tasks, tmp_path)[0]
    assert run_grid(CFG, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 0
    METRICS["top_speed_mps"] = metric
    assert run_grid(CFG, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 1
    assert "top_speed_mps" in load_metrics(tasks, tmp_path)[0]
    # a new version of the metric's code is another identity too
    from carl_lib.evaluation.rollout import rollout_identity

    now = rollout_identity(CFG, "idm", 0.0, 0)
    METRICS["top_speed_mps"] = dataclasses.replace(metric, version=2)
    assert rollout_identity(CFG, "idm", 0.0, 0) != now


def test_a_new_rl_setting_trains_in_worker_processes_on_its_own_reward(toy, tmp_path):
    from carl_lib.rl.policies import load_policy
    from carl_lib.rl.training import PolicySpec, budgets, train_all

    assert budgets(CFG)["toy_speed"] == CFG.rl.timesteps_leader  # its budget key, no line in training
    spec = PolicySpec("toy_speed_p05", "toy_speed", 0.05)
    records = train_all(CFG, [spec], tmp_path / "policies", {"toy_speed": 160}, workers=1)
    record = records["toy_speed_p05"]
    assert not record["loaded"] and record["timesteps"] >= 160
    policy = load_policy(tmp_path / "policies" / "toy_speed_p05.zip", CFG.rv.accel_bound_mps2)
    assert np.isfinite(policy(np.zeros((1, 3), dtype=np.float32))).all()
    # its episodes' returns are its own reward's: a sum of speeds, never negative (Wu's pays -4 mean |a| too)
    curve = np.asarray(record["curve"])
    assert len(curve) and (curve[:, 1] > 0).all()


def test_a_new_rl_setting_trains_in_sumo_too(toy, tmp_path):
    """On ``rl.backend: libsumo`` the SUMO rings run in subprocesses of the training worker: they import the
    setting's module as well (a one-agent setting of its own: :class:`~carl_lib.rl.envs.SingleAgentEnv`)."""
    from carl_lib.rl.training import PolicySpec, train_all

    cfg = CFG.replace(rl={"backend": "libsumo"})
    spec = PolicySpec("toy_speed_p05", "toy_speed", 0.05)
    record = train_all(cfg, [spec], tmp_path, {"toy_speed": 80}, workers=1)["toy_speed_p05"]
    assert record["backend"] == "libsumo" and record["timesteps"] >= 80 and (tmp_path / "toy_speed_p05.zip").is_file()


def test_a_new_trajectory_source_feeds_the_filter_the_same_samples(toy, tmp_path, monkeypatch):
    """The stand-in day as one document per line, read by the toy source: the filter's samples are the JSON
    array's, in one process and in two (its worker imports the source's module); the original notebook's parser
    refuses it."""
    import json

    import carl_lib.i24.cf_filter as cf
    from carl_lib.i24.cf_filter import filter_day
    from carl_lib.i24.synthetic import SyntheticDay, write_day

    day = tmp_path / "day.json"
    write_day(day, SyntheticDay(minutes=0.3, warmup_s=30.0, road_length_m=600.0, bottleneck_length_m=100.0), 1)
    lines = tmp_path / "day.ndjson"
    lines.write_text("".join(json.dumps(doc) + "\n" for doc in json.loads(day.read_text())))
    import pyarrow.parquet as pq

    import carl_lib.i24.staging as staging

    i24 = CFG.i24
    ndjson = CFG.replace(i24={"source": "toy_ndjson"}).i24
    counts = filter_day(day, tmp_path / "array.parquet", i24, progress=False)
    assert counts["samples"] > 100
    assert filter_day(lines, tmp_path / "lines.parquet", ndjson, progress=False) == counts
    monkeypatch.setattr(cf, "PARALLEL_MIN_BYTES", 0)  # the source's split: the filter's worker reads a half
    spans, join = [], staging.joined
    monkeypatch.setattr(staging, "joined", lambda halves: spans.append(len(halves)) or join(halves))
    assert filter_day(lines, tmp_path / "two.parquet", ndjson, progress=False) == counts
    assert spans == [2]
    array = pq.read_table(tmp_path / "array.parquet")
    for name in ("lines.parquet", "two.parquet"):
        samples = pq.read_table(tmp_path / name)
        assert samples.equals(array)  # the same samples, column by column, row by row
        assert b"toy_ndjson" in samples.schema.metadata[b"source"]  # and the file says where they came from
    from carl_lib.i24.pipeline import run_filter

    with pytest.raises(ValueError, match="carl_compat is the original notebook's I-24 MOTION parser"):
        run_filter(lines, tmp_path / "x.parquet", ndjson, mode="carl_compat")
    with pytest.raises(ValueError, match="unknown trajectory source 'nope'.*i24_motion"):
        filter_day(lines, tmp_path / "x.parquet", CFG.replace(i24={"source": "nope"}).i24, progress=False)
