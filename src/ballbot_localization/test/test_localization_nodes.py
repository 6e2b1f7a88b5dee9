"""The frame_publisher and localizer nodes in-process (``ros`` fixture)."""
import math
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ballbot_dynamics.description import robot_geometry
from ballbot_dynamics.frames import body_tilt
from ballbot_dynamics.transforms import Transform
from ballbot_dynamics.urdf_kinematics import KinematicTree
from ballbot_common.node_params import ParameterError
from ballbot_localization.nodes.common import stamp_ns, to_transform, transform_stamped, yaw_of
from ballbot_localization.nodes.frame_publisher import FramePublisherNode
from ballbot_localization.nodes.localizer import LocalizerNode
from ballbot_msgs.msg import BallbotState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import JointState, LaserScan
from std_msgs.msg import String
from std_srvs.srv import Empty
from tf2_msgs.msg import TFMessage

from loc_support import LabLaser, lab_circle, pose_error

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
S = 1_000_000_000


class Inbox:
    """Every message of a topic, kept in arrival order."""

    def __init__(self, node, msg_type, topic, qos=100):
        self.msgs = []
        node.create_subscription(msg_type, topic, self.msgs.append, qos)

    def transforms(self):
        return [t for m in self.msgs for t in m.transforms]


def overrides(**params):
    return [Parameter(k, value=v) for k, v in params.items()]


# ----------------------------------------------------------------------------- frames
def test_frame_publisher_description_static_and_moving_frames(ros):
    probe = ros.node("frames_probe")
    desc = Inbox(probe, String, "robot_description", LATCHED)
    static = Inbox(probe, TFMessage, "/tf_static", LATCHED)
    tf = Inbox(probe, TFMessage, "/tf")
    node = ros.add(FramePublisherNode(context=ros.context,
                                      parameter_overrides=overrides(publish_frequency=50.0)))
    ros.wait_for(lambda: desc.msgs and static.msgs, 10.0, "latched description and static frames")
    tree = KinematicTree(desc.msgs[-1].data)
    assert tree.root == "base_link"
    geometry = robot_geometry("ballbot_3d")
    statics = {t.child_frame_id: t for t in static.transforms()}
    laser = to_transform(statics["laser"].transform)
    assert statics["laser"].header.frame_id == "base_link"
    np.testing.assert_allclose(laser.translation, geometry.laser_in_base_link)
    assert "imu_link" in statics and "leg_1_screw" in statics

    pub_js = probe.create_publisher(JointState, "joint_states", 10)
    pub_st = probe.create_publisher(BallbotState, "ballbot_state", 10)
    ros.wait_for(lambda: pub_js.get_subscription_count() and pub_st.get_subscription_count(), 10.0)
    for k in range(8):                          # 200 Hz for 40 ms: 50 Hz gives 2 of each
        stamp = transform_stamped("a", "b", 5_000_000 * k + S, Transform()).header.stamp
        js = JointState(name=["ball_x", "ball_y", "yaw", "leg_1", "leg_2", "leg_3"],
                        position=[0.1, 0.2, 0.3, 0.05, 0.06, 0.07])
        js.header.stamp = stamp
        st = BallbotState(x=1.0, y=2.0, yaw=0.3, roll=0.04, pitch=-0.05)
        st.header.stamp, st.header.frame_id = stamp, "odom"
        pub_js.publish(js)
        pub_st.publish(st)
    ros.wait_for(lambda: len(tf.msgs) >= 4, 10.0, "joint and body frames")
    time.sleep(0.2)
    frames = {}
    for t in tf.transforms():
        frames.setdefault(t.child_frame_id, []).append(t)
    assert len(frames["base_footprint"]) == 2 and len(frames["ball"]) == 2
    footprint = frames["base_footprint"][0]
    assert footprint.header.frame_id == "odom" and stamp_ns(footprint.header.stamp) == S
    assert yaw_of(footprint.transform.rotation) == pytest.approx(0.3)
    tilt = to_transform(frames["base_link"][0].transform)
    assert tilt.close_to(body_tilt(0.04, -0.05, 0.3, geometry.ball_radius), 1e-12, 1e-9)
    hoof = to_transform(frames["leg_2_hoof"][0].transform)
    assert hoof.translation[2] == pytest.approx(-0.06)      # 6 cm down the screw
    assert node.missing_joints == set()


def test_frame_publisher_refuses_an_unknown_model(ros):
    with pytest.raises(ParameterError, match="model"):
        FramePublisherNode(context=ros.context, parameter_overrides=overrides(model="cart_pole"))


# ----------------------------------------------------------------------------- localizer
def grid_message(occupancy_map) -> OccupancyGrid:
    m = OccupancyGrid()
    m.header.frame_id = "map"
    m.info.resolution = occupancy_map.resolution
    m.info.width, m.info.height = occupancy_map.width, occupancy_map.height
    m.info.origin.position.x, m.info.origin.position.y = occupancy_map.origin[:2]
    m.info.origin.orientation.w = 1.0
    m.data = [int(v) for v in occupancy_map.data.reshape(-1)]
    return m


class FakeRobot:
    """Publishes what the localizer needs of the graph: the map, odometry, the body
    frames and scans along a path (odom offset from the map by ``odom_in_map``)."""

    def __init__(self, ros, lab, odom_in_map=(0.5, -0.3, 0.4)):
        self.ros, self.node = ros, ros.node("fake_robot")
        self.laser = LabLaser(lab[0])
        self.odom_in_map = Transform.planar(*odom_in_map)
        self.pub_map = self.node.create_publisher(OccupancyGrid, "map", LATCHED)
        self.pub_odom = self.node.create_publisher(Odometry, "odom", 50)
        self.pub_tf = self.node.create_publisher(TFMessage, "/tf", 100)
        self.pub_static = self.node.create_publisher(TFMessage, "/tf_static", LATCHED)
        self.pub_scan = self.node.create_publisher(LaserScan, "scan", 10)
        self.pub_map.publish(grid_message(lab[0]))
        self.geometry = robot_geometry("ballbot_3d")
        self.pub_static.publish(TFMessage(transforms=[transform_stamped(
            "base_link", "laser", 0, Transform(self.geometry.laser_in_base_link))]))

    def step(self, k: int, truth) -> int:
        t = (k + 1) * S // 10
        odom = self.odom_in_map.inverse() * Transform.planar(*truth)
        o = Odometry()
        o.header.stamp, o.header.frame_id = transform_stamped("a", "b", t, odom).header.stamp, "odom"
        o.pose.pose.position.x, o.pose.pose.position.y = odom.translation[:2]
        o.pose.pose.orientation.z, o.pose.pose.orientation.w = odom.rotation[2], odom.rotation[3]
        self.pub_odom.publish(o)
        tilt = body_tilt(0.0, 0.0, 0.0, self.geometry.ball_radius)
        self.pub_tf.publish(TFMessage(transforms=[transform_stamped("base_footprint", "base_link", t, tilt)]))
        scan = self.laser.scan(truth)
        msg = LaserScan(angle_min=scan.angle_min, angle_increment=scan.angle_increment,
                        range_min=scan.range_min, range_max=scan.range_max,
                        ranges=[float(r) for r in scan.ranges])
        msg.angle_max = scan.angle_min + scan.angle_increment * (len(scan.ranges) - 1)
        msg.header.stamp, msg.header.frame_id = o.header.stamp, "laser"
        self.pub_scan.publish(msg)
        return t


def test_localizer_tracks_publishes_and_relocalizes_on_request(ros, lab):
    poses = lab_circle(40, step=0.03)
    x0, y0, yaw0 = poses[0]
    probe = ros.node("localizer_probe")
    pose_in = Inbox(probe, PoseWithCovarianceStamped, "localization/pose", LATCHED)
    particles = Inbox(probe, PoseArray, "particles", 10)
    tf = Inbox(probe, TFMessage, "/tf")
    diag = Inbox(probe, DiagnosticArray, "diagnostics", 10)
    node = ros.add(LocalizerNode(context=ros.context, parameter_overrides=overrides(
        **{"initial_pose.set": True, "initial_pose.x": x0 + 0.05, "initial_pose.y": y0 - 0.05,
           "initial_pose.yaw": yaw0 + 0.05, "diagnostics_period": 0.2,
           "input_timeout": 10.0})))       # a loaded machine must not make it skip the laser's /tf
    robot = FakeRobot(ros, lab)
    ros.wait_for(lambda: node.core.filter is not None, 10.0, "the map at the localizer")
    ros.wait_for(lambda: robot.pub_scan.get_subscription_count() > 0, 10.0)
    for k, truth in enumerate(poses):
        t = robot.step(k, truth)
        ros.wait_for(lambda: pose_in.msgs and stamp_ns(pose_in.msgs[-1].header.stamp) == t,
                     10.0, f"the pose of scan {k}")
    last = pose_in.msgs[-1]
    assert last.header.frame_id == "map"
    p = last.pose.pose
    est = (p.position.x, p.position.y, yaw_of(p.orientation))
    d, a = pose_error(est, poses[-1])
    assert d < 0.03 and a < math.radians(2.0)
    cov = np.asarray(last.pose.covariance).reshape(6, 6)
    assert 0 < cov[0, 0] < 0.01 and 0 < cov[5, 5] < 0.01
    # map -> odom, dated ahead of the scan, chains with the odometry to the estimate; it
    # travels on another topic than the pose, so it may arrive after it
    ahead = stamp_ns(last.header.stamp) + int(0.1 * S)
    ros.wait_for(lambda: any(stamp_ns(t.header.stamp) == ahead for t in tf.transforms()
                             if t.child_frame_id == "odom"), 10.0, "map -> odom of the last scan")
    ros.wait_for(lambda: particles.msgs and particles.msgs[-1].header.stamp == last.header.stamp,
                 10.0, "the particles of the last scan")
    m2o = [t for t in tf.transforms() if t.child_frame_id == "odom"]
    assert m2o[-1].header.frame_id == "map"
    assert stamp_ns(m2o[-1].header.stamp) == ahead
    assert to_transform(m2o[-1].transform).close_to(robot.odom_in_map, 0.03, math.radians(2.0))
    assert len(particles.msgs[-1].poses) >= 500
    assert node.stats["scans_dropped"] == 0 and node.stats["laser_tf_fallbacks"] == 0

    # an initial pose in another frame is refused; a global localization spreads the particles
    bad = PoseWithCovarianceStamped()
    bad.header.frame_id = "odom"
    bad.pose.pose.position.x = 3.0
    probe.create_publisher(PoseWithCovarianceStamped, "initialpose", 1).publish(bad)
    client = probe.create_client(Empty, "/localizer/global_localization")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Empty.Request())
    ros.wait_for(future.done, 5.0, "global_localization")
    assert node.core.filter.count == 5000
    ros.wait_for(lambda: diag.msgs and diag.msgs[-1].status[0].level == DiagnosticStatus.WARN,
                 5.0, "a not-localized diagnostic")
    assert pose_error(node.core.estimate.pose, poses[-1])[0] > 0.03 or node.core.estimate.clusters > 1


def test_localizer_refuses_bad_parameters(ros):
    with pytest.raises(ParameterError, match="particles.resampling"):
        LocalizerNode(context=ros.context, parameter_overrides=overrides(**{"particles.resampling": "best"}))
    with pytest.raises(ParameterError, match="min_particles"):
        LocalizerNode(context=ros.context, parameter_overrides=overrides(
            **{"particles.min": 600, "particles.max": 500}))
