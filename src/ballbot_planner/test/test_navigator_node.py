"""The navigator node in-process (``ros`` fixture) against an ideal robot: a probe that
serves set_mode, publishes the map, and publishes ballbot_state and ground_truth/state
that follow the last reference_trajectory exactly (odom = map). The stand-in palette is
injected (the node's own default is the verified palette file)."""
import math
import time

import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from graph_fixtures import full_palette
from ballbot_common.stamps import stamp_ns, to_stamp
from ballbot_msgs.action import NavigateToPose
from ballbot_msgs.msg import BallbotState, NavigatorStatus, ReferenceTrajectory
from ballbot_msgs.srv import SetMode
from ballbot_planner.nodes.navigator import NavigatorNode
from ballbot_planner.procedural_maps import lab_like_map
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
NS = 1_000_000_000


def grid_message(grid) -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id = "map"
    msg.info.resolution = grid.resolution
    msg.info.height, msg.info.width = grid.shape
    msg.info.origin.position.x, msg.info.origin.position.y = grid.origin
    msg.info.origin.orientation.w = 1.0
    msg.data = np.where(grid.occupied, 100, 0).astype(np.int8).ravel().tolist()
    return msg


def pose(x, y, yaw=0.0, frame="map"):
    m = PoseStamped()
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y = float(x), float(y)
    m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return m


class IdealRobot:
    """Serves set_mode and publishes the state of a robot that tracks references exactly."""

    def __init__(self, node, xy):
        self.node, self.xy, self.mode, self.yaw = node, np.asarray(xy, float), "balance", 0.0
        self.ref, self.t = None, NS
        self.navigator = None
        self.refs, self.statuses, self.paths, self.markers, self.diags = [], [], [], [], []
        node.create_service(SetMode, "set_mode", self._set_mode)
        self.pub_state = node.create_publisher(BallbotState, "ballbot_state", 10)
        self.pub_truth = node.create_publisher(BallbotState, "ground_truth/state", 10)
        node.create_subscription(ReferenceTrajectory, "reference_trajectory", self._on_ref, 10)
        node.create_subscription(NavigatorStatus, "navigator/status",
                                 lambda m: self.statuses.append((time.monotonic(), m)), 100)
        node.create_subscription(Path, "plan", self.paths.append, LATCHED)
        node.create_subscription(MarkerArray, "policy_markers", self.markers.append, LATCHED)
        node.create_subscription(DiagnosticArray, "diagnostics", self.diags.append, 10)
        node.create_subscription(Float64, "heading_cmd", self._on_heading, 10)

    def _set_mode(self, req, res):
        if req.mode == "station_keep":
            self.xy, self.ref = self.position(), None
        self.mode, res.success, res.message = req.mode, True, f"mode {req.mode}"
        return res

    def _on_heading(self, msg):
        self.yaw = msg.data                    # turns at once (odom = map here)

    def _on_ref(self, msg):
        self.xy = self.position()
        self.ref = msg
        self.refs.append(msg)

    def position(self):
        return self.sample()[0]

    def sample(self):
        if self.ref is None:
            return self.xy, np.zeros(2)
        pts = self.ref.points
        t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in pts])
        tau = (self.t - stamp_ns(self.ref.header.stamp)) / NS
        if tau >= t[-1]:
            return np.array(pts[-1].position), np.zeros(2)
        tau = max(tau, 0.0)
        pos = np.array([np.interp(tau, t, [p.position[i] for p in pts]) for i in (0, 1)])
        vel = np.array([np.interp(tau, t, [p.velocity[i] for p in pts]) for i in (0, 1)])
        return pos, vel

    def step(self, dt=0.05):
        self.t += int(dt * NS)
        p, v = self.sample()
        for pub in (self.pub_state, self.pub_truth):
            m = BallbotState(x=float(p[0]), y=float(p[1]), vx=float(v[0]), vy=float(v[1]),
                             yaw=self.yaw, mode=self.mode)
            m.header.stamp, m.header.frame_id = to_stamp(self.t), "odom"
            pub.publish(m)

    def last_status(self):
        return self.statuses[-1][1] if self.statuses else None


def drive(ros, robot, until, timeout=60.0):
    """Step the robot in lockstep with the navigator (each state once it took the last)."""
    deadline = time.monotonic() + timeout
    node = robot.navigator
    while not until():
        if time.monotonic() > deadline:
            events = node.core.events[-8:] if node is not None and node.core else []
            raise TimeoutError(f"navigator did not get there: {robot.last_status()}; {events}")
        robot.step()
        while node is not None and node.state_ns < robot.t and time.monotonic() < deadline:
            time.sleep(0.0002)


def _navigator(ros, name):
    """A probe with an ideal robot at (0.5, 0.5) that has published no state yet, the
    map, and the navigator node."""
    probe = ros.node(name)
    robot = IdealRobot(probe, (0.5, 0.5))
    map_pub = probe.create_publisher(OccupancyGrid, "map", LATCHED)
    map_pub.publish(grid_message(lab_like_map()))
    node = ros.add(NavigatorNode(palette=full_palette(), context=ros.context, parameter_overrides=[
        Parameter("state_source", value="ground_truth"), Parameter("status_rate", value=5.0),
        Parameter("markers_rate", value=0.5), Parameter("diagnostics_period", value=0.5),
        Parameter("supervisor.rate", value=20.0)]))
    ros.wait_for(lambda: node.core is not None, 30.0, "the policy library")
    robot.navigator = node
    return probe, robot, node


@pytest.fixture
def setup(ros):
    probe, robot, node = _navigator(ros, "navigator_probe")
    drive(ros, robot, lambda: node.core.now > 0 or robot.t > 2 * NS)
    return probe, robot, node


def test_a_goal_before_the_first_pose_waits_for_it(ros):
    # planned from the origin it would be refused (no policy starts there)
    probe, robot, node = _navigator(ros, "navigator_probe_early")
    goal_pub = probe.create_publisher(PoseStamped, "goal_pose", 10)
    ros.wait_for(lambda: goal_pub.get_subscription_count() > 0, 10.0)
    goal_pub.publish(pose(2.0, 2.0))
    ros.wait_for(lambda: node.pending is not None, 10.0, "the goal kept")
    assert not node.last_error and node.stats["goals_rejected"] == 0
    drive(ros, robot, lambda: (s := robot.last_status()) is not None and s.state == "succeeded")
    assert node.stats["goals_rejected"] == 0
    assert np.hypot(*(robot.position() - (2.0, 2.0))) < 1e-6


def test_topic_goals_bad_goals_and_the_outputs(ros, setup):
    probe, robot, node = setup
    goal_pub = probe.create_publisher(PoseStamped, "goal_pose", 10)
    ros.wait_for(lambda: goal_pub.get_subscription_count() > 0, 10.0)
    goal_pub.publish(pose(2.0, 2.0, 0.4))
    drive(ros, robot, lambda: robot.refs and node.core.state == "executing")
    ref = robot.refs[0]
    assert ref.header.frame_id == "odom" and stamp_ns(ref.header.stamp) > 0 and len(ref.points) > 100
    assert ref.policy.id >= 0 and ref.policy.primitive
    cases = {"not_finite": pose(math.nan, 1.0), "outside_map": pose(9.0, 1.0),
             "in_obstacle": pose(1.25, 2.25), "not_covered": pose(0.21, 3.29),
             "wrong_frame": pose(1.0, 1.0, frame="nowhere")}
    seen = {}
    for reason, msg in cases.items():
        goal_pub.publish(msg)
        drive(ros, robot, lambda: (s := robot.last_status()) is not None and f"({reason})" in s.last_error)
        seen[reason] = robot.last_status().last_error
        assert robot.last_status().state == "executing"       # the run goes on
    assert len(set(seen.values())) == len(cases)
    drive(ros, robot, lambda: robot.last_status().state == "succeeded")
    s = robot.last_status()
    assert s.state == "succeeded" and s.distance_remaining < 1e-6 and s.active_policy == -1
    assert abs(s.goal.pose.position.x - 2.0) < 1e-9 and robot.yaw == pytest.approx(0.4)
    assert np.hypot(*(robot.position() - (2.0, 2.0))) < 1e-6
    # status at >= 2 Hz (wall clock) even when nothing changes
    n = len(robot.statuses)
    time.sleep(1.5)
    assert len(robot.statuses) - n >= 3
    assert robot.paths and robot.paths[0].header.frame_id == "map" and len(robot.paths[0].poses) > 10
    assert robot.markers and any(m.ns == "start_sets" for a in robot.markers for m in a.markers)
    diag = [st for d in robot.diags for st in d.status if st.name == "navigator"][-1]
    values = {kv.key: kv.value for kv in diag.values}
    assert int(values["goals_rejected"]) == len(cases) and float(values["max_jump_position"]) < 1e-9
    # a goal given in odom (map -> odom known: identity here) is moved into the map
    goal_pub.publish(pose(3.0, 0.5, 0.0, frame="odom"))
    drive(ros, robot, lambda: robot.last_status().state == "succeeded"
          and robot.last_status().goal.pose.position.x == 3.0)
    assert np.hypot(*(robot.position() - (3.0, 0.5))) < 1e-6


def test_the_action_bad_goals_and_preemption(ros, setup):
    probe, robot, node = setup
    client = ActionClient(probe, NavigateToPose, "navigate_to_pose")
    assert client.wait_for_server(timeout_sec=10.0)
    feedback = []

    def send(x, y, frame="map"):
        fut = client.send_goal_async(NavigateToPose.Goal(pose=pose(x, y, frame=frame)),
                                     feedback_callback=lambda f: feedback.append(f.feedback))
        ros.wait_for(fut.done, 10.0, "goal response")
        handle = fut.result()
        assert handle.accepted
        return handle.get_result_async()

    bad = send(1.25, 2.25)                     # inside an obstacle: aborted with the reason
    drive(ros, robot, bad.done)
    assert not bad.result().result.success and "in_obstacle" in bad.result().result.message
    good = send(2.0, 2.0)
    drive(ros, robot, lambda: node.core.state == "executing" and feedback)
    worse = send(math.inf, 1.0)
    drive(ros, robot, worse.done)
    assert "not_finite" in worse.result().result.message and not good.done()
    assert feedback[-1].state == "executing" and feedback[-1].active_policy >= 0
    drive(ros, robot, good.done)
    assert good.result().result.success and good.result().result.time_taken > 0
    # a topic goal preempts an action goal
    again = send(3.0, 0.5)
    drive(ros, robot, lambda: node.core.state == "executing")
    goal_pub = probe.create_publisher(PoseStamped, "goal_pose", 10)
    ros.wait_for(lambda: goal_pub.get_subscription_count() > 0, 10.0)
    goal_pub.publish(pose(0.5, 0.5))
    drive(ros, robot, again.done)
    assert not again.result().result.success and "preempted" in again.result().result.message


def test_the_goal_and_patrol_commands_follow_the_status_to_the_end(ros, setup):
    import subprocess
    from pathlib import Path
    probe, robot, node = setup
    ballbot = Path(__file__).resolve().parents[3] / "ballbot"

    def command(*args, timeout=120.0):
        proc = subprocess.Popen([str(ballbot), *args], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        drive(ros, robot, lambda: proc.poll() is not None, timeout=timeout)
        out, err = proc.communicate()
        return proc.returncode, out, err

    code, out, err = command("goal", "3.0", "0.5", "--yaw", "1.0")
    assert code == 0, out + err
    assert "executing" in out and "succeeded" in out.splitlines()[-1]
    assert np.hypot(*(robot.position() - (3.0, 0.5))) < 1e-6 and robot.yaw == pytest.approx(1.0)
    code, out, err = command("goal", "1.25", "2.25")
    assert code == 1 and "goal rejected (in_obstacle)" in err
    code, out, err = command("patrol", "2.0", "0.5", "3.0", "2.0", "1.5", "3.0", "0.5", "1.5",
                             "--loops", "1", timeout=180.0)
    assert code == 0, out + err
    assert "4 goals, 1 loops" in out
    drive(ros, robot, lambda: robot.last_status().state == "idle")     # the patrol was cancelled
