"""The behavioural-cloning model and the perturbation statistics."""

import numpy as np
import pandas as pd
import pytest

from carl_lib.config.sections import ImitationConfig
from carl_lib.models.imitation import BCModel, fit_models, network, train_bc
from carl_lib.perturbation.events import EventRule, event_table, frequency_per_6min, perturbation_model, segment_events


def linear_data(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 15, n), rng.uniform(0, 15, n)])
    y = 0.3 * (X[:, 0] - 5) + 0.5 * (X[:, 2] - X[:, 1]) + rng.normal(0, 0.1, n)
    return X, y


def test_network_has_exactly_801_parameters():
    assert sum(p.numel() for p in network().parameters()) == 801


def test_training_is_deterministic_learns_and_round_trips(tmp_path):
    X, y = linear_data()
    a, log_a = train_bc(X, y, epochs=15, seed=4, progress=False)
    b, log_b = train_bc(X, y, epochs=15, seed=4, progress=False)
    assert log_a.val_loss == log_b.val_loss
    assert a.n_parameters() == 801
    assert a.info["val_mse"] < 0.2 * a.info["target_variance"]  # it learns the relation, not just the mean
    loaded = BCModel.load(a.save(tmp_path / "bc.npz"))
    np.testing.assert_array_equal(loaded.predict(X), a.predict(X))


def test_models_trained_in_worker_processes_equal_those_trained_here(tmp_path):
    X, y = linear_data(n=4000, seed=1)
    samples = pd.DataFrame({"space_gap_m": X[:, 0], "ego_speed_mps": X[:, 1], "leader_speed_mps": X[:, 2]})
    samples["accel_mps2"] = y
    im = ImitationConfig(epochs=3, max_training_samples=2500)  # both sets subsampled: the draws' order matters
    here, logs_here, _ = fit_models(samples, im, seed=3, progress=False, workers=1)
    apart, logs_apart, _ = fit_models(samples, im, seed=3, progress=False, workers=2)
    assert set(here) == set(apart) == {"all", "close"}
    for name in here:
        assert logs_apart[name].val_loss == logs_here[name].val_loss
        one, other = (m.save(tmp_path / f"{name}_{k}.npz") for k, m in (("here", here[name]), ("apart", apart[name])))
        assert one.read_bytes() == other.read_bytes()


def test_normalisation_is_the_training_one_at_inference(tmp_path):
    X, y = linear_data()
    model, _ = train_bc(X, y, epochs=2, seed=0, progress=False)
    train_rows = X  # the stored mean/std come from the training split, close to the full data's
    np.testing.assert_allclose(model.mean, train_rows.mean(axis=0), rtol=0.05)
    # the hook (gap, speed, leader_speed) and the row form agree, through the same stored standardisation
    hook = model(X[:50, 0], X[:50, 1], X[:50, 2])
    np.testing.assert_allclose(hook, model.predict(X[:50]))
    z = model.normalise(X[:5])
    np.testing.assert_allclose(z * model.std + model.mean, X[:5])


def test_event_segmentation_on_a_hand_made_series():
    rule = EventRule(threshold_mps2=0.5, merge_gap_s=0.08, step_s=0.04)
    a = np.array([0, 0.6, 0.7, 0.1, 0.8, 0, 0, 0, -0.9, -1.2, -0.6, 0.2, 0.55])
    # 0.6 0.7 | one sub-threshold sample | 0.8 -> merged (gap 1 sample <= 2); then a braking event; then 0.55 alone
    assert segment_events(a, rule) == [(1, 4, 1), (8, 10, -1), (12, 12, 1)]
    no_merge = EventRule(threshold_mps2=0.5, merge_gap_s=0.0, step_s=0.04)
    assert segment_events(a, no_merge) == [(1, 2, 1), (4, 4, 1), (8, 10, -1), (12, 12, 1)]


def test_event_table_intensity_duration_and_frequency():
    t = np.arange(0, 120, 0.04)
    a = np.zeros(len(t))
    a[100:125] = -2.0  # 1 s at -2
    a[500:510] = 1.0  # 0.4 s at +1
    samples = pd.DataFrame({"vehicle_id": "v", "time_s": t, "accel_mps2": a})
    events, vehicles = event_table(samples, EventRule())
    assert list(events.sign) == [-1, 1]
    np.testing.assert_allclose(events.intensity_mps2, [2.0, 1.0])
    np.testing.assert_allclose(events.duration_s, [1.0, 0.4])
    freq = frequency_per_6min(vehicles, min_following_s=60)
    assert freq["v"] == pytest.approx(2 / 120 * 360)
    model = perturbation_model(events, freq, (0.0, 1.0), synthetic=True)
    assert (model["tau_min_s"], model["tau_max_s"]) == pytest.approx((0.4, 1.0))
    assert model["corr_intensity_duration"] == pytest.approx(1.0)
    assert model["synthetic"] is True and "SYNTHETIC" in model["source"]  # the flag carl_lib.perturbation.hybrid reads
    assert perturbation_model(events, freq, (0.0, 1.0), synthetic=False)["synthetic"] is False


def test_intensity_frequency_correlation_pairs_each_vehicle_with_its_own_frequency():
    t = np.arange(0, 120, 0.04)
    frames = []
    for k, (n_events, level) in enumerate([(1, 3.0), (3, 2.0), (6, 1.0)]):  # stronger events, fewer of them
        a = np.zeros(len(t))
        for e in range(n_events):
            a[100 + 300 * e : 110 + 300 * e] = level
        frames.append(pd.DataFrame({"vehicle_id": f"v{k}", "time_s": t, "accel_mps2": a}))
    events, vehicles = event_table(pd.concat(frames), EventRule())
    model = perturbation_model(events, frequency_per_6min(vehicles), (0.0, 1.0), synthetic=True)
    assert model["corr_intensity_frequency"] == pytest.approx(-1.0)
