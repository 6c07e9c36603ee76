"""The attribution's records (:mod:`carl_lib.stages.attribution`) ranked, tabulated and drawn."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd


def change(base, moved):
    """|moved - base| over the mean of their magnitudes, in [0, 2] (0 when both are 0): unlike the shift relative
    to ``base`` it stays bounded when a metric starts near zero (a DRAC of 0.001 m/s² that becomes 1 is a change
    of 2, not of 100,000 %), so that one such cell cannot rank a switch."""
    base, moved = np.asarray(base, dtype=float), np.asarray(moved, dtype=float)
    scale = (np.abs(base) + np.abs(moved)) / 2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(scale > 0, np.abs(moved - base) / scale, 0.0)


def ranking(records: list[dict]) -> pd.DataFrame:
    """Switches ranked by the mean bounded relative change (:func:`change`) they cause, per metric."""
    frame = pd.DataFrame(records)
    if frame.empty:
        return frame
    frame["change"] = change(frame["base"], frame["switched"])
    table = frame.pivot_table(index="switch", columns="metric", values="change", aggfunc="mean")
    return table.assign(mean=table.mean(axis=1)).sort_values("mean", ascending=False)


LABEL_WIDTH, WRAP_WIDTH = 28, 25
"""Switch names longer than ``LABEL_WIDTH`` characters wrap at ``WRAP_WIDTH``, so that the bars and the axis label
keep their width in one column."""
BAR_HEIGHT_IN = 0.24
"""Figure height per switch beyond the smallest figure (2.6 in), so that wrapped names do not overlap."""


RANKING_NOTE = (
    "Each metric's column: the mean over the methods the switch moves of |switched − base| / the mean of their "
    "magnitudes (0: unmoved, 2: one of them 0); `mean`: over the metrics. The figure shows each method's change "
    "signed.\n\n"
)


def caption(profile: str, towards: str, penetrations, n_seeds: int) -> str:
    """What an attribution measured: its direction, penetrations and seeds."""
    shares = ", ".join(f"{100 * p:g} %" for p in penetrations)
    return (
        f"From the {profile} profile, each switch set to the {towards} profile's value alone; "
        f"{shares} penetration, {n_seeds} seed{'s' if n_seeds != 1 else ''} a cell"
    )


def switch_key(base, other, switches) -> pd.DataFrame:
    """What each switch sets: one row per setting, its value in ``base`` (the profile the attribution starts from)
    and in ``other`` (the one it switches towards); only the settings where the two differ."""
    mine, theirs = base.to_dict(), other.to_dict()
    rows = [
        {"switch": name, "setting": f"{section}.{key}", "from": mine[section][key], "to": theirs[section][key]}
        for name, switch in switches.items()
        for section, keys in switch.keys.items()
        for key in keys
        if mine[section][key] != theirs[section][key]
    ]
    return pd.DataFrame(rows, columns=["switch", "setting", "from", "to"])


def export(
    records: list[dict],
    folders: list[Path],
    stem: str = "attribution",
    title: str = "",
    key: pd.DataFrame | None = None,
) -> list[Path]:
    """``<stem>.csv`` (every record), ``<stem>_ranking.md`` and a bar figure of the ranking, into each folder;
    ``title`` (:func:`caption`) heads the Markdown and the figure; ``key`` (:func:`switch_key`), what each switch
    sets, follows the ranking in the Markdown."""
    from carl_lib.artifacts import write_text_atomic
    from carl_lib.reporting import figures
    from carl_lib.reporting.tables import LABELS, to_markdown, write_frame

    table = ranking(records)
    fig, ax = figures.figure("single", max(2.8, 1.0 + BAR_HEIGHT_IN * len(table)))
    if not table.empty:
        order = list(table.index[::-1])  # the largest on top
        ax.barh(range(len(order)), table["mean"].loc[order], color="0.8", height=0.7, label="mean |change|")
        # each method's change in each metric, signed (left: fell, right: rose), one marker and hue per metric
        cells = pd.DataFrame(records)
        cells["signed"] = np.sign(cells["switched"] - cells["base"]) * change(cells["base"], cells["switched"])
        for k, (metric, marker) in enumerate(zip(dict.fromkeys(cells.metric), "o^sD")):
            of = cells[cells.metric == metric]
            rows = np.array([order.index(name) for name in of.switch]) + (k - 1.5) * 0.14  # apart by metric
            ax.scatter(
                of.signed, rows, s=5, marker=marker, color=f"C{k}", lw=0, zorder=3, label=LABELS.get(metric, metric)
            )
        ax.axvline(0, color="k", lw=0.6)
        names = [textwrap.fill(name, WRAP_WIDTH) if len(name) > LABEL_WIDTH else name for name in order]
        ax.set_yticks(range(len(order)), names)
        ax.set_xlim(-2.05, 2.05)
        fig.legend(loc="outside lower center", ncols=3, fontsize=7, frameon=False, markerscale=1.6)
    # right-aligned: the switch names take the left of the column, so a centred label would run off its right
    ax.set_xlabel(
        "change (switched − base) / mean of their magnitudes\n(−2 to 2); a marker: one method's metric",
        loc="right",
    )
    if title:
        heading = title + (f"; what each switch sets: {stem}_ranking.md" if key is not None else "")
        ax.set_title(textwrap.fill(heading, 60), fontsize=7, loc="right")
    shown = table.rename(columns=LABELS).round(3).reset_index().astype(str)
    text = (f"{title}.\n\n" if title else "") + RANKING_NOTE + to_markdown(shown)
    if key is not None:  # the switches this attribution ran (a short profile skips some)
        text += "\nWhat each switch sets (from: this profile; to: the one switched towards):\n\n"
        text += to_markdown(key[key.switch.isin(table.index)].astype(str))
    paths = []
    for folder in folders:
        paths += write_frame(pd.DataFrame(records), folder, stem)
        paths.append(write_text_atomic(Path(folder) / f"{stem}_ranking.md", text))
        paths += figures.save(fig, folder, f"{stem}_ranking")
    return paths
