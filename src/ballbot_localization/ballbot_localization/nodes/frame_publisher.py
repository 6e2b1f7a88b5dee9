"""frame_publisher: the robot model on ``robot_description`` and its frames on ``/tf``.

What robot_state_publisher does (it is C++ and not among the PyPI wheels), plus the
body frames of the state estimate:

* ``robot_description`` (std_msgs/String, transient local): the URDF generated from the
  model's parameters (``ballbot_dynamics.description``), or the ``robot_description``
  parameter's text;
* ``/tf_static`` (transient local): the URDF's fixed joints (``base_link -> imu_link,
  laser``, the leg mounts, the arms' hands);
* ``/tf`` from ``joint_states``: the moving joints (``yaw``, ``ball_x``, ``ball_y``,
  ``leg_i``, the arm joints), stamped as the joint states;
* ``/tf`` from ``ballbot_state`` (with ``publish_base_frames``): ``odom ->
  base_footprint`` (the ball centre on the floor, the heading) and ``base_footprint ->
  base_link`` (the body tilt: the drive-frame lean rotated into the heading frame,
  ``ballbot_dynamics.frames.base_frames``), stamped as the state;
* ``diagnostics``.
Both /tf streams are published at most ``publish_frequency`` times per second of
message time.
"""
from __future__ import annotations

from ballbot_msgs.msg import BallbotState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from ballbot_common.node_main import run
from ballbot_common.node_params import declare_from_config
from ballbot_common.publication_counter import count_publications
from ballbot_dynamics import load_params
from ballbot_dynamics.description import BASE_LINK, DESCRIBED_MODELS, urdf
from ballbot_dynamics.frames import base_frames
from ballbot_dynamics.urdf_kinematics import KinematicTree, UrdfError

from .common import (LATCHED_QOS, PACKAGE, STREAM_QOS, TF_QOS, frame_name, ns_to_stamp, positive,
                     stamp_ns, steady_timer, transform_stamped)

DESCRIPTIONS = {
    "model": f"robot model whose generated URDF and ball radius are used ({', '.join(DESCRIBED_MODELS)})",
    "robot_description": "URDF text to publish and use instead of the generated one (empty: generate from model)",
    "publish_frequency": "Hz of message time, the most often the joint and body frames go on /tf",
    "publish_base_frames": "publish odom -> base_footprint -> base_link from ballbot_state "
                           "(false when another node publishes them)",
    "odom_frame": "frame of the state estimate (parent of base_footprint)",
    "footprint_frame": "the ball centre on the floor with the body heading (parent of base_link)",
    "diagnostics_period": "wall s between diagnostics messages",
}
VALIDATORS = {
    "model": lambda v: True if v in DESCRIBED_MODELS else f"must be one of {list(DESCRIBED_MODELS)}",
    "publish_frequency": positive, "diagnostics_period": positive,
    "odom_frame": frame_name, "footprint_frame": frame_name,
}


class _Throttle:
    """True at most once per ``period_ns`` of message time (time going back resets)."""

    def __init__(self, period_ns: int):
        self.period_ns, self.last = period_ns, None

    def due(self, stamp: int) -> bool:
        if self.last is not None and self.last <= stamp < self.last + self.period_ns:
            return False
        self.last = stamp
        return True


class FramePublisherNode(Node):
    def __init__(self, **kwargs):
        super().__init__("frame_publisher", **kwargs)
        count_publications(self)
        p = declare_from_config(self, PACKAGE, DESCRIPTIONS, VALIDATORS)
        self.p = p
        text = p["robot_description"] or urdf(p["model"])
        try:
            self.tree = KinematicTree(text)
        except UrdfError as exc:
            raise UrdfError(f"robot_description: {exc}") from None
        if p["publish_base_frames"] and self.tree.root != BASE_LINK:
            raise UrdfError(f"robot_description: the root link must be {BASE_LINK!r} to hang it "
                            f"under {p['footprint_frame']!r}, got {self.tree.root!r}")
        self.ball_radius = float(load_params(p["model"])["r"])
        period_ns = int(round(1e9 / p["publish_frequency"]))
        self.joint_throttle, self.base_throttle = _Throttle(period_ns), _Throttle(period_ns)
        self.pub_description = self.create_publisher(String, "robot_description", LATCHED_QOS)
        self.pub_static = self.create_publisher(TFMessage, "/tf_static", LATCHED_QOS)
        self.pub_tf = self.create_publisher(TFMessage, "/tf", TF_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_subscription(JointState, "joint_states", self._on_joints, STREAM_QOS)
        if p["publish_base_frames"]:
            self.create_subscription(BallbotState, "ballbot_state", self._on_state, STREAM_QOS)
        self.counts = {"joint_states": 0, "ballbot_state": 0, "published": 0}
        self.missing_joints: set[str] = set()
        self.pub_description.publish(String(data=text))
        self._publish_static()
        self.diag_timer = steady_timer(self, p["diagnostics_period"], self._diagnostics)

    def _publish_static(self) -> None:
        now = self.get_clock().now().nanoseconds
        msg = TFMessage(transforms=[transform_stamped(j.parent, j.child, now, t)
                                    for j, t in self.tree.fixed_transforms()])
        self.pub_static.publish(msg)

    def _on_joints(self, msg: JointState) -> None:
        self.counts["joint_states"] += 1
        k = stamp_ns(msg.header.stamp)
        if not self.joint_throttle.due(k):
            return
        positions = {n: float(q) for n, q in zip(msg.name, msg.position)}
        frames = self.tree.joint_transforms(positions)
        self.missing_joints = {j.name for j in self.tree.moving_joints} - positions.keys()
        if frames:
            self.pub_tf.publish(TFMessage(transforms=[
                transform_stamped(j.parent, j.child, k, t) for j, t in frames]))
            self.counts["published"] += 1

    def _on_state(self, msg: BallbotState) -> None:
        self.counts["ballbot_state"] += 1
        k = stamp_ns(msg.header.stamp)
        if not self.base_throttle.due(k):
            return
        try:
            footprint, tilt = base_frames(msg.x, msg.y, msg.yaw, msg.roll, msg.pitch, self.ball_radius)
        except ValueError as exc:
            self.get_logger().warn(f"ballbot_state at {k * 1e-9:.3f} s not published on /tf: {exc}",
                                   throttle_duration_sec=5.0)
            return
        odom = msg.header.frame_id or self.p["odom_frame"]
        fp = self.p["footprint_frame"]
        self.pub_tf.publish(TFMessage(transforms=[
            transform_stamped(odom, fp, k, footprint), transform_stamped(fp, BASE_LINK, k, tilt)]))
        self.counts["published"] += 1

    def _diagnostics(self) -> None:
        st = DiagnosticStatus(name="frame_publisher: frames", hardware_id="ballbot")
        if self.counts["joint_states"] == 0:
            st.level, st.message = DiagnosticStatus.WARN, "no joint_states yet"
        elif self.missing_joints:
            st.level = DiagnosticStatus.WARN
            st.message = f"joints of the URDF without a state: {sorted(self.missing_joints)}"
        else:
            st.level, st.message = DiagnosticStatus.OK, "publishing"
        st.values = [KeyValue(key=k, value=str(v)) for k, v in self.counts.items()]
        st.values.append(KeyValue(key="links", value=str(len(self.tree.links))))
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = ns_to_stamp(self.get_clock().now().nanoseconds)
        self.pub_diag.publish(arr)


def main(args=None):
    from ballbot_common.node_params import ParameterError
    run(FramePublisherNode, args, user_errors=(ParameterError, UrdfError))


if __name__ == "__main__":
    main()
