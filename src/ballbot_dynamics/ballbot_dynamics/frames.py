"""The ballbot's REP-105/120 frames from its state (ROS-free).

Frames:

* ``odom``: fixed at the drive unit's pose when the estimate starts (or at a reset);
  its axes are the drive unit's, which does not yaw (model assumption).
* ``base_footprint``: the point of the floor under the ball centre, z up, x along the
  body's heading ``yaw`` (the body's heading in the frame the lean is expressed in;
  the state estimator's ``yaw`` = psi in odom).
* ``base_link``: the body, origin at the ball centre (the centre the body leans about),
  x towards the body's front, z along the body axis. It tilts with the body.

The model's lean angles ``roll`` (phi_x) and ``pitch`` (phi_y) are expressed in the
drive-unit frame, whose heading is fixed: the body's orientation there is
``R = Ry(pitch) Rx(roll) Rz(yaw)`` (ballbot_dynamics.kinematics, then the yaw joint).
The footprint's orientation is ``Rz(yaw)``, so ``base_footprint -> base_link`` is

    Rz(-yaw) Ry(pitch) Rx(roll) Rz(yaw),   translation (0, 0, r):

the drive-frame lean rotated into the heading frame (exact, not small-angle). With
yaw = 0 it is just Ry(pitch) Rx(roll). A positive pitch leans the body towards the
drive frame's +x, a positive roll towards -y.

``map -> odom`` is planar: the localizer's pose of base_footprint in map composed with
the inverse of the odometry's pose of base_footprint in odom.
"""
from __future__ import annotations

import math

from .transforms import Transform, quat_from_matrix, rot_x, rot_y, rot_z

__all__ = ["footprint_in_odom", "body_tilt", "base_frames", "map_to_odom", "planar_pose",
           "lean_in_heading_frame"]


def footprint_in_odom(x: float, y: float, yaw: float) -> Transform:
    """``odom -> base_footprint``: ball centre (x, y) on the floor (m), heading yaw (rad)."""
    return Transform.planar(x, y, yaw)


def body_tilt(roll: float, pitch: float, yaw: float, ball_radius: float) -> Transform:
    """``base_footprint -> base_link`` for the drive-frame lean (rad) and the body
    heading ``yaw`` in that frame (rad); ``ball_radius`` (m) lifts the origin to the
    ball centre (see the module docstring)."""
    for name, v in (("roll", roll), ("pitch", pitch), ("yaw", yaw), ("ball_radius", ball_radius)):
        if not math.isfinite(v):
            raise ValueError(f"body_tilt: {name} must be finite, got {v!r}")
    R = rot_z(-yaw) @ rot_y(pitch) @ rot_x(roll) @ rot_z(yaw)
    return Transform((0.0, 0.0, ball_radius), quat_from_matrix(R))


def base_frames(x: float, y: float, yaw: float, roll: float, pitch: float,
                ball_radius: float) -> tuple[Transform, Transform]:
    """(``odom -> base_footprint``, ``base_footprint -> base_link``) from a state
    estimate in odom (ballbot_msgs/BallbotState x, y, yaw, roll, pitch)."""
    return footprint_in_odom(x, y, yaw), body_tilt(roll, pitch, yaw, ball_radius)


def lean_in_heading_frame(roll: float, pitch: float, yaw: float) -> tuple[float, float]:
    """The body axis's lean as (roll, pitch) seen in the heading frame: the ZYX roll and
    pitch of ``base_footprint -> base_link`` (what an IMU on the body reads)."""
    R = rot_z(-yaw) @ rot_y(pitch) @ rot_x(roll) @ rot_z(yaw)
    return math.atan2(R[2, 1], R[2, 2]), math.asin(max(-1.0, min(1.0, -R[2, 0])))


def planar_pose(t: Transform) -> tuple[float, float, float]:
    """(x, y, yaw) of a transform's projection on the floor."""
    return t.translation[0], t.translation[1], t.yaw


def map_to_odom(pose_in_map, pose_in_odom) -> Transform:
    """``map -> odom`` such that map->odom * odom->base_footprint is ``pose_in_map``.

    Both poses are (x, y, yaw) of base_footprint (m, rad)."""
    m = Transform.planar(*pose_in_map)
    o = Transform.planar(*pose_in_odom)
    t = m * o.inverse()
    return Transform.planar(t.translation[0], t.translation[1], t.yaw)
