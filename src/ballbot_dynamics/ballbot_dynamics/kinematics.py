"""Rotations and rigid-body kinetic energy on CasADi symbols (REP-103 axes).

World frame at the ball centre: x forward, y left, z up. Body orientation
R = R_y(phi_y) R_x(phi_x): pitch about the world y axis, then roll about the pitched
body x axis. This is the order whose kinetic energy reproduces the thesis's eqs. 3.3,
3.8, 3.9: the body pitch-rate inertia is I'zz + (m_b l^2 + I'yy - I'zz) cos^2(phi_x)
(the g3 C^2(phi_x) term of M_44) while the roll-rate inertia stays constant. A positive
pitch leans the body toward +x, a positive roll toward -y.
"""
from __future__ import annotations

import casadi as ca

from .lagrange import time_derivative

__all__ = ["rot_x", "rot_y", "body_rotation", "vee", "body_angular_velocity",
           "rigid_body_kinetic_energy"]


def rot_x(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def rot_y(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def body_rotation(phi_x, phi_y):
    """Body-to-world rotation for roll phi_x and pitch phi_y (see module docstring)."""
    return ca.mtimes(rot_y(phi_y), rot_x(phi_x))


def vee(W):
    """Vector of a skew-symmetric 3x3 matrix."""
    return ca.vertcat(W[2, 1], W[0, 2], W[1, 0])


def body_angular_velocity(R, q, qd):
    """Angular velocity in the rotating frame, vee(R^T dR/dt)."""
    return vee(ca.mtimes(R.T, time_derivative(R, q, qd)))


def rigid_body_kinetic_energy(mass, p, R, inertia_diag, q, qd):
    """1/2 m |dp/dt|^2 + 1/2 w^T I w, p the CoM (world), I diagonal about the CoM in R."""
    v = time_derivative(p, q, qd)
    T = 0.5 * mass * ca.dot(v, v)
    if R is not None and any(float(i) != 0.0 for i in inertia_diag):
        w = body_angular_velocity(R, q, qd)
        T = T + 0.5 * sum(float(i) * w[k] ** 2 for k, i in enumerate(inertia_diag))
    return T
