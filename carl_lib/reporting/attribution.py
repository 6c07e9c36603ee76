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


def caption(profile: str, towards: str, penetrations, n_seeds: int) -> str:
    """What an attribution measured: its direction, penetrations and seeds."""
    shares = ", ".join(f"{p:.0%}" for p in penetrations)
    return (
        f"From the {profile} profile, each switch set to the {towards} profile's value alone; "
        f"{shares}, {n_seeds} seed{'s' if n_seeds != 1 else ''} a cell"
    )


def export(records: list[dict], folders: list[Path], stem: str = "attribution", title: str = "") -> list[Path]:
    """``<stem>.csv`` (every record), ``<stem>_ranking.md`` and a bar figure of the ranking, into each folder;
    ``title`` (:func:`caption`) heads the Markdown and the figure."""
    from carl_lib.artifacts import write_text_atomic
    from carl_lib.reporting import figures
    from carl_lib.reporting.tables import LABELS, to_markdown, write_frame

    table = ranking(records)
    fig, ax = figures.figure("single", max(2.6, 0.6 + BAR_HEIGHT_IN * len(table)))
    if not table.empty:
        bars = table["mean"].iloc[::-1]
        bars.index = [textwrap.fill(name, WRAP_WIDTH) if len(name) > LABEL_WIDTH else name for name in bars.index]
        bars.plot.barh(ax=ax, color="tab:blue")
    # right-aligned: the switch names take the left of the column, so a centred label would run off its right
    ax.set_xlabel(
        "relative change |switched − base| / their mean,\naveraged over the methods, cells and Table II's metrics",
        loc="right",
    )
    ax.set_ylabel("")  # the bars are named by their switch
    if title:
        ax.set_title(textwrap.fill(title, 60), fontsize=7, loc="right")
    paths = []
    for folder in folders:
        paths += write_frame(pd.DataFrame(records), folder, stem)
        shown = table.rename(columns=LABELS).round(3).reset_index().astype(str)
        heading = f"{title}.\n\n" if title else ""
        paths.append(write_text_atomic(Path(folder) / f"{stem}_ranking.md", heading + to_markdown(shown)))
        paths += figures.save(fig, folder, f"{stem}_ranking")
    return paths
