"""Command validation, the watchdog, sensors and determinism of the simulator core."""
import math

import numpy as np
import pytest

from ballbot_hw_sim.simulator import Simulator
from ballbot_hw_sim.sim_config import sim_config


def make(**overrides):
    return Simulator(sim_config(overrides))


@pytest.mark.parametrize("bad", [[math.nan, 0, 0, 0], [0, math.inf, 0, 0], [1, 2, 3],
                                 ["a", 0, 0, 0], [0, 0, 0, 0, 0]])
def test_non_finite_or_malformed_currents_are_refused(bad):
    sim = make(**{"initial.legs_down": True})
    sim.set_ball_currents([1.0, 1.0, 0.0, 0.0])
    result = sim.set_ball_currents(bad)
    assert not result.accepted
    assert np.allclose(sim.currents, [1.0, 1.0, 0.0, 0.0])   # never integrated
    events = sim.take_events()
    assert events and events[-1][0] == "error" and "refused" in events[-1][1]
    sim.step_control()
    assert np.all(np.isfinite(sim.X))


def test_other_commands_validate_and_saturate():
    sim = make()
    assert not sim.set_yaw_torque(math.nan).accepted
    r = sim.set_yaw_torque(100.0)
    assert r.accepted and r.saturated and sim.tau_yaw == pytest.approx(10.0)
    assert not sim.set_leg_velocities([0.0, math.inf, 0.0]).accepted
    assert not sim.set_leg_velocities([0.0, 0.0]).accepted
    assert not sim.set_arm_torques(["arm_left_1"], [1.0]).accepted      # no arms in ballbot_3d
    assert any("saturated" in text for level, text in sim.take_events() if level == "warn")


def test_arm_commands_and_limits():
    sim = make(model="ballbot_3d_arms", **{"initial.legs_down": True})
    assert "arm_right_2" in sim.joint_names
    assert not sim.set_arm_torques(["arm_left_1", "bogus"], [1.0, 1.0]).accepted
    assert not sim.set_arm_torques(["arm_left_1"], [math.nan]).accepted
    r = sim.set_arm_torques(["arm_left_1", "arm_right_1"], [50.0, 5.0])
    assert r.accepted and r.saturated
    for _ in range(400):                                     # 2 s pushing the left arm forward
        sim.set_ball_currents([0.0] * 4)
        sim.set_arm_torques(["arm_left_1", "arm_right_1"], [50.0, 5.0])   # every period
        m = sim.step_control()
    arms = sim.ground_truth()["arms"]
    assert arms[0] > 1.5                                     # swung forward ...
    assert arms[0] < sim.robot.arm_upper[0] + 0.1   # ... but held by its limit
    assert m.joint_names[-4:] == ["arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2"]


def test_watchdog_cuts_motors_and_deploys_legs():
    """Balancing start (legs up); commands stop: after watchdog_timeout (50 ms simulated)
    the motors are cut, the status says watchdog and the legs extend until the hoof
    switches close; a fresh command clears it."""
    sim = make(**{"initial.legs_down": False})
    for _ in range(4):
        sim.set_ball_currents([0.5, 0.5, 0.0, 0.0])
        sim.step_control()
    assert sim.status == "ok"
    t_last = sim.time
    fired = None
    for _ in range(40):
        sim.step_control()
        if sim.status == "watchdog" and fired is None:
            fired = sim.time
    assert fired is not None
    assert 0.05 - 1e-9 <= fired - t_last <= 0.05 + 1.0 / sim.control_rate + 1e-9
    assert np.all(sim.applied["currents"] == 0.0)
    assert np.all(sim.applied["v_leg"][~sim.hoof_contact] > 0.0)
    assert any(level == "error" and "watchdog" in text for level, text in sim.take_events())
    before = sim.leg_positions
    sim.step_control()
    assert np.all(sim.leg_positions > before)
    assert sim.set_ball_currents([0.0] * 4).accepted
    assert sim.status == "ok"


def test_a_silent_yaw_or_leg_controller_stops_its_actuator():
    """A yaw or leg controller that stops answering (dead, stalled) must not leave its
    last torque or speed applied: after command_timeout (simulated) that actuator is
    stopped and reported once; the ball motors, still commanded, keep balancing; the
    next command restores it."""
    sim = make(**{"initial.legs_down": False})
    timeout = sim.config.safety.command_timeout
    for _ in range(4):
        sim.set_ball_currents([0.0] * 4)
        sim.set_yaw_torque(3.0)
        sim.set_leg_velocities([-0.01] * 3)
        sim.step_control()
    sim.take_events()
    t_last, stopped = sim.time, None
    for _ in range(int(2 * timeout * sim.control_rate)):
        sim.set_ball_currents([0.0] * 4)              # only the ball commands go on
        sim.step_control()
        if stopped is None and sim.applied["tau_yaw"] == 0.0:
            stopped = sim.time
    assert stopped is not None and timeout - 1e-9 <= stopped - t_last <= timeout + 2.0 / sim.control_rate
    assert np.all(sim.applied["v_leg"] == 0.0) and sim.status == "ok"
    silent = [text for level, text in sim.take_events() if level == "error" and "silent" in text]
    assert sorted(t.split()[0] for t in silent) == ["leg_cmd", "yaw_cmd"]      # once each
    sim.set_yaw_torque(1.0)
    sim.set_ball_currents([0.0] * 4)
    sim.step_control()
    assert sim.applied["tau_yaw"] == 1.0
    assert any("yaw_cmd resumed" in text for _, text in sim.take_events())


def test_watchdog_deploys_legs_until_hoof_switches_close():
    """Legs lifted 2 cm off the floor, commands stop: the watchdog extends each leg
    until its hoof switch closes, then holds it; the robot ends resting on its legs."""
    sim = make(**{"initial.legs_down": True, "initial.pitch": 0.0})
    for _ in range(int(0.2 * sim.control_rate)):          # lift the legs 2 cm
        sim.set_ball_currents([0.0] * 4)
        sim.set_leg_velocities([-0.1, -0.1, -0.1])
        sim.step_control()
    sim.set_leg_velocities([0.0, 0.0, 0.0])
    assert not sim.hoof_contact.any() and sim.status == "ok"
    lifted = sim.leg_positions
    for _ in range(int(1.0 * sim.control_rate)):          # no more commands
        sim.step_control()
    assert sim.status == "watchdog"
    assert sim.hoof_contact.all()
    assert np.all(sim.leg_positions > lifted + 0.015)
    held = sim.leg_positions
    for _ in range(20):
        sim.step_control()
    np.testing.assert_allclose(sim.leg_positions, held, atol=1e-9)
    assert sim.lean_angle() < 0.01


def test_reset_validation_and_state():
    sim = make()
    assert not sim.reset(0.0, 0.0, 0.0, math.nan, 0.0, True).accepted
    assert not sim.reset(0.0, 0.0, 0.0, 0.0, 1.0, False).accepted      # beyond the fall angle
    inside = sim.reset(1.0, 2.0, 0.5, 0.0, 0.02, True)        # one of the lab's obstacles
    assert not inside.accepted and "overlap map" in inside.message
    assert sim.reset(1.0, 1.2, 0.5, 0.0, 0.02, True).accepted
    truth = sim.ground_truth()
    assert (truth["x"], truth["y"], truth["heading"]) == pytest.approx((1.0, 1.2, 0.5))
    assert truth["pitch"] == pytest.approx(0.02) and sim.hoof_contact.all()


def test_sensors_imu_and_encoders():
    sim = make(**{"initial.legs_down": True, "initial.pitch": 0.03, "initial.yaw": 1.0,
                  "imu.orientation_noise": 0.0, "imu.gyro_noise": 0.0, "imu.accel_noise": 0.0})
    for _ in range(300):                                     # settle on the legs
        sim.set_ball_currents([0.0] * 4)
        m = sim.step_control()
    pitch = sim.ground_truth()["pitch"]
    # at rest: the accelerometer reads g tilted by the lean
    assert m.imu.pitch == pytest.approx(0.03, abs=2e-3) and m.imu.yaw == pytest.approx(1.0, abs=1e-6)
    acc = m.imu.linear_acceleration
    assert np.linalg.norm(acc) == pytest.approx(9.81, rel=1e-2)
    assert acc[0] == pytest.approx(-9.81 * math.sin(pitch), abs=0.01)   # body x leans down
    res = sim.config.encoders.ball_resolution
    assert np.allclose(np.round(m.joint_position[:2] / res) * res, m.joint_position[:2])
    assert m.joint_names == ["ball_x", "ball_y", "yaw", "leg_1", "leg_2", "leg_3"]
    assert m.scan is None or len(m.scan) == 501


def _trajectory(seed, steps=300):
    sim = make(**{"initial.legs_down": False, "initial.pitch": 0.01, "seed": seed})
    sim.apply_disturbance(20.0, 5.0, 0.1)
    out = []
    for k in range(steps):
        m = sim.measurement
        # a noisy-sensor PD "controller": the result depends on the IMU noise stream
        i = 8.0 * m.imu.pitch + 1.5 * m.imu.angular_velocity[1]
        j = -8.0 * m.imu.roll - 1.5 * m.imu.angular_velocity[0]
        sim.set_ball_currents([i, i, j, j])
        m = sim.step_control()
        out.append([m.truth["x"], m.truth["y"], m.truth["pitch"], *m.joint_position])
        if m.scan is not None:
            out[-1].append(float(np.nansum(np.where(np.isfinite(m.scan), m.scan, 0.0))))
    return out


def test_same_seed_identical_different_seed_differs():
    a, b, c = _trajectory(1), _trajectory(1), _trajectory(2)
    assert a == b
    assert a != c
