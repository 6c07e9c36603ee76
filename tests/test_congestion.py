"""Congestion stages: the labelling rule, the zone layout, the dataset and the classifier."""

import numpy as np
import pytest

from carl_lib.config import CongestionConfig, load_profile
from carl_lib.congestion.classifier import StageClassifier, stratified_split, train
from carl_lib.congestion.data import Run, balance, collect_run, make_pairs
from carl_lib.congestion.zones import (
    CONGESTED,
    FORMING,
    FREE_FLOW,
    LEAVING,
    NO_VEHICLE,
    UNDEFINED,
    label_spacings,
    zone_features,
)

RULE = CongestionConfig()


@pytest.mark.parametrize(
    "spacings, label",
    [
        ([], NO_VEHICLE),
        ([7.0, 8.0, 9.0], LEAVING),  # each spacing > 1.05 x the one before, not all >= 9.86 m
        ([10.0, 8.0, 7.0], FORMING),  # 10 > 1.1 x 8
        ([12.0, 12.0, 12.0], FREE_FLOW),  # all >= 1.45 x 6.8 m
        ([7.0, 7.0, 7.0], CONGESTED),  # all <= 1.2 x 6.8 m
        ([8.0, 7.0, 6.5], CONGESTED),  # shrinking, but Congested overrides Forming
        ([10.0, 12.0, 14.0], FREE_FLOW),  # growing, but Free flow overrides Leaving
        ([7.0, 9.0, 8.5], UNDEFINED),
        ([20.0], FREE_FLOW),  # one vehicle ahead, far
        ([7.0], LEAVING),  # one vehicle ahead, close: Leaving holds vacuously and wins (original)
    ],
)
def test_labelling_rule_on_hand_made_zones(spacings, label):
    assert label_spacings(np.array(spacings), RULE) == label


def test_zone_layout_is_padded_and_relative():
    ahead = np.array([[10.0, 30.0, 60.0, 80.0]])  # the third and fourth vehicles are beyond 55 m
    speeds = np.array([[6.0, 7.0, 8.0, 9.0]])
    X, y = zone_features(ahead, speeds, np.array([5.0]), RULE)
    rows = X.reshape(10, 2)
    np.testing.assert_allclose(rows[0], [0.0, 0.5])
    np.testing.assert_allclose(rows[1], [10 / 55, 0.1])
    np.testing.assert_allclose(rows[2], [30 / 55, 0.2])
    assert (rows[3:] == -1).all()
    assert y[0] == label_spacings(np.array([10.0, 20.0]), RULE)


def fake_runs():
    rng = np.random.default_rng(0)
    runs = []
    for k in range(3):
        y = rng.integers(0, 6, size=400)
        runs.append(Run(200.0 + k, k, np.column_stack([y + 100 * k, np.zeros(400)]), y))
    return runs


def test_no_pair_crosses_a_run_boundary():
    runs = fake_runs()
    pairs = make_pairs(runs, 10)
    assert len(pairs.current) == 3 * 390
    for i, run in enumerate(runs):
        mine = pairs.run == i
        # the input's first column encodes run and label; its label at t + 10 is the pair's future
        np.testing.assert_array_equal(pairs.X[mine, 0] - 100 * i, run.y[:-10])
        np.testing.assert_array_equal(pairs.future[mine], run.y[10:])


def test_balancing_gives_equal_cells_and_fills_no_vehicle():
    cfg = load_profile("smoke").replace(congestion={"max_rows": 1})
    pairs = make_pairs(fake_runs(), 10)
    X, y, info = balance(pairs, cfg, np.random.default_rng(1))
    dropped = (pairs.current == NO_VEHICLE) & (pairs.future != NO_VEHICLE)
    assert info["dropped_no_vehicle_transitions"] == int(dropped.sum())
    # the dropped pairs were all binned under labels 0-4; the smallest of those cells sets the count
    transition = pairs.transition[~dropped].astype(int)
    cells = np.zeros((2, 6), dtype=int)
    np.add.at(cells, (transition, pairs.future[~dropped]), 1)
    assert info["per_cell"] == cells[:, :NO_VEHICLE].min()
    np.testing.assert_array_equal(np.bincount(y, minlength=6), 2 * info["per_cell"])
    synthetic = X[len(X) - info["synthetic_no_vehicle"] :]
    assert (synthetic[:, 0] == 0).all() and (y[len(X) - info["synthetic_no_vehicle"] :] == NO_VEHICLE).all()


def separable(n=600, seed=0):
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(6), n // 6)
    X = rng.normal(size=(len(y), 20)) * 0.3
    X[np.arange(len(y)), y] += 3.0
    return X, y


def test_training_is_deterministic_and_the_artifact_round_trips(tmp_path):
    X, y = separable()
    c = CongestionConfig(epochs=4, batch_size=32)
    a, log_a, val_a = train(X, y, c, seed=3, progress=False)
    b, log_b, val_b = train(X, y, c, seed=3, progress=False)
    assert log_a.val_loss == log_b.val_loss
    np.testing.assert_array_equal(val_a, val_b)
    assert (a.predict(X[val_a]) == y[val_a]).mean() > 0.95
    assert a.n_parameters() == (20 * 32 + 32) + (32 * 16 + 16) + (16 * 16 + 16) + (16 * 6 + 6)
    reloaded = StageClassifier.load(a.save(tmp_path / "clf.npz"))
    np.testing.assert_array_equal(reloaded.predict(X), a.predict(X))
    np.testing.assert_allclose(reloaded.logits(X), a.logits(X))


def test_stratified_split_keeps_class_shares():
    y = np.repeat(np.arange(6), [100, 200, 300, 100, 100, 200])
    train_idx, val_idx = stratified_split(y, 0.15, np.random.default_rng(0))
    assert len(np.intersect1d(train_idx, val_idx)) == 0 and len(train_idx) + len(val_idx) == len(y)
    np.testing.assert_array_equal(np.bincount(y[val_idx]), [15, 30, 45, 15, 15, 30])


def test_missing_classifier_names_the_notebook(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"run notebook 05 \(the congestion classifier\) first"):
        StageClassifier.load(tmp_path / "nope.npz")


@pytest.mark.sumo
def test_collected_run_is_seeded_and_labelled():
    cfg = load_profile("smoke").replace(congestion={"steps_per_run": 600, "brake_windows_steps": [[500, 600]]})
    a, b = collect_run(cfg, 258.0, 0), collect_run(cfg, 258.0, 0)
    np.testing.assert_array_equal(a.X, b.X)
    assert a.X.shape == (600, 20) and set(np.unique(a.y)) <= set(range(6))
    assert not np.array_equal(a.X, collect_run(cfg, 258.0, 1).X)
    # at rest and evenly spaced (11.73 m centre to centre, above 1.45 x 6.8 m) the zone is in free flow
    assert a.y[0] == FREE_FLOW


def test_the_test_rings_are_seeds_the_training_never_sees():
    """The held-out test set's runs come after the training data's in every ring length, none of theirs among
    them; the paper profile holds out three per length, smoke one."""
    from carl_lib.congestion.data import test_seeds, training_seeds

    for profile, held_out in (("paper", 3), ("smoke", 1)):
        c = load_profile(profile).congestion
        train_runs, test_runs = set(training_seeds(c)), set(test_seeds(c))
        assert len(test_runs) == held_out and not train_runs & test_runs
        assert min(test_runs) == max(train_runs) + 1
