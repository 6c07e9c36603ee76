"""Rollouts and the grid: schema, determinism, resumption, bad input."""

import json
import warnings

import numpy as np
import pyarrow.parquet as pq
import pytest

from carl_lib.artifacts import file_digest
from carl_lib.config import load_profile
from carl_lib.evaluation.grid import Task, grid_tasks, parse_seeds, run_grid
from carl_lib.evaluation.rollout import run_rollout, simulate

pytestmark = pytest.mark.sumo

COLUMNS = [
    "step",
    "time_s",
    "vehicle_id",
    "kind",
    "controller",
    "ring_pos_m",
    "odometer_m",
    "speed_mps",
    "accel_mps2",
    "gap_m",
    "leader_id",
    "leader_speed_mps",
    "fuel_mg_per_s",
    "perturbed",
]


@pytest.fixture(scope="module")
def tiny():
    """A short run in SUMO (the reference backend): 300 steps warm-up, perturbations and metrics over steps
    [400, 600)."""
    short = {"total_steps": 700, "window_start_step": 400, "window_end_step": 600, "trajectory": "full"}
    return load_profile("smoke").replace(
        ring={"warmup_steps": 300},
        perturbation={"start_step": 400, "end_step": 600},
        rollout={**short, "backend": "libsumo"},
    )


def test_parquet_schema_and_no_collision_for_idm_baseline(tiny, tmp_path):
    metrics = run_rollout(tiny, "idm", 0.0, 0, tmp_path / "r")
    table = pq.read_table(tmp_path / "r" / "trajectory.parquet")
    assert table.column_names == COLUMNS
    assert table.num_rows == (tiny.rollout.total_steps + 1) * 22
    frame = table.to_pandas()
    assert set(frame.kind) == {"hv"} and frame.perturbed.any()
    assert (frame.gap_m > 0).all() and metrics["collisions"] == 0
    assert frame.ring_pos_m.between(0, 260).all()
    # the leader of hv_3 is hv_4, and its recorded speed is hv_4's
    s = frame[frame.step == 650].set_index("vehicle_id")
    assert s.loc["hv_3", "leader_id"] == "hv_4" and s.loc["hv_3", "leader_speed_mps"] == s.loc["hv_4", "speed_mps"]
    saved = json.loads((tmp_path / "r" / "metrics.json").read_text())
    for key in (
        "ttc_s",
        "drac_mps2",
        "fuel_economy_mpg",
        "throughput_vph",
        "mean_speed_mps",
        "window",
        "seed",
        "parameters",
    ):
        assert key in saved


@pytest.mark.parametrize(
    "codes, labels",
    [
        ([1, 0, 1, 1, 0], ["hv", "rv"]),  # the second label first
        ([0, 0, 1, 1], ["idm", "idm"]),  # a repeated label
        ([2, 2, 2], ["a", "b", "c"]),  # labels that never occur
        ([3, 1, 0, 2, 3, 1], ["v0", "v1", "v2", "v3"]),
        ([], ["hv", "rv"]),  # an empty window
    ],
)
def test_dictionary_columns_equal_arrows_own_encoding(codes, labels):
    import pyarrow as pa

    from carl_lib.evaluation.rollout import dictionary_column

    codes = np.array(codes, dtype=np.int8)
    built = dictionary_column(codes, labels)
    expected = pa.array(np.array(labels)[codes], pa.string()).dictionary_encode()
    assert built.type == expected.type and built.equals(expected)


def test_rv_controller_switches_on_after_warmup(tiny, tmp_path):
    run_rollout(tiny, "fs", 0.2, 1, tmp_path / "fs")
    frame = pq.read_table(tmp_path / "fs" / "trajectory.parquet").to_pandas()
    rv = frame[frame.kind == "rv"]
    assert rv.vehicle_id.nunique() == 4
    assert set(rv[rv.step < 300].controller) == {"idm"} and set(rv[rv.step >= 300].controller) == {"fs"}
    assert not rv.perturbed.any()
    # after warm-up the RV accelerations respect the bound
    assert rv[rv.step > 300].accel_mps2.abs().max() <= tiny.rv.accel_bound_mps2 + 1e-9


def test_same_seed_same_metrics_file(tiny, tmp_path):
    run_rollout(tiny, "piws", 0.05, 3, tmp_path / "a")
    run_rollout(tiny, "piws", 0.05, 3, tmp_path / "b")
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())
    a.pop("provenance"), b.pop("provenance")
    assert a == b
    run_rollout(tiny, "piws", 0.05, 4, tmp_path / "c")
    assert json.loads((tmp_path / "c" / "metrics.json").read_text())["ttc_s"] != a["ttc_s"]


def test_bc_model_is_called_exactly_at_close_headway(tiny):
    calls = []

    def model(gap, speed, leader_speed):
        calls.append(gap.copy())
        return np.full(len(gap), -0.5)

    rec = simulate(tiny, "idm", 0.0, 2, bc_model=model)
    seen = np.concatenate(calls) if calls else np.zeros(0)
    # every call is at gap <= 5 m, and every perturbed step at such a gap was a call
    assert len(seen) and (seen <= 5.0).all()
    expected = int((rec.perturbed & (rec.gap <= 5.0)).sum())
    assert rec.bc_calls == len(seen) == expected


def test_hybrid_perturbations_come_from_the_notebook_artifacts(tiny, tmp_path, monkeypatch):
    from carl_lib import products
    from carl_lib.artifacts import write_json, write_summary
    from carl_lib.models.imitation import BCModel
    from carl_lib.stages.perturbations import with_hybrid_perturbations

    def bc_model_file(profile):
        return products.path(profile, "bc_model")

    def perturbation_model_file(profile):
        return products.path(profile, "perturbation_model")

    def complete(*notebooks):  # what the notebooks' last cells do
        for notebook in notebooks:
            write_summary(products.folder("smoke", notebook), {})

    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path))
    cfg, note = with_hybrid_perturbations(tiny, "smoke")
    assert cfg == tiny and note == {"bc_model": None, "perturbation_model": None}
    brake = BCModel([np.zeros((3, 1))], [np.array([-0.7])], np.zeros(3), np.ones(3), {})
    brake.save(bc_model_file("smoke"))
    measured = {"tau_min_s": 0.2, "tau_max_s": 1.5, "frequency_min_per_6min": 12.4, "frequency_max_per_6min": 27.6}
    write_json(perturbation_model_file("smoke"), {**measured, "synthetic": True})
    with pytest.raises(products.IncompleteRunError):  # made, but 03 and 04 have not completed: refused
        with_hybrid_perturbations(tiny, "smoke")
    complete(products.IMITATION, products.PERTURBATIONS)
    cfg, note = with_hybrid_perturbations(tiny, "smoke")  # synthetic ranges: the profile's stay by default
    assert cfg.perturbation.bc_model_path == str(bc_model_file("smoke"))
    assert (cfg.perturbation.tau_min_s, cfg.perturbation.frequency_range) == (
        tiny.perturbation.tau_min_s,
        tiny.perturbation.frequency_range,
    )
    assert note["perturbation_model"]["ranges_used"] is False
    cfg, _ = with_hybrid_perturbations(tiny.replace(perturbation={"data_ranges": "always"}), "smoke")
    assert cfg.perturbation.tau_max_s == 1.5
    with pytest.raises(ValueError, match=r"data_ranges must be one of \[.*\], got 'sometimes'"):  # at load, once
        tiny.replace(perturbation={"data_ranges": "sometimes"})
    write_json(perturbation_model_file("smoke"), {**measured, "synthetic": False})
    with pytest.raises(products.IncompleteRunError, match="rerun notebook 04"):  # changed since 04 completed
        with_hybrid_perturbations(tiny, "smoke")
    complete(products.PERTURBATIONS)
    cfg, note = with_hybrid_perturbations(tiny, "smoke")
    assert cfg.perturbation.bc_model_path == str(bc_model_file("smoke"))
    assert (cfg.perturbation.tau_min_s, cfg.perturbation.tau_max_s, cfg.perturbation.frequency_range) == (
        0.2,
        1.5,
        (12, 28),
    )
    rec = simulate(cfg, "idm", 0.0, 2)
    assert rec.info["bc_model"] and rec.bc_calls > 0


def test_interrupted_grid_resumes_without_redoing(tiny, tmp_path):
    tasks = grid_tasks(["idm", "bcm"], [0.2], [0, 1])
    assert [t.method for t in tasks] == ["idm", "idm", "bcm", "bcm"]
    first = run_grid(tiny, tasks[:3], tmp_path, workers=1, progress=False)  # "interrupted" after three
    stamp = (tasks[0].folder(tmp_path) / "metrics.json").stat().st_mtime_ns
    (tmp_path / "bcm" / "p20" / ".seed_1.partial").mkdir(parents=True)  # debris of a killed worker
    second = run_grid(tiny, tasks, tmp_path, workers=1, progress=False)
    assert (first["rollouts_run"], second["rollouts_run"], second["rollouts_skipped"]) == (3, 1, 3)
    assert (tasks[0].folder(tmp_path) / "metrics.json").stat().st_mtime_ns == stamp
    changed = tiny.replace(perturbation={"tau_max_s": 2.0})  # other parameters: nothing may be reused
    assert run_grid(changed, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 4


def test_where_a_rollout_runs_is_not_part_of_its_identity(tiny):
    from carl_lib.evaluation.rollout import rollout_identity

    sumo = rollout_identity(tiny, "fs", 0.2, 0)
    assert "engine" not in sumo["parameters"] and "sweep" not in sumo["parameters"]
    assert "backend" not in sumo["parameters"]["rollout"]  # the reference: SUMO rollouts made before stay valid
    assert rollout_identity(tiny.replace(engine="ray", sweep={"n_seeds": 9}), "fs", 0.2, 0) == sumo
    assert rollout_identity(tiny.replace(rollout={"backend": "twin"}), "fs", 0.2, 0) != sumo


def test_twin_rollouts_of_an_older_twin_are_redone(tiny, tmp_path):
    from carl_lib.evaluation.rollout import TWIN_SCHEMA

    twin = tiny.replace(rollout={"backend": "twin"})
    tasks = grid_tasks(["fs"], [0.2], [0])
    assert run_grid(twin, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 1
    path = tasks[0].folder(tmp_path) / "metrics.json"
    made = json.loads(path.read_text())
    assert made["identity"]["twin_schema"] == TWIN_SCHEMA
    del made["identity"]["twin_schema"]  # as the twin wrote it before it kept positions on arcs
    path.write_text(json.dumps(made))
    digests = path.parent / "digests.json"  # a whole rollout of that older twin: its digests as written
    digests.write_text(json.dumps(dict(json.loads(digests.read_text()), **{"metrics.json": file_digest(path)})))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # redone for its identity alone, not for a damaged file
        assert run_grid(twin, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 1
    assert run_grid(twin, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 0


def test_resume_is_keyed_on_what_the_rollout_reads(tiny, tmp_path):
    tasks = grid_tasks(["bcm"], [0.2], [0])
    assert run_grid(tiny, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 1
    # workers, seed counts, method lists and Fig. 4's settings do not change a Table II rollout
    same = tiny.replace(rollout={"workers": 1, "n_seeds": 7, "methods": ["bcm"]}, fig4={"n_seeds": 3})
    assert run_grid(same, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 0
    # 20.5 % is five RVs, not the four of 20 %: the same folder, another task, redone
    five = grid_tasks(["bcm"], [0.205], [0])
    assert run_grid(tiny, five, tmp_path, workers=1, progress=False)["rollouts_run"] == 1
    made = json.loads((five[0].folder(tmp_path) / "metrics.json").read_text())
    assert made["n_rv"] == 5 and made["identity"]["n_rv"] == 5 and made["identity"]["schema"] >= 2


def test_twin_grid_batches_seeds_and_keeps_them_apart_from_sumo_rollouts(tiny, tmp_path, monkeypatch):
    from carl_lib.evaluation import grid
    from carl_lib.evaluation.grid import batches, load_metrics

    twin = tiny.replace(rollout={"backend": "twin"})
    tasks = grid_tasks(["idm", "piws"], [0.2], [0, 1, 2])
    assert [len(b) for b in batches(tasks, "twin", 2)] == [3, 3]  # as many methods as workers: each one whole
    assert [len(b) for b in batches(tasks[:3], "twin", 2)] == [2, 1]  # one method: split to keep both busy
    assert [len(b) for b in batches(tasks, "libsumo", 2)] == [1] * 6
    mixed = grid_tasks(["piws"], [0.2, 0.4], [0, 1, 2])
    assert batches(mixed, "twin", 1) == [mixed]  # one method's penetrations step together
    monkeypatch.setattr(grid, "TWIN_BATCH_RINGS", 4)
    assert [len(b) for b in batches(mixed + tasks[:3], "twin", 1)] == [3, 3, 3]  # at most 4 rings a task
    monkeypatch.undo()
    # one method's two penetrations in one task, written as each alone would be
    assert run_grid(twin, mixed, tmp_path / "mixed", workers=1, progress=False)["rollouts_run"] == 6
    together = load_metrics(mixed, tmp_path / "mixed")
    alone = run_rollout(twin, "piws", 0.4, 2, tmp_path / "alone_p40")
    assert together[5]["penetration"] == 0.4 and together[5]["n_rv"] == alone["n_rv"] > together[0]["n_rv"]
    for key in ("fuel_economy_mpg", "ttc_s", "drac_mps2", "collisions", "speed_series", "identity"):
        assert together[5][key] == alone[key], key
    assert run_grid(twin, tasks[:3], tmp_path, workers=2, progress=False)["rollouts_run"] == 3  # idm split 2 + 1
    assert run_grid(twin, tasks, tmp_path, workers=2, progress=False)["rollouts_run"] == 3
    batched = load_metrics(tasks, tmp_path)
    alone = run_rollout(twin, "piws", 0.2, 1, tmp_path / "alone")  # seed 1 ran beside seeds 0 and 2 in the grid
    for key in ("fuel_economy_mpg", "ttc_s", "drac_mps2", "collisions", "bc_model_calls", "speed_series"):
        assert batched[4][key] == alone[key], key
    assert batched[4]["parameters"]["rollout"]["backend"] == "twin"
    # the reference backend does not take the twin's rollouts for its own
    assert run_grid(tiny, tasks[:1], tmp_path, workers=1, progress=False)["rollouts_run"] == 1


def test_two_tasks_sharing_a_folder_are_refused(tiny, tmp_path):
    """A penetration finer than its folder's name is refused before anything runs (it would share 0.2's folder,
    in this grid or a later one)."""
    with pytest.raises(ValueError, match="more digits than a rollout folder's name keeps"):
        run_grid(tiny, grid_tasks(["bcm"], [0.2, 0.2 + 1e-10], [0]), tmp_path, workers=1, progress=False)
    assert not (tmp_path / "bcm").exists()


def test_a_truncated_metrics_file_is_redone_with_a_warning(tiny, tmp_path):
    tasks = grid_tasks(["idm"], [0.0], [0])
    run_grid(tiny, tasks, tmp_path, workers=1, progress=False)
    path = tasks[0].folder(tmp_path) / "metrics.json"
    path.write_text(path.read_text()[:100])
    with pytest.warns(UserWarning, match="metrics.json is missing or changed since it was written"):
        assert run_grid(tiny, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 1
    assert json.loads(path.read_text())["method"] == "idm"


@pytest.mark.parametrize("damage", ["truncate trajectory", "delete trajectory", "edit metrics", "delete digests"])
def test_a_rollout_counts_as_done_only_if_its_files_are_as_written(tiny, tmp_path, damage):
    """Resume checks every file of a rollout against the digests recorded when it was written: a damaged
    trajectory or a hand-edited metrics file is redone (with a warning naming it), and the redone numbers are the
    simulated ones, not the edited ones."""
    tasks = grid_tasks(["idm"], [0.0], [0])
    run_grid(tiny, tasks, tmp_path, workers=1, progress=False)
    folder = tasks[0].folder(tmp_path)
    original = json.loads((folder / "metrics.json").read_text())
    if damage == "truncate trajectory":
        data = (folder / "trajectory.parquet").read_bytes()
        (folder / "trajectory.parquet").write_bytes(data[: len(data) // 2])
    elif damage == "delete trajectory":
        (folder / "trajectory.parquet").unlink()
    elif damage == "edit metrics":
        edited = dict(original, ttc_s=2 * original["ttc_s"], fuel_economy_mpg=2 * original["fuel_economy_mpg"])
        (folder / "metrics.json").write_text(json.dumps(edited))
    else:
        (folder / "digests.json").unlink()
    named = {"truncate trajectory": "trajectory.parquet", "delete trajectory": "trajectory.parquet"}
    with pytest.warns(UserWarning, match=named.get(damage, "metrics.json|digests.json")):
        assert run_grid(tiny, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 1
    redone = json.loads((folder / "metrics.json").read_text())
    assert redone["ttc_s"] == original["ttc_s"] and redone["fuel_economy_mpg"] == original["fuel_economy_mpg"]
    assert run_grid(tiny, tasks, tmp_path, workers=1, progress=False)["rollouts_run"] == 0  # whole again


def test_a_rollouts_record_names_no_absolute_path(tiny, tmp_path, monkeypatch):
    """The BC model given by its absolute path inside the artifacts root: the record names it relative to it."""
    from carl_lib.models.imitation import BCModel

    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path / "artifacts"))
    model = tmp_path / "artifacts" / "mine" / "bc_model.npz"
    BCModel([np.zeros((3, 1))], [np.array([-0.7])], np.zeros(3), np.ones(3), {}).save(model)
    cfg = tiny.replace(perturbation={"bc_model_path": str(model)})
    tasks = grid_tasks(["idm"], [0.0], [0])
    run_grid(cfg, tasks, tmp_path / "runs", workers=1, progress=False)
    made = json.loads((tasks[0].folder(tmp_path / "runs") / "metrics.json").read_text())
    assert made["parameters"]["perturbation"]["bc_model_path"] == "artifacts/mine/bc_model.npz"
    assert str(tmp_path) not in json.dumps(made)
    assert run_grid(cfg, tasks, tmp_path / "runs", workers=1, progress=False)["rollouts_run"] == 0  # resumes


def test_grid_redoes_rollouts_whose_model_was_retrained(tiny, tmp_path):
    from carl_lib.models.imitation import BCModel

    model_path = tmp_path / "bc_model.npz"
    BCModel([np.zeros((3, 1))], [np.array([-0.7])], np.zeros(3), np.ones(3), {}).save(model_path)
    cfg = tiny.replace(perturbation={"bc_model_path": str(model_path)})
    tasks = grid_tasks(["idm"], [0.0], [0])
    assert run_grid(cfg, tasks, tmp_path / "runs", workers=1, progress=False)["rollouts_run"] == 1
    assert run_grid(cfg, tasks, tmp_path / "runs", workers=1, progress=False)["rollouts_run"] == 0
    BCModel([np.zeros((3, 1))], [np.array([-1.2])], np.zeros(3), np.ones(3), {}).save(model_path)  # same path
    assert run_grid(cfg, tasks, tmp_path / "runs", workers=1, progress=False)["rollouts_run"] == 1


def test_bad_input_gives_clear_errors(tmp_path):
    with pytest.raises(KeyError, match="unknown method 'warp'"):
        grid_tasks(["warp"], [0.2], [0])
    with pytest.raises(ValueError, match="holds no seeds"):
        parse_seeds("")
    with pytest.raises(ValueError, match="bad seed range"):
        parse_seeds("5-2")
    assert parse_seeds("0-2,7") == [0, 1, 2, 7]
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(PermissionError, match="cannot write rollouts"):
        run_grid(load_profile("smoke"), [Task("fs", 0.2, 0)], blocker / "out", progress=False)


def test_every_trajectory_column_describes_the_same_step(tiny):
    """A row's ``perturbed`` flag belongs to the transition that produced its ``accel_mps2`` (from the previous
    row): exactly the steps at which the schedule perturbed a vehicle, one row later; on the other HV rows the
    realised acceleration minus IDM is FLOW's noise (sqrt(dt) * 0.2 = 0.063 m/s^2, median |.| 0.043)."""
    from carl_lib.controllers.idm import idm
    from carl_lib.controllers.neighbourhood import Neighbourhood
    from carl_lib.evaluation.rollout import trajectory_table

    cfg = tiny.replace(perturbation={"frequency_range": [40, 60]})
    rec = simulate(cfg, "idm", 0.0, 3)
    frame = trajectory_table(cfg, rec).to_pandas()
    flags = frame.perturbed.to_numpy().reshape(len(rec.steps), -1)
    active = np.array(
        [
            ~np.isnan(rec.schedule.at(s - 1))
            if s > 0 and rec.schedule.at(s - 1) is not None
            else np.zeros(flags.shape[1], bool)
            for s in rec.steps
        ]
    )
    assert flags.sum() > 50 and np.array_equal(flags, active)
    accel = frame.accel_mps2.to_numpy().reshape(flags.shape)[1:]
    nb = Neighbourhood(rec.speed[:-1].ravel(), rec.gap[:-1].ravel(), rec.leader_speed[:-1].ravel(), 0, 0)
    residual = accel.ravel() - idm(nb, cfg.idm)[0]
    quiet = ~flags[1:].ravel() & (rec.speed[1:].ravel() > 0)  # no perturbation, not stopped at v = 0
    assert np.median(np.abs(residual[quiet])) == pytest.approx(0.6745 * np.sqrt(0.1) * 0.2, rel=0.15)


def test_two_penetrations_never_share_a_rollout_folder(tiny, tmp_path):
    """0.205 (5 RVs of 22) then 0.2 (4 RVs) into one folder: two folders, neither replaced."""
    first = grid_tasks(["fs"], [0.205], [0])
    run_grid(tiny, first, tmp_path, workers=1, progress=False)
    second = grid_tasks(["fs"], [0.2], [0])
    run_grid(tiny, second, tmp_path, workers=1, progress=False)
    assert first[0].folder(tmp_path).name == second[0].folder(tmp_path).name == "seed_0"
    assert {p.name for p in (tmp_path / "fs").iterdir()} == {"p20.5", "p20"}
    rvs = [json.loads((t.folder(tmp_path) / "metrics.json").read_text())["identity"]["n_rv"] for t in first + second]
    assert rvs == [5, 4]


def test_rv_window_trajectories_keep_what_the_driving_checks_read(tiny, tmp_path):
    """``rollout.trajectory: rv_window`` writes only the RVs' rows of the metric window: the same metrics (the
    speed series included) and the same driving checks as a full trajectory, a fraction of the rows."""
    from carl_lib.evaluation.driving_checks import rv_headways

    window = (tiny.rollout.window_start_step, tiny.rollout.window_end_step)
    tasks = grid_tasks(["fs"], [0.2], [0])
    found = {}
    for scope in ("full", "rv_window"):
        cfg = tiny.replace(rollout={"trajectory": scope})
        run_grid(cfg, tasks, tmp_path / scope, workers=1, progress=False)
        folder = tasks[0].folder(tmp_path / scope)
        metrics = json.loads((folder / "metrics.json").read_text())
        found[scope] = (
            {k: v for k, v in metrics.items() if k not in ("parameters", "identity", "provenance")},
            rv_headways(tasks, tmp_path / scope, window),
            pq.read_table(folder / "trajectory.parquet").to_pandas(),
        )
    (full_metrics, full_checks, full), (rv_metrics, rv_checks, rv) = found["full"], found["rv_window"]
    assert rv_metrics == full_metrics and rv_checks.equals(full_checks) and not rv_checks.empty
    in_window = full[(full.kind == "rv") & full.step.between(window[0], window[1] - 1)]
    assert len(rv) == len(in_window) == 4 * (window[1] - window[0]) and len(rv) < len(full) / 10
    assert (rv.reset_index(drop=True).astype(str) == in_window.reset_index(drop=True).astype(str)).all().all()


def test_a_recording_limited_to_its_window_keeps_the_whole_runs_speed_series(tiny):
    from carl_lib.evaluation.rollout import simulate_batch, speed_series

    on_twin = tiny.replace(rollout={"backend": "twin"})
    whole = simulate_batch(on_twin, "fs", 0.2, [0])[0]
    window = simulate_batch(on_twin, "fs", 0.2, [0], detail=(399, 600))[0]
    assert window.steps[0] == 399 and window.steps[-1] == 600 and window.speed.shape == (202, 22)
    np.testing.assert_array_equal(window.gap, whole.gap[399:601])
    assert speed_series(window) == speed_series(whole)  # every 10th step of the whole run in both
    assert speed_series(window)["step"][-1] == 700
    with pytest.raises(ValueError, match="detail"):
        simulate_batch(on_twin, "fs", 0.2, [0], detail=(600, 800))


def test_a_batch_takes_the_model_it_is_given_and_loads_none_simulate_loads_the_profiles(tiny):
    """simulate_batch reads no file of its own (its callers pass the model); simulate, run_rollouts and the grid
    load the profile's."""
    import warnings

    from carl_lib.evaluation.rollout import profile_bc_model, simulate, simulate_batch

    elsewhere = tiny.replace(rollout={"backend": "twin"}, perturbation={"bc_model_path": "nowhere/bc_model.npz"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no BC model: said once, not the point here
        rec = simulate_batch(elsewhere, "fs", 0.2, [0])[0]
    assert rec.info["bc_model"] is False and rec.bc_calls == 0
    with pytest.raises(Exception, match="bc_model.npz"):
        simulate(elsewhere, "fs", 0.2, 0)
    assert profile_bc_model(elsewhere, perturb=False) is None
