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


class StatusWatch:
    """Follows navigator/status and says what changed, for the goal and patrol commands."""

    def __init__(self, node, out=sys.stdout):
        from ballbot_msgs.msg import NavigatorStatus
        self.latest = None
        self.received = 0
        self.out = out
        self._last_line = None
        node.create_subscription(NavigatorStatus, "navigator/status", self._on_status, 10)

    def _on_status(self, msg) -> None:
        self.latest = msg
        self.received += 1

    def rejection(self, msg, before: str, goals) -> bool:
        """Whether ``msg`` reports that our goal was refused: a rejection that is new
        since ``before`` (the last error before we published) or names one of ``goals``."""
        text = msg.last_error
        if not text.startswith("goal rejected"):
            return False
        return text != before or any(f"({x:.3f}, {y:.3f})" in text for x, y in goals)

    @staticmethod
    def goal_xy(msg) -> tuple[float, float]:
        return msg.goal.pose.position.x, msg.goal.pose.position.y

    def report(self, msg) -> None:
        """One line per change of state, policy or goal."""
        p = msg.active_policy_id
        policy = f"{p.primitive} (node {msg.active_policy})" if msg.active_policy >= 0 else (
            p.primitive or "-")
        gx, gy = self.goal_xy(msg)
        key = (msg.state, policy, round(gx, 3), round(gy, 3), msg.last_error)
        if key == self._last_line:
            return
        self._last_line = key
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        line = (f"[{t:8.2f} s] {msg.state:<10} goal ({gx:.2f}, {gy:.2f})  policy {policy}  "
                f"cost to goal {msg.cost_to_goal:.2f}  distance {msg.distance_remaining:.2f} m")
        if msg.last_error:
            line += f"\n             last error: {msg.last_error}"
        print(line, file=self.out, flush=True)


def _node(name: str):
    import rclpy
    rclpy.init()
    return rclpy.create_node(name)


def _publish_to_navigator(node, msg_type, topic: str, command: str, wait: float):
    """A reliable publisher on ``topic`` once the navigator subscribes, and the status
    watch: (publisher, watch), or None (said why) when nobody subscribes in ``wait`` s."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    pub = node.create_publisher(msg_type, topic, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    watch = StatusWatch(node)
    if not _wait_for(lambda: pub.get_subscription_count() > 0, wait, node, rclpy.spin_once):
        print(f"ballbot {command}: nobody subscribes to {topic} after {wait:.1f} s "
              "(is the navigator running?)", file=sys.stderr)
        return None
    _wait_for(lambda: watch.latest is not None, 1.0, node, rclpy.spin_once)
    return pub, watch


def _send(pub, watch: StatusWatch, msg) -> tuple[int, str]:
    """Publish ``msg``: (status messages seen before, the last error before)."""
    seen = watch.received
    before = watch.latest.last_error if watch.latest is not None else ""
    pub.publish(msg)
    return seen, before


def publish_goal(x: float, y: float, yaw: float, wait: float = 5.0, timeout: float = 600.0) -> int:
    """Publish one PoseStamped on goal_pose (frame map), then print the navigator's
    status until the goal succeeds (exit 0) or fails or is rejected (exit 1)."""
    import rclpy
    from geometry_msgs.msg import PoseStamped

    node = _node("ballbot_goal_cli")
    try:
        ready = _publish_to_navigator(node, PoseStamped, "goal_pose", "goal", wait)
        if ready is None:
            return 1
        pub, watch = ready
        msg = PoseStamped()
        msg.header.frame_id = "map"
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        seen, before = _send(pub, watch, msg)
        print(f"goal published: x={x:.3f} m, y={y:.3f} m, yaw={yaw:.3f} rad (frame map)", flush=True)
        return _follow_goal(node, watch, seen, before, (x, y), timeout)
    finally:
        rclpy.try_shutdown()


def _follow_goal(node, watch: StatusWatch, seen: int, before: str, goal, timeout: float) -> int:
    import rclpy
    ours = False
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        msg = watch.latest
        if msg is None or watch.received == seen:
            continue
        mine = math.dist(watch.goal_xy(msg), goal) < 1e-6
        if not ours and watch.rejection(msg, before, [goal]) and not (
                mine and msg.state in ("planning", "executing", "recovering")):
            watch.report(msg)
            print(f"ballbot goal: {msg.last_error}", file=sys.stderr)
            return 1
        if not mine:
            continue
        if msg.state in ("planning", "executing", "recovering"):
            ours = True
        watch.report(msg)
        if ours and msg.state == "succeeded":
            print(f"succeeded: {msg.distance_remaining:.3f} m from the goal")
            return 0
        if ours and msg.state in ("failed", "idle"):
            print(f"ballbot goal: {msg.state}: {msg.last_error or 'cancelled'}", file=sys.stderr)
            return 1
    print(f"ballbot goal: no result within {timeout:g} s", file=sys.stderr)
    return 1


def patrol(points: list[tuple[float, float]], loops: int = 0, wait: float = 5.0) -> int:
    """Publish ``points`` on surveillance_goals (frame map, each heading toward the next)
    and print each goal reached; stops after ``loops`` loops (0: until Ctrl-C), then
    cancels the patrol (an empty goal list)."""
    import rclpy
    from geometry_msgs.msg import Pose, PoseArray

    node = _node("ballbot_patrol_cli")
    ready = _publish_to_navigator(node, PoseArray, "surveillance_goals", "patrol", wait)
    if ready is None:
        rclpy.try_shutdown()
        return 1
    pub, watch = ready
    try:
        msg = PoseArray()
        msg.header.frame_id = "map"
        msg.header.stamp = node.get_clock().now().to_msg()
        for i, (x, y) in enumerate(points):
            nx, ny = points[(i + 1) % len(points)]
            yaw = math.atan2(ny - y, nx - x)
            p = Pose()
            p.position.x, p.position.y = float(x), float(y)
            p.orientation.z, p.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            msg.poses.append(p)
        seen, before = _send(pub, watch, msg)
        print(f"patrol published: {len(points)} goals (frame map)", flush=True)
        return _follow_patrol(node, watch, seen, before, points, loops)
    except KeyboardInterrupt:
        return 0
    finally:
        pub.publish(PoseArray())                # cancel the patrol
        _wait_for(lambda: False, 0.3, node, rclpy.spin_once)
        rclpy.try_shutdown()


def _follow_patrol(node, watch: StatusWatch, seen: int, before: str, points, loops: int) -> int:
    import rclpy
    current, reached, started = None, 0, False
    while True:
        rclpy.spin_once(node, timeout_sec=0.1)
        msg = watch.latest
        if msg is None or watch.received == seen:
            continue
        if not started and watch.rejection(msg, before, points):
            print(f"ballbot patrol: {msg.last_error}", file=sys.stderr)
            return 1
        g = watch.goal_xy(msg)
        index = next((i for i, p in enumerate(points) if math.dist(p, g) < 1e-6), None)
        if index is None:
            continue
        if msg.state in ("failed", "idle") and started:
            print(f"ballbot patrol: {msg.state}: {msg.last_error}", file=sys.stderr)
            return 1
        started = started or msg.state in ("planning", "executing", "recovering")
        if current is not None and index != current:
            reached += 1
            print(f"reached goal {current} ({points[current][0]:.2f}, {points[current][1]:.2f}): "
                  f"{reached} goals, {reached // len(points)} loops", flush=True)
            if loops and reached >= loops * len(points):
                return 0
        current = index
        watch.report(msg)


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
