"""The claims table as a reader meets it (``figures/claims.md``): one compact table of claim x profile x policies,
measured against the paper with the 95 % interval and the verdict, then each claim's rule and its per-penetration
values."""

from __future__ import annotations

import numpy as np
import pandas as pd

from carl_lib.reporting.tables import to_markdown

POLICY_NAMES = {"ours": "ours", "authors": "the authors'"}
"""The policies column's words; a sentence says "our policies" / "the authors' policies"."""
WHOSE = {"ours": "our", "authors": "the authors'"}


def value(x: float, unit: str) -> str:
    """A claim's number as its unit reads: seconds, a percentage of IDM*'s, a rank."""
    if not np.isfinite(x):
        return "–"
    if unit == "s":
        return f"{x:.2f} s"
    if unit == "fraction":
        return f"{x * 100:.1f} %"
    return f"{x:.0f}"


def measured(row) -> str:
    """ "measured [low, high]" (a rank claim: its rank with the probability that the rank holds everywhere)."""
    if not np.isfinite(row.measured):
        return "not evaluated"
    if row.unit == "rank":
        return f"rank {row.measured:.0f} (P = {row.p_holds:.2f})"
    low, high = (value(x, row.unit).split()[0] for x in (row.ci_low, row.ci_high))  # the unit once, after the value
    return f"{value(row.measured, row.unit)} [{low}, {high}] at {row.penetration * 100:.0f} %"


def paper(row) -> str:
    if row.unit == "s":
        return f"> {row.paper:g} s"
    if row.unit == "rank":
        return f"rank {row.paper:.0f}"
    return value(row.paper, row.unit)


def verdict(row) -> str:
    text = str(row.verdict)
    if text.startswith("inconclusive") and np.isfinite(row.seeds_to_decide):
        text += f" ({row.seeds_to_decide:.0f} seeds would decide)"
    elif text.startswith("inconclusive") and row.seeds_to_decide == np.inf:
        text += " (on the boundary)"
    return text


def compact(frame: pd.DataFrame) -> pd.DataFrame:
    """claim, profile, policies, paper, measured [95 % interval], verdict: one row each."""
    return pd.DataFrame(
        [
            {
                "claim": r.claim,
                "profile": r.profile,
                "policies": POLICY_NAMES.get(r.policies, r.policies),
                "paper": paper(r),
                "measured [95 % interval]": measured(r),
                "verdict": verdict(r),
            }
            for r in frame.itertuples()
        ]
    )


def claims_markdown(frame: pd.DataFrame, best: str | None = None) -> str:
    """The compact table, then per claim its rule and each row's per-penetration values and flagged cells."""
    lines = [to_markdown(compact(frame))]
    if best:
        lines.append(
            f"Profiles in the order of `table2_identification.md`: **{best}** matches the paper's "
            "policy-independent rows best, so its verdicts are read first.\n"
        )
    lines.append(
        "Verdicts: *reproduces* (the interval meets the rule), *inconclusive* (it straddles a boundary of the rule; "
        "the seeds per cell that would decide it at today's spread in brackets), *falls short* / *overshoots* (it "
        "lies wholly below / above); *on implausible driving* when a cell the claim rests on was flagged (a stalled "
        "ring, RVs beyond the sensing zone, bumper-to-bumper platoons). Intervals: percentile bootstrap over seeds, "
        "10,000 replicates, generator seeded 0 (`carl_lib.reporting.intervals`); per-seed values in each profile's "
        "`table2_seeds.csv`.\n"
    )
    for claim, rows in frame.groupby("claim", sort=False):
        lines.append(f"## {claim}\n\nRule: {rows.rule.iloc[0]}.\n")
        for r in rows.itertuples():
            line = f"- {r.profile}, {WHOSE.get(r.policies, r.policies)} policies: {r.per_penetration}"
            if isinstance(r.flagged_cells, str) and r.flagged_cells:
                line += f". Flagged: {r.flagged_cells}"
            lines.append(line)
        lines.append("")
    return "\n".join(lines)
