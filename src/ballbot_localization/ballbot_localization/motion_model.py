"""The ball-encoder odometry motion model (ROS-free).

The ballbot is omnidirectional: its odometry (ball centre from the drive encoders and
the lean, heading from the yaw encoder) moves by a displacement (dx, dy) in the body
frame of the previous pose and turns by dyaw. Each particle moves by the same motion,
perturbed (Probabilistic Robotics 5.4, in the omnidirectional form AMCL uses) with
zero-mean Gaussian errors whose standard deviations grow with the distance travelled
``t`` and the angle turned ``a``:

    along the motion:   sqrt((translation_per_m t)^2 + (translation_per_rad a)^2)   m
    across it:          sqrt((strafe_per_m t)^2 + (translation_per_rad a)^2)        m
    heading:            sqrt((rotation_per_rad a)^2 + (rotation_per_m t)^2)         rad

They model ball slip, a ball radius that differs from the nominal one (the coat
compresses) and the drive unit's own slow yaw, which the model of the drive assumes
away.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["OdometryNoise", "relative_motion", "sample_motion", "wrap_angle"]


def wrap_angle(a):
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class OdometryNoise:
    translation_per_m: float = 0.05     # m per m travelled, along the motion
    strafe_per_m: float = 0.05          # m per m travelled, across the motion
    translation_per_rad: float = 0.01   # m per rad turned
    rotation_per_rad: float = 0.05      # rad per rad turned
    rotation_per_m: float = 0.02        # rad per m travelled

    def __post_init__(self):
        for name, value in self.__dict__.items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"odometry noise {name} must be finite and >= 0, got {value!r}")


def relative_motion(old, new) -> tuple[float, float, float]:
    """(dx, dy, dyaw): pose ``new`` (x, y, yaw) seen from pose ``old``'s body frame."""
    c, s = math.cos(old[2]), math.sin(old[2])
    dx, dy = new[0] - old[0], new[1] - old[1]
    return c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(new[2] - old[2]))


def sample_motion(poses: np.ndarray, motion, noise: OdometryNoise,
                  rng: np.random.Generator) -> np.ndarray:
    """Particle poses (N, 3) moved by the body-frame ``motion`` (dx, dy, dyaw) with noise."""
    dx, dy, dyaw = motion
    n = len(poses)
    t, a = math.hypot(dx, dy), abs(dyaw)
    s_along = math.hypot(noise.translation_per_m * t, noise.translation_per_rad * a)
    s_across = math.hypot(noise.strafe_per_m * t, noise.translation_per_rad * a)
    s_rot = math.hypot(noise.rotation_per_rad * a, noise.rotation_per_m * t)
    if t > 1e-12:
        ux, uy = dx / t, dy / t
    else:
        ux, uy = 1.0, 0.0
    along = t + s_along * rng.standard_normal(n)
    across = s_across * rng.standard_normal(n)
    bx = along * ux - across * uy
    by = along * uy + across * ux
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    out = np.empty_like(poses)
    out[:, 0] = poses[:, 0] + c * bx - s * by
    out[:, 1] = poses[:, 1] + s * bx + c * by
    out[:, 2] = wrap_angle(poses[:, 2] + dyaw + s_rot * rng.standard_normal(n))
    return out
