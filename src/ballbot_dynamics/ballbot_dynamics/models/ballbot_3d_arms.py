"""3D ballbot with two 2-DOF arms, 8 DOF (thesis 3.3.2, Appendix A).

q = [theta_x, theta_y, arm_left_1, arm_left_2, arm_right_1, arm_right_2, phi_x, phi_y].
Ball and body as in ballbot_3d (body: rigid cylinder, m_b, l, I' from Table A.1).
Each arm: a massless link of length l_a from its shoulder, at body-frame offset
(0, +d_y, d_z) (left) or (0, -d_y, d_z) (right), to a point mass m_a; optionally the
end body also carries the Table A.1 arm inertias diag(I_a_xx, I_a_yy, I_a_zz) in the arm
frame (set them to 0 for the thesis's pure point masses).

Arm frame, body-relative: A = R_y(-a1) R_x(a2); the arm points along A (0, 0, -1):
  direction = (sin a1 cos a2, sin a2, -cos a1 cos a2)   (body frame)
  joint 1 (a1, about the body y axis through the shoulder): 0 hanging straight down,
    +pi/2 pointing forward (+x);
  joint 2 (a2, about the swung arm's x axis): positive moves the end mass toward +y
    (left) for BOTH arms (same sign on both sides, as in the thesis's eqs. B.19/B.20,
    where both arms have the same gravity Jacobian).
At the hanging-down origin each arm's two joints move the end mass forward and
sideways, so dG_body/d(a1, a2) = m_a g l_a [[0, 1], [-1, 0]] is invertible (property (h)).
Shape sets: body [phi_x, phi_y] (unactuated), left arm, right arm (actuated).
"""
from __future__ import annotations

import casadi as ca

from ..kinematics import rot_x, rot_y, rigid_body_kinetic_energy
from ..model import Model
from .ballbot_3d import ball_and_body

Q_NAMES = ["theta_x", "theta_y", "arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2",
           "phi_x", "phi_y"]


def arm_direction(a1, a2):
    """Arm frame relative to the body (3x3); the arm points along its -z column."""
    return ca.mtimes(rot_y(-a1), rot_x(a2))


def build(p: dict) -> Model:
    q = ca.SX.sym("q", 8)
    qd = ca.SX.sym("qd", 8)
    T, V, center, R, moment = ball_and_body(p, q, qd, q[0], q[1], q[6], q[7])
    inertia = (p["I_a_xx"], p["I_a_yy"], p["I_a_zz"])
    for side, (i1, i2) in ((+1.0, (2, 3)), (-1.0, (4, 5))):
        A = ca.mtimes(R, arm_direction(q[i1], q[i2]))
        shoulder = center + ca.mtimes(R, ca.vertcat(0, side * p["d_y"], p["d_z"]))
        end = shoulder + ca.mtimes(A, ca.vertcat(0, 0, -p["l_a"]))
        T = T + rigid_body_kinetic_energy(p["m_a"], end, A, inertia, q, qd)
        V = V + p["m_a"] * p["g"] * end[2]
        moment = moment + p["m_a"] * end
    return Model("ballbot_3d_arms", Q_NAMES, q, qd, T, V, actuated_idx=range(6),
                 position_idx=[0, 1], shape_sets=[[6, 7], [2, 3], [4, 5]], friction_idx=[0, 1],
                 params=p, position_expr=center[:2], mass_moment_expr=moment)
