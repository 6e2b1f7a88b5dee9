"""Ball drive: currents <-> torques, and the eq. 3.7 Jacobian derived by virtual work."""
import casadi as ca
import numpy as np

from ballbot_dynamics import load_model, load_params
from ballbot_dynamics import drive
from ballbot_dynamics.kinematics import body_rotation, vee
from ballbot_dynamics.lagrange import time_derivative


def test_currents_round_trip(rng):
    p = load_params("ballbot")
    tau = rng.uniform(-20, 20, (50, 2))
    i = drive.ball_torques_to_currents(tau, p)
    assert i.shape == (50, 4)
    assert np.allclose(i[:, 0], i[:, 1]) and np.allclose(i[:, 2], i[:, 3])
    tx, ty = drive.currents_to_ball_torques(i, p)
    assert np.allclose(np.stack([tx, ty], -1), tau)
    # K_t per drive direction: 1 A in both motors of a pair gives K_t on the ball
    tx, ty = drive.currents_to_ball_torques([1.0, 1.0, 0.0, 0.0], p)
    assert np.isclose(tx, p["K_t"]) and ty == 0.0


def test_jacobian_matches_kinematics(rng):
    q, qd = ca.SX.sym("q", 4), ca.SX.sym("qd", 4)
    r = 0.106
    R = body_rotation(q[2], q[3])
    w_body = vee(ca.mtimes(time_derivative(R, q, qd), R.T))  # world frame
    v = ca.jtimes(ca.vertcat(r * (q[0] + q[3]), r * (q[1] - q[2]), 0), q, qd)
    w_ball = ca.vertcat(-v[1] / r, v[0] / r, 0)
    w_rel = w_ball - w_body
    rates = ca.vertcat(ca.dot(R[:, 1], w_rel), -ca.dot(R[:, 0], w_rel))
    J_sym = ca.Function("J", [q], [ca.jacobian(rates, qd)])
    for _ in range(20):
        qq = rng.uniform(-1, 1, 4)
        J_full = drive.drive_jacobian_full(qq[2], qq[3])
        assert np.allclose(np.asarray(J_sym(qq)), J_full, atol=1e-12)
    assert np.allclose(drive.drive_jacobian(0.0, 0.0), np.eye(2))


def test_virtual_work_and_inverse(rng):
    p = load_params("ballbot")
    for _ in range(10):
        phx, phy = rng.uniform(-0.3, 0.3, 2)
        tau = rng.uniform(-10, 10, 2)
        u = drive.motor_torques_to_generalized_forces(tau, phx, phy)
        thd = rng.uniform(-1, 1, 2)
        # power of the motors with the body at rest equals u . thd
        assert np.isclose(tau @ (drive.drive_jacobian(phx, phy) @ thd), u @ thd)
        assert np.allclose(drive.generalized_forces_to_motor_torques(u, phx, phy), tau)
        currents = drive.generalized_forces_to_currents(u, phx, phy, p)
        assert np.allclose(drive.currents_to_generalized_forces(currents, phx, phy, p), u)
    # vectorized over body angles
    J = drive.drive_jacobian(np.zeros(5), np.linspace(-0.2, 0.2, 5))
    assert J.shape == (5, 2, 2)
    # the batched solve and the one-state path (solved by hand) agree
    phx, phy = rng.uniform(-0.3, 0.3, (2, 6))
    u = rng.uniform(-10, 10, (6, 2))
    batched = drive.generalized_forces_to_currents(u, phx, phy, p)
    one_by_one = [drive.generalized_forces_to_currents(u[i], phx[i], phy[i], p) for i in range(6)]
    assert batched.shape == (6, 4)
    assert np.allclose(batched, one_by_one, rtol=1e-12, atol=1e-12)


def test_drive_moves_the_ball_and_tilts_the_body_back():
    """Current on the x pair rolls the ball toward +x and, by reaction, pitches the body
    back (phi_y'' < 0); the y pair rolls it toward +y and rolls the body toward -y
    (phi_x'' > 0)."""
    model = load_model("ballbot_3d")
    p = model.params
    u = drive.currents_to_generalized_forces([2.0, 2.0, 0.0, 0.0], 0.0, 0.0, p)
    assert np.allclose(u, [2 * p["K_t"], 0.0])
    qdd = model.forward_dynamics(np.zeros(4), np.zeros(4), u)
    assert p["r"] * (qdd[0] + qdd[3]) > 0 and qdd[3] < 0 and np.allclose(qdd[[1, 2]], 0)
    u = drive.currents_to_generalized_forces([0.0, 0.0, 2.0, 2.0], 0.0, 0.0, p)
    qdd = model.forward_dynamics(np.zeros(4), np.zeros(4), u)
    assert p["r"] * (qdd[1] - qdd[2]) > 0 and qdd[2] > 0 and np.allclose(qdd[[0, 3]], 0)
