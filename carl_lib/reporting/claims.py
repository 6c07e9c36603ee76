"""The paper's claims about its RL rows, checked on a Table II of this replication."""

from __future__ import annotations

import numpy as np
import pandas as pd
import yaml

from carl_lib.config import PARAMS_DIR
from carl_lib.controllers import classic_controllers

COLUMNS = {"ours": "wu", "ours_authors": "wu_authors"}
"""The merged CARL row of each column and the Wu row it is ranked with (this replication's policies, the
authors')."""


def paper_claims() -> dict:
    return yaml.safe_load((PARAMS_DIR / "paper_results.yaml").read_text())["claims"]


def check_claims(table: pd.DataFrame, tolerance: float = 0.1, ours: str = "ours") -> list[dict]:
    """Each claim with the replication's value and whether it reproduces, for the CARL row ``ours`` ("ours": our
    policies; "ours_authors": the authors' own policies in our ring).

    "Up to X %" claims reproduce when the best value over penetrations comes within ``tolerance`` (absolute, as a
    fraction) of X, on either side (far more than X is another number, not a reproduction); the TTC claim needs
    every penetration above the threshold; the fuel-economy claim needs the efficiency RV second among the RV types
    at every penetration. Each claim's ``reason`` says which: "reproduces", "overshoots" (an "up to" beyond it),
    "falls short".
    """
    c = paper_claims()
    t = table.set_index(["method", "penetration"])
    pens = sorted(p for m, p in t.index if m == ours)
    if not pens or ("idm", 0.0) not in t.index:
        return [{"claim": "all", "reproduced": None, "reason": "the table has no Ours or IDM* rows"}]
    idm = t.loc[("idm", 0.0)]
    ttc = {p: float(t.loc[(ours, p), "ttc_s_mean"]) for p in pens}
    drac_cut = {p: float(1 - t.loc[(ours, p), "drac_mps2_mean"] / idm["drac_mps2_mean"]) for p in pens}
    gain = {p: float(t.loc[(ours, p), "throughput_vph_mean"] / idm["throughput_vph_mean"] - 1) for p in pens}
    rank = {}
    for p in pens:
        ranked = (*classic_controllers(), COLUMNS[ours], ours)  # the RV types of the table
        fe = {m: t.loc[(m, p), "fuel_economy_mpg_mean"] for m in ranked if (m, p) in t.index}
        order = sorted(fe, key=lambda m: -fe[m] if np.isfinite(fe[m]) else np.inf)
        rank[p] = order.index(ours) + 1

    def up_to(values: dict, claimed: float) -> dict:
        best = max(values.values())
        near = abs(best - claimed) <= tolerance
        reason = "reproduces" if near else "overshoots" if best > claimed else "falls short"
        return {"reproduced": near, "reason": reason}

    def every(held: bool) -> dict:
        return {"reproduced": held, "reason": "reproduces" if held else "falls short"}

    return [
        {
            "claim": f"safety RV TTC above {c['safety_ttc_threshold_s']} s at every penetration",
            "value": ttc,
            "method": f"{ours}_safety",
            **every(all(v > c["safety_ttc_threshold_s"] for v in ttc.values())),
        },
        {
            "claim": f"DRAC down by up to {c['drac_reduction_vs_idm']:.0%} vs IDM*",
            "value": drac_cut,
            "method": f"{ours}_safety",
            **up_to(drac_cut, c["drac_reduction_vs_idm"]),
        },
        {
            "claim": f"efficiency RV throughput up by up to {c['throughput_gain_vs_idm']:.0%} vs IDM*",
            "value": gain,
            "method": f"{ours}_efficiency",
            **up_to(gain, c["throughput_gain_vs_idm"]),
        },
        {
            "claim": "efficiency RV fuel economy second highest at every penetration",
            "value": rank,
            "method": f"{ours}_efficiency",
            **every(all(r == c["fuel_economy_rank"] for r in rank.values())),
        },
    ]


def judge(claims: list[dict], flags: dict[tuple[str, float], list[str]]) -> list[dict]:
    """Each claim with its ``verdict``: a claim that reproduces while it rests on RVs flagged by the driving checks
    (:func:`carl_lib.evaluation.driving_checks.driving_flags`) passes "only mechanically", and names the flagged
    penetrations."""
    judged = []
    for c in claims:
        c = dict(c)
        verdict = {True: "REPRODUCED", False: "DOES NOT REPRODUCE", None: "not evaluated"}[c["reproduced"]]
        resting_on = [f"{p:.0%}" for (m, p) in sorted(flags) if m == c.get("method")]
        if c["reproduced"] and resting_on:
            verdict = "ONLY MECHANICALLY"
            c["flagged_penetrations"] = resting_on
            c["reason"] = "reproduces only on implausible driving"
        c["verdict"] = verdict
        c["resting_on"] = resting_on
        judged.append(c)
    return judged
