"""RV plausibility checks on hand-made trajectories."""

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from carl_lib.evaluation.driving_checks import rv_headways
from carl_lib.evaluation.grid import Task


def write(task, out, steps, kind, gap, speed):
    folder = task.folder(out)
    folder.mkdir(parents=True)
    pq.write_table(
        pa.table({"step": steps, "kind": kind, "gap_m": gap, "speed_mps": speed}), folder / "trajectory.parquet"
    )


def test_median_gap_and_time_headway_of_the_rvs_in_the_window(tmp_path):
    steps = np.repeat(np.arange(4), 3)  # 4 steps x (2 RVs + 1 HV)
    kind = np.tile(["rv", "rv", "hv"], 4)
    gap = np.tile([1.0, 3.0, 50.0], 4)
    speed = np.tile([10.0, 10.0, 1.0], 4)
    speed[9:11] = 0.0  # both RVs stopped at step 3: no time headway then
    fs = Task("fs", 0.2, 0)
    write(fs, tmp_path, steps, kind, gap, speed)
    write(Task("fs", 0.2, 1), tmp_path, steps, kind, gap * 2, speed)
    out = rv_headways([fs, Task("fs", 0.2, 1), Task("idm", 0.0, 0)], tmp_path, (1, 4))
    assert list(out.index) == [("fs", 0.2)]  # IDM has no RVs
    # window steps 1-3 of both seeds: gaps {1, 3} and {2, 6}; moving only at steps 1 and 2
    assert out.loc[("fs", 0.2), "median_gap_m"] == pytest.approx(np.median([1, 3] * 3 + [2, 6] * 3))
    assert out.loc[("fs", 0.2), "median_time_headway_s"] == pytest.approx(np.median([0.1, 0.3, 0.2, 0.6] * 2))


def test_flags_name_what_is_implausible():
    import pandas as pd

    from carl_lib.evaluation.driving_checks import driving_flags

    speeds = pd.Series({("idm", 0.0): 3.2, ("ours_safety", 0.05): 0.5, ("fs", 0.2): 3.0, ("wu", 0.6): 6.0})
    headways = pd.DataFrame(
        {"median_gap_m": [66.0, 5.0, 1.0], "median_time_headway_s": [30.0, 1.5, 0.1]},
        index=pd.MultiIndex.from_tuples([("ours_safety", 0.05), ("fs", 0.2), ("wu", 0.6)]),
    )
    flags = driving_flags(speeds, headways, idm_speed=3.2, zone_m=55.0)
    assert set(flags) == {("ours_safety", 0.05), ("wu", 0.6)}
    assert len(flags[("ours_safety", 0.05)]) == 2  # stands still and hangs back
    assert "bumper to bumper" in flags[("wu", 0.6)][0]


def test_a_stalled_ring_is_flagged_by_its_throughput_as_by_its_speed():
    """The authors' safety leader at 20 % in the original profile: a ring at 291 veh/h against IDM*'s 1000, whose
    speed stays above a quarter of IDM*'s, was not flagged; now anything below half of IDM*'s speed or throughput
    is."""
    import pandas as pd

    from carl_lib.evaluation.driving_checks import driving_flags

    speeds = pd.Series({("idm", 0.0): 3.2, ("ours_authors_safety", 0.2): 2.0, ("fs", 0.2): 3.0, ("lacc", 0.4): 1.5})
    flows = pd.Series(
        {("idm", 0.0): 1000.0, ("ours_authors_safety", 0.2): 291.0, ("fs", 0.2): 980.0, ("lacc", 0.4): 900.0}
    )
    no_rvs = pd.DataFrame(columns=["median_gap_m", "median_time_headway_s"])
    flags = driving_flags(speeds, no_rvs, 3.2, 55.0, flows, 1000.0)
    assert set(flags) == {("ours_authors_safety", 0.2), ("lacc", 0.4)}  # by throughput; by speed (1.5 < 1.6)
    assert flags[("ours_authors_safety", 0.2)] == [
        "ring stalled, below half of IDM*'s (mean speed 2.00 m/s against IDM*'s 3.20, "
        "throughput 291 veh/h against 1000)"
    ]
    assert driving_flags(speeds, no_rvs, 3.2, 55.0) == {
        ("lacc", 0.4): [flags[("lacc", 0.4)][0].split(", throughput")[0] + ")"]
    }
