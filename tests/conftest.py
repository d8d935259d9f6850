import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")


@pytest.fixture(autouse=True)
def _seed():
    np.random.seed(12345)  # noqa: NPY002 - seeds any legacy global-state use


@pytest.fixture
def rng():
    return np.random.default_rng(2024)
