"""Which configuration made the paper's Table II: each profile (and FLOW's own runs) on the cells no trained
policy touches, the IDM* row and the classical controllers at every penetration, against the paper's values.

A cell holds the paper's value when the paper's mean lies inside the 95 % interval of the profile's mean over its
seeds (:func:`~carl_lib.reporting.intervals.mean_interval`), and lies near it when the profile's mean is within
:data:`NEAR` of the paper's (relative). The profile that holds the most cells (then: the most near) is the
configuration the paper's Table II most likely ran; the RL claims are read first in it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from carl_lib.controllers import classic_controllers
from carl_lib.reporting import intervals
from carl_lib.reporting.tables import LABELS, PAPER_METRICS, paper_table, to_markdown

NEAR = 0.20
"""A cell's mean within 20 % of the paper's counts as near it."""
COLUMNS = ["source", "metric", "n_cells", "paper_inside_interval", "within_20pct", "n_seeds"]


def policy_free_cells() -> list[tuple[str, float]]:
    """The paper's Table II cells that no trained policy touches: IDM*, then each classical controller at each of
    the paper's penetrations (17 rows of four metrics: 68 cells)."""
    paper = paper_table()
    return [(m, float(p)) for m in ("idm", *classic_controllers()) if m in paper for p in paper[m]]


def cell_rows(source: str, seeds: pd.DataFrame) -> list[dict]:
    """Every policy-independent cell of one source's per-seed table (``table2_seeds.csv``'s columns) beside the
    paper's."""
    paper = paper_table()
    rows = []
    for method, pen in policy_free_cells():
        picked = seeds[(seeds.method == method) & np.isclose(seeds.penetration, pen)]
        if picked.empty:
            continue
        for metric in PAPER_METRICS:
            values = intervals.finite(picked[metric].to_numpy(dtype=float))
            ref = float(paper[method][pen][metric][0])
            mean = float(values.mean()) if values.size else float("nan")
            low, high = intervals.mean_interval(values)
            rows.append(
                {
                    "source": source,
                    "method": method,
                    "penetration": pen,
                    "metric": metric,
                    "paper": ref,
                    "mean": mean,
                    "ci_low": low,
                    "ci_high": high,
                    "n_seeds": int(values.size),
                    "paper_inside_interval": bool(low <= ref <= high),
                    "within_20pct": bool(abs(mean - ref) <= NEAR * abs(ref)),
                }
            )
    return rows


def identification(seeds_by_source: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Per source and metric (and "all"): how many policy-independent cells it has, how many hold the paper's value
    inside their interval, how many lie within 20 %."""
    cells = pd.DataFrame([r for source, seeds in seeds_by_source.items() for r in cell_rows(source, seeds)])
    rows = []
    for source in seeds_by_source:
        mine = cells[cells.source == source] if len(cells) else cells
        for metric in [*PAPER_METRICS, "all"]:
            part = mine if metric == "all" else mine[mine.metric == metric]
            rows.append(
                {
                    "source": source,
                    "metric": metric,
                    "n_cells": len(part),
                    "paper_inside_interval": int(part.paper_inside_interval.sum()) if len(part) else 0,
                    "within_20pct": int(part.within_20pct.sum()) if len(part) else 0,
                    "n_seeds": int(part.n_seeds.min()) if len(part) else 0,
                }
            )
    return pd.DataFrame(rows, columns=COLUMNS)


def best_match(frame: pd.DataFrame) -> str | None:
    """The source with every policy-independent cell that holds the most of the paper's values inside its intervals
    (ties: the most within 20 %); None without one."""
    overall = frame[frame.metric == "all"]
    complete = overall[overall.n_cells == overall.n_cells.max()] if len(overall) else overall
    if complete.empty:
        return None
    ranked = complete.sort_values(["paper_inside_interval", "within_20pct"], ascending=False, kind="stable")
    return str(ranked.source.iloc[0])


def markdown(frame: pd.DataFrame) -> str:
    """One row per source: per metric and overall, "inside / within 20 % of n", and the best match named."""
    rows = []
    for source, part in frame.groupby("source", sort=False):
        row = {"source": source, "seeds": str(part.n_seeds.iloc[-1])}
        for r in part.itertuples():
            head = "all" if r.metric == "all" else LABELS[r.metric]
            row[head] = f"{r.paper_inside_interval} / {r.within_20pct} of {r.n_cells}"
        rows.append(row)
    best = best_match(frame)
    note = (
        "\nEach cell: how many of the paper's values lie inside the 95 % interval of the source's mean / how many "
        f"of its means lie within {NEAR * 100:.0f} % of the paper's, of the policy-independent cells it has (IDM* "
        "and the classical controllers at 5-60 %; FLOW's own runs: IDM* only, three seeds).\n"
    )
    if best:
        note += f"\nBest match to the paper's policy-independent rows: **{best}**.\n"
    return to_markdown(pd.DataFrame(rows).fillna("–")) + note
