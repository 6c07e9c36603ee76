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
"""Switch names longer than ``LABEL_WIDTH`` characters wrap at ``WRAP_WIDTH``, so that the markers keep their width
in one column."""
LINE_IN = 0.1
"""Figure height per line of the switches' names: a two-line name takes two, so that no two names overlap."""
LINEAR_WITHIN_PCT = 10.0
"""The change axis is linear within ± this many per cent, logarithmic beyond: a +528 % and a -3 % both show."""
METRIC_STYLE = (("o", "#0072B2"), ("^", "#E69F00"), ("s", "#009E73"), ("D", "#D55E00"))
"""Each metric's marker and colour (Okabe and Ito's hues), in the records' metric order."""


def _decade_ticks(low: float, high: float, most_per_side: int = 3) -> list[float]:
    """The powers of ten from the linear region out, each side within [low, high] (0 is the line drawn there); every
    other one when a side would hold more than ``most_per_side`` (the ticks of a narrow column)."""
    ticks = []
    for sign, edge in ((-1, -low), (1, high)):
        decades = [10.0**k for k in range(1, 12) if LINEAR_WITHIN_PCT <= 10.0**k <= edge]
        step = 1 if len(decades) <= most_per_side else 2
        ticks += [sign * d for d in decades[::step]]
    return sorted(ticks)


def _decade_label(x: float) -> str:
    if x == 0:
        return "0"
    k = int(round(np.log10(abs(x))))
    return f"{'+' if x > 0 else '−'}{abs(x):.0f}" if k <= 2 else f"${'+' if x > 0 else '-'}10^{{{k}}}$"


def draw_ranking(records: list[dict]):
    """The switches ranked (the largest :func:`ranking` mean on top, its value at the right), each method's change
    of each metric relative to the unswitched row, signed, on an axis that holds every one of them."""
    from carl_lib.evaluation.metric_registry import MetricField
    from carl_lib.reporting import figure_checks, figures

    table = ranking(records)
    names = [textwrap.fill(n, WRAP_WIDTH) if len(n) > LABEL_WIDTH else n for n in table.index]
    lines = [name.count("\n") + 1 for name in names]
    fig, ax = figures.figure("single", 1.2 + LINE_IN * (sum(lines) + len(lines)))
    if table.empty:
        return fig
    rows = -np.cumsum([0.0, *[(a + b) / 2 + 1 for a, b in zip(lines, lines[1:])]])  # top down, apart by their lines
    at = dict(zip(table.index, rows))
    cells = pd.DataFrame(records)
    cells["pct"] = 100 * cells["shift"]
    labels = MetricField("label")
    for k, (metric, (marker, colour)) in enumerate(zip(dict.fromkeys(cells.metric), METRIC_STYLE)):
        of = cells[(cells.metric == metric) & np.isfinite(cells.pct)]
        y = np.array([at[name] for name in of.switch]) + (k - 1.5) * 0.16  # apart by metric
        ax.scatter(of.pct, y, s=6, marker=marker, color=colour, lw=0, zorder=3, label=labels.get(metric, metric))
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xscale("symlog", linthresh=LINEAR_WITHIN_PCT, linscale=0.4)  # the decades the room
    shown = cells.pct[np.isfinite(cells.pct)]
    low = shown.min() * 1.3 if shown.min() < -100 else max(shown.min() * 1.3, -110)  # a fall stops at -100 %
    ax.set_xlim(min(-LINEAR_WITHIN_PCT, low), max(LINEAR_WITHIN_PCT, shown.max() * 1.3))
    ax.set_xticks(_decade_ticks(*ax.get_xlim()))
    ax.xaxis.set_major_formatter(lambda x, _: _decade_label(x))
    ax.minorticks_off()
    ax.set_yticks(rows, names)
    ax.set_ylim(rows[-1] - 1, rows[0] + 1)
    for name, y in at.items():
        ax.annotate(
            f"{table.loc[name, 'mean']:.2f}",
            (1, y),
            xycoords=("axes fraction", "data"),
            xytext=(3, 0),
            textcoords="offset points",
            va="center",
            fontsize=7,
            color="0.3",
        )
    ax.annotate(
        "rank", (1, 1), xycoords="axes fraction", xytext=(3, 2), textcoords="offset points", fontsize=7, color="0.3"
    )
    ax.set_xlabel("change of the metric's mean, switched vs base (%)", loc="right")
    fig.legend(loc="outside lower center", ncols=4, fontsize=7, frameon=False, markerscale=1.6)
    if missed := figure_checks.outside_view(ax, x=shown):
        raise ValueError(f"attribution figure: changes beyond its axis: {missed[:3]}")
    return fig


RANKING_NOTE = (
    "Each metric's column: the mean over the methods the switch moves of |switched − base| / the mean of their "
    "magnitudes (0: unmoved, 2: one of them 0); `mean`: over the metrics, the ranking. The figure shows each "
    "method's change of each metric's mean relative to the unswitched one (`shift` in the CSV), signed, on an axis "
    "linear within ±10 % and logarithmic beyond, and each switch's `mean` at the right.\n\n"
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
    """``<stem>.csv`` (every record), ``<stem>_ranking.md`` and the ranking's figure (:func:`draw_ranking`) into
    each folder; ``title`` (:func:`caption`) heads the Markdown; ``key`` (:func:`switch_key`), what each switch sets,
    follows the ranking in the Markdown."""
    from carl_lib.artifacts import write_text_atomic
    from carl_lib.reporting import figures
    from carl_lib.reporting.tables import LABELS, to_markdown, write_frame

    table = ranking(records)
    fig = draw_ranking(records)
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
