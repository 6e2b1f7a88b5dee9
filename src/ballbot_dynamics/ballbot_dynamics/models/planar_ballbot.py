"""Planar ballbot, q = [theta, phi] (thesis Fig. 3.5).

theta (rad): ball angle relative to the body (what the drive encoders measure), the
actuated position variable; phi (rad): body lean from the vertical, positive toward +x,
the unactuated shape variable. The ball rolls without slip: ball centre x = r (theta + phi),
absolute ball rotation theta + phi. Body CoM at (x + l sin phi, l cos phi); I_b = I'yy
about the body CoM (Table 3.1). Generalized forces [tau, 0], tau the drive torque between
body and ball.
"""
from __future__ import annotations

import casadi as ca

from ..model import Model


def build(p: dict) -> Model:
    q = ca.SX.sym("q", 2)
    qd = ca.SX.sym("qd", 2)
    theta, phi = q[0], q[1]
    r, l = p["r"], p["l"]
    x = r * (theta + phi)
    ball_rate = qd[0] + qd[1]
    body = ca.vertcat(x + l * ca.sin(phi), l * ca.cos(phi))
    vb = ca.jtimes(body, q, qd)
    xd = r * ball_rate
    T = (0.5 * p["m_w"] * xd ** 2 + 0.5 * p["I_w"] * ball_rate ** 2
         + 0.5 * p["m_b"] * ca.dot(vb, vb) + 0.5 * p["I_yy"] * qd[1] ** 2)
    V = p["m_b"] * p["g"] * body[1]
    return Model("planar_ballbot", ["theta", "phi"], q, qd, T, V, actuated_idx=[0],
                 position_idx=[0], shape_sets=[[1]], friction_idx=[0], params=p,
                 position_expr=x)
