"""Notebook 08's figures: the penetration x density sweep (:mod:`carl_lib.evaluation.sweep`) as a wave-amplitude
map and the cost of stabilising in the paper's metrics, each method in its registered colour and line style, every
stalled or flagged ring marked wherever it is drawn."""

from __future__ import annotations

import numpy as np
import pandas as pd

from carl_lib.evaluation.driving_checks import stalled
from carl_lib.evaluation.methods import get_method, row_label
from carl_lib.reporting import figure_checks, figures

TTC_CAP_S = 60.0
"""Larger worst-case TTCs (RVs that never close in) are drawn at the cap, on a log axis."""
FLAG_MARK = {"marker": "s", "s": 30, "facecolors": "none", "edgecolors": "k", "linewidths": 0.8, "zorder": 5}
"""A flagged ring (Table II's driving checks: RVs bumper to bumper, beyond the sensing zone, a stalled ring)."""
STALL_MARK = {"marker": "x", "s": 24, "linewidths": 1.2, "zorder": 4}
"""A stalled ring, off its method's line, in its colour."""
COST_PANELS = (
    ("wave_amplitude_mps", "wave amplitude (m/s)"),
    ("ttc_s", "worst TTC (s, log)"),
    ("drac_mps2", "DRAC (m/s$^2$)"),
    ("fuel_economy_mpg", "fuel economy (mpg)"),
    ("throughput_vph", "throughput (veh/h)"),
)


def cell_edges(values) -> np.ndarray:
    """Edges of cells centred on sorted ``values``, midway between neighbours: a map's columns spaced by value."""
    v = np.asarray(values, dtype=float)
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _check_marked(ax, expected: list[tuple[float, float]], collection, what: str) -> None:
    drawn = {tuple(np.round(xy, 9)) for xy in collection.get_offsets()} if collection is not None else set()
    shown = [xy for xy in expected if np.isfinite(xy).all()]  # a value of NaN is drawn nowhere
    missed = [xy for xy in shown if tuple(np.round(xy, 9)) not in drawn]
    if missed:
        raise ValueError(f"{ax.get_title() or 'a panel'}: {len(missed)} {what} cells drawn without their mark")


def draw_wave_amplitude(table: pd.DataFrame, methods: list[str], moving_fraction: float):
    """One map per method: wave amplitude over penetration (columns spaced by value) and density; penetration 0 is
    the IDM ring in every panel. Marked: a stabilised ring (white dot), a stalled one (grey, red x), a flagged one
    (black square); white: not run. The colour scale ends just above the IDM ring's waves (larger: the top colour,
    their values written)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    densities = sorted(set(table.density_veh_per_km))
    penetrations = sorted(set(table.penetration))
    x_edges, y_edges = cell_edges(penetrations), np.arange(len(densities) + 1) - 0.5
    idm_rows = table[table.method == "idm"]
    top = float(np.ceil(idm_rows.wave_amplitude_mps.max()))
    ncols = min(4, len(methods))
    nrows = -(-len(methods) // ncols)
    fig, axes = figures.figure(
        "double", 1.55 * nrows + 0.9, nrows=nrows, ncols=ncols, sharex=True, sharey=True, squeeze=False
    )
    slow_rows = table[stalled(table, moving_fraction)]
    for ax, method in zip(axes.flat, methods):
        rows = pd.concat([idm_rows, table[table.method == method]])
        grid = np.full((len(densities), len(penetrations)), np.nan)
        for r in rows.itertuples():
            grid[densities.index(r.density_veh_per_km), penetrations.index(r.penetration)] = r.wave_amplitude_mps
        y_of = {d: i for i, d in enumerate(densities)}
        slow = rows.index.isin(slow_rows.index) & (rows.method == method)
        shown = np.where(np.isnan(grid), np.nan, grid)
        for r in rows[slow].itertuples():  # a stalled ring is no good tile: grey, not in the scale's colours
            shown[y_of[r.density_veh_per_km], penetrations.index(r.penetration)] = np.nan
        image = ax.pcolormesh(x_edges, y_edges, shown, cmap="viridis", vmin=0, vmax=top)
        grey = np.full_like(grid, np.nan)
        for r in rows[slow].itertuples():
            grey[y_of[r.density_veh_per_km], penetrations.index(r.penetration)] = 1.0
        ax.pcolormesh(x_edges, y_edges, grey, cmap="Greys", vmin=0, vmax=2.5)
        at = lambda frame: [(r.penetration, y_of[r.density_veh_per_km]) for r in frame.itertuples()]  # noqa: E731
        stalls = ax.scatter(*zip(*at(rows[slow])), color="#D55E00", **STALL_MARK) if slow.any() else None
        _check_marked(ax, at(rows[slow]), stalls, "stalled")
        calm = rows[rows.stabilised & (rows.method == method)]
        if len(calm):
            ax.scatter(*zip(*at(calm)), s=8, color="white", edgecolors="k", linewidths=0.3, zorder=3)
        flagged = rows[(rows.driving_flags != "") & (rows.method == method)]
        marks = ax.scatter(*zip(*at(flagged)), **FLAG_MARK) if len(flagged) else None
        _check_marked(ax, at(flagged), marks, "flagged")
        for r in rows[(rows.method == method) & ~slow].itertuples():  # beyond the scale: its value, upright
            if r.wave_amplitude_mps > top:
                ax.text(
                    r.penetration,
                    y_of[r.density_veh_per_km],
                    f"{r.wave_amplitude_mps:.1f}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="k",
                    rotation=90,
                )
        ax.set_title(row_label(method))
        ax.set_xticks([0, 0.2, 0.4, 0.6, 0.8, 1.0], ["0", "20", "40", "60", "80", "100"])
        ax.tick_params(labelbottom=True)
    for ax in axes.flat[len(methods) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("RV penetration (%)")
    for ax in axes[:, 0]:
        ax.set_yticks(range(len(densities)), [f"{d:g}" for d in densities])
        ax.set_ylabel("density (veh/km)")
    fig.colorbar(image, ax=axes, label="wave amplitude (m/s)", shrink=0.8, extend="max")
    key = [
        Line2D([], [], ls="none", marker="o", ms=4, mfc="white", mec="k", mew=0.3),
        Line2D([], [], ls="none", marker="x", ms=5, color="#D55E00", mew=1.2),
        Line2D([], [], ls="none", marker="s", ms=6, mfc="none", mec="k", mew=0.8),
        Patch(facecolor="white", edgecolor="0.6"),
    ]
    names = [
        "stabilised",
        f"stalled (slower than {moving_fraction:g}× the IDM ring)",
        "flagged: implausible driving (Table II's checks)",
        "not run (RL RVs at their trained penetrations)",
    ]
    fig.legend(key, names, loc="outside lower center", ncols=2, frameon=False)
    return fig


def draw_costs(table: pd.DataFrame, methods: list[str], n_seeds: int, moving_fraction: float):
    """The paper's four metrics and the wave amplitude (rows) against penetration at each density (columns), one
    line per method in its colour and line style; a stalled ring is a cross off its line, a flagged ring's point is
    boxed; the IDM ring a grey line."""
    from matplotlib.lines import Line2D

    densities = sorted(set(table.density_veh_per_km))
    fig, axes = figures.figure(
        "double",
        1.3 * len(COST_PANELS) + 0.9,
        nrows=len(COST_PANELS),
        ncols=len(densities),
        sharex=True,
        squeeze=False,
    )
    slow_rows = table[stalled(table, moving_fraction)]
    never_close = table.ttc_infinite_seeds == n_seeds  # no seed had a vehicle closing in: TTC infinite, at the cap
    for col, d in enumerate(densities):
        at = table[table.density_veh_per_km == d]
        idm = at[at.method == "idm"].iloc[0]
        for row, (key, label) in enumerate(COST_PANELS):
            ax, capped = axes[row, col], key == "ttc_s"
            for method in methods:
                spec = get_method(method)
                rows = at[at.method == method].sort_values("penetration")
                values = rows[key].where(~never_close[rows.index], np.inf) if capped else rows[key]
                values = np.minimum(values, TTC_CAP_S) if capped else values
                slow = rows.index.isin(slow_rows.index)
                ax.plot(
                    rows.penetration,
                    values.mask(slow),
                    ls=spec.line_style,
                    color=spec.colour,
                    lw=1.1,
                    marker="o",
                    markersize=2,
                    label=row_label(method),
                )
                if slow.any():
                    ax.scatter(rows.penetration[slow], values[slow], color=spec.colour, **STALL_MARK)
                flagged = (rows.driving_flags != "").to_numpy()
                if flagged.any():
                    marks = ax.scatter(rows.penetration[flagged], values[flagged], **FLAG_MARK)
                    _check_marked(ax, list(zip(rows.penetration[flagged], values[flagged])), marks, "flagged")
            if capped:
                ax.set_yscale("log")
                ax.axhline(TTC_CAP_S, color="0.3", linestyle=":", linewidth=0.7)
                ax.set_yticks([0.3, 1, 3, 10, 60], ["0.3", "1", "3", "10", f"≥{TTC_CAP_S:g}"])
                ax.minorticks_off()
            ax.axhline(min(idm[key], TTC_CAP_S) if capped else idm[key], color="0.5", lw=0.6, label="IDM ring (no RV)")
            if col == 0:
                ax.set_ylabel(label)
        axes[0, col].set_title(f"{d:g} veh/km")
        axes[-1, col].set_xlabel("RV penetration (%)")
        axes[-1, col].set_xticks([0, 0.2, 0.4, 0.6, 0.8, 1.0], ["0", "20", "40", "60", "80", "100"])
    handles, names = axes[0, 0].get_legend_handles_labels()
    handles += [
        Line2D([], [], ls="none", marker="x", ms=5, color="0.3", mew=1.2),
        Line2D([], [], ls="none", marker="s", ms=6, mfc="none", mec="k", mew=0.8),
    ]
    names += [
        f"stalled (slower than {moving_fraction:g}× the IDM ring), off its line",
        "flagged: implausible driving (Table II's checks)",
    ]
    fig.legend(handles, names, loc="outside lower center", ncols=4, frameon=False)
    check_range(fig)
    return fig


def check_range(fig) -> None:
    """Every drawn value inside its panel's range (the capped TTC at the cap)."""
    for ax in fig.axes:
        for line in ax.get_lines():
            y = np.asarray(line.get_ydata(), dtype=float)
            if missed := figure_checks.outside_view(ax, y=y[np.isfinite(y)]):
                raise ValueError(f"sweep figure: {missed[:3]}")
