import numpy as np
import pytest

import elmcal


@pytest.fixture(scope="session")
def ns12():
    return elmcal.load_robot("ns12-185")


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)
