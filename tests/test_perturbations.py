import numpy as np
import pytest

from carl_lib.config import PerturbationConfig, from_dict
from carl_lib.perturbation.sampler import (
    PerturbationConfigError,
    duration_mode,
    sample_duration,
    sample_intensity,
    sample_schedule,
    triangular_pdf,
)

HV = np.arange(21)


def schedule(cfg=None, seed=0, n_vehicles=22):
    cfg = cfg or PerturbationConfig()
    return sample_schedule(cfg, HV, n_vehicles, 0.1, np.random.default_rng(seed))


def test_per_hv_frequency_lies_in_the_papers_range_per_six_minutes():
    cfg = PerturbationConfig(start_step=0, end_step=3600)  # exactly six minutes
    counts = np.concatenate([np.bincount(schedule(cfg, s).vehicle, minlength=22)[:21] for s in range(20)])
    # overlap pushes may drop a few at the window's end, never add any
    assert counts.max() <= 30 and counts.min() >= 8
    assert counts.mean() == pytest.approx(20, abs=1.0)


def test_counts_scale_with_the_window():
    short = PerturbationConfig(start_step=0, end_step=1800)  # three minutes: 5..15 per HV
    counts = np.concatenate([np.bincount(schedule(short, s).vehicle, minlength=22)[:21] for s in range(10)])
    assert counts.max() <= 15 and counts.mean() == pytest.approx(10, abs=1.0)


def test_intensity_range_and_original_variants():
    rng = np.random.default_rng(1)
    a = sample_intensity(rng, 50_000, PerturbationConfig())
    assert a.min() >= -3 and a.max() <= 3 and abs(a.mean()) < 0.05
    orig = sample_intensity(rng, 50_000, PerturbationConfig(intensity_min_abs_mps2=1.0))
    assert np.abs(orig).min() >= 1.0 and (orig > 0).mean() == pytest.approx(0.5, abs=0.01)
    brake = sample_intensity(rng, 1000, PerturbationConfig(intensity_range_mps2=(-3.0, -1.0)))
    assert brake.max() <= -1.0


def test_duration_mode_negative_and_positive_trends():
    cfg = PerturbationConfig()
    np.testing.assert_allclose(duration_mode(np.array([0.0, -1.5, 3.0]), cfg), [2.5, 1.3, 0.1])
    pos = PerturbationConfig(duration_mode_trend="positive")
    np.testing.assert_allclose(duration_mode(np.array([0.0, 3.0]), pos), [0.1, 2.5])


def test_triangular_sampler_matches_the_papers_pdf():
    cfg = PerturbationConfig()
    mode = 0.8
    samples = sample_duration(np.random.default_rng(2), np.full(200_000, mode), cfg)
    assert samples.min() >= cfg.tau_min_s and samples.max() <= cfg.tau_max_s
    hist, edges = np.histogram(samples, bins=24, range=(cfg.tau_min_s, cfg.tau_max_s), density=True)
    centres = 0.5 * (edges[1:] + edges[:-1])
    np.testing.assert_allclose(hist, triangular_pdf(centres, mode, cfg.tau_min_s, cfg.tau_max_s), atol=0.03)
    # the pdf integrates to one and peaks at the mode
    grid = np.linspace(cfg.tau_min_s, cfg.tau_max_s, 100_001)
    pdf = triangular_pdf(grid, mode, cfg.tau_min_s, cfg.tau_max_s)
    assert np.trapezoid(pdf, grid) == pytest.approx(1.0, abs=1e-4)
    assert grid[pdf.argmax()] == pytest.approx(mode, abs=1e-3)


def test_schedule_is_seeded_and_never_overlaps_itself():
    a, b = schedule(seed=4), schedule(seed=4)
    np.testing.assert_array_equal(a.start_step, b.start_step)
    np.testing.assert_array_equal(a.intensity_mps2, b.intensity_mps2)
    assert not np.array_equal(a.start_step, schedule(seed=5).start_step)
    busy = ~np.isnan(a.table)
    assert busy.sum() == a.n_steps.sum()  # every step of every perturbation is in the table, none twice
    assert not busy[:, 21].any()  # vehicle 21 is not an HV here
    assert (a.n_steps >= 1).all() and (a.duration_s <= 2.5 + 1e-9).all()
    assert a.at(a.window_start - 1) is None and a.at(a.window_start) is not None


def test_shared_total_is_the_originals_single_count():
    cfg = PerturbationConfig(frequency_scope="shared_total", frequency_range=(10, 29), start_step=8000, end_step=11000)
    totals = [len(schedule(cfg, s)) for s in range(30)]
    assert min(totals) >= 8 and max(totals) <= 25  # 10..29 per 6 min, scaled to 5 min


def test_bad_perturbation_settings_are_refused():
    with pytest.raises(ValueError, match=r"frequency_scope must be one of \['per_hv', 'shared_total'\]"):
        from_dict({"perturbation": {"frequency_scope": "often"}})  # a choice is checked once, at load
    with pytest.raises(PerturbationConfigError, match="tau_min_s < tau_max_s"):
        schedule(PerturbationConfig(tau_min_s=3.0))
