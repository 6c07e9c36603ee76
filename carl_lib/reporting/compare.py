"""One comparison table: every Table II cell as the paper printed it, as the profiles reproduce it (paper,
original and ``original_head``, the last of these beside the same metrics on FLOW's own runs of it where they
exist), and, for the RL rows, with the authors' own policies in each profile; the claims judged per column.

Made from the profiles' exported Table II (``figures/table2.csv``, ``figures/<profile>/table2.csv``), their
per-seed results (``table2_seeds.csv`` beside each) and FLOW's Table II rows (:mod:`carl_lib.reporting.flow_reference`)
by ``python -m carl_lib compare``, into ``figures/table2_compare.{csv,md,tex}``, ``figures/claims.{csv,md}`` (every
claim judged with its interval and rule, :mod:`carl_lib.reporting.claims`) and
``figures/table2_identification.{csv,md}`` (which profile matches the paper's policy-independent rows best,
:mod:`carl_lib.reporting.identification`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from carl_lib.artifacts import write_text_atomic
from carl_lib.evaluation.methods import authors_row
from carl_lib.evaluation.metric_registry import get_metric
from carl_lib.reporting import identification
from carl_lib.reporting.claims import claims_frame
from carl_lib.reporting.claims_table import claims_markdown
from carl_lib.reporting.tables import (
    CSV_FLOAT_FORMAT,
    FLAG_NOTE,
    LABELS,
    METHOD_NAMES,
    PAPER_METRICS,
    flagged,
    paper_table,
    rounded,
    to_markdown,
)

PROFILES = {"paper": "paper prof.", "original": "original prof.", "original_head": "orig. head prof."}
"""The profiles compared, by their column heads."""
FLOW = "flow"
"""The column of FLOW's own runs (of ``original_head``'s set-up)."""


def columns(profiles) -> list[tuple[str, str]]:
    """(column, head) in table order: the paper, each profile, FLOW, the authors' policies in each profile."""
    out = [("paper", "paper")]
    out += [(f"{name}_profile", PROFILES.get(name, name)) for name in profiles]
    out += [(FLOW, "FLOW")]
    out += [(f"authors_{name}_profile", f"authors', {PROFILES.get(name, name)}") for name in profiles]
    return out


def compare(tables: dict[str, pd.DataFrame], flow: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per method and penetration of the paper's Table II, the mean of each metric in every column:
    ``tables`` maps a profile to its exported Table II, ``flow`` holds FLOW's rows (NaN where it has none)."""
    paper = paper_table()
    indexed = {name: t.set_index(["method", "penetration"]) for name, t in tables.items()}
    flow_indexed = flow.set_index(["method", "penetration"]) if flow is not None else None
    rows = []
    for method, by_pen in paper.items():
        for pen, cells in by_pen.items():
            row = {"method": method, "penetration": float(pen)}
            for metric in PAPER_METRICS:
                row[f"{metric}_paper"] = cells[metric][0]
                for name, t in indexed.items():
                    row[f"{metric}_{name}_profile"] = _mean(t, method, pen, metric)
                row[f"{metric}_{FLOW}"] = _mean(flow_indexed, method, pen, metric) if flow is not None else np.nan
                for name, t in indexed.items():
                    authors = authors_row(method)
                    row[f"{metric}_authors_{name}_profile"] = _mean(t, authors, pen, metric) if authors else np.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _mean(table: pd.DataFrame, method: str, pen: float, metric: str) -> float:
    key = (method, float(pen))
    column = f"{metric}_mean"
    return float(table.loc[key, column]) if key in table.index and column in table.columns else np.nan


def _cell(value: float, metric: str) -> str:
    if not np.isfinite(value):
        return "–"
    return rounded(value, get_metric(metric).decimals)  # the rule of table2.md, whose means these are


def _profiles(frame: pd.DataFrame) -> list[str]:
    """The profiles of a :func:`compare` frame, in its column order."""
    metric = PAPER_METRICS[0]
    prefix, suffix = f"{metric}_", "_profile"
    return [
        c[len(prefix) : -len(suffix)]
        for c in frame.columns
        if c.startswith(prefix) and c.endswith(suffix) and not c.startswith(f"{prefix}authors_")
    ]


def _flag_of(column: str, method: str, penetration: float, flags: dict[str, dict], metric: str) -> str:
    """A dagger when the column's cell rests on RVs that drove implausibly in its profile (notebook 07's flags; a
    merged "Ours" cell: the RV whose column it is)."""
    for name, profile_flags in flags.items():
        if column == f"{name}_profile" and flagged(profile_flags, method, penetration, metric):
            return " †"
        authors = authors_row(method)
        if authors and column == f"authors_{name}_profile" and flagged(profile_flags, authors, penetration, metric):
            return " †"
    return ""


FLAGS_NOTE = f"\n† In that profile: {FLAG_NOTE}\n"


def display(frame: pd.DataFrame, flags: dict[str, dict] | None = None) -> pd.DataFrame:
    """Strings, one column per metric and source; a cell whose RVs drove implausibly in its profile (``flags``,
    per profile) carries a dagger."""
    heads = columns(_profiles(frame))
    rows = []
    for _, r in frame.iterrows():
        row = {
            "RV%": "0" if r.method == "idm" else f"{round(r.penetration * 100)}",
            "RV type": METHOD_NAMES.get(r.method, r.method),
        }
        for metric in PAPER_METRICS:
            for column, head in heads:
                cell = _cell(r[f"{metric}_{column}"], metric)
                mark = _flag_of(column, r.method, r.penetration, flags or {}, metric) if cell != "–" else ""
                row[f"{LABELS[metric]} {head}"] = cell + mark
        rows.append(row)
    return pd.DataFrame(rows)


def _latex_mark(row, metric: str, column: str, flags: dict[str, dict]) -> str:
    """$^\\dagger$ on a value that rests on implausible driving in its profile."""
    finite = np.isfinite(row[f"{metric}_{column}"])
    return r"$^\dagger$" if finite and _flag_of(column, row.method, row.penetration, flags, metric) else ""


SHORT = {"paper": "pp", "original": "op", "original_head": "oh"}
"""Column keys of the LaTeX table, per profile."""


def to_latex(frame: pd.DataFrame, flags: dict[str, dict] | None = None) -> str:
    """booktabs: per metric, the paper's value, each profile, FLOW, the authors' policies in each profile; a cell
    resting on implausible driving in its profile (``flags``) carries $^\\dagger$."""
    profiles = _profiles(frame)
    keys = ["P"] + [SHORT.get(p, p) for p in profiles] + ["F"] + ["a" + SHORT.get(p, p) for p in profiles]
    heads = columns(profiles)
    n = len(heads)
    lines = [
        r"\begin{tabular}{ll" + "c" * n * len(PAPER_METRICS) + "}",
        r"\toprule",
        "& & " + " & ".join(rf"\multicolumn{{{n}}}{{c}}{{{LABELS[m]}}}" for m in PAPER_METRICS) + r" \\",
        "RV\\% & RV type & " + " & ".join([" & ".join(keys)] * len(PAPER_METRICS)) + r" \\",
        r"\midrule",
    ]
    for _, r in frame.iterrows():
        pct = "0" if r.method == "idm" else f"{round(r.penetration * 100)}"
        cells = [
            _cell(r[f"{m}_{c}"], m).replace("–", "--") + _latex_mark(r, m, c, flags or {})
            for m in PAPER_METRICS
            for c, _ in heads
        ]
        lines.append(f"{pct} & {METHOD_NAMES.get(r.method, r.method)} & " + " & ".join(cells) + r" \\")
    legend = ", ".join(f"{k} {h}" for k, (_, h) in zip(keys, heads))
    lines += [r"\bottomrule", r"\end{tabular}", f"% {legend}"]
    if flags and any(flags.values()):
        lines.append(f"% $^\\dagger$ in that profile: {FLAG_NOTE}")
    lines.append("")
    return "\n".join(lines)


def export(
    tables: dict[str, pd.DataFrame],
    folder: Path,
    flow: pd.DataFrame | None = None,
    flags: dict[str, dict] | None = None,
    seeds: dict[str, pd.DataFrame] | None = None,
    flow_seeds: pd.DataFrame | None = None,
) -> list[Path]:
    """``table2_compare.{csv,md,tex}`` into ``folder``; ``flags``: each profile's implausible rows (its
    ``table2_flags.csv``), which mark the cells; with ``seeds`` (each profile's ``table2_seeds.csv``) also
    ``claims.{csv,md}`` and ``table2_identification.{csv,md}`` (with FLOW's IDM* runs, ``flow_seeds``)."""
    frame = compare(tables, flow)
    folder = Path(folder)
    marked = any(flags.values()) if flags else False
    paths = [
        write_text_atomic(folder / "table2_compare.csv", frame.to_csv(index=False, float_format=CSV_FLOAT_FORMAT)),
        write_text_atomic(
            folder / "table2_compare.md", to_markdown(display(frame, flags)) + (FLAGS_NOTE if marked else "")
        ),
        write_text_atomic(folder / "table2_compare.tex", to_latex(frame, flags)),
    ]
    if not seeds:
        return paths
    found = identification.identification({**seeds, **({"flow": flow_seeds} if flow_seeds is not None else {})})
    best = identification.best_match(found)
    order = [best, *[p for p in seeds if p != best]] if best in seeds else list(seeds)
    claims = claims_frame({p: (seeds[p], (flags or {}).get(p, {})) for p in order})
    paths += [
        write_text_atomic(folder / "claims.csv", claims.to_csv(index=False, float_format=CSV_FLOAT_FORMAT)),
        write_text_atomic(folder / "claims.md", claims_markdown(claims, best)),
        write_text_atomic(
            folder / "table2_identification.csv", found.to_csv(index=False, float_format=CSV_FLOAT_FORMAT)
        ),
        write_text_atomic(folder / "table2_identification.md", identification.markdown(found)),
    ]
    return paths
