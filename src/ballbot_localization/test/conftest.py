"""Fixtures of the localization tests (helpers in loc_support.py)."""
import pytest

from loc_support import LabLaser, load_lab


@pytest.fixture(scope="session")
def lab():
    return load_lab()


@pytest.fixture
def lab_laser(lab):
    return LabLaser(lab[0])
