"""Message conversions and QoS shared by the ballbot_localization nodes (rclpy)."""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ballbot_dynamics.transforms import Transform

PACKAGE = "ballbot_localization"

#: /tf, as tf2_ros's TransformBroadcaster and TransformListener
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: /tf_static and robot_description: latched for late joiners
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: sensor and state streams
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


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


def positive(v):
    return True if v > 0 else "must be > 0"


def non_negative(v):
    return True if v >= 0 else "must be >= 0"


def in_unit_interval(v):
    return True if 0 <= v <= 1 else "must lie in [0, 1]"


def frame_name(v):
    return True if v and "/" not in v.strip("/") and " " not in v else "must be a frame name"
