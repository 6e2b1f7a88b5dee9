"""Small rclpy clients behind ``./ballbot goal`` and ``./ballbot push``."""

from __future__ import annotations

import math
import sys
import time


def _wait_for(predicate, timeout: float, node, spin) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        spin(node, timeout_sec=0.05)
    return predicate()


def publish_goal(x: float, y: float, yaw: float, wait: float = 5.0) -> int:
    """Publish one PoseStamped on goal_pose (frame map) once a subscriber is there."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    try:
        node = rclpy.create_node("ballbot_goal_cli")
        pub = node.create_publisher(PoseStamped, "goal_pose",
                                    QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        if not _wait_for(lambda: pub.get_subscription_count() > 0, wait, node, rclpy.spin_once):
            print(f"ballbot goal: nobody subscribes to goal_pose after {wait:.1f} s "
                  "(is the navigator running?)", file=sys.stderr)
            return 1
        msg = PoseStamped()
        msg.header.frame_id = "map"
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        pub.publish(msg)
        # Give the middleware a moment to deliver before the process exits.
        _wait_for(lambda: False, 0.3, node, rclpy.spin_once)
        print(f"goal published: x={x:.3f} m, y={y:.3f} m, yaw={yaw:.3f} rad (frame map)")
        return 0
    finally:
        rclpy.try_shutdown()


def push(fx: float, fy: float, duration: float, height: float, timeout: float = 5.0) -> int:
    """Call hw_sim/apply_disturbance and report its answer."""
    import rclpy
    from ballbot_msgs.srv import ApplyDisturbance

    rclpy.init()
    try:
        node = rclpy.create_node("ballbot_push_cli")
        cli = node.create_client(ApplyDisturbance, "hw_sim/apply_disturbance")
        if not cli.wait_for_service(timeout_sec=timeout):
            print(f"ballbot push: service hw_sim/apply_disturbance not available after "
                  f"{timeout:.1f} s (is hw_sim running?)", file=sys.stderr)
            return 1
        req = ApplyDisturbance.Request(force_x=float(fx), force_y=float(fy),
                                       duration=float(duration), height=float(height))
        future = cli.call_async(req)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        if not future.done():
            print("ballbot push: no answer from hw_sim/apply_disturbance", file=sys.stderr)
            return 1
        res = future.result()
        print(("pushed: " if res.success else "push refused: ") + res.message)
        return 0 if res.success else 1
    finally:
        rclpy.try_shutdown()
