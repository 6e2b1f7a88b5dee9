"""The floor the robot balances on: a plane inclined by up to 5 deg in any direction.
ROS-free.

Frames. The model is written for a flat floor: its coordinates live in the drive-unit
frame D, whose z is the floor's normal, and the hoofs touch the plane z = -r. On a ramp
the whole robot model stays in that frame (rolling without slip in the floor plane,
the legs against the plane: nothing changes), and only gravity is no longer along -z:
in the floor frame F (x, y along the floor, z its normal; the map and odom lie in the
floor: distances along it) gravity is g_F = R_WF^T (0, 0, -g), where R_WF tilts the
floor by ``incline`` about the horizontal axis perpendicular to the uphill direction
``direction`` (rad, map frame). In D (F turned by the reset yaw about the normal) it is
g_D. The model's own gravity is (0, 0, -g); the difference dg = g_D - (0, 0, -g) acts on
every mass as a uniform field, so its generalized force is J_m(q)^T dg with J_m the
Jacobian of the model's mass moment sum m_i p_i (``Model.f_mass_moment``): exact, and
nothing else of the model changes. (Its normal part, g (1 - cos(incline)), is 0.4 % of
g at 5 deg.)

Body lean. The model's angles (phi_x, phi_y) are the body's lean from the floor normal;
what an IMU, the controllers and the user see is the lean from the vertical. The two
are converted through the body axis: ``lean_from_vertical`` and ``lean_from_normal``
(same convention, R = R_y(phi_y) R_x(phi_x), in the drive unit's heading).

A robot at rest on a ramp of incline a must lean into the slope from the vertical by
asin(M r sin(a) / (m_b l)) (M the whole robot's mass): the ball's drive torque holds
the whole weight's downhill part, M g r sin(a), and the body's weight balances that
torque's reaction (``static_lean``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Floor", "MAX_INCLINE"]

#: the steepest floor accepted (rad): 5 deg (the thesis's robot drove ramps of about 4)
MAX_INCLINE = math.radians(5.0)


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _axis(phi_x: float, phi_y: float) -> np.ndarray:
    """The body axis R_y(phi_y) R_x(phi_x) e_z."""
    return np.array([math.cos(phi_x) * math.sin(phi_y), -math.sin(phi_x),
                     math.cos(phi_x) * math.cos(phi_y)])


def _angles(axis: np.ndarray) -> tuple[float, float]:
    """(phi_x, phi_y) of a body axis (inverse of ``_axis``)."""
    x, y, z = axis / np.linalg.norm(axis)
    return -math.asin(max(-1.0, min(1.0, y))), math.atan2(x, z)


@dataclass(frozen=True)
class Floor:
    """An inclined plane: ``incline`` (rad, 0 flat, at most 5 deg) rising towards
    ``direction`` (rad, map frame)."""
    incline: float = 0.0
    direction: float = 0.0
    g: float = 9.81

    def __post_init__(self):
        for name in ("incline", "direction", "g"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"floor {name} must be finite, got {getattr(self, name)!r}")
        if not 0.0 <= self.incline <= MAX_INCLINE + 1e-12:
            raise ValueError(f"floor incline must lie in [0, {math.degrees(MAX_INCLINE):g}] deg "
                             f"(the model's floor is one plane), got "
                             f"{math.degrees(self.incline):.3g} deg")

    @property
    def flat(self) -> bool:
        return self.incline == 0.0

    @property
    def rotation(self) -> np.ndarray:
        """R_WF: floor frame -> world (gravity-aligned) frame."""
        a = self.incline
        if a == 0.0:
            return np.eye(3)
        d = np.array([math.cos(self.direction), math.sin(self.direction), 0.0])
        k = np.array([-d[1], d[0], 0.0])              # the tilt axis, z x d
        K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        # Rodrigues with angle -a: the uphill direction d goes up by a
        return np.eye(3) - math.sin(a) * K + (1.0 - math.cos(a)) * (K @ K)

    def gravity(self, yaw0: float = 0.0) -> np.ndarray:
        """Gravity (m/s^2) in the drive-unit frame of heading ``yaw0`` (map frame)."""
        g_F = self.rotation.T @ np.array([0.0, 0.0, -self.g])
        return _rot_z(yaw0).T @ g_F

    def gravity_change(self, yaw0: float = 0.0) -> np.ndarray:
        """g_D - (0, 0, -g): the uniform field the model lacks (drive-unit frame)."""
        return self.gravity(yaw0) - np.array([0.0, 0.0, -self.g])

    def up(self, yaw0: float = 0.0) -> np.ndarray:
        """The vertical (unit, upwards) in the drive-unit frame."""
        return -self.gravity(yaw0) / self.g

    def _heading_rotation(self, yaw0: float) -> np.ndarray:
        """R_HD: drive-unit frame -> the vertical frame of the same heading (H: z up, x
        the drive unit's heading projected on the horizontal)."""
        up = self.up(yaw0)
        x = np.array([1.0, 0.0, 0.0]) - up[0] * up     # the drive's x, levelled
        x /= np.linalg.norm(x)
        y = np.cross(up, x)
        return np.stack([x, y, up])                    # rows: H axes in D

    def lean_from_vertical(self, phi_x: float, phi_y: float, yaw0: float = 0.0) -> tuple[float, float]:
        """The body's lean from the vertical (roll, pitch in the drive unit's heading)
        for model angles (lean from the floor normal)."""
        if self.flat:
            return float(phi_x), float(phi_y)
        return _angles(self._heading_rotation(yaw0) @ _axis(phi_x, phi_y))

    def lean_from_normal(self, roll: float, pitch: float, yaw0: float = 0.0) -> tuple[float, float]:
        """The model angles (lean from the floor normal) of a lean from the vertical."""
        if self.flat:
            return float(roll), float(pitch)
        return _angles(self._heading_rotation(yaw0).T @ _axis(roll, pitch))

    def cos_lean(self, phi_x: float, phi_y: float, yaw0: float = 0.0) -> float:
        """Cosine of the body's angle from the vertical."""
        return float(_axis(phi_x, phi_y) @ self.up(yaw0))

    def world_rotation(self, yaw0: float = 0.0) -> np.ndarray:
        """R_WD: the drive-unit frame in the world (gravity-aligned, map heading)."""
        return self.rotation @ _rot_z(yaw0)

    @staticmethod
    def static_lean(incline: float, total_mass: float, r: float, m_b: float, l: float) -> float:
        """The lean into the slope from the vertical (rad) that holds the robot at rest."""
        return math.asin(total_mass * r * math.sin(incline) / (m_b * l))
