"""The ``original_head`` ring against FLOW's own runs of it: an oracle written by nobody here.

FLOW's runs (the authors' environment code over SUMO 1.28; ``tests/data/flow_reference/README.md``) are compared
with the suite's rollouts of the same set-up, ``params/original_head.yaml``, as distributions over seeds
(:mod:`carl_lib.reporting.flow_reference`: our mean within FLOW's seed range, widened by half its width and a floor
of 0.1 m/s for speeds, 2 m for gaps, 0.05 for a share of steps). Notebook 07 of that profile writes the same
comparison as ``figures/original_head/flow_windows.*``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from carl_lib.config import REPO_ROOT, load_profile
from carl_lib.reporting import flow_reference as ref

HERE = REPO_ROOT / "tests" / "data" / "flow_reference"
RAW = Path(os.environ.get("CARL_FLOW_REFERENCE", REPO_ROOT.parent / "shared" / "data" / "flow_reference"))
FLOW = ref.flow_windows(HERE)
METHODS = ref.POLICIES
SEEDS = ref.SEEDS
disagreements = ref.disagreements


@pytest.fixture(scope="module")
def head():
    import carl_lib.rl  # noqa: F401  (registers the RL methods)
    from carl_lib.models.imitation import BCModel

    cfg = load_profile("original_head")
    return cfg, BCModel.load(REPO_ROOT / cfg.perturbation.bc_model_path)


def run_windows(cfg, bc, method: str) -> dict[int, dict]:
    from carl_lib.stages.results import flow_window_summaries

    return flow_window_summaries(cfg, method, bc)


@pytest.mark.parametrize("method", list(METHODS))
def test_the_authors_policies_drive_our_ring_as_they_drove_flows(head, method):
    """Mean ring speed, the RV's speed and gap, and (CARL) the classifier's stage shares, window by window. The
    safety leader stalls both rings at about 1.03 m/s 86 m behind its leader; the efficiency leader's free-flow
    hold decides 93 % of its steps before the perturbations in both and keeps it at 19-21 m; Wu's RV keeps its
    2.5 m minGap."""
    cfg, bc = head
    ours = run_windows(cfg, bc, method)
    assert disagreements(ours, METHODS[method]) == []
    table = ref.window_table({method: ours})  # notebook 07's table of it
    assert table.inside_widened.all() and set(table.window) == set(ref.WINDOWS) and len(table) >= 15


def test_the_ring_before_flows_facts_fails_this_oracle(head):
    """The bunched start, the Krauss cap and the humans' IDM for the RV in warm-up (this profile's ring before it
    followed FLOW's runs) fail the oracle: the warm-up ends 1 m/s too slow and Wu's RV tailgates at about 1 m."""
    cfg, bc = head
    before = cfg.replace(
        ring={"bunching_m": 50.0, "bunching_scope": "rl"},
        failsafe={"model": "krauss", "wu_rv_min_gap_m": 0.1},
        rv={"warmup_driver": "idm"},
    )
    found = disagreements(run_windows(before, bc, "wu_authors"), "wu_p05")
    assert any(f.startswith("warmup ring_speed") for f in found), found
    assert any(f.startswith("15000-17500 rv_gap") for f in found), found
    # and without the free-flow hold the efficiency leader closes up to its leader as FLOW's never did
    found = disagreements(
        run_windows(cfg.replace(rl={"free_flow_hold_factor": 0.0}), bc, "ours_authors_efficiency"),
        "ours_efficiency_leader",
    )
    assert any("rv_gap" in f for f in found), found


@pytest.mark.sumo
def test_the_twin_runs_the_authors_wu_in_original_head_as_sumo_does(head):
    """The oracle's rollouts run on the twin; here one of them runs in SUMO too and must be the same, bit for bit."""
    from carl_lib.evaluation.rollout import simulate_batch

    cfg, bc = head
    short = {"total_steps": 6000, "window_start_step": 4000, "window_end_step": 6000}
    cfg = cfg.replace(rollout=short, perturbation={"start_step": 4000, "end_step": 6000})  # perturbed, capped
    twin = simulate_batch(cfg, "wu_authors", 0.05, [0], bc_model=bc, backend="twin")[0]
    sumo = simulate_batch(cfg, "wu_authors", 0.05, [0], bc_model=bc, backend="libsumo")[0]
    assert np.array_equal(twin.speed, sumo.speed) and np.array_equal(twin.travelled, sumo.travelled)
    assert twin.bc_calls > 0 and len(twin.schedule) > 0


# -- the IDM* ring -------------------------------------------------------------------------------------------------
def flow_idm_metrics(seed: int) -> dict[str, float]:
    """Table II's metrics by the suite's own code on FLOW's IDM* trajectories (vehicle 0 for TTC and DRAC, as the
    original; the original's DRAC without the factor 2; throughput from lap counts; fuel by HBEFA3)."""
    from carl_lib.reporting.flow_reference import idm_metrics

    return idm_metrics(seed, HERE)


def test_our_metric_code_on_flows_idm_trajectories_gives_the_references_numbers():
    """The FLOW reference's README computed these by the authors' rules, independently of this suite."""
    expected = {0: (1.77, 1.98, 970), 1: (1.32, 1.75, 980), 2: (2.14, 1.03, 970)}
    for seed, (ttc, drac, throughput) in expected.items():
        got = flow_idm_metrics(seed)
        assert round(got["ttc_s"], 2) == ttc and round(got["drac_mps2"], 2) == drac
        assert round(got["throughput_vph"], -1) == throughput
        assert 7.5 < got["fuel_economy_mpg"] < 7.8  # a stop-and-go ring of 22 HVs (the paper's IDM*: 7.63 mpg)


@pytest.fixture(scope="module")
def idm_rings(head):
    from carl_lib.evaluation.rollout import rollout_metrics, simulate_batch

    cfg, bc = head
    recs = simulate_batch(cfg, "idm", 0.0, list(range(10)), bc_model=bc, backend="twin")
    return recs, [rollout_metrics(cfg, r) for r in recs]


def test_the_idm_ring_grows_stop_and_go_in_warm_up_as_flows_does(idm_rings):
    """From an even start, the onset of stop-and-go (the speeds' range first above 1 m/s) and the speed spread at
    the end of warm-up vary by seed in both rings: our median lies within FLOW's four runs' range."""
    recs, _ = idm_rings
    rings = FLOW["idm_rings"].values()
    onsets = [r["onset_step"] for r in rings]
    spreads = [r["speed_std"]["2500"] for r in rings]
    ours_onset = np.median([np.flatnonzero(r.speed.max(1) - r.speed.min(1) > 1.0)[0] for r in recs])
    ours_spread = np.median([r.speed[2500].std() for r in recs])
    assert min(onsets) <= ours_onset <= max(onsets), (ours_onset, onsets)
    assert min(spreads) <= ours_spread <= max(spreads), (ours_spread, spreads)


def test_original_head_idm_row_is_flows(idm_rings):
    """Table II's IDM* row of ``original_head`` (10 seeds) against the same metrics on FLOW's 3 IDM* runs: TTC and
    DRAC (one vehicle's worst case, so seeds spread widely: 1.32-2.14 s in FLOW) within FLOW's seed range;
    throughput (lap counts, 10 veh/h apart) within 2 % of FLOW's mean."""
    _, metrics = idm_rings
    flow = [flow_idm_metrics(s) for s in range(3)]
    for key in ("ttc_s", "drac_mps2"):
        ours, theirs = np.mean([r[key] for r in metrics]), [f[key] for f in flow]
        assert min(theirs) <= ours <= max(theirs), (key, ours, theirs)
    ours, theirs = np.mean([r["throughput_vph"] for r in metrics]), np.mean([f["throughput_vph"] for f in flow])
    assert abs(ours - theirs) <= 0.02 * theirs, (ours, theirs)


# -- the derived files are FLOW's -----------------------------------------------------------------------------------
@pytest.mark.skipif(not RAW.is_dir(), reason=f"FLOW's reference runs are not at {RAW} (set CARL_FLOW_REFERENCE)")
def test_the_shipped_table_and_arrays_are_derived_from_flows_runs():
    import importlib.util

    spec = importlib.util.spec_from_file_location("derive", HERE / "derive.py")
    derive = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(derive)
    table, arrays = derive.derive(RAW)
    assert table == FLOW
    shipped = np.load(HERE / "idm_classic_window.npz")
    assert sorted(shipped.files) == sorted(arrays)
    assert all(np.array_equal(shipped[k], arrays[k]) for k in arrays)
