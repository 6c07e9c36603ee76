import warnings

import pytest

from carl_lib.config import load_profile


@pytest.fixture(scope="session")
def paper():
    return load_profile("paper")


@pytest.fixture(autouse=True)
def _quiet_bc_warning():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="no behavioural-cloning model")
        yield
