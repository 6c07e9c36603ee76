"""One comparison table: every Table II cell as the paper printed it, as the profiles reproduce it (paper,
original and ``original_head``, the last of these beside the same metrics on FLOW's own runs of it where they
exist), and, for the RL rows, with the authors' own policies in each profile; the claims judged per column.

Made from the profiles' exported Table II (``figures/table2.csv``, ``figures/<profile>/table2.csv``) and FLOW's
Table II rows (:mod:`carl_lib.reporting.flow_reference`) by ``python -m carl_lib compare``, into
``figures/table2_compare.{csv,md,tex}`` and ``figures/claims_compare.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from carl_lib.artifacts import write_text_atomic
from carl_lib.evaluation.metric_registry import get_metric
from carl_lib.reporting.claims import check_claims, judge
from carl_lib.reporting.tables import (
    CSV_FLOAT_FORMAT,
    LABELS,
    METHOD_NAMES,
    METRICS,
    flagged,
    paper_table,
    rounded,
    to_markdown,
)

AUTHORS_ROW = {"wu": "wu_authors", "ours": "ours_authors"}
"""The row of the same method with the authors' policies."""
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
            for metric in METRICS:
                row[f"{metric}_paper"] = cells[metric][0]
                for name, t in indexed.items():
                    row[f"{metric}_{name}_profile"] = _mean(t, method, pen, metric)
                row[f"{metric}_{FLOW}"] = _mean(flow_indexed, method, pen, metric) if flow is not None else np.nan
                for name, t in indexed.items():
                    authors = AUTHORS_ROW.get(method)
                    row[f"{metric}_authors_{name}_profile"] = _mean(t, authors, pen, metric) if authors else np.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _mean(table: pd.DataFrame, method: str, pen: float, metric: str) -> float:
    key = (method, float(pen))
    column = f"{metric}_mean"
    return float(table.loc[key, column]) if key in table.index and column in table.columns else np.nan


CLAIMS_NOTE = (
    "\nEach verdict on the profile's Table II: *reproduces*; *reproduces only on implausible driving* (it rests on RVs"
    " the profile's notebook 07 flagged: hanging back beyond the sensing zone, nearly standing, bumper to bumper);"
    ' *overshoots* (an "up to" claim far beyond its number, e.g. DRAC down by 100 % on a stalled ring); *falls'
    " short*.\n"
)


def claim_columns(profiles) -> dict[str, tuple[str, str]]:
    """Claims' column -> (profile, the row of "Ours"): our policies and the authors' in each profile."""
    out = {}
    for name in profiles:
        out[f"{name} profile, our policies"] = (name, "ours")
        out[f"{name} profile, the authors' policies"] = (name, "ours_authors")
    return out


def claims_by_column(tables: dict[str, pd.DataFrame], flags: dict[str, dict] | None = None) -> pd.DataFrame:
    """Each paper claim's verdict in each column (our policies or the authors', in each profile), with its reason
    (:func:`carl_lib.reporting.claims.check_claims`, :func:`~carl_lib.reporting.claims.judge` on the profile's
    ``flags``), or "not evaluated" (the table lacks the column's rows)."""
    out: dict[str, dict[str, str]] = {}
    heads = claim_columns(tables)
    for column, (profile, row) in heads.items():
        for c in judge(check_claims(tables[profile], ours=row), (flags or {}).get(profile, {})):
            if c["reproduced"] is None:  # no rows for this column: every claim unevaluated
                continue
            out.setdefault(c["claim"], {})[column] = c["reason"]
    frame = pd.DataFrame.from_dict(out, orient="index").reindex(columns=list(heads))
    return frame.astype(object).fillna("not evaluated").rename_axis("claim")


def _cell(value: float, metric: str) -> str:
    if not np.isfinite(value):
        return "–"
    return rounded(value, get_metric(metric).decimals)  # the rule of table2.md, whose means these are


def _profiles(frame: pd.DataFrame) -> list[str]:
    """The profiles of a :func:`compare` frame, in its column order."""
    metric = METRICS[0]
    prefix, suffix = f"{metric}_", "_profile"
    return [
        c[len(prefix) : -len(suffix)]
        for c in frame.columns
        if c.startswith(prefix) and c.endswith(suffix) and not c.startswith(f"{prefix}authors_")
    ]


def _flag_of(column: str, method: str, penetration: float, flags: dict[str, dict]) -> str:
    """A dagger when the column's rows drove implausibly in its profile (notebook 07's flags)."""
    for name, profile_flags in flags.items():
        if column == f"{name}_profile" and flagged(profile_flags, method, penetration):
            return " †"
        authors = AUTHORS_ROW.get(method)
        if authors and column == f"authors_{name}_profile" and flagged(profile_flags, authors, penetration):
            return " †"
    return ""


FLAGS_NOTE = (
    "\n† RVs that drove implausibly in that profile (beyond the sensing zone, near standstill or bumper to bumper).\n"
)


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
        for metric in METRICS:
            for column, head in heads:
                cell = _cell(r[f"{metric}_{column}"], metric)
                mark = _flag_of(column, r.method, r.penetration, flags or {}) if cell != "–" else ""
                row[f"{LABELS[metric]} {head}"] = cell + mark
        rows.append(row)
    return pd.DataFrame(rows)


SHORT = {"paper": "pp", "original": "op", "original_head": "oh"}
"""Column keys of the LaTeX table, per profile."""


def to_latex(frame: pd.DataFrame) -> str:
    """booktabs: per metric, the paper's value, each profile, FLOW, the authors' policies in each profile."""
    profiles = _profiles(frame)
    keys = ["P"] + [SHORT.get(p, p) for p in profiles] + ["F"] + ["a" + SHORT.get(p, p) for p in profiles]
    heads = columns(profiles)
    n = len(heads)
    lines = [
        r"\begin{tabular}{ll" + "c" * n * len(METRICS) + "}",
        r"\toprule",
        "& & " + " & ".join(rf"\multicolumn{{{n}}}{{c}}{{{LABELS[m]}}}" for m in METRICS) + r" \\",
        "RV\\% & RV type & " + " & ".join([" & ".join(keys)] * len(METRICS)) + r" \\",
        r"\midrule",
    ]
    for _, r in frame.iterrows():
        pct = "0" if r.method == "idm" else f"{round(r.penetration * 100)}"
        cells = [_cell(r[f"{m}_{c}"], m).replace("–", "--") for m in METRICS for c, _ in heads]
        lines.append(f"{pct} & {METHOD_NAMES.get(r.method, r.method)} & " + " & ".join(cells) + r" \\")
    legend = ", ".join(f"{k} {h}" for k, (_, h) in zip(keys, heads))
    lines += [r"\bottomrule", r"\end{tabular}", f"% {legend}", ""]
    return "\n".join(lines)


def export(
    tables: dict[str, pd.DataFrame],
    folder: Path,
    flow: pd.DataFrame | None = None,
    flags: dict[str, dict] | None = None,
) -> list[Path]:
    """``table2_compare.{csv,md,tex}`` and ``claims_compare.md`` into ``folder``; ``flags``: each profile's
    implausible rows (its ``table2_flags.csv``), which mark the Markdown's cells and decide the claims' verdicts."""
    frame = compare(tables, flow)
    claims = claims_by_column(tables, flags)
    folder = Path(folder)
    marked = any(flags.values()) if flags else False
    return [
        write_text_atomic(folder / "table2_compare.csv", frame.to_csv(index=False, float_format=CSV_FLOAT_FORMAT)),
        write_text_atomic(
            folder / "table2_compare.md", to_markdown(display(frame, flags)) + (FLAGS_NOTE if marked else "")
        ),
        write_text_atomic(folder / "table2_compare.tex", to_latex(frame)),
        write_text_atomic(folder / "claims_compare.md", to_markdown(claims.reset_index()) + CLAIMS_NOTE),
    ]
