import warnings

import pytest

import carl_lib.rl  # noqa: F401  (the library's RL methods: Table II's RL rows, merged rows, the claims' policies)
from carl_lib.config import load_profile


@pytest.fixture(scope="session")
def paper():
    return load_profile("paper")


@pytest.fixture(autouse=True)
def _quiet_bc_warning():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="no behavioural-cloning model")
        yield


@pytest.fixture()
def some_classifier():
    """A congestion classifier with random weights: settings that need one get a stage, whatever it is."""
    import numpy as np

    from carl_lib.congestion.classifier import StageClassifier

    rng = np.random.default_rng(0)
    return StageClassifier([rng.normal(size=(20, 6))], [np.zeros(6)], np.zeros(20), np.ones(20), {})
