"""Teleoperation and learn/repeat in the parts: the leg controller's mode rules, the
outer loop's laws and the yaw rate (ROS-free)."""
import math

import numpy as np
import pytest

from ballbot_control.estimator import EstimatedState
from ballbot_control.legs import LegInputs
from ballbot_control.outer_loop import Reference
from ballbot_control.parts import BALANCING_MODES, LegPart, OuterPart, YawPart

DT = 0.005


def _inputs(t, hoofs=(False, False, False), legs=(0.0, 0.0, 0.0)):
    return LegInputs(t, (0.0, 0.0), (0.0, 0.0), legs, hoofs, 0.0, "ok")


def _balancing_legs(mode="balance"):
    part = LegPart.load({"initial_mode": "balance"})
    part.core.step(_inputs(0.0))
    ok, _ = part.request(mode)
    assert ok and part.mode == mode
    return part


def _run_legs(part, t0, t1):
    events = []
    for k in range(int(round((t1 - t0) / DT))):
        part.core.step(_inputs(t0 + k * DT))
        events += part.core.events
    return events


def _state(k, mode, **fields):
    s = EstimatedState(stamp_ns=k * 5_000_000)
    s.mode = mode
    for key, v in fields.items():
        setattr(s, key, v)
    return s


def test_learn_repeat_and_teleop_are_balancing_modes():
    assert {"learn", "repeat", "teleop"} <= set(BALANCING_MODES)


@pytest.mark.parametrize("start", ["balance", "station_keep"])
def test_cmd_vel_starts_teleop_and_its_timeout_returns_to_station_keeping(start):
    part = _balancing_legs(start)
    timeout = part.core.p.teleop_timeout
    ok, why = part.cmd_vel()
    assert ok and part.mode == "teleop"
    events = _run_legs(part, 0.005, 0.2)
    assert any("teleoperation from " + start in e for e in events)
    part.cmd_vel()                                     # refreshed at t = 0.195
    _run_legs(part, 0.2, 0.195 + timeout - 0.01)
    assert part.mode == "teleop"
    events = _run_legs(part, 0.195 + timeout - 0.01, 0.195 + timeout + 0.02)
    assert part.mode == start
    assert any("teleoperation ended" in e and "keeping station" in e for e in events)


@pytest.mark.parametrize("mode,needle", [("navigate", "navigating"), ("learn", "learning"),
                                         ("repeat", "repeating")])
def test_cmd_vel_is_refused_with_the_reason_once_per_burst(mode, needle):
    part = _balancing_legs(mode)
    ok, why = part.cmd_vel()
    assert not ok and needle in why and part.mode == mode
    events = _run_legs(part, 0.005, 0.1)
    assert [e for e in events if e.startswith("cmd_vel ignored")] == [f"cmd_vel ignored: {why}"]
    part.cmd_vel()                                     # same burst: not said again
    assert not [e for e in _run_legs(part, 0.1, 0.2) if "ignored" in e]
    _run_legs(part, 0.2, 0.2 + part.core.p.teleop_timeout + 0.1)
    part.cmd_vel()                                     # a new burst: said again
    assert [e for e in _run_legs(part, 0.9, 0.95) if "ignored" in e]


def test_cmd_vel_at_rest_is_refused_and_velocity_mode_takes_it():
    part = LegPart.load({"initial_mode": "rest"})
    part.core.step(_inputs(0.0, (True, True, True), (0.2, 0.2, 0.2)))
    ok, why = part.cmd_vel()
    assert not ok and "resting" in why and part.mode == "rest"
    legs = _balancing_legs("velocity")
    assert legs.cmd_vel() == (True, "velocity") and legs.mode == "velocity"


def test_repeat_requested_again_while_repeating_is_said():
    part = _balancing_legs("repeat")
    ok, why = part.request("repeat")
    assert ok and "already repeating" in why


def test_teleop_twist_is_in_the_heading_frame_and_velocity_mode_in_odom():
    part = OuterPart.load()
    part.step(_state(1, "balance"))
    part.set_cmd_vel(0.3, 0.0)
    part.step(_state(2, "teleop", yaw=math.pi / 2))           # heading +y
    np.testing.assert_allclose(part.loop.v_cmd, [0.0, 0.3], atol=1e-12)
    part.step(_state(3, "velocity", yaw=math.pi / 2))
    np.testing.assert_allclose(part.loop.v_cmd, [0.3, 0.0], atol=1e-12)
    # teleop -> station mode: the stopping controller
    part.step(_state(4, "teleop", yaw=0.0, vx=0.3))
    part.step(_state(5, "balance", vx=0.3))
    assert part.loop.mode == "stopping"


def test_teleop_reference_turns_with_the_heading():
    """Commanding forward while the heading turns at w: the velocity reference turns at
    w too, and its feedforward includes the turn's acceleration w x v."""
    part = OuterPart.load()
    part.step(_state(0, "balance"))
    w, yaw = 0.5, 0.0
    part.set_cmd_vel(0.3, 0.0)
    def tracking(k):                                          # the robot on its reference
        loop = part.loop
        return _state(k, "teleop", yaw=yaw, yaw_rate=w, x=float(loop.x_ref[0]),
                      y=float(loop.x_ref[1]), vx=float(loop.v_ref[0]), vy=float(loop.v_ref[1]))
    for k in range(1, 1201):                                  # 6 s
        yaw += w * DT
        part.step(tracking(k))
    v_ref = part.loop.v_ref
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    assert np.linalg.norm(v_ref - 0.3 * heading) < 0.003
    a_turn = w * 0.3                                          # centripetal, m/s^2
    lean = part.step(tracking(1201))
    lean_plane = np.array([lean.pitch, -lean.roll])
    normal = np.array([-heading[1], heading[0]])
    assert lean_plane @ normal == pytest.approx(a_turn / part.loop.k_acc[0], rel=0.05)


def test_learn_is_a_damper_without_a_station():
    part = OuterPart.load()
    part.step(_state(1, "balance"))
    cmd = part.step(_state(2, "learn", x=1.0, y=-2.0))        # far from any station
    assert part.loop.mode == "compliant" and cmd.pitch == 0.0 and cmd.roll == 0.0
    cmd = part.step(_state(3, "learn", vx=0.2))
    assert cmd.pitch == pytest.approx(-part.loop.kd[0] * 0.2 * part.cfg.learn_damping)
    part.step(_state(4, "station_keep", vx=0.2))               # leaving learn: stop, then station
    assert part.loop.mode == "stopping"


def test_repeat_tracks_references_like_navigate():
    t = np.linspace(0.0, 1.0, 11)
    z = np.zeros((11, 2))
    ref = Reference(t, np.stack([0.1 * t, 0 * t], 1), z, z, z, z, z)
    part = OuterPart.load()
    part.step(_state(1, "repeat"))
    assert part.loop.mode == "station_keep"                   # no plan yet: keep station
    part.set_reference(ref)
    part.step(_state(2, "repeat"))
    assert part.loop.mode == "trajectory" and "reference" not in part.faults


def test_yaw_rate_follows_angular_z_in_teleop_only():
    part = YawPart.load()
    cfg = part.cfg
    part.step(_state(0, "balance"))
    assert part.set_yaw_rate(5.0) and not part.set_yaw_rate(math.nan)
    rates = []
    for k in range(1, 401):
        part.step(_state(k, "teleop", yaw=part.heading))
        rates.append(part.rate_ref)
    assert max(rates) == pytest.approx(cfg.max_rate)          # angular.z limited to max_rate
    ramp = cfg.max_rate / cfg.max_yaw_accel
    assert rates[int(ramp / DT) - 2] < cfg.max_rate            # reached at max_yaw_accel
    heading = part.heading
    for k in range(401, 801):                                  # teleop over: the turn stops
        part.step(_state(k, "balance", yaw=part.heading))
    assert part.rate_ref == 0.0
    turned_after = part.heading - heading
    assert turned_after == pytest.approx(0.5 * cfg.max_rate * ramp, rel=0.02)
