"""The comparison of Table II: the paper, both profiles, the authors' policies."""

import numpy as np
import pandas as pd

from carl_lib.reporting.compare import compare, export
from carl_lib.reporting.tables import PAPER_METRICS


def _table(rows):
    return pd.DataFrame(
        [
            {"method": m, "penetration": p, **{f"{k}_mean": v for k, v in zip(PAPER_METRICS, values)}}
            for m, p, values in rows
        ]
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


def test_flagged_cells_carry_a_dagger_in_their_profiles_columns_and_in_latex(tmp_path):
    """A cell resting on RVs notebook 07 flagged carries a dagger in its profile's columns only, in the Markdown and
    the LaTeX; the merged "Ours" row carries the safety RV's flag in TTC and DRAC only."""
    flags = {"paper": {("ours_safety", 0.05): ["RVs hang back beyond the 55 m sensing zone (median gap 86 m)"]}}
    export({"paper": PAPER_PROFILE, "original": ORIGINAL}, tmp_path, flags=flags)
    md = (tmp_path / "table2_compare.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| 5 | Ours |"))
    assert "| 5.00 † |" in row and "| 1.00 |" in row  # the paper profile's cell, not the original profile's
    assert "| 0.30 † |" in row and "| 13.00 |" in row and "| 1400 |" in row  # FE, throughput: the efficiency RV's
    assert "† In that profile: RVs that drove implausibly" in md
    tex = (tmp_path / "table2_compare.tex").read_text()
    ours = next(line for line in tex.splitlines() if line.startswith("5 & Ours &"))
    assert ours.count(r"$^\dagger$") == 2 and r"5.00$^\dagger$" in ours and r"0.30$^\dagger$" in ours
    assert "% $^\\dagger$ in that profile" in tex


def test_without_seeds_no_claims_with_seeds_claims_and_the_identification(tmp_path):
    assert {p.name for p in export({"paper": PAPER_PROFILE}, tmp_path)} == {
        "table2_compare.csv",
        "table2_compare.md",
        "table2_compare.tex",
    }
    rows = []
    for k, (ttc, drac, fe, thr) in enumerate([(1.8, 1.6, 7.6, 990), (1.9, 1.7, 7.7, 985)]):
        rows.append(
            {
                "method": "idm",
                "penetration": 0.0,
                "seed": k,
                "ttc_s": ttc,
                "drac_mps2": drac,
                "fuel_economy_mpg": fe,
                "throughput_vph": thr,
            }
        )
    near = pd.DataFrame(rows)
    far = near.assign(ttc_s=near.ttc_s * 3)
    paths = export({"paper": PAPER_PROFILE, "original": ORIGINAL}, tmp_path, seeds={"paper": far, "original": near})
    assert {"claims.csv", "claims.md", "table2_identification.csv", "table2_identification.md"} <= {
        p.name for p in paths
    }
    found = pd.read_csv(tmp_path / "table2_identification.csv").set_index(["source", "metric"])
    assert found.loc[("original", "ttc_s"), "paper_inside_interval"] == 1  # 1.82 inside [1.8, 1.9]
    assert found.loc[("paper", "ttc_s"), "within_20pct"] == 0 and found.loc[("paper", "all"), "n_cells"] == 4
    assert (
        "Best match to the paper's policy-independent rows: **original**"
        in (tmp_path / "table2_identification.md").read_text()
    )
    claims = pd.read_csv(tmp_path / "claims.csv")
    assert list(dict.fromkeys(claims.profile)) == ["original", "paper"]  # the best match first
    assert set(claims.verdict) == {"not evaluated"}  # no RL rows in these seeds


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


def test_the_policy_free_cells_are_idm_and_the_classical_controllers_68_in_all():
    from carl_lib.reporting.identification import policy_free_cells

    cells = policy_free_cells()
    assert cells[0] == ("idm", 0.0) and len(cells) == 17 and len(cells) * len(PAPER_METRICS) == 68
    assert {m for m, _ in cells} == {"idm", "fs", "piws", "bcm", "lacc"}
