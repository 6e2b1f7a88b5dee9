"""3D ballbot without arms, q = [theta_x, theta_y, phi_x, phi_y] (thesis 3.3.1).

Body roll phi_x and pitch phi_y (rad) with orientation R = R_y(phi_y) R_x(phi_x)
(see kinematics.py); ball angles chosen so that the ball centre is at
x = r (theta_x + phi_y), y = r (theta_y - phi_x), z = 0 (m). No slip, no yaw of ball or
body. The ball's angular velocity follows from rolling: w_ball = (-ydot/r, xdot/r, 0).
Body: rigid, CoM at R (0, 0, l), inertia diag(I'xx, I'yy, I'zz) about the CoM in the
body frame. Actuated: theta_x, theta_y (generalized forces J^T tau_motor, drive.py);
unactuated shape set: the body angles.
"""
from __future__ import annotations

import casadi as ca

from ..kinematics import body_rotation, rigid_body_kinetic_energy
from ..model import Model

Q_NAMES = ["theta_x", "theta_y", "phi_x", "phi_y"]


def ball_and_body(p: dict, q, qd, theta_x, theta_y, phi_x, phi_y):
    """Kinetic and potential energy of ball + body, the ball-centre position, R, and
    the mass moment m_w c + m_b com (kg m, its z times g is V)."""
    r = p["r"]
    center = ca.vertcat(r * (theta_x + phi_y), r * (theta_y - phi_x), 0)
    v = ca.jtimes(center, q, qd)
    w_ball = ca.vertcat(-v[1] / r, v[0] / r, 0)
    T_ball = 0.5 * p["m_w"] * ca.dot(v, v) + 0.5 * p["I_w"] * ca.dot(w_ball, w_ball)
    R = body_rotation(phi_x, phi_y)
    com = center + ca.mtimes(R, ca.vertcat(0, 0, p["l"]))
    T_body = rigid_body_kinetic_energy(p["m_b"], com, R, (p["I_xx"], p["I_yy"], p["I_zz"]), q, qd)
    V = p["m_b"] * p["g"] * com[2]
    return T_ball + T_body, V, center, R, p["m_w"] * center + p["m_b"] * com


def build(p: dict) -> Model:
    q = ca.SX.sym("q", 4)
    qd = ca.SX.sym("qd", 4)
    T, V, center, _, moment = ball_and_body(p, q, qd, q[0], q[1], q[2], q[3])
    return Model("ballbot_3d", Q_NAMES, q, qd, T, V, actuated_idx=[0, 1], position_idx=[0, 1],
                 shape_sets=[[2, 3]], friction_idx=[0, 1], params=p, position_expr=center[:2],
                 mass_moment_expr=moment)
