"""The paper's claims checked on hand-made Table II rows."""

import pandas as pd
import pytest

from carl_lib.reporting.claims import check_claims


def table(ours, others_fe=None):
    """IDM* with TTC 2, DRAC 2, throughput 1000; Ours per penetration as (ttc, drac, throughput, fe)."""
    rows = [
        {
            "method": "idm",
            "penetration": 0.0,
            "ttc_s_mean": 2.0,
            "drac_mps2_mean": 2.0,
            "throughput_vph_mean": 1000.0,
            "fuel_economy_mpg_mean": 8.0,
        }
    ]
    for p, (ttc, drac, thr, fe) in ours.items():
        rows.append(
            {
                "method": "ours",
                "penetration": p,
                "ttc_s_mean": ttc,
                "drac_mps2_mean": drac,
                "throughput_vph_mean": thr,
                "fuel_economy_mpg_mean": fe,
            }
        )
        for m, value in (others_fe or {}).items():
            rows.append(
                {
                    "method": m,
                    "penetration": p,
                    "ttc_s_mean": 1.0,
                    "drac_mps2_mean": 1.0,
                    "throughput_vph_mean": 1000.0,
                    "fuel_economy_mpg_mean": value,
                }
            )
    return pd.DataFrame(rows)


def verdicts(t):
    return [c["reproduced"] for c in check_claims(t)]


def test_claims_as_the_paper_states_them_reproduce():
    # TTC > 4 everywhere; best DRAC cut 1 - 0.4/2 = 80 %; best throughput gain 49 %; FE second behind FS
    t = table({0.05: (7.9, 0.4, 1490.0, 12.0), 0.2: (5.0, 1.0, 1200.0, 11.0)}, {"fs": 13.0, "bcm": 9.0})
    assert verdicts(t) == [True, True, True, True]
    by_claim = {c["claim"]: c for c in check_claims(t)}
    assert by_claim["DRAC down by up to 80% vs IDM*"]["value"][0.05] == pytest.approx(0.8)
    assert {c["method"] for c in check_claims(t)} == {"ours_safety", "ours_efficiency"}


def test_far_more_than_the_paper_claims_is_not_a_reproduction():
    # TTC 3.9 at 20 %; DRAC cut 100 %; throughput gain 150 %; FE first
    t = table({0.05: (7.9, 0.0, 2500.0, 20.0), 0.2: (3.9, 0.0, 1200.0, 20.0)}, {"fs": 13.0})
    assert verdicts(t) == [False, False, False, False]


def test_a_table_without_ours_is_not_evaluated():
    assert check_claims(table({}))[0]["reproduced"] is None
