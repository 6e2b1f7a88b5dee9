"""A peer process for the cross-process message tests.

Serves every ballbot_msgs service and the NavigateToPose action, answering with the
request's content, and relays every ballbot_msgs message type from
``echo_in/<Type>`` to ``echo_out/<Type>``. Runs until SIGINT.
"""

import json

import rclpy
from rclpy.action import ActionServer
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

import ballbot_msgs.msg as bmsg
import ballbot_msgs.srv as bsrv
from ballbot_msgs.action import NavigateToPose

def to_plain(value):
    """A ROS message (nested, arrays) as plain JSON-able data."""
    if hasattr(value, "get_fields_and_field_types"):
        return {f: to_plain(getattr(value, f)) for f in value.get_fields_and_field_types()}
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    return value


SERVICES = {"apply_disturbance": bsrv.ApplyDisturbance, "reset": bsrv.ResetSimulation,
            "set_mode": bsrv.SetMode, "set_obstacles": bsrv.SetObstacles,
            "plan": bsrv.PlanShapeTrajectory}
MESSAGES = [name for name in dir(bmsg) if not name.startswith("_")
            and isinstance(getattr(bmsg, name), type)]


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("echo_peer")

    def answer(request, response):
        response.success = True
        response.message = json.dumps(to_plain(request))
        return response

    keep = [node.create_service(t, f"echo/{name}", answer) for name, t in SERVICES.items()]

    def execute(goal_handle):
        pose = goal_handle.request.pose
        feedback = NavigateToPose.Feedback(state="executing", active_policy=7,
                                           cost_to_goal=1.5,
                                           distance_remaining=pose.pose.position.x)
        goal_handle.publish_feedback(feedback)
        goal_handle.succeed()
        return NavigateToPose.Result(success=True, message=pose.header.frame_id,
                                     time_taken=pose.pose.position.y)

    keep.append(ActionServer(node, NavigateToPose, "echo/navigate_to_pose", execute))
    for name in MESSAGES:
        msg_type = getattr(bmsg, name)
        pub = node.create_publisher(msg_type, f"echo_out/{name}", 10)
        keep.append(pub)
        keep.append(node.create_subscription(msg_type, f"echo_in/{name}",
                                             lambda m, p=pub: p.publish(m), 10))
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
