"""Planar cart-pole, q = [x, phi].

x (m): cart position, actuated by a horizontal force (N). phi (rad): pole lean from the
upright, positive toward +x; pole CoM at (x + l sin phi, l cos phi). Unactuated shape
variable phi, position variable x.
"""
from __future__ import annotations

import casadi as ca

from ..model import Model


def build(p: dict) -> Model:
    q = ca.SX.sym("q", 2)
    qd = ca.SX.sym("qd", 2)
    x, phi = q[0], q[1]
    xd, phid = qd[0], qd[1]
    pole = ca.vertcat(x + p["l"] * ca.sin(phi), p["l"] * ca.cos(phi))
    v = ca.jtimes(pole, q, qd)
    T = 0.5 * p["m_c"] * xd ** 2 + 0.5 * p["m_p"] * ca.dot(v, v) + 0.5 * p["I_p"] * phid ** 2
    V = p["m_p"] * p["g"] * pole[1]
    return Model("cart_pole", ["x", "phi"], q, qd, T, V, actuated_idx=[0], position_idx=[0],
                 shape_sets=[[1]], friction_idx=[0], params=p, position_expr=x)
