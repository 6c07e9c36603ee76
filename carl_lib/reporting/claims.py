"""The paper's claims about its RL rows, judged on a profile's per-seed results with 95 % intervals.

Each claim is judged on the seeds of the cells it reads (``table2_seeds.csv``: one row per method, penetration and
seed), by a rule written out in its row: the claim's quantity per penetration with a percentile-bootstrap interval
(:mod:`carl_lib.reporting.intervals`), and a verdict from where that interval lies against the rule's boundary:

- *reproduces*: the interval meets the rule;
- *inconclusive*: the interval straddles a boundary of the rule (``seeds_to_decide`` says how many seeds per cell
  would decide it at today's spread);
- *falls short* / *overshoots*: the interval lies wholly below / above what the rule asks;

each "on implausible driving" when a cell it rests on was flagged by the driving checks
(:func:`carl_lib.evaluation.driving_checks.driving_flags`), failing verdicts included. A rank claim carries the
bootstrap probability that the rank holds (``p_holds``) and is decided when that probability is at least 0.95 or
at most 0.05; its ``seeds_to_decide`` are those that would settle the sign of every fuel-economy difference to a
rival whose interval straddles zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import yaml

from carl_lib.config import PARAMS_DIR
from carl_lib.controllers import classic_controllers
from carl_lib.evaluation.methods import LiveMapping, member, policy_sources
from carl_lib.reporting import intervals

UP_TO_TOLERANCE = 0.10
"""An "up to X %" claim reproduces when the best penetration's interval lies within 10 points of X, either side."""
RANK_DECIDED = 0.95
"""A rank claim is decided when the bootstrap probability that it holds is at least this (or at most 1 - this)."""
POLICIES = LiveMapping(policy_sources)
"""Whose policies a claim is judged on ("ours", "authors"): the merged CARL row and the Wu method ranked beside
them (:func:`~carl_lib.evaluation.methods.policy_sources`)."""
COLUMNS = [
    "claim",
    "profile",
    "policies",
    "paper",
    "paper_source",
    "unit",
    "measured",
    "ci_low",
    "ci_high",
    "n_seeds",
    "penetration",
    "rule",
    "verdict",
    "flagged",
    "p_holds",
    "seeds_to_decide",
    "per_penetration",
    "flagged_cells",
]
"""The columns of ``claims.csv``: ``measured`` and its interval are the quantity the rule judges, at
``penetration`` (the worst for "at every", the best for "up to"); ``per_penetration`` lists each penetration's."""


def paper_claims() -> dict:
    """The claims' numbers as the paper's text gives them (``params/paper_results.yaml``)."""
    return yaml.safe_load((PARAMS_DIR / "paper_results.yaml").read_text())["claims"]


def paper_table_best(metric: str, method: str = "ours") -> float:
    """The paper's own Table II value of an "up to" claim: the best over penetrations of the reduction of DRAC
    (``drac_mps2``) or the gain of throughput (``throughput_vph``) of its ``method`` row against its IDM* row."""
    table = yaml.safe_load((PARAMS_DIR / "paper_results.yaml").read_text())["table2"]
    idm = table["idm"][0.0][metric][0]
    values = [cells[metric][0] for cells in table[method].values()]
    return max(1 - v / idm for v in values) if metric == "drac_mps2" else max(v / idm - 1 for v in values)


@dataclass(frozen=True)
class Cell:
    """One method at one penetration: its seeds' values of one metric."""

    method: str
    penetration: float
    values: np.ndarray


def cell(seeds: pd.DataFrame, method: str, penetration: float, metric: str) -> Cell:
    rows = seeds[(seeds.method == method) & np.isclose(seeds.penetration, penetration)]
    return Cell(method, float(penetration), intervals.finite(rows[metric].to_numpy(dtype=float)))


def penetrations(seeds: pd.DataFrame, method: str) -> list[float]:
    return sorted({float(p) for p in seeds.penetration[seeds.method == method]})


def _pct(p: float) -> str:
    return f"{p * 100:.0f} %"


def _flag_notes(flags: dict, method: str, pens: list[float]) -> list[str]:
    return [f"{method} {_pct(p)}: {'; '.join(flags[(method, p)])}" for p in pens if (method, p) in flags]


def _row(claim: str, paper: float, source: str, unit: str, rule: str, **values) -> dict:
    """A claim's row; ``unit``: "s", "fraction" (of IDM*'s) or "rank"."""
    return {"claim": claim, "paper": paper, "paper_source": source, "unit": unit, "rule": rule, **values}


def _verdict(base: str, flagged: bool) -> str:
    return base + (" on implausible driving" if flagged else "")


def _interval_row(row: dict, deciding: tuple, base: str, notes: list[str], needed: float, per_text: str) -> dict:
    """A claim judged on an interval: ``deciding`` (cell, measured, low, high) the penetration the verdict rests
    on, ``base`` the verdict before the flags, ``notes`` the flagged cells, ``needed`` the seeds that would decide."""
    c, m, lo, hi = deciding
    return {
        **row,
        "measured": m,
        "ci_low": lo,
        "ci_high": hi,
        "n_seeds": len(c.values),
        "penetration": c.penetration,
        "verdict": _verdict(base, bool(notes)),
        "flagged": bool(notes),
        "seeds_to_decide": needed if base == "inconclusive" else float("nan"),
        "per_penetration": per_text,
        "flagged_cells": " | ".join(notes),
    }


def ttc_claim(seeds: pd.DataFrame, flags: dict, row: str) -> dict:
    threshold = float(paper_claims()["safety_ttc_threshold_s"])
    method = member(row, "safety")
    cells = [cell(seeds, method, p, "ttc_s") for p in penetrations(seeds, method)]
    per = [(c, float(c.values.mean()), *intervals.mean_interval(c.values)) for c in cells]
    claim = f"safety RV TTC above {threshold:g} s at every penetration"
    rule = (
        f"the lower bound of the 95 % interval of the safety RV's mean TTC above {threshold:g} s at each of "
        + ", ".join(_pct(c.penetration) for c in cells)
    )
    if not per:
        return _row(claim, threshold, "text", "s", rule, verdict="not evaluated")
    below = [x for x in per if x[3] < threshold]
    if below:
        base, decide = "falls short", min(below, key=lambda x: x[3])
    else:
        base = "reproduces" if all(x[2] > threshold for x in per) else "inconclusive"
        decide = min(per, key=lambda x: x[2])
    needed = max(
        (intervals.seeds_to_decide(len(c.values), m, lo, hi, threshold) for c, m, lo, hi in per if lo <= threshold),
        default=float("nan"),
    )
    notes = _flag_notes(flags, method, [c.penetration for c in cells])
    text = "; ".join(f"{_pct(c.penetration)}: {m:.2f} [{lo:.2f}, {hi:.2f}] s" for c, m, lo, hi in per)
    return _interval_row(_row(claim, threshold, "text", "s", rule), decide, base, notes, needed, text)


UP_TO = {
    "drac_mps2": ("safety", "DRAC down by up to {text:.0%} vs IDM*", "reduction", lambda rv, idm: 1 - rv / idm),
    "throughput_vph": (
        "efficiency",
        "efficiency RV throughput up by up to {text:.0%} vs IDM*",
        "gain",
        lambda rv, idm: rv / idm - 1,
    ),
}
"""The "up to" claims: the RV they judge, their wording, what the quantity is, and it from the two means."""
TEXT_KEY = {"drac_mps2": "drac_reduction_vs_idm", "throughput_vph": "throughput_gain_vs_idm"}


def up_to_claim(seeds: pd.DataFrame, flags: dict, row: str, metric: str) -> dict:
    kind, wording, noun, quantity = UP_TO[metric]
    text_value = float(paper_claims()[TEXT_KEY[metric]])
    paper = paper_table_best(metric)
    method = member(row, kind)
    idm = cell(seeds, "idm", 0.0, metric)
    low, high = paper - UP_TO_TOLERANCE, paper + UP_TO_TOLERANCE
    claim = wording.format(text=text_value)
    rule = (
        f"the 95 % interval of the {kind} RV's {noun} against IDM* (1 - its mean / IDM*'s), at its best penetration, "
        f"inside [{low * 100:.1f} %, {high * 100:.1f} %]: the paper's Table II value {paper * 100:.1f} % (its text: "
        f"{text_value * 100:.0f} %) ± {UP_TO_TOLERANCE * 100:.0f} points"
    )
    if metric == "throughput_vph":
        rule = rule.replace("1 - its mean / IDM*'s", "its mean / IDM*'s - 1")
    cells = [cell(seeds, method, p, metric) for p in penetrations(seeds, method)]
    if not cells or idm.values.size == 0:
        return _row(claim, paper, "Table II", "fraction", rule, verdict="not evaluated")
    per = []
    for c in cells:
        m = float(quantity(c.values.mean(), idm.values.mean()))
        per.append((c, m, *intervals.statistic_interval([c.values, idm.values], quantity)))
    c, m, lo, hi = max(per, key=lambda x: x[1])
    if low <= lo and hi <= high:
        base = "reproduces"
    elif lo > high:
        base = "overshoots"
    elif hi < low:
        base = "falls short"
    else:
        base = "inconclusive"
    straddled = [b for b in (low, high) if lo < b < hi]
    needed = max((intervals.seeds_to_decide(len(c.values), m, lo, hi, b) for b in straddled), default=float("nan"))
    notes = _flag_notes(flags, method, [c.penetration])
    text = "; ".join(f"{_pct(c.penetration)}: {m * 100:.1f} % [{lo * 100:.1f}, {hi * 100:.1f}]" for c, m, lo, hi in per)
    return _interval_row(_row(claim, paper, "Table II", "fraction", rule), (c, m, lo, hi), base, notes, needed, text)


def ranks(means: np.ndarray) -> np.ndarray:
    """Each row's rank of its first column among all its columns, highest first (1 = best); NaN ranks last."""
    filled = np.where(np.isfinite(means), means, -np.inf)
    return 1 + (filled[:, 1:] > filled[:, :1]).sum(axis=1)


def rank_claim(seeds: pd.DataFrame, flags: dict, row: str, wu: str) -> dict:
    rank = int(paper_claims()["fuel_economy_rank"])
    method = member(row, "efficiency")
    rivals = [*classic_controllers(), wu]
    pens = penetrations(seeds, method)
    claim = "efficiency RV fuel economy second highest at every penetration"
    rule = (
        f"the efficiency RV's mean fuel economy ranked {rank} among the RV types ({', '.join(rivals)} and it) at "
        f"each penetration in at least {RANK_DECIDED * 100:.0f} % of the bootstrap replicates (each method's seeds "
        "resampled on its own)"
    )
    if not pens:
        return _row(claim, rank, "text", "rank", rule, verdict="not evaluated")
    samples, layout = [], []
    for p in pens:
        found = [cell(seeds, m, p, "fuel_economy_mpg").values for m in [method, *rivals]]
        present = [values for values in found if values.size]  # the RV types this penetration has
        layout.append((p, len(present)))
        samples += present
    means = intervals.resampled_means(samples)
    point = [float(np.mean(s)) for s in samples]
    holds = np.ones(intervals.RESAMPLES, dtype=bool)
    per, start, needed = [], 0, []
    for p, width in layout:
        block = np.column_stack(means[start : start + width])
        replicate_ranks = ranks(block)
        point_rank = int(ranks(np.array([point[start : start + width]]))[0])
        holds &= replicate_ranks == rank
        lo, hi = intervals.percentile_interval(replicate_ranks)
        per.append((p, point_rank, float(np.mean(replicate_ranks == rank)), lo, hi))
        # the rank is undecided where the difference to a rival straddles zero: the seeds that would settle it
        n = len(samples[start])
        for k in range(1, width):
            gap = block[:, 0] - block[:, k]
            g_lo, g_hi = intervals.percentile_interval(gap)
            if g_lo < 0 < g_hi:
                diff = point[start] - point[start + k]
                needed.append(intervals.seeds_to_decide(n, diff, g_lo, g_hi, 0.0))
        start += width
    p_holds = float(holds.mean())
    p, point_rank, _, lo, hi = min(per, key=lambda x: x[2])
    if p_holds >= RANK_DECIDED:
        base = "reproduces"
    elif p_holds <= 1 - RANK_DECIDED:
        base = "overshoots" if point_rank < rank else "falls short"
    else:
        base = "inconclusive"
    notes = _flag_notes(flags, method, pens)
    return _row(
        claim,
        rank,
        "text",
        "rank",
        rule,
        measured=point_rank,
        ci_low=lo,
        ci_high=hi,
        n_seeds=min(len(s) for s in samples),
        penetration=p,
        verdict=_verdict(base, bool(notes)),
        flagged=bool(notes),
        p_holds=p_holds,
        seeds_to_decide=max(needed, default=float("nan")) if base == "inconclusive" else float("nan"),
        per_penetration="; ".join(f"{_pct(p)}: rank {r} (P = {q:.2f})" for p, r, q, _, _ in per),
        flagged_cells=" | ".join(notes),
    )


def judge_claims(seeds: pd.DataFrame, flags: dict, policies: str = "ours") -> list[dict]:
    """Each paper claim judged on ``seeds`` (``table2_seeds.csv`` of one profile) with ``policies``' CARL rows
    ("ours": this suite's; "authors": the authors' policies in the same ring), ``flags`` the profile's driving
    flags by (method, penetration)."""
    if policies not in POLICIES:
        raise KeyError(
            f"no merged CARL row of {policies!r} policies is registered (registered: {sorted(POLICIES)}); "
            "import carl_lib.rl, which registers the library's RL methods"
        )
    merged, wu = POLICIES[policies]
    rows = [
        ttc_claim(seeds, flags, merged),
        up_to_claim(seeds, flags, merged, "drac_mps2"),
        up_to_claim(seeds, flags, merged, "throughput_vph"),
        rank_claim(seeds, flags, merged, wu),
    ]
    return [{"policies": policies, **row} for row in rows]


def claims_frame(by_profile: dict[str, tuple[pd.DataFrame, dict]]) -> pd.DataFrame:
    """Every claim x profile x policies: ``by_profile`` maps a profile to its (per-seed table, flags)."""
    rows = []
    for profile, (seeds, flags) in by_profile.items():
        for policies in POLICIES:
            rows += [{"profile": profile, **row} for row in judge_claims(seeds, flags, policies)]
    return pd.DataFrame(rows).reindex(columns=COLUMNS)
