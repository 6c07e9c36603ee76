"""The committed verdicts, recomputed from the committed per-seed results by a short routine of this test's own
(not the library's judge): every interval and verdict of ``figures/claims.csv``, and every Table II mean and
interval of each profile, from its ``table2_seeds.csv``."""

import numpy as np
import pandas as pd
import pytest
import yaml

from carl_lib.config import REPO_ROOT

FIGURES = REPO_ROOT / "figures"
PROFILES = {"paper": FIGURES, "original": FIGURES / "original", "original_head": FIGURES / "original_head"}
PENS = (0.05, 0.2, 0.4, 0.6)
CLASSIC = ("fs", "piws", "bcm", "lacc")
PAPER = yaml.safe_load((REPO_ROOT / "params" / "paper_results.yaml").read_text())


def bootstrap(samples, statistic=lambda m: m):
    """The documented procedure: one PCG64 generator seeded 0, 10,000 resamples of each sample in order."""
    rng = np.random.default_rng(0)
    means = []
    for x in samples:
        x = np.asarray(x, dtype=float)
        means.append(x[rng.integers(0, len(x), size=(10_000, len(x)))].mean(axis=1))
    return statistic(*means)


def interval(samples, statistic=lambda m: m):
    if len(samples) == 1 and np.ptp(samples[0]) == 0:
        return float(samples[0][0]), float(samples[0][0])
    low, high = np.percentile(bootstrap(samples, statistic), [2.5, 97.5])
    return float(low), float(high)


def values(seeds, method, pen, metric):
    rows = seeds[(seeds.method == method) & np.isclose(seeds.penetration, pen)]
    x = rows[metric].to_numpy(dtype=float)
    return x[np.isfinite(x)]


def flagged_methods(folder):
    flags = pd.read_csv(folder / "table2_flags.csv")
    return {(m, round(float(p), 6)) for m, p in zip(flags.method, flags.penetration)}


def ttc(seeds, flags, prefix):
    cells = []
    for p in PENS:
        x = values(seeds, f"{prefix}_safety", p, "ttc_s")
        cells.append((p, x.mean(), *interval([x])))
    if any(hi < 4 for *_, hi in cells):
        verdict, (p, m, lo, hi) = "falls short", min(cells, key=lambda c: c[3])
    else:
        verdict = "reproduces" if all(lo > 4 for _, _, lo, _ in cells) else "inconclusive"
        p, m, lo, hi = min(cells, key=lambda c: c[2])
    on_flag = any((f"{prefix}_safety", q) in flags for q in PENS)
    return verdict, m, lo, hi, on_flag


def up_to(seeds, flags, prefix, kind, metric):
    idm = values(seeds, "idm", 0.0, metric)
    table = PAPER["table2"]
    if metric == "drac_mps2":
        f = lambda rv, base: 1 - rv / base  # noqa: E731
    else:
        f = lambda rv, base: rv / base - 1  # noqa: E731
    paper = max(f(cell[metric][0], table["idm"][0.0][metric][0]) for cell in table["ours"].values())
    cells = []
    for p in PENS:
        x = values(seeds, f"{prefix}_{kind}", p, metric)
        cells.append((p, f(x.mean(), idm.mean()), *interval([x, idm], f)))
    p, m, lo, hi = max(cells, key=lambda c: c[1])
    if paper - 0.1 <= lo and hi <= paper + 0.1:
        verdict = "reproduces"
    elif lo > paper + 0.1:
        verdict = "overshoots"
    elif hi < paper - 0.1:
        verdict = "falls short"
    else:
        verdict = "inconclusive"
    return verdict, m, lo, hi, (f"{prefix}_{kind}", p) in flags


def second_in_fuel_economy(seeds, flags, prefix, wu):
    samples, widths = [], []
    for p in PENS:
        present = [m for m in (f"{prefix}_efficiency", *CLASSIC, wu) if len(values(seeds, m, p, "fuel_economy_mpg"))]
        samples += [values(seeds, m, p, "fuel_economy_mpg") for m in present]
        widths.append(len(present))
    means = bootstrap(samples, lambda *m: np.column_stack(m))
    holds, start = np.ones(len(means), dtype=bool), 0
    for width in widths:
        block = means[:, start : start + width]
        holds &= (block[:, 1:] > block[:, :1]).sum(axis=1) == 1
        start += width
    p = holds.mean()
    verdict = "reproduces" if p >= 0.95 else "inconclusive" if p > 0.05 else "falls short or overshoots"
    return verdict, p, any((f"{prefix}_efficiency", q) in flags for q in PENS)


def committed():
    path = FIGURES / "claims.csv"
    if not path.is_file():
        pytest.fail("figures/claims.csv is missing: python -m carl_lib compare writes it")
    return pd.read_csv(path)


@pytest.mark.parametrize("profile", list(PROFILES))
def test_every_committed_verdict_and_interval_follows_from_the_seeds(profile):
    folder = PROFILES[profile]
    seeds, flags = pd.read_csv(folder / "table2_seeds.csv"), flagged_methods(folder)
    claims = committed()
    rows = claims[claims.profile == profile].set_index(["policies", "claim"])
    checked = 0
    for policies, prefix, wu in (("ours", "ours", "wu"), ("authors", "ours_authors", "wu_authors")):
        if not len(values(seeds, f"{prefix}_safety", 0.05, "ttc_s")):
            continue
        mine = {
            "safety RV TTC above 4 s at every penetration": ttc(seeds, flags, prefix),
            "DRAC down by up to 80% vs IDM*": up_to(seeds, flags, prefix, "safety", "drac_mps2"),
            "efficiency RV throughput up by up to 49% vs IDM*": up_to(
                seeds, flags, prefix, "efficiency", "throughput_vph"
            ),
        }
        for claim, (verdict, m, lo, hi, on_flag) in mine.items():
            row = rows.loc[(policies, claim)]
            assert row.verdict == verdict + (" on implausible driving" if on_flag else ""), (profile, claim)
            assert [row.measured, row.ci_low, row.ci_high] == pytest.approx([m, lo, hi], rel=1e-5, abs=1e-9)
            checked += 1
        verdict, p, on_flag = second_in_fuel_economy(seeds, flags, prefix, wu)
        row = rows.loc[(policies, "efficiency RV fuel economy second highest at every penetration")]
        assert row.p_holds == pytest.approx(p, rel=1e-5, abs=1e-9)
        base = row.verdict.replace(" on implausible driving", "")
        assert base == verdict or (verdict == "falls short or overshoots" and base in ("falls short", "overshoots"))
        assert row.verdict.endswith("on implausible driving") == on_flag
        checked += 1
    assert checked >= 4


@pytest.mark.parametrize("profile", list(PROFILES))
def test_table_ii_means_and_intervals_are_the_seeds(profile):
    folder = PROFILES[profile]
    seeds, table = pd.read_csv(folder / "table2_seeds.csv"), pd.read_csv(folder / "table2.csv")
    for r in table.itertuples():
        if r.method in ("ours", "ours_authors"):
            continue  # merged rows: each column from its own RV's row
        for metric in ("ttc_s", "drac_mps2", "fuel_economy_mpg", "throughput_vph"):
            x = values(seeds, r.method, r.penetration, metric)
            lo, hi = interval([x])
            got = [getattr(r, f"{metric}_mean"), getattr(r, f"{metric}_ci_low"), getattr(r, f"{metric}_ci_high")]
            assert got == pytest.approx([x.mean(), lo, hi], rel=1e-5, abs=1e-9), (r.method, r.penetration, metric)


def test_the_committed_comparison_is_what_the_committed_tables_make(tmp_path):
    """figures/claims.*, table2_identification.* and table2_compare.* are, byte for byte, what notebook 07 (and
    python -m carl_lib compare) make from the committed Table II, flags and seeds: none is stale."""
    from carl_lib.stages.results import publish_comparison

    made = publish_comparison(tmp_path)
    assert {p.name for p in made} >= {"claims.csv", "claims.md", "table2_identification.md", "table2_compare.md"}
    for path in made:
        assert path.read_bytes() == (FIGURES / path.name).read_bytes(), path.name
