"""The paper's claims judged on hand-made per-seed results: each verdict, its interval, its rule."""

import numpy as np
import pandas as pd
import pytest

from carl_lib.reporting import intervals
from carl_lib.reporting.claims import judge_claims, paper_table_best
from carl_lib.reporting.claims_table import claims_markdown, compact

PENS = (0.05, 0.2, 0.4, 0.6)


def seeds(cells: dict[tuple[str, float], dict[str, list[float]]]) -> pd.DataFrame:
    """Per-seed rows from {(method, penetration): {metric: values}}; metrics not given are 1.0."""
    rows = []
    for (method, pen), metrics in cells.items():
        n = len(next(iter(metrics.values())))
        for k in range(n):
            row = {"method": method, "penetration": pen, "seed": k}
            for metric in ("ttc_s", "drac_mps2", "fuel_economy_mpg", "throughput_vph"):
                row[metric] = metrics.get(metric, [1.0] * n)[k]
            rows.append(row)
    return pd.DataFrame(rows)


def world(ttc=(8.0,), drac=(0.44,), throughput=(1490.0,), fe=(12.0,), rivals_fe=None, n=10):
    """IDM* (DRAC 2.0, 1000 veh/h, constant); the safety and efficiency RVs at every penetration, ``n`` seeds of
    the given values repeated; FS and BCM with their own fuel economy."""

    def rep(values):
        return [values[k % len(values)] for k in range(n)]

    cells = {("idm", 0.0): {"drac_mps2": rep((2.0,)), "throughput_vph": rep((1000.0,)), "ttc_s": rep((2.0,))}}
    for p in PENS:
        cells[("ours_safety", p)] = {"ttc_s": rep(ttc), "drac_mps2": rep(drac)}
        cells[("ours_efficiency", p)] = {"throughput_vph": rep(throughput), "fuel_economy_mpg": rep(fe)}
        for method, values in (rivals_fe or {"fs": (13.0,), "bcm": (9.0,)}).items():
            cells[(method, p)] = {"fuel_economy_mpg": rep(values)}
    return seeds(cells)


def verdicts(frame, flags=None):
    return [c["verdict"] for c in judge_claims(frame, flags or {})]


def test_claims_as_the_paper_states_them_reproduce_with_their_evidence():
    judged = {c["claim"]: c for c in judge_claims(world(), {})}
    assert [c["verdict"] for c in judged.values()] == ["reproduces"] * 4
    drac = judged["DRAC down by up to 80% vs IDM*"]
    assert drac["paper"] == pytest.approx(1 - 0.36 / 1.62) and drac["paper_source"] == "Table II"
    assert "77.8 %" in drac["rule"] and "its text: 80 %" in drac["rule"]
    assert drac["measured"] == pytest.approx(0.78) and drac["ci_low"] == drac["ci_high"]  # constant: zero width
    assert drac["n_seeds"] == 10
    ttc = judged["safety RV TTC above 4 s at every penetration"]
    assert (ttc["measured"], ttc["ci_low"], ttc["ci_high"]) == (8.0, 8.0, 8.0)
    assert ttc["per_penetration"].count("8.00 [8.00, 8.00] s") == 4
    assert judged["efficiency RV fuel economy second highest at every penetration"]["p_holds"] == 1.0


def test_far_more_than_the_paper_claims_overshoots_and_less_falls_short():
    # TTC 3.0 everywhere; DRAC cut 100 %; throughput gain 150 %; fuel economy first
    assert verdicts(world(ttc=(3.0,), drac=(0.0,), throughput=(2500.0,), fe=(20.0,))) == [
        "falls short",
        "overshoots",
        "overshoots",
        "overshoots",
    ]
    # DRAC cut 10 %, throughput gain 5 %, fuel economy last
    assert verdicts(world(drac=(1.8,), throughput=(1050.0,), fe=(5.0,)))[1:] == ["falls short"] * 3


def test_an_interval_that_straddles_the_rule_is_inconclusive_and_says_how_many_seeds_decide():
    judged = judge_claims(world(ttc=(2.0, 7.0)), {})[0]  # mean 4.5, seeds spread 2-7: straddles 4 s
    assert judged["verdict"] == "inconclusive"
    assert judged["ci_low"] < 4.0 < judged["ci_high"]
    half, distance = (judged["ci_high"] - judged["ci_low"]) / 2, judged["measured"] - 4.0
    assert judged["seeds_to_decide"] == np.ceil(10 * (half / distance) ** 2) > 10
    assert "seeds would decide" in compact(pd.DataFrame([{"profile": "x", **judged}])).verdict[0]


def test_a_rank_that_holds_in_some_replicates_only_is_inconclusive_with_its_probability():
    # the efficiency RV's fuel economy 11 or 12.5 (mean 11.75) against FS's 12: second in most replicates, not all
    judged = judge_claims(world(fe=(11.0, 12.5), rivals_fe={"fs": (12.0,), "bcm": (9.0,)}), {})[3]
    assert judged["verdict"] == "inconclusive" and 0.05 < judged["p_holds"] < 0.95
    assert "P = " in judged["per_penetration"]
    assert judged["seeds_to_decide"] > 10  # to settle the 0.25 mpg below FS at today's spread


def test_every_verdict_on_a_flagged_cell_says_so_failing_ones_included():
    flags = {("ours_safety", 0.2): ["ring stalled"], ("ours_efficiency", 0.6): ["bumper to bumper"]}
    failing = verdicts(world(ttc=(3.0,), drac=(1.8,), throughput=(1050.0,)), flags)
    assert failing[0] == "falls short on implausible driving"  # TTC rests on every penetration
    assert failing[1] == "falls short"  # the DRAC cut is judged at its best penetration, 5 % (all equal): not flagged
    judged = judge_claims(world(), flags)
    assert judged[0]["flagged"] and "ours_safety 20 %: ring stalled" in judged[0]["flagged_cells"]
    assert judged[3]["verdict"] == "reproduces on implausible driving"


def test_the_authors_policies_are_judged_on_their_own_rows():
    frame = world()
    frame = pd.concat([frame, frame.assign(method=frame.method.str.replace("ours_", "ours_authors_"))])
    frame.loc[frame.method == "ours_authors_safety", "ttc_s"] = 3.0
    assert [c["verdict"] for c in judge_claims(frame, {}, "authors")][0] == "falls short"
    assert judge_claims(frame, {}, "ours")[0]["verdict"] == "reproduces"


def test_no_rows_no_verdict_and_the_markdown_carries_the_rules():
    judged = judge_claims(seeds({("idm", 0.0): {"ttc_s": [1.0]}}), {})
    assert {c["verdict"] for c in judged} == {"not evaluated"}
    frame = pd.DataFrame([{"profile": "p", **c} for c in judge_claims(world(), {})])
    md = claims_markdown(frame, best="p")
    assert md.count("Rule: ") == 4 and "**p** matches" in md and "| reproduces |" in md


def test_the_papers_table_values_of_its_up_to_claims():
    assert paper_table_best("drac_mps2") == pytest.approx(1 - 0.36 / 1.62)  # 77.8 %, the text's 80 %
    assert paper_table_best("throughput_vph") == pytest.approx(1473 / 988 - 1)  # 49.1 %


def test_intervals_constant_zero_width_and_one_documented_procedure():
    assert intervals.mean_interval([0.1] * 10) == (0.1, 0.1)  # not 0.09999999999999999, not NaN
    assert np.isnan(intervals.mean_interval([])[0])
    x = np.array([1.0, 2.0, 4.0, 8.0])
    rng = np.random.default_rng(intervals.SEED)
    means = x[rng.integers(0, 4, size=(intervals.RESAMPLES, 4))].mean(axis=1)
    assert intervals.mean_interval(x) == tuple(np.percentile(means, [2.5, 97.5]))
    assert intervals.seeds_to_decide(10, 4.5, 3.5, 5.5, 4.0) == 40  # half 1, distance 0.5: four times the seeds
