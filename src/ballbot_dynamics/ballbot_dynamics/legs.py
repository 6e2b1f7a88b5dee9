"""The three legs' geometry and the rest-tilt relation (robot description, ROS-free).

Geometry (body frame: origin at the ball centre, z along the body axis, x towards the
body's front, i.e. its heading). Leg i (i = 1, 2, 3) is a screw whose axis starts at
the attachment point

    a_i = (rho cos alpha_i, rho sin alpha_i, h_a)

and runs along the unit direction (down and outwards by the splay angle beta)

    d_i = (sin beta cos alpha_i, sin beta sin alpha_i, -cos beta).

The hoof sits at ``a_i + s_i d_i``, ``s_i`` the leg position (m, 0 = retracted, the
motor stalls at the body there; ``max_length`` fully extended). With the default
azimuths alpha = (0, 120, -120) degrees, leg 1 is at the front: it changes the pitch
only, legs 2 and 3 both angles (thesis 3.5, legs-adjust).

Tilt convention: the body orientation relative to the world is R = Rz(yaw) Ry(pitch)
Rx(roll) (ZYX Euler angles, i.e. the IMU's roll and pitch in the body's heading
frame). The height of a body point p above the floor (the floor is at z = -r in the
ball-centre frame, r the ball radius) is ``r + n . p`` with the third row of R,

    n(roll, pitch) = (-sin pitch, cos pitch sin roll, cos pitch cos roll),

independent of the heading. So a hoof touches the floor when

    s_i = -(r + n . a_i) / (n . d_i)                      (``touch_lengths``)

and its linearization at zero tilt is the legs-adjust relation of the thesis,
``s ~= K_leg [roll, pitch] + c_leg`` (``leg_linearization``).

The numbers are the robot's (``config/robot.yaml``, ``legs:``; read with
``ballbot_dynamics.robot.load_robot``): the simulator integrates the contact of these
hoofs (``hoof_heights_expr``, its floor contact model in ballbot_hw_sim.plant) and the
leg controller levels the body with ``leg_linearization``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["LegGeometry", "floor_normal_row", "hoof_points_body", "hoof_heights",
           "touch_lengths", "leg_linearization", "tilt_from_lengths", "hoof_heights_expr"]


@dataclass(frozen=True)
class LegGeometry:
    """Leg mechanism numbers (robot.yaml ``legs``) plus the ball radius (model)."""
    azimuths: tuple[float, float, float]   # rad, alpha_i in the body frame
    attach_radius: float                   # m, rho
    attach_height: float                   # m, h_a above the ball centre along the body axis
    splay: float                           # rad, beta, screw axis from the body axis
    max_length: float                      # m, fully extended leg position
    ball_radius: float                     # m, r (from the model parameters)

    def __post_init__(self):
        if len(self.azimuths) != 3:
            raise ValueError("LegGeometry: exactly three leg azimuths expected")
        for name in ("attach_radius", "attach_height", "max_length", "ball_radius"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"LegGeometry: {name} must be finite and > 0, got {value!r}")
        if not (0.0 <= self.splay < math.pi / 2):
            raise ValueError(f"LegGeometry: splay must be in [0, pi/2), got {self.splay!r}")

    @property
    def attach(self) -> np.ndarray:
        """a_i, (3, 3) rows in the body frame (m)."""
        a = np.asarray(self.azimuths, float)
        return np.stack([self.attach_radius * np.cos(a), self.attach_radius * np.sin(a),
                         np.full(3, self.attach_height)], axis=1)

    @property
    def direction(self) -> np.ndarray:
        """d_i, (3, 3) unit rows in the body frame."""
        a = np.asarray(self.azimuths, float)
        sb, cb = math.sin(self.splay), math.cos(self.splay)
        return np.stack([sb * np.cos(a), sb * np.sin(a), np.full(3, -cb)], axis=1)


def floor_normal_row(roll, pitch) -> np.ndarray:
    """n = third row of Ry(pitch) Rx(roll): body point p is r + n.p above the floor."""
    return np.array([-math.sin(pitch), math.cos(pitch) * math.sin(roll),
                     math.cos(pitch) * math.cos(roll)])


def hoof_points_body(geom: LegGeometry, lengths: Sequence[float]) -> np.ndarray:
    """Hoof positions (3, 3) in the body frame for leg positions ``lengths`` (m)."""
    s = np.asarray(lengths, float).reshape(3, 1)
    return geom.attach + s * geom.direction


def hoof_heights(geom: LegGeometry, roll: float, pitch: float,
                 lengths: Sequence[float]) -> np.ndarray:
    """Height (m) of each hoof above the floor (negative: pressed into it)."""
    n = floor_normal_row(roll, pitch)
    return geom.ball_radius + hoof_points_body(geom, lengths) @ n


def touch_lengths(geom: LegGeometry, roll: float, pitch: float) -> np.ndarray:
    """Leg positions (m) at which each hoof just touches the floor at this body tilt.

    ``roll``, ``pitch``: the body's lean in its own heading frame (rad). Values outside
    [0, max_length] mean the leg cannot reach (the caller checks).
    """
    n = floor_normal_row(roll, pitch)
    num = geom.ball_radius + geom.attach @ n
    den = geom.direction @ n
    return -num / den


def leg_linearization(geom: LegGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(K_leg (3, 2), c_leg (3,)): touch_lengths(roll, pitch) ~= K_leg [roll, pitch] + c_leg.

    The legs-adjust controller's map (thesis 3.5): with all hoofs on the floor, the leg
    positions that hold the body at small tilt phi = [roll, pitch] (rad, heading frame).
    Exact first-order expansion of ``touch_lengths`` at zero tilt: with n ~= (-pitch,
    roll, 1), N = r + n.a_i, D = n.d_i, s = -N / D and ds = -(dN D - N dD) / D^2.
    """
    a, d, r = geom.attach, geom.direction, geom.ball_radius
    N0 = r + a[:, 2]
    D0 = d[:, 2]
    c_leg = -N0 / D0
    dN = np.stack([a[:, 1], -a[:, 0]], axis=1)      # d/droll, d/dpitch
    dD = np.stack([d[:, 1], -d[:, 0]], axis=1)
    K_leg = -(dN * D0[:, None] - N0[:, None] * dD) / (D0[:, None] ** 2)
    return K_leg, c_leg


def tilt_from_lengths(geom: LegGeometry, lengths: Sequence[float],
                      iterations: int = 20) -> tuple[float, float, np.ndarray]:
    """Body tilt (roll, pitch) that best fits the three hoofs onto the floor.

    Gauss-Newton least squares of the three hoof heights; returns (roll, pitch,
    residual heights). With the legs set by ``touch_lengths`` the residual is zero.
    """
    s = np.asarray(lengths, float)
    K, c = leg_linearization(geom)
    phi = np.linalg.lstsq(K, s - c, rcond=None)[0]
    for _ in range(iterations):
        h = hoof_heights(geom, phi[0], phi[1], s)
        eps = 1e-7
        J = np.stack([(hoof_heights(geom, phi[0] + eps, phi[1], s) - h) / eps,
                      (hoof_heights(geom, phi[0], phi[1] + eps, s) - h) / eps], axis=1)
        step = np.linalg.lstsq(J, -h, rcond=None)[0]
        phi = phi + step
        if np.max(np.abs(step)) < 1e-12:
            break
    return float(phi[0]), float(phi[1]), hoof_heights(geom, phi[0], phi[1], s)


def hoof_heights_expr(geom: LegGeometry, R, lengths):
    """CasADi expressions of the three hoof heights above the floor.

    ``R``: symbolic body-to-world rotation (3x3, heading included or not: only its
    third row matters); ``lengths``: a 3-vector of symbolic leg positions.
    """
    import casadi as ca

    a, d = geom.attach, geom.direction
    n = R[2, :]
    heights = []
    for i in range(3):
        p = ca.DM(a[i]) + lengths[i] * ca.DM(d[i])
        heights.append(geom.ball_radius + ca.mtimes(n, p))
    return ca.vertcat(*heights)
