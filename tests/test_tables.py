"""Table II's exports: the paper's layout in LaTeX and Markdown, units, the paper's values, flagged RV types."""

import numpy as np
import pandas as pd
import pytest

from carl_lib.reporting import tables


def small_table() -> pd.DataFrame:
    rows = []
    for method, p in [("idm", 0.0), ("fs", 0.05), ("wu", 0.05), ("fs", 0.2)]:
        row = {"method": method, "penetration": p}
        for m in tables.PAPER_METRICS:
            row[f"{m}_mean"], row[f"{m}_std"] = 1.5, 0.25
        rows.append(row)
    return tables.with_paper(pd.DataFrame(rows))


def test_latex_is_the_papers_layout_with_its_values():
    tex = tables.to_latex(small_table(), flags={("wu", 0.05): ["hangs back"]})
    assert r"\multicolumn{2}{c}{Safety}" in tex and r"\multicolumn{2}{c}{Efficiency}" in tex
    body = tex.split(r"\midrule", 1)[1]
    assert body.count(r"\midrule") == 2  # between 0 and 5 %, between 5 and 20 %
    assert r"{\scriptsize [1.82]}" in tex  # IDM*'s TTC in the paper
    assert r"Wu$^\dagger$" in tex and r"FS$^\dagger$" not in tex and r"$^\dagger$RVs that drove" in tex
    assert tex.count(r"\begin{tabular}") == tex.count(r"\end{tabular}") == 1


def test_markdown_has_units_and_marks_flagged_rows(tmp_path):
    paths = tables.export(small_table(), tmp_path, flags={("wu", 0.05): ["near standstill"]})
    md = next(p for p in paths if p.suffix == ".md").read_text()
    header = md.splitlines()[0]
    assert "TTC (s)" in header and "DRAC (m/s²)" in header and "Throughput (veh/h)" in header
    assert "| Wu † |" in md and "| FS † |" not in md and "† RVs that drove implausibly" in md
    assert np.isclose(pd.read_csv(next(p for p in paths if p.suffix == ".csv")).ttc_s_mean, 1.5).all()


def test_merged_ours_row_carries_the_flag_of_either_controller():
    assert tables._flagged({("ours_safety", 0.05): ["hangs back"]}, "ours", 0.05) == ["hangs back"]
    assert tables._flagged({("ours_safety", 0.05): ["hangs back"]}, "ours", 0.2) == []


def merged_table() -> pd.DataFrame:
    rows = []
    for method in ("idm", "ours_safety", "ours_efficiency"):
        row = {"method": method, "penetration": 0.0 if method == "idm" else 0.2, "n_rollouts": 2, "collisions": 0}
        for m in tables.PAPER_METRICS:
            row[f"{m}_mean"], row[f"{m}_std"], row[f"{m}_n_finite"] = 1.5, 0.25, 2
        rows.append(row)
    return tables.with_paper(tables.merge_ours(pd.DataFrame(rows)))


def test_the_merged_row_carries_each_rvs_own_flag_in_its_own_columns(tmp_path):
    """The safety RV flagged, the efficiency RV not: "Ours" 20 % marks TTC and DRAC, never fuel economy or
    throughput, in the Markdown, the CSV and the LaTeX (the defect: "8.37 †" and "920 †" from the safety RV)."""
    flags = {("ours_safety", 0.2): ["RVs platoon bumper to bumper (median time headway 0.17 s)"]}
    tables.export(merged_table(), tmp_path, flags=flags)
    row = next(line for line in (tmp_path / "table2.md").read_text().splitlines() if "| Ours |" in line)
    cells = [c.strip() for c in row.strip("|").split("|")][2:]
    assert [c.endswith("†") for c in cells] == [True, True, False, False]
    csv = pd.read_csv(tmp_path / "table2.csv").set_index("method")
    assert csv.loc["ours", ["ttc_s_flagged", "drac_mps2_flagged"]].all()
    assert not csv.loc["ours", ["fuel_economy_mpg_flagged", "throughput_vph_flagged"]].any()
    assert csv.loc["ours_safety", "fuel_economy_mpg_flagged"] and not csv.loc["ours_efficiency"].ttc_s_flagged
    tex = next(line for line in (tmp_path / "table2.tex").read_text().splitlines() if "& Ours" in line)
    assert tex.count(r"$^\dagger$") == 2 and r"Ours$^\dagger$" not in tex
    efficiency_only = {("ours_efficiency", 0.2): ["bumper to bumper"]}
    row = tables.display_table(merged_table(), efficiency_only).set_index("RV type").loc["Ours"]
    assert [str(v).endswith("†") for v in row.iloc[1:]] == [False, False, True, True]


def test_every_mean_carries_its_95_percent_interval_and_the_seeds_behind_it(tmp_path):
    results = [
        {
            "method": "fs",
            "penetration": 0.2,
            "seed": k,
            "ttc_s": v,
            "drac_mps2": 1.0,
            "fuel_economy_mpg": 10.0,
            "throughput_vph": 1000.0 + k,
            "mean_speed_mps": 5.0,
            "collisions": 0,
        }
        for k, v in enumerate([3.0, 4.0, 5.0, 6.0])
    ]
    table = tables.aggregate(results)
    low, high = table.loc[0, "ttc_s_ci_low"], table.loc[0, "ttc_s_ci_high"]
    assert 3.0 <= low < 4.5 < high <= 6.0
    assert table.loc[0, "drac_mps2_ci_low"] == table.loc[0, "drac_mps2_ci_high"] == 1.0  # constant: zero width
    md = tables.to_markdown(tables.display_table(tables.with_paper(table)))
    assert f"4.50 ± 1.12 [{tables.rounded(low, 2)}, {tables.rounded(high, 2)}] (paper 4.22" in md
    seeds = tables.seed_table(results)
    assert list(seeds.columns[:3]) == ["method", "penetration", "seed"] and len(seeds) == 4
    assert seeds.ttc_s.mean() == table.loc[0, "ttc_s_mean"] and seeds.median_gap_m.isna().all()
    tables.export(tables.with_paper(table), tmp_path, seeds=seeds)
    assert pd.read_csv(tmp_path / "table2_seeds.csv").equals(seeds)  # every digit written


def test_no_footnote_without_a_flagged_row_and_names_escaped():
    tex = tables.to_latex(small_table(), flags={("lacc", 0.4): ["near standstill"]})  # not in this table
    assert r"\dagger" not in tex
    assert tables._latex_escape("my_rv & co") == r"my\_rv \& co"


def test_the_latex_header_and_footer_are_the_papers_to_the_byte():
    """The header the metric registry builds for the paper's four metrics, and the footer's width, as written
    by hand before the registry (a drop-in for the paper's table must not move)."""
    lines = tables.to_latex(small_table()).splitlines()
    assert lines[:6] == [
        r"\begin{tabular}{llcccc}",
        r"\toprule",
        r" & & \multicolumn{2}{c}{Safety} & \multicolumn{2}{c}{Efficiency} \\",
        r"\cmidrule(lr){3-4} \cmidrule(lr){5-6}",
        r"RV\% & RV type & TTC (s) $\uparrow$ & DRAC (m/s$^2$) $\downarrow$ & FE (mpg) $\uparrow$ & "
        r"Throughput (veh/h) $\uparrow$ \\",
        r"\midrule",
    ]
    assert lines[-1] == r"\end{tabular}"
    assert lines[-2].startswith(r"\multicolumn{6}{p{0.95\linewidth}}{\footnotesize Mean $\pm$ std over rollouts;")


def test_a_metric_registered_late_joins_its_group_and_names_are_checked():
    from carl_lib.evaluation import metric_registry as R

    table = small_table().assign(gap_min_m_mean=1.0, gap_min_m_std=0.0)
    before = dict(R.METRICS)
    try:
        R.register_metric(R.Metric("gap_min_m", lambda w: 0.0, "Min gap", "m", True, "Safety"))
        order = [m.name for m in R.table_metrics()]
        assert order == ["ttc_s", "drac_mps2", "gap_min_m", "fuel_economy_mpg", "throughput_vph"]
        tex = tables.to_latex(table)
        assert r"\multicolumn{3}{c}{Safety} & \multicolumn{2}{c}{Efficiency}" in tex and r"\cmidrule(lr){3-5}" in tex
        assert r"Min gap (m) $\uparrow$ & FE (mpg)" in tex  # under its group, not after throughput
        with pytest.raises(ValueError, match="may not be named 'collisions'"):
            R.register_metric(R.Metric("collisions", lambda w: 0.0, "Collisions", "", False))
        with pytest.raises(ValueError, match="'ttc_s' is registered already"):
            R.register_metric(R.Metric("ttc_s", lambda w: 0.0, "TTC", "s", True, "Safety"))
    finally:
        R.METRICS.clear()
        R.METRICS.update(before)


def test_one_rounding_rule_half_away_from_zero_on_the_number_as_written():
    from carl_lib.reporting.tables import rounded

    assert rounded(495.935, 2) == "495.94"  # Python's f"{495.935:.2f}" gives 495.93 (the binary value lies below)
    assert rounded(495.93498, 2) == "495.94"  # the CSV's 495.935, as the comparison reads it back
    assert rounded(0.125, 2) == "0.13" and rounded(1229.5, 0) == "1230" and rounded(1229.49, 0) == "1229"
    assert rounded(-2.675, 2) == "-2.68" and rounded(3, 2) == "3.00" and rounded(float("nan"), 2) == "nan"
    assert rounded(1234567.8, 0) == "1234570"  # six significant digits, as the CSV


def test_the_comparison_prints_each_profiles_mean_as_its_table_ii_does():
    """The committed ``table2_compare.md`` against each profile's committed ``table2.md``: one rounding rule."""
    import re

    from carl_lib.config import REPO_ROOT
    from carl_lib.reporting.compare import PROFILES

    compare = (REPO_ROOT / "figures" / "table2_compare.md").read_text().splitlines()
    heads = [h.strip() for h in compare[0].strip("|").split("|")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in compare[2:]]
    checked = 0
    for profile, head in PROFILES.items():
        path = REPO_ROOT / "figures" / ("" if profile == "paper" else profile) / "table2.md"
        if not path.is_file():
            continue
        lines = path.read_text().splitlines()
        table_heads = [h.strip() for h in lines[0].strip("|").split("|")]
        means = {}
        for line in lines[2:]:
            cells = [c.strip() for c in line.strip("|").split("|")]
            if len(cells) != len(table_heads):
                continue
            for label, cell in zip(table_heads[2:], cells[2:]):
                found = re.match(r"(-?[\d.]+) ±", cell)
                if found:
                    means[(cells[0], cells[1].rstrip(" †"), label.split(" (")[0])] = found.group(1)
        for row in rows:
            for column, cell in zip(heads, row):
                metric, _, source = column.partition(" ")
                if source == head and (row[0], row[1], metric) in means:
                    assert cell.removesuffix(" †") == means[(row[0], row[1], metric)], (profile, row[:2], metric)
                    checked += 1
    assert checked > 100


def test_the_flags_travel_beside_table_ii_and_read_back(tmp_path):
    from carl_lib.reporting.tables import aggregate, export, read_flags

    results = [
        {"method": m, "penetration": p, "collisions": 0, "ttc_s": 2.0, "drac_mps2": 1.0, "fuel_economy_mpg": 9.0}
        | {"throughput_vph": 1000.0, "fuel_economy_vehicle_std_mpg": 0.1, "mean_speed_mps": 3.0}
        for m, p in (("idm", 0.0), ("ours_safety", 0.05))
    ]
    flags = {("ours_safety", 0.05): ["ring nearly stands still (0.45 m/s)", "RVs hang back"]}
    paths = export(aggregate(results), tmp_path, flags=flags)
    assert tmp_path / "table2_flags.csv" in paths
    assert read_flags(tmp_path / "table2_flags.csv") == flags
    assert read_flags(tmp_path / "none.csv") == {}
    assert tmp_path / "table2_flags.csv" not in export(aggregate(results), tmp_path / "b")  # no flags given
