"""Rigid transforms and unit quaternions with numpy (ROS-free, REP-103).

Quaternions are ``(x, y, z, w)`` arrays, as in geometry_msgs/Quaternion. A
``Transform`` maps points of its child frame into its parent frame,
``p_parent = R p_child + t``: the meaning of a geometry_msgs/TransformStamped from
``header.frame_id`` (parent) to ``child_frame_id``. ``a * b`` chains them
(parent of a <- child of a = parent of b <- child of b).

Euler angles follow REP-103's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["quat_from_rpy", "rpy_from_quat", "quat_from_axis_angle", "quat_from_matrix",
           "quat_to_matrix", "quat_multiply", "quat_conjugate", "quat_normalize", "quat_slerp",
           "yaw_from_quat", "rot_x", "rot_y", "rot_z", "Transform"]


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_normalize(q) -> np.ndarray:
    """``q`` scaled to unit norm with w >= 0 (one of the two equal rotations); raises
    ValueError for a zero or non-finite quaternion."""
    q = np.asarray(q, dtype=float).reshape(4)
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"not a rotation quaternion: {q.tolist()}")
    q = q / n
    return -q if q[3] < 0.0 else q


def quat_from_axis_angle(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float).reshape(3)
    n = float(np.linalg.norm(axis))
    if n < 1e-12:
        raise ValueError("quat_from_axis_angle: zero axis")
    s = math.sin(0.5 * angle) / n
    return np.array([axis[0] * s, axis[1] * s, axis[2] * s, math.cos(0.5 * angle)])


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product ``a b`` (rotation b first, then a)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def quat_conjugate(q) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]], dtype=float)


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll) (rad)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return np.array([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy])


def quat_to_matrix(q) -> np.ndarray:
    x, y, z, w = quat_normalize(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def quat_from_matrix(R) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    return quat_normalize(q)


def rpy_from_quat(q) -> tuple[float, float, float]:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll), pitch in [-pi/2, pi/2]."""
    R = quat_to_matrix(q)
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def yaw_from_quat(q) -> float:
    """Heading (rad) of the rotated x axis projected on the xy plane."""
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_slerp(a, b, t: float) -> np.ndarray:
    """Spherical interpolation from ``a`` (t = 0) to ``b`` (t = 1) on the short arc."""
    a, b = quat_normalize(a), quat_normalize(b)
    d = float(np.dot(a, b))
    if d < 0.0:
        b, d = -b, -d
    if d > 0.9995:
        return quat_normalize(a + t * (b - a))
    theta = math.acos(d)
    s = math.sin(theta)
    return quat_normalize((math.sin((1.0 - t) * theta) * a + math.sin(t * theta) * b) / s)


@dataclass(frozen=True)
class Transform:
    """A rigid transform: child-frame points to parent-frame points (m, unit quaternion)."""
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self):
        t = tuple(float(v) for v in np.asarray(self.translation, float).reshape(3))
        if not all(math.isfinite(v) for v in t):
            raise ValueError(f"Transform: non-finite translation {t}")
        object.__setattr__(self, "translation", t)
        object.__setattr__(self, "rotation", tuple(float(v) for v in quat_normalize(self.rotation)))

    @classmethod
    def identity(cls) -> "Transform":
        return cls()

    @classmethod
    def planar(cls, x: float, y: float, yaw: float, z: float = 0.0) -> "Transform":
        """A translation in the xy plane (and z) with a heading ``yaw`` about z."""
        return cls((x, y, z), (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)))

    @classmethod
    def from_matrix(cls, T) -> "Transform":
        T = np.asarray(T, dtype=float)
        return cls(T[:3, 3], quat_from_matrix(T[:3, :3]))

    @classmethod
    def from_rpy(cls, xyz, rpy) -> "Transform":
        """URDF ``<origin xyz rpy>`` form."""
        return cls(xyz, quat_from_rpy(*rpy))

    @property
    def rotation_matrix(self) -> np.ndarray:
        return quat_to_matrix(self.rotation)

    @property
    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.rotation_matrix
        T[:3, 3] = self.translation
        return T

    @property
    def yaw(self) -> float:
        return yaw_from_quat(self.rotation)

    def __mul__(self, other: "Transform") -> "Transform":
        R = self.rotation_matrix
        t = np.asarray(self.translation) + R @ np.asarray(other.translation)
        return Transform(t, quat_multiply(self.rotation, other.rotation))

    def inverse(self) -> "Transform":
        qi = quat_conjugate(self.rotation)
        t = -(quat_to_matrix(qi) @ np.asarray(self.translation))
        return Transform(t, qi)

    def apply(self, points) -> np.ndarray:
        """Points (..., 3) of the child frame in the parent frame."""
        p = np.asarray(points, dtype=float)
        return p @ self.rotation_matrix.T + np.asarray(self.translation)

    def interpolate(self, other: "Transform", t: float) -> "Transform":
        """Linear in translation, slerp in rotation; t = 0 gives self, 1 gives other."""
        a, b = np.asarray(self.translation), np.asarray(other.translation)
        return Transform(a + t * (b - a), quat_slerp(self.rotation, other.rotation, t))

    def close_to(self, other: "Transform", tol_m: float = 1e-9, tol_rad: float = 1e-9) -> bool:
        dt = float(np.linalg.norm(np.subtract(self.translation, other.translation)))
        d = abs(float(np.dot(self.rotation, other.rotation)))
        angle = 2.0 * math.acos(min(1.0, d))
        return dt <= tol_m and angle <= tol_rad
