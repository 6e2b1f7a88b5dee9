"""Message conversions shared by the ballbot_localization nodes (rclpy)."""
from __future__ import annotations

import math

from geometry_msgs.msg import TransformStamped
from rclpy.clock import Clock, ClockType

from ballbot_common.stamps import stamp_ns, to_stamp as ns_to_stamp  # noqa: F401
from ballbot_dynamics.config import in_range, non_negative, positive  # noqa: F401
from ballbot_dynamics.transforms import Transform

PACKAGE = "ballbot_localization"

in_unit_interval = in_range(0.0, 1.0)


def to_transform(msg) -> Transform:
    """geometry_msgs/Transform -> Transform (raises ValueError when not finite)."""
    t, q = msg.translation, msg.rotation
    return Transform((t.x, t.y, t.z), (q.x, q.y, q.z, q.w))


def transform_stamped(parent: str, child: str, stamp_ns_: int, t: Transform) -> TransformStamped:
    msg = TransformStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns_)
    msg.header.frame_id = parent
    msg.child_frame_id = child
    tr, q = msg.transform.translation, msg.transform.rotation
    tr.x, tr.y, tr.z = t.translation
    q.x, q.y, q.z, q.w = t.rotation
    return msg


def yaw_of(q) -> float:
    """Heading of a geometry_msgs/Quaternion (rad)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def steady_timer(node, period: float, callback):
    """A wall-clock timer (independent of use_sim_time)."""
    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def frame_name(v):
    return True if v and "/" not in v.strip("/") and " " not in v else "must be a frame name"
