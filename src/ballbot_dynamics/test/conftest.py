import numpy as np
import pytest

from ballbot_dynamics import MODEL_NAMES, load_model


@pytest.fixture(params=MODEL_NAMES)
def model(request):
    return load_model(request.param)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
