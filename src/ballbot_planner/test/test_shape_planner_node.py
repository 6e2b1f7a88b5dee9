"""In-process test of the shape_planner node's service and reference publication."""
import math

import numpy as np
import pytest
from rclpy.parameter import Parameter

from ballbot_msgs.msg import ReferenceTrajectory
from ballbot_msgs.srv import PlanShapeTrajectory
from ballbot_planner.nodes.shape_planner import ShapePlannerNode


def request(**kw):
    req = PlanShapeTrajectory.Request()
    req.model = "planar_ballbot"
    req.trajectory_type = "nonic"
    req.waypoint_times = [0.0, 10.0]
    req.waypoints = [0.0, 0.0, 2.0, 0.0]
    req.optimize = True
    for k, v in kw.items():
        setattr(req, k, v)
    return req


@pytest.fixture
def planner_node(ros):
    node = ShapePlannerNode(context=ros.context, parameter_overrides=[
        Parameter("preload_models", value=["planar_ballbot"])])
    ros.add(node)
    client_node = ros.node("plan_client")
    client = client_node.create_client(PlanShapeTrajectory, "shape_planner/plan")
    assert client.wait_for_service(timeout_sec=10.0)
    received = []
    client_node.create_subscription(ReferenceTrajectory, "reference_trajectory", received.append, 10)

    def call(req):
        future = client.call_async(req)
        ros.wait_for(future.done, 20.0, "service response")
        return future.result()

    return call, received, ros


def test_plan_service_and_publication(planner_node):
    call, received, ros = planner_node
    res = call(request(publish=True, frame_id="map"))
    assert res.success, res.message
    assert res.shape.shape_names == ["phi"] and len(res.shape.time) == 1001
    assert len(res.k_matrix) == 1 and math.isfinite(res.sse) and res.sse > 0
    assert 0 < res.solve_time < 5.0
    pts = res.reference.points
    assert len(pts) == 1001 and res.reference.header.frame_id == "map"
    assert pts[-1].position[0] == pytest.approx(2.0, abs=0.05)
    lean = np.array([p.body_angles[1] for p in pts])
    assert lean.max() > 0.005 and np.allclose([p.body_angles[0] for p in pts], 0.0)
    assert pts[100].time_from_start.sec == 1 and pts[150].time_from_start.nanosec == 500_000_000
    ros.wait_for(lambda: len(received) == 1, 10.0, "published reference")
    assert len(received[0].points) == 1001 and not received[0].has_arms
    # a spline in 3D without publishing
    res = call(request(model="ballbot_3d", trajectory_type="spline", waypoint_times=[0.0, 4.0, 8.0],
                       waypoints=[0.0, 0.0, 0.5, 0.3, 1.0, 1.0], sample_period=0.02))
    assert res.success, res.message
    assert len(res.shape.time) == 401 and res.shape.shape_names == ["phi_x", "phi_y"]
    assert len(res.k_matrix) == 4
    assert res.reference.points[-1].position[1] == pytest.approx(1.0, abs=0.05)
    assert len(received) == 1


@pytest.mark.parametrize("fields,needle", [
    ({"waypoints": [0.0, 0.0, float("nan"), 0.0]}, "waypoints[2]: not finite"),
    ({"waypoint_times": [0.0, 2.0]}, "acceleration_bound_body"),
    ({"weights": [0.5, 0.5]}, "weights"),
    ({"waypoints": [0.0, 0.0, 2.0]}, "waypoints must have"),
    ({"model": "unicycle"}, "model must be one of"),
    ({"trajectory_type": "cubic"}, "trajectory_type"),
    ({"sample_period": -1.0}, "sample_period"),
    ({"model": "ballbot_3d_arms", "weights": [0.5, 0.5, 0.5, 0.5, 0.5, 0.5],
      "waypoints": [0.0, 0.0, 0.0, 0.0]}, "sum to the identity"),
])
def test_bad_requests_get_a_clear_message(planner_node, fields, needle):
    call, received, _ = planner_node
    res = call(request(publish=True, **fields))
    assert not res.success
    assert needle in res.message, res.message
    assert received == []


def test_learn_records_publishes_saves_loads_and_repeat_plans(planner_node, tmp_path):
    """mode learn + states along an L -> learned_path; save, load; mode repeat ->
    a reference_trajectory along the path (the node's topics and services)."""
    from ballbot_common import qos
    from ballbot_msgs.msg import BallbotState
    from ballbot_msgs.srv import PathFile
    from nav_msgs.msg import Path
    from std_msgs.msg import String
    _, received, ros = planner_node
    n = ros.node("learn_driver")
    mode_pub = n.create_publisher(String, "mode", qos.LATCHED)
    state_pub = n.create_publisher(BallbotState, "ballbot_state", qos.CONTROL)
    paths = []
    n.create_subscription(Path, "learned_path", paths.append, qos.LATCHED)
    save = n.create_client(PathFile, "learned_path/save")
    load = n.create_client(PathFile, "learned_path/load")

    def state(t, x, y, mode):
        st = BallbotState(x=float(x), y=float(y), mode=mode)
        st.header.stamp.sec, st.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
        state_pub.publish(st)

    def call(client, file):
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(PathFile.Request(path=str(file)))
        ros.wait_for(future.done, 10.0, "path service")
        return future.result()

    assert not call(save, tmp_path / "none.yaml").success          # nothing learned yet
    mode_pub.publish(String(data="learn"))
    ros.wait_for(lambda: state_pub.get_subscription_count() > 0, 10.0, "state subscription in learn")
    import time
    time.sleep(0.3)                                    # both sides matched
    corner = [(0.1 * k, 0.0) for k in range(10)] + [(1.0, 0.1 * k) for k in range(7)]
    for k, (x, y) in enumerate(corner):                # 0.5 s apart: each one is published
        state(10.0 + 0.5 * k, x, y, "learn")
        ros.wait_for(lambda: paths and len(paths[-1].poses) == k + 1, 10.0, f"path point {k}")
    mode_pub.publish(String(data="station_keep"))
    ros.wait_for(lambda: state_pub.get_subscription_count() == 0, 10.0, "unsubscribed")
    last = paths[-1]
    assert last.header.frame_id == "odom" and len(last.poses) == len(corner)
    assert last.poses[-1].pose.position.y == pytest.approx(0.6)
    stamps = [p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in last.poses]
    assert np.allclose(np.diff(stamps), 0.5, atol=1e-6)
    res = call(save, tmp_path / "l.yaml")
    assert res.success and f"{len(last.poses)} points" in res.message, res.message
    assert not call(load, tmp_path / "missing.yaml").success
    count = len(paths)
    assert call(load, tmp_path / "l.yaml").success
    ros.wait_for(lambda: len(paths) > count, 10.0, "the loaded path published")
    before = len(received)
    mode_pub.publish(String(data="repeat"))
    ros.wait_for(lambda: state_pub.get_subscription_count() > 0, 10.0, "state subscription")
    state(20.0, 1.0, 0.6, "repeat")                                 # at the end of the L
    ros.wait_for(lambda: len(received) > before, 60.0, "the repeat's reference")
    ref = received[-1]
    pos = np.array([p.position for p in ref.points])
    assert ref.header.frame_id == "odom" and len(pos) > 100
    assert np.hypot(*(pos[0] - [1.0, 0.6])) < 0.01 and np.hypot(*(pos[-1] - [1.0, 0.6])) < 0.01
    assert np.min(np.hypot(*pos.T)) < 0.01                          # went back to the start
