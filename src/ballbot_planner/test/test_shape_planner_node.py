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
