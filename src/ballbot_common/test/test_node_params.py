"""Parameter defaults from YAML and their validation (no ROS needed)."""

import math

import pytest

from ballbot_dynamics import config
from ballbot_dynamics.config import ParameterError, check_value, in_range


def test_types_follow_the_default():
    assert check_value("rate", 500, 200.0) == 500.0
    with pytest.raises(ParameterError, match="'rate': expected float"):
        check_value("rate", "fast", 200.0)
    with pytest.raises(ParameterError, match="expected bool"):
        check_value("lockstep", 1, False)
    with pytest.raises(ParameterError, match="expected int"):
        check_value("seed", 1.5, 3)


def test_non_finite_and_validators_are_refused():
    with pytest.raises(ParameterError, match="must be finite"):
        check_value("gain", math.nan, 1.0)
    with pytest.raises(ParameterError, match="must be finite"):
        check_value("gains", [1.0, math.inf], [1.0, 2.0])
    positive = lambda v: v > 0 or "must be positive"  # noqa: E731
    with pytest.raises(ParameterError, match="'rate' = -1.0: must be positive"):
        check_value("rate", -1.0, 200.0, positive)
    assert check_value("rate", 3.0, 200.0, positive) == 3.0


def test_defaults_read_and_flattened(monkeypatch):
    monkeypatch.setattr(config, "load_yaml", lambda pkg, fn: {
        "node": {"ros__parameters": {"rate": 200.0, "gains": {"kp": 1.0, "kd": 0.1}}}})
    assert config.node_defaults("pkg", "node") == {"rate": 200.0, "gains.kp": 1.0,
                                                        "gains.kd": 0.1}
    with pytest.raises(ParameterError, match="no 'other: ros__parameters:'"):
        config.node_defaults("pkg", "other")


def test_a_range_is_checked_and_reported():
    rate = in_range(10.0, 2000.0)
    assert rate.range == (10.0, 2000.0)
    with pytest.raises(ParameterError, match=r"within \[10, 2000\]"):
        check_value("control_rate", 5000.0, 200.0, rate)
