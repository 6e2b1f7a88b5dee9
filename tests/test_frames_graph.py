"""The frames of the running graph: /tf and /tf_static from the sim graph plus
frame_publisher and localizer, as processes.

The robot starts at rest on its legs with a known lean and heading (hw_sim
``initial.*``), so the truth is static: the test reads /tf, checks that every link of
``robot_description`` hangs under ``map`` (REP-105/120), that the chain agrees with
``ground_truth/state`` (the pose in the map, the lean), that the tilt is in
base_link while base_footprint stays level, and that every topic of the shipped RViz
config exists in the graph with the type its display shows.
"""
import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ballbot_bringup import graph as descriptions
from ballbot_bringup.launcher import node_argv
from ballbot_dynamics.transforms import rot_x, rot_y, rot_z
from ballbot_dynamics.urdf_kinematics import KinematicTree

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parent.parent
RVIZ = ROOT / "src" / "ballbot_bringup" / "rviz" / "ballbot.rviz"
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
START = {"initial.x": 1.2, "initial.y": 0.8, "initial.yaw": 0.6, "initial.roll": 0.04,
         "initial.pitch": -0.03, "initial.legs_down": True}

#: RViz display class -> the message type it shows
DISPLAY_TYPES = {
    "rviz_default_plugins/Map": "nav_msgs/msg/OccupancyGrid",
    "rviz_default_plugins/RobotModel": "std_msgs/msg/String",
    "rviz_default_plugins/LaserScan": "sensor_msgs/msg/LaserScan",
    "rviz_default_plugins/PoseArray": "geometry_msgs/msg/PoseArray",
    "rviz_default_plugins/PoseWithCovariance": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "rviz_default_plugins/Path": "nav_msgs/msg/Path",
    "rviz_default_plugins/MarkerArray": "visualization_msgs/msg/MarkerArray",
}
TOOL_TYPES = {
    "rviz_default_plugins/SetInitialPose": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "rviz_default_plugins/SetGoal": "geometry_msgs/msg/PoseStamped",
}
#: what the navigator publishes and reads: required once it is installed
NAVIGATOR_TOPICS = {"/plan", "/policy_markers", "/goal_pose"}


def rviz_topics():
    """(display topics: topic -> type, tool topics: topic -> type) of the RViz config."""
    doc = yaml.safe_load(RVIZ.read_text())
    manager = doc["Visualization Manager"]
    shown = {}
    for d in manager["Displays"]:
        for key in ("Topic", "Description Topic"):
            if key in d:
                shown[d[key]["Value"]] = DISPLAY_TYPES[d["Class"]]
    tools = {t["Topic"]["Value"]: TOOL_TYPES[t["Class"]] for t in manager["Tools"] if "Topic" in t}
    assert manager["Global Options"]["Fixed Frame"] == "map"
    return shown, tools


def test_rviz_config_parses_and_names_every_display_topic():
    shown, tools = rviz_topics()
    assert {"/map", "/robot_description", "/scan", "/particles", "/localization/pose",
            "/plan", "/policy_markers"} <= set(shown)
    assert tools == {"/initialpose": TOOL_TYPES["rviz_default_plugins/SetInitialPose"],
                     "/goal_pose": TOOL_TYPES["rviz_default_plugins/SetGoal"]}


def _navigator_installed() -> bool:
    from ballbot_bringup.ament import find_executable
    try:
        find_executable("ballbot_planner", "navigator")
    except Exception:
        return False
    return True


def _start_graph(harness):
    specs, _ = descriptions.describe("sim", {"compose": "false"})
    # the initial pose known to 2 cm: the robot rests, so the filter hardly moves its
    # particles, and the frames' agreement with the truth checked below is the frames'
    # (the filter's accuracy is src/ballbot_localization/test/test_particle_filter.py's)
    extra = {"hw_sim": START, "localizer": {
        "initial_pose.x": START["initial.x"], "initial_pose.y": START["initial.y"],
        "initial_pose.yaw": START["initial.yaw"], "initial_pose.std_xy": 0.02,
        "initial_pose.std_yaw": 0.02}}
    specs = [descriptions.with_params(s, extra.get(s.name, {})) for s in specs]
    for spec in specs:
        harness.start_command(spec.name, node_argv(spec))
    return [s.name for s in specs]


def test_tf_tree_is_complete_and_agrees_with_ground_truth(ros, graph):
    from ballbot_msgs.msg import BallbotState
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage

    from ballbot_localization.nodes.common import stamp_ns, to_transform
    from ballbot_localization.tf_buffer import TransformBuffer

    buf = TransformBuffer(cache_s=30.0)
    got = {"truth": None, "description": None, "pose": None}
    probe = ros.node("frames_graph_probe")

    def on_tf(msg, static=False):
        for t in msg.transforms:
            buf.set(t.header.frame_id, t.child_frame_id, stamp_ns(t.header.stamp),
                    to_transform(t.transform), static)

    probe.create_subscription(TFMessage, "/tf", on_tf, 100)
    probe.create_subscription(TFMessage, "/tf_static", lambda m: on_tf(m, True), LATCHED)
    probe.create_subscription(BallbotState, "ground_truth/state",
                              lambda m: got.__setitem__("truth", m), 10)
    probe.create_subscription(String, "robot_description",
                              lambda m: got.__setitem__("description", m.data), LATCHED)
    probe.create_subscription(PoseWithCovarianceStamped, "localization/pose",
                              lambda m: got.__setitem__("pose", m), LATCHED)
    names = _start_graph(graph)
    ros.wait_for_nodes(names, timeout=90.0)
    ros.wait_for(lambda: got["description"] and got["pose"] and got["truth"]
                 and stamp_ns(got["truth"].header.stamp) > 3 * 10**9
                 and buf.can_transform("map", "base_link"), 120.0,
                 "3 s of simulated time with the localized pose and the frames")
    graph.check_alive()

    # every link of the URDF hangs under map, through odom, base_footprint, base_link
    tree = KinematicTree(got["description"])
    frames = buf.frames()
    for link in tree.links:
        path = buf.path_to_root(link)
        assert path[-1] == "map", f"{link}: {path}"
    assert buf.path_to_root("base_link")[:4] == ["base_link", "base_footprint", "odom", "map"]
    assert frames["laser"] == "base_link" and frames["imu_link"] == "base_link"
    assert buf.is_static("laser") and not buf.is_static("base_footprint")

    # agreement with the ground truth (static: the robot rests on its legs)
    truth = got["truth"]
    footprint = buf.lookup("map", "base_footprint")
    assert math.hypot(footprint.translation[0] - truth.x, footprint.translation[1] - truth.y) < 0.03
    assert abs(math.remainder(footprint.yaw - truth.yaw, 2 * math.pi)) < math.radians(2.0)
    assert footprint.rotation_matrix[2, 2] == pytest.approx(1.0)        # level
    # the tilt is in base_link: base_footprint -> base_link is the drive-frame lean
    # rotated into the heading frame, psi = heading - reset yaw
    psi = truth.yaw - START["initial.yaw"]
    tilt = buf.lookup("base_footprint", "base_link")
    expected = rot_z(-psi) @ rot_y(truth.pitch) @ rot_x(truth.roll) @ rot_z(psi)
    np.testing.assert_allclose(tilt.rotation_matrix, expected, atol=2e-3)
    lean = math.acos(tilt.rotation_matrix[2, 2])
    assert lean == pytest.approx(math.acos(math.cos(0.04) * math.cos(0.03)), abs=3e-3)
    body = buf.lookup("map", "base_link")
    np.testing.assert_allclose(body.rotation_matrix,
                               rot_z(START["initial.yaw"]) @ rot_y(truth.pitch) @ rot_x(truth.roll)
                               @ rot_z(psi), atol=3e-3)

    # the RViz config's topics exist with the types its displays show
    shown, tools = rviz_topics()
    navigator = _navigator_installed()
    for topic, msg_type in shown.items():
        if topic in NAVIGATOR_TOPICS and not navigator:
            continue
        pubs = probe.get_publishers_info_by_topic(topic)
        assert pubs, f"RViz shows {topic}, which nobody publishes"
        assert {p.topic_type for p in pubs} == {msg_type}, topic
    for topic, msg_type in tools.items():
        if topic in NAVIGATOR_TOPICS and not navigator:
            continue
        subs = probe.get_subscriptions_info_by_topic(topic)
        assert subs and {s.topic_type for s in subs} == {msg_type}, topic
