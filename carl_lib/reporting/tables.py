"""Table II: rollout metrics aggregated per method and penetration, beside the paper's numbers.

Exports CSV, Markdown and LaTeX (booktabs) with byte-stable formatting.
"""

from __future__ import annotations

from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from carl_lib.artifacts import write_text_atomic
from carl_lib.config import PARAMS_DIR
from carl_lib.evaluation.methods import LiveMapping, merged_rows, paper_row, row_label, row_order
from carl_lib.evaluation.metric_registry import MetricField, get_metric, table_metrics
from carl_lib.evaluation.metrics import summarise
from carl_lib.reporting.intervals import mean_interval

PAPER_METRICS = ("ttc_s", "drac_mps2", "fuel_economy_mpg", "throughput_vph")
"""The paper's Table II metrics: what its numbers compare with. Table II itself has a column group for every
registered metric with a group (:func:`~carl_lib.evaluation.metric_registry.table_metrics`)."""
LABELS = MetricField("label")
UNITS = MetricField("unit")
METHOD_NAMES = LiveMapping(lambda: {row: row_label(row) for row in row_order()})
"""Every Table II row's name, in the table's order (:func:`~carl_lib.evaluation.methods.row_order`): the
registered methods' labels and the merged rows', read from the registries at each use."""
MERGED = LiveMapping(merged_rows)
"""Rows that merge two methods as the paper's "Ours" row does, with their members: TTC and DRAC of the first (the
safety RV), FE and throughput of the second (:func:`~carl_lib.evaluation.methods.merged_rows`)."""


def columns() -> list[str]:
    """Table II's metrics by name, in column order (the registry's, read when a table is made)."""
    return [metric.name for metric in table_metrics()]


def safety_metrics() -> list[str]:
    """The metrics the merged "Ours" rows take from the safety RV: Table II's "Safety" group."""
    return [metric.name for metric in table_metrics() if metric.group == "Safety"]


def paper_results() -> dict:
    """Everything in ``params/paper_results.yaml``."""
    return yaml.safe_load((PARAMS_DIR / "paper_results.yaml").read_text())


def paper_table() -> dict:
    """The paper's Table II: {method: {penetration: {metric: [mean, std]}}}."""
    return paper_results()["table2"]


SEED_COLUMNS = ["method", "penetration", "seed"]
"""The keys of ``table2_seeds.csv``; after them every registered Table II metric, then what the driving checks
read (:data:`PLAUSIBILITY_COLUMNS`)."""
PLAUSIBILITY_COLUMNS = ["mean_speed_mps", "collisions", "median_gap_m", "median_time_headway_s"]


def seed_table(results: list[dict], headways: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per method, penetration and seed: the Table II metrics of each rollout and the quantities the
    plausibility flags read (the ring's mean speed; the RVs' median gap and time headway, ``headways`` of
    :func:`~carl_lib.evaluation.driving_checks.rv_headways` by seed, NaN without RVs). Table II's means are its
    means."""
    frame = pd.DataFrame(results)
    out = frame[SEED_COLUMNS + columns() + PLAUSIBILITY_COLUMNS[:2]].copy()
    out["penetration"] = out.penetration.astype(float)
    if headways is not None and len(headways):
        keyed = headways.reset_index()
        keyed["penetration"] = keyed.penetration.astype(float)
        out = out.merge(keyed, on=SEED_COLUMNS, how="left")
    else:
        out["median_gap_m"] = out["median_time_headway_s"] = np.nan
    return out.reindex(columns=SEED_COLUMNS + columns() + PLAUSIBILITY_COLUMNS).reset_index(drop=True)


def aggregate(results: list[dict]) -> pd.DataFrame:
    """One row per (method, penetration): mean, std and 95 % interval of the mean over rollouts of each metric
    (:func:`~carl_lib.reporting.intervals.mean_interval`), and the rollout count."""
    rows = []
    frame = pd.DataFrame(results)
    for (method, pen), group in frame.groupby(["method", "penetration"], sort=False):
        row = {"method": method, "penetration": float(pen), "n_rollouts": len(group)}
        for metric in columns():
            mean, std, n = summarise(list(group[metric]))
            row[f"{metric}_mean"], row[f"{metric}_std"] = mean, std
            row[f"{metric}_ci_low"], row[f"{metric}_ci_high"] = mean_interval(list(group[metric]))
            row[f"{metric}_n_finite"] = n
        row["collisions"] = int(group["collisions"].sum())
        rows.append(row)
    return pd.DataFrame(rows)


def merge_ours(table: pd.DataFrame) -> pd.DataFrame:
    """Add the paper's "Ours" rows (and the same of the authors' policies, :data:`MERGED`): TTC and DRAC of the
    safety RV, fuel economy and throughput of the efficiency RV (the paper's table merges the two controllers the
    same way); rows sorted as the paper's table."""
    rows = []
    for merged, (safety_method, efficiency_method) in MERGED.items():
        rows += _merged_rows(table, merged, safety_method, efficiency_method)
    out = pd.concat([table, pd.DataFrame(rows)], ignore_index=True) if rows else table.copy()
    order = list(METHOD_NAMES)
    out["_order"] = out.method.map({m: i for i, m in enumerate(order)}).fillna(len(order))
    return out.sort_values(["penetration", "_order"], kind="stable").drop(columns="_order").reset_index(drop=True)


def _merged_rows(table: pd.DataFrame, merged: str, safety_method: str, efficiency_method: str) -> list[dict]:
    safety = table[table.method == safety_method].set_index("penetration")
    efficiency = table[table.method == efficiency_method].set_index("penetration")
    rows = []
    for pen in sorted(set(safety.index) & set(efficiency.index)):
        row = efficiency.loc[pen].to_dict()
        for metric in safety_metrics():
            for suffix in ("_mean", "_std", "_ci_low", "_ci_high", "_n_finite"):
                if metric + suffix in safety.columns:
                    row[metric + suffix] = safety.loc[pen, metric + suffix]
        row.update(
            method=merged,
            penetration=pen,
            n_rollouts=int(min(safety.loc[pen, "n_rollouts"], row["n_rollouts"])),
            collisions=int(safety.loc[pen, "collisions"] + row["collisions"]),
        )
        rows.append(row)
    return rows


def with_paper(table: pd.DataFrame, paper: dict | None = None) -> pd.DataFrame:
    """Add the paper's mean and the relative difference (ours - paper) / paper of each metric."""
    paper = paper_table() if paper is None else paper
    out = table.copy()
    for metric in columns():
        ref = [
            paper.get(paper_row(m), {}).get(p, {}).get(metric, [np.nan])[0] for m, p in zip(out.method, out.penetration)
        ]
        out[f"{metric}_paper"] = ref
        out[f"{metric}_rel_diff"] = (out[f"{metric}_mean"] - out[f"{metric}_paper"]) / out[f"{metric}_paper"]
    return out


CSV_FLOAT_FORMAT = "%.6g"
"""How the tables' CSV files write a number: six significant digits."""


def rounded(value: float, decimals: int) -> str:
    """``value`` to ``decimals`` places by the tables' one rule: from the number as the CSV writes it
    (:data:`CSV_FLOAT_FORMAT`), half away from zero; so that every printed number (Markdown, LaTeX, the
    comparison, which reads the CSV back) is the CSV's, rounded alike (a mean of 495.93498 is 495.935 in the CSV
    and 495.94 everywhere)."""
    value = float(value)
    if not np.isfinite(value):
        return str(value)  # nan, inf: as Python writes them
    written = Decimal(CSV_FLOAT_FORMAT % value)
    return str(written.quantize(Decimal(1).scaleb(-decimals), rounding=ROUND_HALF_UP))


def _cell(mean: float, std: float, metric: str) -> str:
    if not np.isfinite(mean):
        return "n/a"
    return f"{rounded(mean, get_metric(metric).decimals)} ± {rounded(std, 2)}"


def _interval(row, metric: str) -> str:
    """The 95 % interval of a cell's mean as " [low, high]", at the mean's decimals ("" for a table without)."""
    low, high = row.get(f"{metric}_ci_low", np.nan), row.get(f"{metric}_ci_high", np.nan)
    if not (np.isfinite(low) and np.isfinite(high)):
        return ""
    decimals = get_metric(metric).decimals
    return f" [{rounded(low, decimals)}, {rounded(high, decimals)}]"


def display_table(table: pd.DataFrame, flags: dict | None = None) -> pd.DataFrame:
    """The paper's layout: RV%, RV type, then "mean ± std [95 % interval] (paper X, +d %)" per metric, units in
    the header; RV types whose RVs drove implausibly (``flags``, keyed by method and penetration) carry a dagger,
    and a merged row each of its RVs' in that RV's own columns."""
    rows = []
    for _, r in table.iterrows():
        name = METHOD_NAMES.get(r.method, r.method)
        row = {
            "RV%": "0" if r.method == "idm" else f"{round(r.penetration * 100)}",
            "RV type": name + (" †" if _name_flagged(flags, r.method, r.penetration) else ""),
        }
        for metric in columns():
            text = _cell(r[f"{metric}_mean"], r[f"{metric}_std"], metric) + _interval(r, metric)
            paper = r.get(f"{metric}_paper", np.nan)
            if np.isfinite(paper):
                diff = r[f"{metric}_rel_diff"]
                text += f" (paper {paper:g}, {diff:+.0%})" if np.isfinite(diff) else f" (paper {paper:g})"
            text += " †" if _cell_flagged(flags, r.method, r.penetration, metric) else ""
            row[f"{LABELS[metric]} ({UNITS[metric]})"] = text
        rows.append(row)
    return pd.DataFrame(rows)


def _flagged(flags: dict, method: str, penetration: float, metric: str | None = None) -> list[str]:
    """The reasons a method's RVs were flagged at a penetration; a merged "Ours" row's: either of its RVs', or,
    for one ``metric``, the RV whose column it is (safety: TTC, DRAC; efficiency: the rest)."""
    methods = MERGED.get(method, (method,))
    if metric is not None and method in MERGED:
        methods = methods[:1] if metric in safety_metrics() else methods[1:]
    return [reason for m in methods for reason in flags.get((m, penetration), [])]


def _name_flagged(flags: dict | None, method: str, penetration: float) -> bool:
    """Whether a row's name carries the dagger: a row of one RV type (a merged row carries it per column)."""
    return bool(flags) and method not in MERGED and bool(_flagged(flags, method, penetration))


def _cell_flagged(flags: dict | None, method: str, penetration: float, metric: str) -> bool:
    """Whether a merged row's cell carries the dagger: the RV whose column it is was flagged."""
    return bool(flags) and method in MERGED and bool(_flagged(flags, method, penetration, metric))


FLAG_NOTE = (
    "RVs that drove implausibly (a stalled ring, beyond the sensing zone or bumper to bumper); in a merged row the "
    "columns of the RV flagged."
)
"""What the dagger says, in every table that carries one."""


def _md_footnote(flags: dict | None, table: pd.DataFrame | None = None) -> str:
    if not flags or (
        table is not None and not any(_flagged(flags, m, p) for m, p in zip(table.method, table.penetration))
    ):
        return ""
    return f"\n† {FLAG_NOTE}\n"


def to_markdown(frame: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table of a frame of strings."""
    header = "| " + " | ".join(frame.columns) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(str(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([header, rule, *body]) + "\n"


def to_latex(table: pd.DataFrame, flags: dict | None = None) -> str:
    """A drop-in of the paper's Table II (booktabs): Safety and Efficiency column groups, a rule between
    penetrations, "mean $\\pm$ std" with the paper's mean beneath in brackets, and a dagger on RV types whose RVs
    drove implausibly (``flags``), explained in a footnote."""
    metrics = table_metrics()
    groups = list(dict.fromkeys(metric.group for metric in metrics))  # in column order
    spans, rules, first = [], [], 3
    for group in groups:
        width = sum(metric.group == group for metric in metrics)
        spans.append(rf"\multicolumn{{{width}}}{{c}}{{{group}}}")
        rules.append(rf"\cmidrule(lr){{{first}-{first + width - 1}}}")
        first += width
    heads = [
        f"{metric.label} ({metric.latex_unit or metric.unit}) "
        + (r"$\uparrow$" if metric.higher_is_better else r"$\downarrow$")
        for metric in metrics
    ]
    lines = [
        rf"\begin{{tabular}}{{ll{'c' * len(metrics)}}}",
        r"\toprule",
        " & & " + " & ".join(spans) + r" \\",
        " ".join(rules),
        "RV\\% & RV type & " + " & ".join(heads) + r" \\",
        r"\midrule",
    ]
    previous = None
    flagged_any = False
    for _, r in table.iterrows():
        pct = "0" if r.method == "idm" else f"{round(r.penetration * 100)}"
        if previous is not None and pct != previous:
            lines.append(r"\midrule")
        previous = pct
        flagged = _name_flagged(flags, r.method, r.penetration)
        marks = [_cell_flagged(flags, r.method, r.penetration, m) for m in columns()]
        flagged_any |= flagged or any(marks)
        name = _latex_escape(METHOD_NAMES.get(r.method, r.method)) + (r"$^\dagger$" if flagged else "")
        ours = [
            _cell(r[f"{m}_mean"], r[f"{m}_std"], m).replace("±", r"$\pm$") + (r"$^\dagger$" if mark else "")
            for m, mark in zip(columns(), marks)
        ]
        lines.append(f"{pct} & {name} & " + " & ".join(ours) + r" \\")
        papers = [r.get(f"{m}_paper", np.nan) for m in columns()]
        if any(np.isfinite(v) for v in papers):
            cells = [rf"{{\scriptsize [{v:g}]}}" if np.isfinite(v) else "" for v in papers]
            lines.append(" & & " + " & ".join(cells) + r" \\")
    note = r"Mean $\pm$ std over rollouts; [bracketed]: the paper's mean."
    if flagged_any:
        note += r" $^\dagger$" + FLAG_NOTE
    width = 2 + len(metrics)
    lines += [
        r"\bottomrule",
        rf"\multicolumn{{{width}}}{{p{{0.95\linewidth}}}}{{\footnotesize {note}}} \\",
        r"\end{tabular}",
    ]
    return "\n".join(lines) + "\n"


def _latex_escape(text: str) -> str:
    for char in "&%$#_{}":
        text = text.replace(char, "\\" + char)
    return text


def write_frame(frame: pd.DataFrame, folder: Path, stem: str) -> list[Path]:
    """Any small result table as ``<stem>.csv`` and ``<stem>.md`` (byte-stable)."""
    folder = Path(folder)
    shown = frame.reset_index() if frame.index.name else frame
    return [
        write_text_atomic(folder / f"{stem}.csv", shown.to_csv(index=False, float_format=CSV_FLOAT_FORMAT)),
        write_text_atomic(folder / f"{stem}.md", to_markdown(shown.astype(str))),
    ]


def export(
    table: pd.DataFrame,
    folder: Path,
    stem: str = "table2",
    flags: dict | None = None,
    seeds: pd.DataFrame | None = None,
) -> list[Path]:
    """Write ``<stem>.csv`` (all numbers), ``<stem>.md`` (paper layout with paper values, units, flagged RV types
    marked) and ``<stem>.tex`` (a drop-in of the paper's table); with ``seeds`` (:func:`seed_table`) also
    ``<stem>_seeds.csv``, the per-seed results its means and intervals come from."""
    folder = Path(folder)
    csv = table.copy()
    if flags is not None:  # each cell's own flag: a merged row's columns follow their own RV
        for metric in columns():
            csv[f"{metric}_flagged"] = [flagged(flags, m, p, metric) for m, p in zip(table.method, table.penetration)]
    paths = [
        write_text_atomic(folder / f"{stem}.csv", csv.to_csv(index=False, float_format=CSV_FLOAT_FORMAT)),
        write_text_atomic(folder / f"{stem}.md", to_markdown(display_table(table, flags)) + _md_footnote(flags, table)),
        write_text_atomic(folder / f"{stem}.tex", to_latex(table, flags)),
    ]
    if flags is not None:  # the rows the dagger marks, and why, for whatever reads the CSV (the comparison)
        rows = [
            {"method": m, "penetration": p, "reason": reason}
            for (m, p), reasons in sorted(flags.items())
            for reason in reasons
        ]
        frame = pd.DataFrame(rows, columns=["method", "penetration", "reason"])
        paths.append(write_text_atomic(folder / f"{stem}_flags.csv", frame.to_csv(index=False)))
    if seeds is not None:
        text = seeds.to_csv(index=False)  # every digit: the claims and intervals are recomputed from it
        paths.append(write_text_atomic(folder / f"{stem}_seeds.csv", text))
    return paths


def read_flags(path: Path) -> dict[tuple[str, float], list[str]]:
    """The flags :func:`export` wrote (``<stem>_flags.csv``), by (method, penetration); none if there is no file."""
    if not Path(path).is_file():
        return {}
    flags: dict[tuple[str, float], list[str]] = {}
    for row in pd.read_csv(path).itertuples(index=False):
        flags.setdefault((row.method, float(row.penetration)), []).append(row.reason)
    return flags


def flagged(flags: dict, method: str, penetration: float, metric: str | None = None) -> bool:
    """Whether a row (a merged "Ours" row: either of its two, or for ``metric`` the one whose column it is)
    drove implausibly."""
    return bool(_flagged(flags, method, penetration, metric))
