"""The parts' mode and safety rules and the control stack's explicit lag (ROS-free)."""
import math

import numpy as np
import pytest

from ballbot_control.balance import AngleCommand
from ballbot_control.estimator import EstimatedState
from ballbot_control.outer_loop import Reference
from ballbot_control.parts import (BalancePart, EstimatorPart, OuterPart, Sensors, YawPart,
                                   node_values)
from ballbot_control.stack import ControlStack

PERIOD = 5_000_000


def _sensors(k, imu=True, status="ok", pitch=0.0, reset_ns=0):
    q = (0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2)) if imu else None
    return Sensors(k * PERIOD, q, (0.0, 0.0, 0.0) if imu else None,
                   {"ball_x": (0.0, 0.0), "ball_y": (0.0, 0.0), "yaw": (0.0, 0.0)},
                   (False, False, False), reset_ns, status)


def _state(k, mode="balance", **fields):
    s = EstimatedState(stamp_ns=k * PERIOD)
    s.mode = mode
    for key, v in fields.items():
        setattr(s, key, v)
    return s


def test_estimator_reports_watchdog_once_the_imu_is_stale():
    part = EstimatorPart.load()
    timeout = part.cfg.imu_timeout_periods
    assert part.step(_sensors(0, pitch=0.01), "balance").mode == "balance"
    modes = [part.step(_sensors(k, imu=False), "balance").mode for k in range(1, timeout + 3)]
    assert modes[:timeout] == ["balance"] * timeout      # within the timeout: still balance
    assert modes[timeout:] == ["watchdog"] * 2 and "imu" in part.faults
    # the last IMU reading is held meanwhile: the lean stays what it was
    assert part.step(_sensors(timeout + 3, imu=False), "balance").pitch == pytest.approx(0.01)
    assert part.step(_sensors(timeout + 4), "balance").mode == "balance"
    assert "imu" not in part.faults


def test_estimator_has_no_attitude_before_the_first_imu_sample():
    # tick 0's encoders can arrive before its IMU (processes): no state then, no watchdog
    part = EstimatorPart.load()
    assert not part.has_attitude(_sensors(0, imu=False))
    assert part.has_attitude(_sensors(0))
    part.step(_sensors(0), "rest")
    assert part.has_attitude(_sensors(1, imu=False))       # the held sample serves


def test_estimator_takes_hw_sim_status_over_the_mode_and_reanchors_at_a_reset():
    part = EstimatorPart.load()
    assert part.step(_sensors(0, status="fallen"), "balance").mode == "fallen"
    s = part.step(_sensors(3, reset_ns=3 * PERIOD), "rest")
    assert s.mode == "rest" and s.odom_reset_ns == 3 * PERIOD
    assert any("re-anchored" in e for e in part.events)


def test_balance_is_off_outside_the_balancing_modes_and_reports_safe_states():
    part = BalancePart.load()
    lean = _state(1, mode="balance", pitch=0.02)
    assert np.max(np.abs(part.step(lean, None))) > 0
    assert not np.any(part.step(_state(2, mode="rest", pitch=0.02), None))
    assert "mode" not in part.faults
    assert not np.any(part.step(_state(3, mode="watchdog", pitch=0.02), None))
    assert "watchdog" in part.faults["mode"]


def test_balance_replaces_a_stale_lean_command_by_upright():
    part = BalancePart.load()
    stale = part.cfg.stale_periods
    cmd = AngleCommand(pitch=0.05)
    fresh = part.step(_state(10), cmd, 9 * PERIOD)              # due: tick 9 (the lag)
    assert "body_angle_cmd" not in part.faults
    part.core.reset()
    late = part.step(_state(10 + stale + 1), cmd, 9 * PERIOD)   # older than due + stale
    assert "body_angle_cmd" in part.faults
    part.core.reset()
    upright = part.step(_state(10 + stale + 1), None)
    np.testing.assert_allclose(late, upright)
    assert not np.allclose(fresh, upright)
    # an absurd lean is clamped to max_lean_command
    part.core.reset()
    huge = part.step(_state(30), AngleCommand(pitch=5.0), 29 * PERIOD)
    part.core.reset()
    clamped = part.step(_state(30), AngleCommand(pitch=part.cfg.max_lean_command), 29 * PERIOD)
    np.testing.assert_allclose(huge, clamped)


def test_outer_loop_laws_follow_the_mode():
    part = OuterPart.load()
    part.step(_state(1, mode="balance"))
    assert part.loop.mode == "station_keep"
    part.set_cmd_vel(0.5, 0.0)
    part.step(_state(2, mode="velocity"))
    assert part.loop.mode == "velocity" and part.loop.v_cmd[0] == pytest.approx(0.5)
    timeout_ticks = int(part.cfg.cmd_vel_timeout / 0.005) + 2
    part.step(_state(2 + timeout_ticks, mode="velocity"))
    assert part.loop.v_cmd[0] == 0.0                            # cmd_vel timed out
    part.step(_state(3 + timeout_ticks, mode="balance", vx=0.3))
    assert part.loop.mode == "stopping"                         # leaving velocity: stop
    assert not part.set_cmd_vel(math.nan, 0.0) and "cmd_vel" in part.faults


def test_outer_loop_tracks_a_reference_only_in_navigate():
    t = np.linspace(0.0, 1.0, 11)
    z = np.zeros((11, 2))
    ref = Reference(t, np.stack([0.1 * t, 0 * t], 1), z, z, z, z, z)
    part = OuterPart.load()
    part.step(_state(1, mode="balance"))
    part.set_reference(ref)
    part.step(_state(2, mode="balance"))
    assert part.loop.mode == "station_keep" and "reference" in part.faults
    part.set_reference(ref)
    part.step(_state(3, mode="navigate"))
    assert part.loop.mode == "trajectory" and "reference" not in part.faults


def test_yaw_holds_the_heading_it_started_balancing_with():
    part = YawPart.load()
    assert part.step(_state(1, mode="rest", yaw=0.3)) == 0.0
    part.step(_state(2, mode="balance", yaw=0.3))
    assert part.heading == pytest.approx(0.3)
    torque = part.step(_state(3, mode="balance", yaw=0.2))
    assert torque > 0                                           # turns back toward 0.3
    assert not part.set_heading(math.inf)


def test_the_stack_holds_the_outer_command_for_one_period():
    """With outer_loop_lag the balance controller tracks the lean the outer loop
    computed one period earlier: an explicit state of the diagram."""
    stack = ControlStack.load()
    assert stack.balance.lag_ns == PERIOD
    stack.request_mode("balance")
    c0 = stack.step(_sensors(0))
    assert stack.angle_command is c0.angle_command and stack.angle_command_ns == 0
    seen = []
    original = stack.balance.step
    stack.balance.step = lambda state, cmd, stamp: (seen.append((cmd, stamp)), original(state, cmd, stamp))[1]
    stack.step(_sensors(1))
    assert seen[0] == (c0.angle_command, 0)


def test_node_values_refuse_unknown_parameters():
    with pytest.raises(KeyError, match="no_such"):
        node_values("outer_loop", {"no_such": 1.0})


@pytest.mark.parametrize("model, lagged", [("ballbot_3d", True), ("ballbot_3d_arms", False)])
def test_outer_loop_lag_auto_takes_the_lag_only_where_the_cascade_stays_stable(model, lagged):
    part = BalancePart.load({"model": model})
    assert (part.lag_ns == PERIOD) is lagged, part.lag_reason
    assert ("on" if lagged else "off") in part.lag_reason
    assert BalancePart.load({"model": model, "outer_loop_lag": "off"}).lag_ns == 0
    with pytest.raises(ValueError, match="on, off or auto"):
        BalancePart.load({"outer_loop_lag": "sometimes"})


def _on_legs(k, status="ok", reset_ns=0):
    s = _sensors(k, status=status, reset_ns=reset_ns)
    return Sensors(s.stamp_ns, s.orientation, s.angular_velocity, s.joints, (True, True, True),
                   s.reset_ns, s.hw_status)


def test_a_fall_or_a_watchdog_clears_once_hw_sim_is_ok_again():
    """The estimator reports the leg controller's mode back to it: a latched ``fallen``
    or ``watchdog`` in that echo must not keep the legs in it after hw_sim's reset."""
    stack = ControlStack.load()
    stack.request_mode("balance")
    for k in range(3):
        stack.step(_sensors(k, status="fallen"))
    assert stack.mode == "fallen"
    stack.step(_on_legs(3, reset_ns=3 * PERIOD))
    stack.step(_on_legs(4, reset_ns=3 * PERIOD))
    assert stack.mode == "rest"
    ok, message = stack.request_mode("balance")
    assert ok, message
    # a watchdog latches, then recovers to rest on the legs with hw_sim ok (hysteresis)
    stack.step(_on_legs(5, status="watchdog", reset_ns=3 * PERIOD))
    assert stack.mode == "watchdog"
    recovery = stack.legs.core.p.watchdog_recovery_time
    k = 6
    while k * PERIOD * 1e-9 < 5 * PERIOD * 1e-9 + recovery + 0.05:
        stack.step(_on_legs(k, reset_ns=3 * PERIOD))
        k += 1
    assert stack.mode == "rest"
