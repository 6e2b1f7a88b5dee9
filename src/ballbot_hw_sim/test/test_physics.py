"""Physics of the simulator core (no ROS): fall rate, rest on the legs, pushes, yaw, legs."""
import math

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from ballbot_dynamics.kinematics import body_rotation
from ballbot_dynamics import legs
from ballbot_hw_sim.simulator import Simulator
from ballbot_hw_sim.sim_config import sim_config


def make(**overrides):
    return Simulator(sim_config(overrides))


def run(sim, seconds, currents=(0.0, 0.0, 0.0, 0.0), until=None):
    for _ in range(int(round(seconds * sim.control_rate))):
        sim.set_ball_currents(currents)
        sim.step_control()
        if until is not None and until(sim):
            break


def test_zero_command_fall_matches_linearization_and_is_reported():
    """From a 0.01 rad pitch at rest with zero currents (friction off: the model's
    linearization is friction-free), the lean follows the linearization's prediction
    x(t) = expm(A t) x0, i.e. phi0 cosh(lambda t) with the unstable eigenvalue lambda
    ~ 4.95 1/s of Table 3.1, and the fall beyond 30 deg is detected and reported."""
    sim = make(**{"initial.legs_down": False, "initial.pitch": 0.01, "friction": False,
                  "drive.body_reaction": False})
    A, _ = sim.model.linearize()
    lam = max(np.linalg.eigvals(A).real)
    assert lam == pytest.approx(4.95, abs=0.01)
    x0 = sim.X[: 2 * sim.model.n].copy()          # phi_y = 0.01, theta_x = -0.01 (ball at 0)
    assert x0[sim.plant.i_phi_y] == 0.01 and np.all(x0[sim.model.n:] == 0)
    i_phi = sim.plant.i_phi_y
    for _ in range(80):                          # 0.4 s, lean stays below 0.04 rad
        sim.set_ball_currents([0.0] * 4)
        sim.step_control()
        predicted = expm(A * sim.time) @ x0
        assert sim.q[i_phi] == pytest.approx(predicted[i_phi], rel=2e-3)
        assert sim.q[0] == pytest.approx(predicted[0], rel=5e-3, abs=1e-5)
    growth = math.acosh(sim.q[i_phi] / 0.01) / sim.time
    pitch_lambda = [ev.real for ev in np.linalg.eigvals(A) if ev.real > 4.9]
    assert min(abs(growth - e) for e in pitch_lambda) < 0.005
    assert sim.status == "ok"
    run(sim, 1.0, until=lambda s: s.fallen)
    assert sim.fallen and sim.status == "fallen"
    assert 0.7 < sim.time < 1.2
    events = sim.take_events()
    assert any(level == "error" and "fallen" in text for level, text in events)
    # motors off and the robot stays where it fell
    frozen = sim.X.copy()
    run(sim, 0.2, currents=(5.0, 5.0, 5.0, 5.0))
    np.testing.assert_array_equal(sim.X, frozen)


def test_legs_down_rests_statically():
    """On the legs with zero currents the robot settles and stays at rest with the
    lean its leg lengths set (legs-adjust geometry), never falling."""
    roll, pitch = -0.02, 0.01
    sim = make(**{"initial.legs_down": True, "initial.roll": roll, "initial.pitch": pitch})
    x0, y0 = sim.ground_truth()["x"], sim.ground_truth()["y"]
    run(sim, 3.0)
    truth = sim.ground_truth()
    assert sim.status == "ok"
    assert abs(truth["roll"] - roll) < 2e-3 and abs(truth["pitch"] - pitch) < 2e-3
    assert np.max(np.abs(sim.qd)) < 1e-3
    assert math.hypot(truth["x"] - x0, truth["y"] - y0) < 5e-3
    assert sim.hoof_contact.all()
    # and it keeps still
    before = sim.X.copy()
    run(sim, 1.0)
    assert np.max(np.abs(sim.X[: 2 * sim.model.n] - before[: 2 * sim.model.n])) < 1e-4


def _momentum_quantities(sim):
    """(ball velocity, body CoM velocity), map frame, from the model's kinematics."""
    model, pl = sim.model, sim.plant
    q = ca.SX.sym("q", model.n)
    qd = ca.SX.sym("qd", model.n)
    center = ca.vertcat(model.f_position(q), 0)
    com = center + ca.mtimes(body_rotation(q[pl.i_phi_x], q[pl.i_phi_y]),
                             ca.DM([0, 0, model.params["l"]]))
    f = ca.Function("v", [q, qd], [ca.jtimes(center, q, qd), ca.jtimes(com, q, qd)])
    vb, vc = (np.array(v).ravel()[:2] for v in f(sim.q, sim.qd))
    c, s = math.cos(sim.yaw0), math.sin(sim.yaw0)
    rot = np.array([[c, -s], [s, c]])
    return rot @ vb, rot @ vc


@pytest.mark.parametrize("height", [0.0, 1.2])
def test_push_changes_horizontal_momentum_by_impulse(height):
    """A push F for dt changes the horizontal momentum of ball + body by F dt plus the
    floor's friction impulse on the ball. With no drive torque and no ball friction
    the body exerts no torque on the ball about its centre, so the ball's spin balance
    I_w dw/dt = r x f_floor gives the floor force f_floor = -(I_w / r^2) a_ball: hence
        m_w dv_ball + m_b dv_com = F dt - (I_w / r^2) dv_ball        (exact, any dt),
    equivalently the generalized momentum conjugate to theta (dL/dtheta_dot, theta the
    cyclic ball coordinates) changes by J_p^T F dt = r F dt. Checked in the map frame
    with the drive unit rotated (yaw0 = 0.7) and for a push at the CoM and above it.
    Fails for a wrong force frame, Jacobian, duration or missing application."""
    sim = make(**{"initial.legs_down": False, "friction": False, "initial.yaw": 0.7})
    p = sim.params
    F, duration = np.array([60.0, -25.0]), 0.2
    vb0, vc0 = _momentum_quantities(sim)
    pgen0 = sim.model.mass_matrix(sim.q) @ sim.qd
    assert sim.apply_disturbance(F[0], F[1], duration, height).accepted
    for _ in range(int(round(duration * sim.control_rate))):
        sim.set_ball_currents([0.0] * 4)
        sim.step_control()
    assert sim.push_ticks_left == 0 and sim.status == "ok"
    vb1, vc1 = _momentum_quantities(sim)
    dP = p["m_w"] * (vb1 - vb0) + p["m_b"] * (vc1 - vc0)
    floor_impulse = -(p["I_w"] / p["r"] ** 2) * (vb1 - vb0)
    np.testing.assert_allclose(dP - floor_impulse, F * duration, rtol=1e-6, atol=1e-6)
    assert np.linalg.norm(floor_impulse) > 1e-3 * np.linalg.norm(F * duration)  # non-trivial
    # generalized momentum of the ball coordinates, drive-unit frame
    c, s = math.cos(0.7), math.sin(0.7)
    F_drive = np.array([c * F[0] + s * F[1], -s * F[0] + c * F[1]])
    dpgen = sim.model.mass_matrix(sim.q) @ sim.qd - pgen0
    np.testing.assert_allclose(dpgen[sim.plant.i_theta], p["r"] * F_drive * duration, rtol=1e-6)


def _generalized_impulse(height, force, dt):
    """(sim, the change of M qd a push of ``force`` N along x for ``dt`` s at ``height``
    makes, against the same 5 ms run without it)."""
    runs = []
    for push in (False, True):
        sim = make(**{"initial.legs_down": False, "friction": False, "initial.pitch": 0.005})
        if push:
            sim.apply_disturbance(force, 0.0, dt, height)
        sim.set_ball_currents([0.0] * 4)
        sim.step_control()                               # 5 ms = the push duration
        runs.append(sim.model.mass_matrix(sim.q) @ sim.qd)
    return sim, runs[1] - runs[0]


def test_push_generalized_impulse_on_body_rows():
    """For a short push the change of generalized momentum M qd, compared with the same
    run without the push, is J_p^T F dt, J_p the Jacobian of the pushed body point:
    the lever arm (r + h) about the floor contact shows up on the body-angle rows."""
    h, F, dt = 1.0, 80.0, 0.005
    sim, dp = _generalized_impulse(h, F, dt)
    i_phi_y = sim.plant.i_phi_y
    # J_p^T F: x = r (theta_x + phi_y) + h sin(phi_y) at phi_x = 0
    expected = np.zeros(sim.model.n)
    expected[0] = sim.params["r"] * F * dt
    expected[i_phi_y] = (sim.params["r"] + h) * F * dt
    np.testing.assert_allclose(dp, expected, rtol=2e-3, atol=1e-5)


def test_disturbance_validation():
    sim = make()
    assert not sim.apply_disturbance(math.nan, 0.0, 0.1).accepted
    assert not sim.apply_disturbance(10.0, 0.0, -1.0).accepted
    assert not sim.apply_disturbance(1e6, 0.0, 0.1).accepted
    assert not sim.apply_disturbance(10.0, 0.0, 0.1, height=-0.5).accepted      # below the ball
    assert sim.apply_disturbance(10.0, 0.0, 0.1).accepted


def test_yaw_dof_follows_motor_torque():
    """I'zz psi'' = tau - friction: with friction zeroed a constant torque gives
    psi = tau t^2 / (2 I'zz), and the joint and IMU heading show it."""
    sim = make(**{"yaw.viscous": 0.0, "yaw.coulomb": 0.0, "initial.yaw": 0.3})
    tau, T = 0.5, 1.0
    for _ in range(int(T * sim.control_rate)):
        sim.set_ball_currents([0.0] * 4)
        sim.set_yaw_torque(tau)
        m = sim.step_control()
    expected = tau * T ** 2 / (2 * sim.params["I_zz"])
    assert sim.psi == pytest.approx(expected, rel=1e-3)
    assert m.joint_position[2] == pytest.approx(expected, abs=1e-3)
    assert m.imu.yaw == pytest.approx(math.atan2(math.sin(0.3 + expected), math.cos(0.3 + expected)),
                                      abs=5e-3)
    assert m.imu.angular_velocity[2] == pytest.approx(tau * T / sim.params["I_zz"], rel=1e-2)


def test_drive_currents_move_the_ball_on_legs():
    """On the legs (casters), a positive x-pair current rolls the robot towards +x of
    the drive unit; the current limit saturates and is reported."""
    sim = make(**{"initial.legs_down": True})
    result = sim.set_ball_currents([100.0, 100.0, 0.0, 0.0])
    assert result.accepted and result.saturated
    limit = sim.robot.drive_max_current
    assert np.allclose(sim.currents, [limit, limit, 0.0, 0.0])
    x0 = sim.ground_truth()["x"]
    run(sim, 0.5, currents=(2.0, 2.0, 0.0, 0.0))
    truth = sim.ground_truth()
    assert truth["vx"] > 0.01 and truth["x"] > x0
    assert abs(truth["vy"]) < 1e-3 * abs(truth["vx"]) + 1e-6


def test_leg_geometry_linearization_and_rest_tilt():
    sim = make()
    g = sim.leg_geometry
    K, c = legs.leg_linearization(g)
    assert K[0, 0] == pytest.approx(0.0, abs=1e-12)        # leg 1 changes the pitch only
    assert abs(K[1, 0]) > 0.1 and abs(K[2, 0]) > 0.1        # legs 2, 3 both
    for roll, pitch in [(0.01, -0.02), (-0.03, 0.0)]:
        exact = legs.touch_lengths(g, roll, pitch)
        assert np.allclose(K @ [roll, pitch] + c, exact, atol=5e-4)
        r, p, resid = legs.tilt_from_lengths(g, exact)
        assert (r, p) == pytest.approx((roll, pitch), abs=1e-9)
    np.testing.assert_allclose(legs.hoof_heights(g, 0.0, 0.0, c), 0.0, atol=1e-12)


def test_legs_retract_stall_at_body_and_lift_robot_off():
    """Legs move at the commanded (limited) speed, stop at the body when fully up, and
    hoof switches open once the legs leave the floor."""
    sim = make(**{"initial.legs_down": True})
    assert sim.hoof_contact.all()
    for _ in range(int(4.0 * sim.control_rate)):
        sim.set_ball_currents([0.0] * 4)
        sim.set_leg_velocities([-1.0, -1.0, -1.0])      # saturated at max_speed
        sim.step_control()
        if sim.fallen:
            break
    assert np.allclose(sim.leg_positions, 0.0)
    assert not sim.hoof_contact.any()
    assert np.allclose(sim.v_leg, -sim.robot.leg_max_speed)


def test_legs_adjust_with_k_leg_sets_the_tilt():
    """Leg speeds v = K_leg omega (the legs-adjust map of legs.py) tilt the resting body
    at the rate omega = (roll rate, pitch rate): the leg lengths set the lean, all hoofs
    stay on the floor with moderate forces."""
    sim = make(**{"initial.legs_down": True})
    K, _ = legs.leg_linearization(sim.leg_geometry)
    omega = np.array([0.01, -0.02])                         # rad/s, heading frame
    for _ in range(int(1.0 * sim.control_rate)):
        sim.set_ball_currents([0.0] * 4)
        sim.set_leg_velocities(K @ omega)
        sim.step_control()
    sim.set_leg_velocities([0.0, 0.0, 0.0])
    run(sim, 1.0)
    truth = sim.ground_truth()
    assert truth["roll"] == pytest.approx(0.01, abs=2e-3)
    assert truth["pitch"] == pytest.approx(-0.02, abs=2e-3)
    assert sim.hoof_contact.all() and np.sum(sim.N) < 0.5 * sim._weight
    r, p, _ = legs.tilt_from_lengths(sim.leg_geometry, sim.leg_positions)
    assert (r, p) == pytest.approx((truth["roll"], truth["pitch"]), abs=2e-3)


def test_extending_leg_stalls_at_stall_force():
    """A leg driven down at full speed against the floor stops once its hoof force
    reaches the stall force (the screw motor stalls) and then holds; one leg pushed
    alone clamps the body between the legs and the ball (which the model keeps on
    the floor), so the excess over the robot's weight is reported."""
    sim = make(**{"initial.legs_down": True})
    stall = sim.robot.leg_stall_force
    s0 = sim.leg_positions[0]
    history = []
    for _ in range(int(2.0 * sim.control_rate)):
        sim.set_ball_currents([0.0] * 4)
        sim.set_leg_velocities([0.1, 0.0, 0.0])
        sim.step_control()
        history.append((sim.leg_positions[0], sim.N[0]))
    s_end, n_end = history[-1]
    assert abs(history[-100][0] - s_end) < 1e-9            # stopped for the last 0.5 s
    assert 0.0 < s_end - s0 < 0.02                          # not the 0.2 m commanded
    assert n_end >= 0.9 * stall
    assert sim.status == "ok" and sim.hoof_contact.all()
    assert any("lift off" in text for level, text in sim.take_events() if level == "warn")


def test_a_kick_at_the_ball_rolls_it_from_under_the_body_a_shove_tips_the_body():
    """Motors off, friction off, upright at rest: the same 100 N for 0.05 s at the ball
    (5 cm below its centre) moves the ball forward and leaves the body leaning back; at
    the shoulder it tips the body forward. The kick's generalized force is the virtual
    work of a point of the rolling ball: the ball centre gets (r + h) / r of the force."""
    def push(height):
        sim = make(**{"initial.legs_down": False, "friction": False})
        assert sim.apply_disturbance(100.0, 0.0, 0.05, height).accepted
        run(sim, 0.05)
        return sim
    kick, shove = push(-0.05), push(1.3)
    pl = kick.plant
    assert kick.ball_motion()[1][0] > 0.02 and kick.q[pl.i_phi_y] < 0     # ball out in front
    assert shove.q[pl.i_phi_y] > 0.004                                     # body tipped forward
    assert abs(kick.q[pl.i_phi_y]) < shove.q[pl.i_phi_y]
    sim = make(**{"initial.legs_down": False})
    too_low = sim.apply_disturbance(10.0, 0.0, 0.1, -0.2)
    assert not too_low.accepted and "kick" in too_low.message
    assert "the ball" in sim.apply_disturbance(10.0, 0.0, 0.1, -0.05).message


def test_kick_generalized_impulse_is_the_rolling_points():
    """A short kick F at the ball, h below its centre: the generalized impulse is
    (r + h) F dt on theta_x and on phi_y (the kicked point of the rolling ball moves at
    (1 + h / r) x'), compared with the same run without the kick."""
    h, F, dt = -0.05, 80.0, 0.005
    sim, dp = _generalized_impulse(h, F, dt)
    r = sim.params["r"]
    expected = np.zeros(sim.model.n)
    expected[0] = expected[sim.plant.i_phi_y] = (r + h) * F * dt
    np.testing.assert_allclose(dp, expected, rtol=3e-3, atol=1e-5)
