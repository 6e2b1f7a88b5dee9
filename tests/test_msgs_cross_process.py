"""Every custom service, the action and every custom message type of ballbot_msgs
round-trip between this process and a peer process started through the harness."""

import json
import math
import sys
from pathlib import Path

import pytest

PEER = Path(__file__).parent / "support" / "echo_peer.py"


@pytest.fixture
def peer(graph, ros):
    graph.start_command("echo_peer", [sys.executable, str(PEER)])
    node = ros.node("cross_process_client")
    ros.wait_for_nodes(["echo_peer"], timeout=30)
    return node


def call(ros, node, srv_type, name, request):
    client = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=20), f"{name} not served"
    future = client.call_async(request)
    ros.wait_for(future.done, 20, f"answer from {name}")
    return future.result()


def test_services_round_trip(ros, peer, graph):
    from ballbot_msgs.msg import DynamicObstacle, ShapeTrajectory
    from ballbot_msgs.srv import (ApplyDisturbance, PlanShapeTrajectory, ResetSimulation,
                                  SetMode, SetObstacles)
    cases = [
        (ApplyDisturbance, "echo/apply_disturbance",
         ApplyDisturbance.Request(force_x=50.0, force_y=-20.5, duration=0.2, height=0.69)),
        (ResetSimulation, "echo/reset",
         ResetSimulation.Request(x=1.5, y=-2.0, yaw=math.pi / 2, roll=0.01, pitch=-0.02,
                                 legs_down=True)),
        (SetMode, "echo/set_mode", SetMode.Request(mode="station_keep")),
        (SetObstacles, "echo/set_obstacles", SetObstacles.Request(obstacles=[
            DynamicObstacle(id="walker", shape=DynamicObstacle.CIRCLE, x=2.0, y=1.0,
                            radius=0.3, vx=0.5),
            DynamicObstacle(id="box", shape=DynamicObstacle.BOX, x=-1.0, size_x=0.4,
                            size_y=0.6, yaw=0.3)])),
        (PlanShapeTrajectory, "echo/plan", PlanShapeTrajectory.Request(
            model="ballbot_3d", trajectory_type=PlanShapeTrajectory.Request.TYPE_NONIC,
            waypoint_times=[0.0, 10.0], waypoints=[0.0, 0.0, 2.0, 0.0], optimize=True,
            arm_constraint=ShapeTrajectory(shape_names=["arm_left_1"], time=[0.0, 1.0],
                                           values=[0.0, 1.57]))),
    ]
    for srv_type, name, request in cases:
        response = call(ros, peer, srv_type, name, request)
        assert response.success
        echoed = json.loads(response.message)
        if srv_type is ApplyDisturbance:
            assert echoed == {"force_x": 50.0, "force_y": -20.5, "duration": 0.2,
                              "height": 0.69}
        elif srv_type is ResetSimulation:
            assert echoed["yaw"] == pytest.approx(math.pi / 2) and echoed["legs_down"] is True
        elif srv_type is SetMode:
            assert echoed == {"mode": "station_keep"}
        elif srv_type is SetObstacles:
            assert [o["id"] for o in echoed["obstacles"]] == ["walker", "box"]
            assert echoed["obstacles"][0]["vx"] == 0.5
            assert echoed["obstacles"][1]["shape"] == DynamicObstacle.BOX
        else:
            assert echoed["waypoints"] == [0.0, 0.0, 2.0, 0.0]
            assert echoed["arm_constraint"]["values"] == [0.0, 1.57]


def test_action_round_trip(ros, peer):
    from ballbot_msgs.action import NavigateToPose
    from rclpy.action import ActionClient
    client = ActionClient(peer, NavigateToPose, "echo/navigate_to_pose")
    assert client.wait_for_server(timeout_sec=20)
    feedback = []
    goal = NavigateToPose.Goal()
    goal.pose.header.frame_id = "map"
    goal.pose.pose.position.x, goal.pose.pose.position.y = 2.0, 3.25
    future = client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f))
    ros.wait_for(future.done, 20, "goal response")
    handle = future.result()
    assert handle.accepted
    result_future = handle.get_result_async()
    ros.wait_for(result_future.done, 20, "result")
    result = result_future.result().result
    assert result.success and result.message == "map" and result.time_taken == 3.25
    ros.wait_for(lambda: bool(feedback), 5, "feedback")
    fb = feedback[0].feedback
    assert fb.state == "executing" and fb.active_policy == 7 and fb.distance_remaining == 2.0


def test_messages_round_trip(ros, peer):
    import ballbot_msgs.msg as bmsg
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    names = [n for n in dir(bmsg) if not n.startswith("_") and isinstance(getattr(bmsg, n), type)]
    assert {"BallbotState", "NavigatorStatus", "BallMotorCommand", "ReferenceTrajectory",
            "BodyAngleCommand", "ShapeTrajectory", "MotionPolicyId"} <= set(names)
    received = {}
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {}
    for name in names:
        msg_type = getattr(bmsg, name)
        peer.create_subscription(msg_type, f"echo_out/{name}",
                                 lambda m, n=name: received.setdefault(n, m), qos)
        pubs[name] = peer.create_publisher(msg_type, f"echo_in/{name}", qos)
    ros.wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 20,
                 "peer subscriptions")
    samples = {
        "BallMotorCommand": bmsg.BallMotorCommand(currents=[1.0, -1.0, 2.5, -2.5]),
        "BallbotState": bmsg.BallbotState(x=1.25, pitch=0.01, mode="balance",
                                          hoof_contact=[True, False, True]),
        "ReferenceTrajectory": bmsg.ReferenceTrajectory(points=[
            bmsg.ReferencePoint(position=[0.1 * i, 0.0], body_angles=[0.0, 0.02 * i])
            for i in range(5)], has_arms=False),
    }
    import time
    deadline = time.monotonic() + 20
    while set(received) != set(names) and time.monotonic() < deadline:
        for name in set(names) - set(received):
            pubs[name].publish(samples.get(name, getattr(bmsg, name)()))
        time.sleep(0.2)
    assert set(received) == set(names)
    assert list(received["BallMotorCommand"].currents) == [1.0, -1.0, 2.5, -2.5]
    assert received["BallbotState"].mode == "balance"
    assert list(received["BallbotState"].hoof_contact) == [True, False, True]
    pts = received["ReferenceTrajectory"].points
    assert [p.body_angles[1] for p in pts] == pytest.approx([0.0, 0.02, 0.04, 0.06, 0.08])
