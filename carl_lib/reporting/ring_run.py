"""Notebook 04's figure: one 100 % human-driven ring under its perturbations, each perturbed vehicle-step a dot."""

from __future__ import annotations

import numpy as np

from carl_lib.reporting import figure_checks, figures

BAND_BIN_S = 1.0
"""The speed band's resolution: over each second the slowest and the fastest vehicle, so that a one-step peak is a
second wide (about 4 px at print size) and every dot lies visibly inside the band."""


def speed_band(t: np.ndarray, speed: np.ndarray, bin_s: float = BAND_BIN_S):
    """(start of each bin, lowest speed in it, highest speed in it) over all vehicles, bins of ``bin_s`` from
    ``t[0]``."""
    index = np.floor((t - t[0]) / bin_s + 1e-9).astype(int)
    starts = np.unique(index)
    low = np.array([speed[index == i].min() for i in starts])
    high = np.array([speed[index == i].max() for i in starts])
    return t[0] + starts * bin_s, low, high


def draw(t, speed, perturbed, gap, window_s: tuple[float, float], close_headway_m: float, bc_model: bool):
    """The ring's speeds over ``t`` (s) as a band (:func:`speed_band`) and its mean, the perturbation window
    shaded, each perturbed vehicle-step (``perturbed``) a dot at its speed, by how its acceleration was chosen (its
    headway ``gap`` above or at most ``close_headway_m``); refuses a dot the band does not visibly hold."""
    fig, ax = figures.figure("double", 2.2)
    ax.axvspan(*window_s, color="gold", alpha=0.15, lw=0, label="perturbation window")
    starts, low, high = speed_band(t, speed)
    edges = np.append(starts, starts[-1] + BAND_BIN_S)
    ax.stairs(
        high,
        edges,
        baseline=low,
        fill=True,
        color="0.85",
        lw=0,
        label=f"range of the {speed.shape[1]} speeds (per second)",
    )
    ax.plot(t, speed.mean(axis=1), lw=0.8, c="k", label="ring mean speed")
    close = perturbed & (gap <= close_headway_m)
    h = close_headway_m
    dots = (
        (perturbed & ~close, "#D55E00", "o", f"perturbed, its intensity sampled (headway > {h:g} m)"),
        (close, "#0072B2", "s", f"perturbed, the BC model's acceleration (headway ≤ {h:g} m)"),
    )
    if not bc_model:
        dots = ((perturbed, "#D55E00", "o", "perturbed, its intensity sampled (no BC model)"),)
    xs, ys = [], []
    for mask, colour, marker, label in dots:
        steps, vehicles = np.nonzero(mask)
        ax.scatter(t[steps], speed[steps, vehicles], s=0.8, c=colour, marker=marker, lw=0, label=label, zorder=3)
        xs.append(t[steps])
        ys.append(speed[steps, vehicles])
    ax.set_xlabel("time (s); each dot one perturbed vehicle at one 0.1 s step")
    ax.set_ylabel("speed (m/s)")
    fig.legend(loc="outside lower center", ncols=2, markerscale=5, frameon=False, fontsize=7)
    px = figure_checks.print_px_per_x(ax, figures.STYLE["savefig.dpi"])
    missed = figure_checks.outside_band(starts, low, high, np.concatenate(xs), np.concatenate(ys), px)
    if missed:
        raise ValueError(f"the speed band does not visibly hold {len(missed)} perturbed points: {missed[:3]}")
    return fig
