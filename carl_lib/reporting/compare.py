"""One comparison table: every Table II cell as the paper printed it, as the paper profile and the original profile
reproduce it, and, for the RL rows, with the authors' own policies in both profiles; the claims judged per column.

Made from the two profiles' exported Table II (``figures/table2.csv`` and ``figures/original/table2.csv``) by
``python -m carl_lib compare``, into ``figures/table2_compare.{csv,md,tex}`` and ``figures/claims_compare.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from carl_lib.artifacts import write_text_atomic
from carl_lib.reporting.claims import check_claims
from carl_lib.reporting.tables import LABELS, METHOD_NAMES, METRICS, paper_table, to_markdown

AUTHORS_ROW = {"wu": "wu_authors", "ours": "ours_authors"}
"""The row of the same method with the authors' policies."""
COLUMNS = ("paper", "paper_profile", "original_profile", "authors_paper_profile", "authors_original_profile")
CLAIM_COLUMNS = {
    "paper profile, our policies": ("paper_profile", "ours"),
    "paper profile, the authors' policies": ("paper_profile", "ours_authors"),
    "original profile, our policies": ("original_profile", "ours"),
    "original profile, the authors' policies": ("original_profile", "ours_authors"),
}


CLAIMS_NOTE = (
    "\nVerdicts on the table's numbers alone. Notebook 07 also reads the trajectories and reports a claim that rests"
    " on implausible RVs (hanging back, standing, bumper to bumper) as passing only mechanically.\n"
)


def compare(paper_profile: pd.DataFrame, original_profile: pd.DataFrame) -> pd.DataFrame:
    """One row per method and penetration of the paper's Table II, the mean of each metric in every column."""
    paper = paper_table()
    tables = {
        "paper_profile": paper_profile.set_index(["method", "penetration"]),
        "original_profile": original_profile.set_index(["method", "penetration"]),
    }
    rows = []
    for method, by_pen in paper.items():
        for pen, cells in by_pen.items():
            row = {"method": method, "penetration": float(pen)}
            for metric in METRICS:
                row[f"{metric}_paper"] = cells[metric][0]
                for name, t in tables.items():
                    row[f"{metric}_{name}"] = _mean(t, method, pen, metric)
                    authors = AUTHORS_ROW.get(method)
                    row[f"{metric}_authors_{name}"] = _mean(t, authors, pen, metric) if authors else np.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _mean(table: pd.DataFrame, method: str, pen: float, metric: str) -> float:
    key = (method, float(pen))
    return float(table.loc[key, f"{metric}_mean"]) if key in table.index else np.nan


def claims_by_column(paper_profile: pd.DataFrame, original_profile: pd.DataFrame) -> pd.DataFrame:
    """Whether each paper claim reproduces in each column (our policies or the authors', in either profile):
    "reproduces", "does not", or "not evaluated" (the table lacks the column's rows)."""
    tables = {"paper_profile": paper_profile, "original_profile": original_profile}
    words = {True: "reproduces", False: "does not"}
    out: dict[str, dict[str, str]] = {}
    for column, (profile, row) in CLAIM_COLUMNS.items():
        for c in check_claims(tables[profile], ours=row):
            if c["reproduced"] is None:  # no rows for this column: every claim unevaluated
                continue
            out.setdefault(c["claim"], {})[column] = words[bool(c["reproduced"])]
    frame = pd.DataFrame.from_dict(out, orient="index").reindex(columns=list(CLAIM_COLUMNS))
    return frame.astype(object).fillna("not evaluated").rename_axis("claim")


def _cell(value: float, metric: str) -> str:
    if not np.isfinite(value):
        return "–"
    return f"{value:.0f}" if metric == "throughput_vph" else f"{value:.2f}"


def display(frame: pd.DataFrame) -> pd.DataFrame:
    """Strings, one column per metric and source."""
    heads = {
        "paper": "paper",
        "paper_profile": "paper prof.",
        "original_profile": "original prof.",
        "authors_paper_profile": "authors', paper prof.",
        "authors_original_profile": "authors', original prof.",
    }
    rows = []
    for _, r in frame.iterrows():
        row = {
            "RV%": "0" if r.method == "idm" else f"{round(r.penetration * 100)}",
            "RV type": METHOD_NAMES.get(r.method, r.method),
        }
        for metric in METRICS:
            for column in COLUMNS:
                row[f"{LABELS[metric]} {heads[column]}"] = _cell(r[f"{metric}_{column}"], metric)
        rows.append(row)
    return pd.DataFrame(rows)


def to_latex(frame: pd.DataFrame) -> str:
    """booktabs: per metric, the paper's value, the paper profile, the original profile, the authors' policies."""
    sub = r"P & pp & op & ap & ao"
    lines = [
        r"\begin{tabular}{ll" + "ccccc" * len(METRICS) + "}",
        r"\toprule",
        "& & " + " & ".join(rf"\multicolumn{{5}}{{c}}{{{LABELS[m]}}}" for m in METRICS) + r" \\",
        "RV\\% & RV type & " + " & ".join([sub] * len(METRICS)) + r" \\",
        r"\midrule",
    ]
    for _, r in frame.iterrows():
        pct = "0" if r.method == "idm" else f"{round(r.penetration * 100)}"
        cells = [_cell(r[f"{m}_{c}"], m).replace("–", "--") for m in METRICS for c in COLUMNS]
        lines.append(f"{pct} & {METHOD_NAMES.get(r.method, r.method)} & " + " & ".join(cells) + r" \\")
    lines += [
        r"\bottomrule",
        r"\end{tabular}",
        "% P paper, pp paper profile, op original profile, ap / ao the authors' policies in them",
        "",
    ]
    return "\n".join(lines)


def export(paper_profile: pd.DataFrame, original_profile: pd.DataFrame, folder: Path) -> list[Path]:
    frame = compare(paper_profile, original_profile)
    claims = claims_by_column(paper_profile, original_profile)
    folder = Path(folder)
    return [
        write_text_atomic(folder / "table2_compare.csv", frame.to_csv(index=False, float_format="%.6g")),
        write_text_atomic(folder / "table2_compare.md", to_markdown(display(frame))),
        write_text_atomic(folder / "table2_compare.tex", to_latex(frame)),
        write_text_atomic(folder / "claims_compare.md", to_markdown(claims.reset_index()) + CLAIMS_NOTE),
    ]
