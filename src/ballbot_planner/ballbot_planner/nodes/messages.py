"""Message builders shared by the ballbot_planner nodes (rclpy message types)."""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Pose, PoseStamped

from ballbot_common.stamps import to_stamp
from ballbot_msgs.msg import ReferencePoint, ReferenceTrajectory

__all__ = ["duration", "reference_trajectory", "pose_stamped"]


def duration(t: float) -> Duration:
    ns = int(round(t * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def reference_trajectory(frame_id: str, t, position, velocity, acceleration, body_angles,
                         body_rates, body_accels, arm_angles=None, arm_rates=None,
                         stamp_ns: int | None = None) -> ReferenceTrajectory:
    """A ReferenceTrajectory from (N,) times (s from the stamp) and (N, 2) arrays (arms
    (N, 4), or none)."""
    msg = ReferenceTrajectory()
    msg.header.frame_id = frame_id
    if stamp_ns is not None:
        msg.header.stamp = to_stamp(stamp_ns)
    msg.policy.id = -1
    n = len(t)
    msg.has_arms = arm_angles is not None
    aa = np.zeros((n, 4)) if arm_angles is None else np.asarray(arm_angles, float)
    ar = np.zeros((n, 4)) if arm_rates is None else np.asarray(arm_rates, float)
    arrays = [np.asarray(a, float) for a in (position, velocity, acceleration, body_angles,
                                             body_rates, body_accels)]
    # one constructor call per point (cheaper than filling a default point field by field)
    msg.points = [ReferencePoint(time_from_start=duration(ti), position=arrays[0][i],
                                 velocity=arrays[1][i], acceleration=arrays[2][i],
                                 body_angles=arrays[3][i], body_rates=arrays[4][i],
                                 body_accels=arrays[5][i], arm_angles=aa[i], arm_rates=ar[i])
                  for i, ti in enumerate(np.asarray(t, float).tolist())]
    return msg


def pose_stamped(frame_id: str, stamp_ns: int, x: float, y: float, yaw: float) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = to_stamp(stamp_ns)
    msg.pose = Pose()
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    yaw = 0.0 if not math.isfinite(yaw) else float(yaw)
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    return msg
