"""The figures' checks (:mod:`carl_lib.reporting.figure_checks`) on hand-made figures: each kind of defect the
published figures once had is caught, and the mended drawing passes."""

import numpy as np
import pandas as pd
import pytest

import carl_lib  # noqa: F401  (pins the numeric platform before matplotlib)
from carl_lib.reporting import figure_checks, figures


def test_overlapping_texts_are_refused_before_any_file_is_written(tmp_path):
    fig, ax = figures.figure("single", 2.4)
    ax.text(0.5, 0.5, "one label here")
    ax.text(0.52, 0.5, "another label")
    assert figure_checks.overlapping_text(fig) == ["'one label here' overlaps 'another label'"]
    with pytest.raises(ValueError, match="overlaps 'another label'"):
        figures.save(fig, tmp_path, "x")
    assert list(tmp_path.iterdir()) == []


def test_two_line_tick_labels_too_close_overlap():
    """The attribution figure's defect: wrapped switch names on rows closer than their two lines."""
    fig, ax = figures.figure("single", 1.6)
    ax.set_yticks(range(8), [f"a switch name long\nenough to wrap {i}" for i in range(8)])
    assert figure_checks.overlapping_text(fig)
    fig, ax = figures.figure("single", 4.0)
    ax.set_yticks(range(8), [f"a switch name long\nenough to wrap {i}" for i in range(8)])
    assert figure_checks.overlapping_text(fig) == []


def test_text_beyond_the_figure_is_refused(tmp_path):
    fig, ax = figures.figure("single", 2.4)
    ax.set_xlabel("a label far too long for one column of an IEEE paper, which runs off both of the figure's edges")
    assert figure_checks.clipped_text(fig)
    with pytest.raises(ValueError, match="runs beyond the figure's edge"):
        figures.save(fig, tmp_path, "x")


def test_two_categories_of_one_legend_in_one_colour_are_refused_greys_exempt(tmp_path):
    """The t-SNE figure's defect: clusters 1 and 4 both in the blue of their most common label."""
    fig, ax = figures.figure("single", 2.4)
    ax.scatter([0], [0], color="C0", marker="o", label="cluster 1")
    ax.scatter([1], [1], color="C0", marker="^", label="cluster 4")
    ax.plot([0, 1], [1, 0], color="0.5", label="reference")
    ax.plot([0, 1], [0.5, 0.5], color="0.5", ls=":", label="another reference")
    ax.legend()
    assert figure_checks.shared_colours(fig) == ["'cluster 1' and 'cluster 4' share one colour"]
    with pytest.raises(ValueError, match="share one colour"):
        figures.save(fig, tmp_path, "x")


def test_a_band_drawn_per_step_does_not_visibly_hold_its_one_step_peaks():
    """The perturbed ring's defect: a vehicle's speed peaks for one 0.1 s step, 0.4 px at print size, so the
    band drawn step by step does not show it while the dot does; the band over seconds holds every dot."""
    from carl_lib.reporting.ring_run import speed_band

    t = np.arange(0, 480, 0.1)
    speed = np.full((len(t), 3), 5.0)
    speed[:, 1] = 3.0
    speed[1000, 2] = 12.7  # one step's peak
    points_x, points_y = t[[1000]], speed[1000, [2]]
    px_per_s = 7.0 * 300 / 480  # a double-column figure's axes over 480 s at 300 dpi
    per_step = figure_checks.outside_band(t, speed.min(axis=1), speed.max(axis=1), points_x, points_y, px_per_s)
    assert per_step and "px wide" in per_step[0]
    starts, low, high = speed_band(t, speed)
    assert figure_checks.outside_band(starts, low, high, points_x, points_y, px_per_s) == []
    assert figure_checks.outside_band(starts, low, high, [10.0], [20.0], px_per_s)  # above the band: caught


def test_a_value_beyond_the_drawn_range_is_found():
    """The attribution figure's defect: an axis capped at ±2 that cannot show the +528 % the docs quote."""
    fig, ax = figures.figure("single", 2.4)
    ax.set_xlim(-2.05, 2.05)
    assert figure_checks.outside_view(ax, x=[5.28]) == ["x = 5.28 beyond [-2.05, 2.05]"]
    assert figure_checks.outside_view(ax, x=[1.0, -2.0]) == []


def test_the_attribution_figure_holds_every_shift_the_docs_quote():
    """figures/README.md quotes LACC's TTC at +528 % from the paper profile's attribution: its figure draws it."""
    from carl_lib.reporting.attribution import draw_ranking

    records = pd.read_csv(figures.__file__.rsplit("/carl_lib/", 1)[0] + "/figures/attribution.csv").to_dict("records")
    lacc = [r for r in records if r["switch"] == "LACC gains and lag" and r["metric"] == "ttc_s"]
    assert round(100 * lacc[0]["shift"]) == 528
    fig = draw_ranking(records)
    low, high = fig.axes[0].get_xlim()
    assert low <= 100 * min(r["shift"] for r in records) and 528 < high
    assert figure_checks.overlapping_text(fig) == []


def sweep_table(flags: dict) -> pd.DataFrame:
    rows = []
    for d in (70.0, 85.0):
        rows.append({"method": "idm", "penetration": 0.0, "density_veh_per_km": d, "wave_amplitude_mps": 2.0})
        for p in (0.05, 0.2, 0.6, 1.0):
            rows.append({"method": "fs", "penetration": p, "density_veh_per_km": d, "wave_amplitude_mps": 1.0 - p})
    table = pd.DataFrame(rows)
    table["mean_speed_mps"] = 4.0
    table["ttc_infinite_seeds"] = 0
    for key in ("ttc_s", "drac_mps2", "fuel_economy_mpg", "throughput_vph"):
        table[key] = 1.0 + table.penetration
    table["driving_flags"] = [
        flags.get((r.method, r.penetration, r.density_veh_per_km), "") for r in table.itertuples()
    ]
    table["stabilised"] = (table.method != "idm") & (table.driving_flags == "")
    return table


def test_the_sweep_figures_mark_every_flagged_ring_and_space_columns_by_value():
    """The sweep's defects: flagged rings drawn as the best without a mark, stabilised dots on flagged cells, and
    penetrations 0, 5, 20, 60, 100 % drawn evenly spaced."""
    import carl_lib.rl  # noqa: F401  (the RL methods' colours)
    from carl_lib.reporting import sweep_figures

    table = sweep_table({("fs", 0.6, 70.0): "RVs platoon bumper to bumper"})
    fig = sweep_figures.draw_wave_amplitude(table, ["fs"], 0.5)
    ax = fig.axes[0]
    offsets = [tuple(c.get_offsets()[0]) for c in ax.collections if len(c.get_offsets()) == 1]
    assert (0.6, 0.0) in offsets  # the flagged cell's square
    dots = [c for c in ax.collections if len(c.get_offsets()) > 1]
    assert all((0.6, 0.0) not in map(tuple, c.get_offsets()) for c in dots)  # no stabilised dot on it
    mesh = ax.collections[0]
    edges = mesh.get_coordinates()[0, :, 0]
    assert np.allclose(np.diff(edges), [0.05, 0.1, 0.275, 0.4, 0.4])  # 0, 5, 20, 60, 100 % spaced by value
    costs = sweep_figures.draw_costs(table, ["fs"], 5, 0.5)
    boxed = [
        tuple(np.round(c.get_offsets()[0], 6))
        for a in costs.axes
        for c in a.collections
        if len(c.get_offsets()) == 1 and len(c.get_facecolor()) == 0
    ]
    assert sorted(boxed) == sorted([(0.6, 1.6)] * 4 + [(0.6, 0.4)])  # each panel of its density: the four metrics
    # and the wave amplitude


def test_a_drawing_that_leaves_a_flagged_cell_unmarked_is_refused():
    from carl_lib.reporting import sweep_figures

    fig, ax = figures.figure("single", 2.4)
    marks = ax.scatter([0.2], [0.0])
    with pytest.raises(ValueError, match="1 flagged cells drawn without their mark"):
        sweep_figures._check_marked(ax, [(0.2, 0.0), (0.6, 0.0)], marks, "flagged")
