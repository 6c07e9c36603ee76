"""The comparison of Table II: the paper, both profiles, the authors' policies."""

import numpy as np
import pandas as pd

from carl_lib.reporting.compare import claims_by_column, compare, export
from carl_lib.reporting.tables import METRICS


def _table(rows):
    return pd.DataFrame(
        [{"method": m, "penetration": p, **{f"{k}_mean": v for k, v in zip(METRICS, values)}} for m, p, values in rows]
    )


PAPER_PROFILE = _table(
    [
        ("idm", 0.0, (1.0, 2.0, 7.0, 1000)),
        ("fs", 0.05, (4.0, 0.9, 12.0, 1280)),
        ("ours", 0.05, (5.0, 0.3, 13.0, 1400)),
        ("ours_authors", 0.05, (8.0, 0.4, 12.5, 1250)),
    ]
)
ORIGINAL = _table([("idm", 0.0, (2.0, 1.2, 7.7, 1000)), ("ours", 0.05, (1.0, 3.0, 9.0, 900))])


def test_every_cell_beside_the_papers():
    flow = _table([("idm", 0.0, (1.7, 1.6, 7.7, 970))])
    frame = compare({"paper": PAPER_PROFILE, "original": ORIGINAL}, flow).set_index(["method", "penetration"])
    ours = frame.loc[("ours", 0.05)]
    assert (ours.ttc_s_paper, ours.ttc_s_paper_profile, ours.ttc_s_original_profile) == (7.95, 5.0, 1.0)
    assert ours.ttc_s_authors_paper_profile == 8.0 and np.isnan(ours.ttc_s_authors_original_profile)
    assert np.isnan(frame.loc[("fs", 0.05), "ttc_s_authors_paper_profile"])  # no authors' FollowerStopper
    assert np.isnan(frame.loc[("fs", 0.2), "ttc_s_paper_profile"])  # not in this table
    assert frame.loc[("idm", 0.0), "ttc_s_flow"] == 1.7 and np.isnan(ours.ttc_s_flow)  # FLOW: IDM* only
    assert len(frame) == 25  # the paper's Table II: IDM* and six methods at four penetrations


def test_claims_are_judged_per_column(tmp_path):
    claims = claims_by_column({"paper": PAPER_PROFILE, "original": ORIGINAL})
    assert set(claims.columns) == {
        "paper profile, our policies",
        "paper profile, the authors' policies",
        "original profile, our policies",
        "original profile, the authors' policies",
    }
    assert (claims["original profile, the authors' policies"] == "not evaluated").all()
    assert (
        claims.loc["safety RV TTC above 4.0 s at every penetration", "paper profile, the authors' policies"]
        == "reproduces"
    )
    paths = export({"paper": PAPER_PROFILE, "original": ORIGINAL}, tmp_path)
    assert {p.name for p in paths} == {
        "table2_compare.csv",
        "table2_compare.md",
        "table2_compare.tex",
        "claims_compare.md",
    }
    assert "reproduces only on implausible driving" in (tmp_path / "claims_compare.md").read_text()  # the legend


def test_each_verdict_says_why_and_flagged_cells_carry_a_dagger(tmp_path):
    """Reproduces, overshoots, falls short; a pass that rests on rows notebook 07 flagged reproduces only on
    implausible driving, and those rows' cells carry a dagger in their profile's columns only."""
    ours = claims_by_column({"paper": PAPER_PROFILE})["paper profile, our policies"]
    assert ours["safety RV TTC above 4.0 s at every penetration"] == "reproduces"  # 5.0 s
    assert ours["DRAC down by up to 80% vs IDM*"] == "reproduces"  # 0.3 against IDM*'s 2.0: 85 %, within 10 points
    stalled = _table([("idm", 0.0, (1.0, 2.0, 7.0, 1000)), ("ours", 0.05, (500.0, 0.0, 7.5, 1050))])
    verdicts = claims_by_column({"paper": stalled})["paper profile, our policies"]
    assert verdicts["DRAC down by up to 80% vs IDM*"] == "overshoots"  # down by 100 %
    assert verdicts["efficiency RV throughput up by up to 49% vs IDM*"] == "falls short"  # 5 %
    flags = {"paper": {("ours_safety", 0.05): ["RVs hang back beyond the 55 m sensing zone (median gap 86 m)"]}}
    judged = claims_by_column({"paper": PAPER_PROFILE}, flags)["paper profile, our policies"]
    assert judged["safety RV TTC above 4.0 s at every penetration"] == "reproduces only on implausible driving"
    export({"paper": PAPER_PROFILE, "original": ORIGINAL}, tmp_path, flags=flags)
    md = (tmp_path / "table2_compare.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| 5 | Ours |"))
    assert "| 5.00 † |" in row and "| 1.00 |" in row  # the paper profile's cell, not the original profile's
    assert "† RVs that drove implausibly in that profile" in md


def test_a_third_profile_is_a_column_of_its_own_and_of_the_authors(tmp_path):
    head = _table([("idm", 0.0, (1.8, 1.5, 7.6, 975)), ("ours_authors", 0.05, (9.0, 0.1, 13.0, 1300))])
    tables = {"paper": PAPER_PROFILE, "original": ORIGINAL, "original_head": head}
    frame = compare(tables).set_index(["method", "penetration"])
    assert frame.loc[("idm", 0.0), "ttc_s_original_head_profile"] == 1.8
    assert frame.loc[("ours", 0.05), "ttc_s_authors_original_head_profile"] == 9.0
    export(tables, tmp_path)
    md = (tmp_path / "table2_compare.md").read_text()
    assert "TTC orig. head prof." in md and "TTC authors', orig. head prof." in md and "TTC FLOW" in md
    tex = (tmp_path / "table2_compare.tex").read_text()
    legend = "% P paper, pp paper prof., op original prof., oh orig. head prof., F FLOW, app authors', paper prof., "
    assert legend + "aop authors', original prof., aoh authors', orig. head prof." in tex
    assert tex.count(r"\multicolumn{8}{c}") == 4  # 8 sources per metric
    claims = (tmp_path / "claims_compare.md").read_text()
    assert "original_head profile, the authors' policies" in claims
