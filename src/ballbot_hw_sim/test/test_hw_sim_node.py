"""hw_sim as a node (in-process, ``ros`` fixture): lockstep, topics, services, diagnostics."""
import math
import threading
import time

import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ballbot_msgs.msg import BallMotorCommand, DynamicObstacle
from ballbot_msgs.srv import ApplyDisturbance, ResetSimulation, SetObstacles
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, LaserScan
from std_msgs.msg import String

from ballbot_hw_sim.nodes.hw_sim import HwSimNode

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class TrivialController:
    """Answers every IMU message with a ball command stamped like it (a noisy PD)."""

    def __init__(self, ros, max_ticks=None):
        self.node = ros.node("trivial_controller")
        self.pub = self.node.create_publisher(BallMotorCommand, "ball_motor_cmd", 10)
        self.node.create_subscription(Imu, "imu/data", self._on_imu, 10)
        self.answer = True
        self.nan_next = False
        self.max_ticks = max_ticks
        self.answered = 0
        self.last = None
        self.lock = threading.Lock()

    def _on_imu(self, msg):
        with self.lock:
            self.last = msg
            if self.answer and (self.max_ticks is None or self.answered < self.max_ticks):
                self._send(msg)

    def _send(self, msg):
        # pitch from the quaternion (small angles): q_y ~ pitch / 2
        i = 8.0 * 2.0 * msg.orientation.y + 1.5 * msg.angular_velocity.y
        j = -8.0 * 2.0 * msg.orientation.x - 1.5 * msg.angular_velocity.x
        cmd = BallMotorCommand()
        cmd.header.stamp = msg.header.stamp
        cmd.currents = [i, i, j, j]
        if self.nan_next:
            cmd.currents = [math.nan, 0.0, 0.0, 0.0]
            self.nan_next = False
        self.answered += 1
        self.pub.publish(cmd)

    def resume(self):
        with self.lock:
            self.answer = True
            if self.last is not None:
                self._send(self.last)


def make_sim(ros, **params):
    from ballbot_dynamics.config import node_defaults
    base = {"lockstep": True, "lockstep_timeout": 5.0,
            "start_timeout": 10.0, "initial.legs_down": True, "seed": 7}
    base.update(params)
    undeclared = set(base) - set(node_defaults("ballbot_hw_sim", "hw_sim"))
    assert not undeclared, f"hw_sim declares no {undeclared} (an override would be ignored)"
    node = HwSimNode(context=ros.context,
                     parameter_overrides=[Parameter(k, value=v) for k, v in base.items()])
    return ros.add(node)


class Recorder:
    def __init__(self, node, msg_type, topic, qos=50):
        self.msgs = []
        node.create_subscription(msg_type, topic, self.msgs.append, qos)

    @property
    def last(self):
        return self.msgs[-1] if self.msgs else None


def call(ros, node, srv_type, name, request, timeout=5.0):
    client = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=timeout), name
    future = client.call_async(request)
    ros.wait_for(future.done, timeout, f"response of {name}")
    return future.result()


def test_lockstep_clock_joints_services_diagnostics(ros):
    controller = TrivialController(ros)
    probe = ros.node("probe")
    clock = Recorder(probe, Clock, "clock", 100)
    joints = Recorder(probe, JointState, "joint_states")
    odom = Recorder(probe, Odometry, "ground_truth/odom")
    scans = Recorder(probe, LaserScan, "scan")
    diags = Recorder(probe, DiagnosticArray, "diagnostics")
    pushes = Recorder(probe, WrenchStamped, "hw_sim/disturbance")
    sim = make_sim(ros)

    ros.wait_for(lambda: clock.last is not None and ns(clock.last.clock) >= 300_000_000, 20.0,
                 "clock to advance under lockstep")
    # clock advances only when commands arrive
    controller.answer = False
    time.sleep(0.3)
    held = ns(clock.last.clock)
    time.sleep(0.5)
    assert ns(clock.last.clock) == held
    assert held % 5_000_000 == 0                         # stamps are control-period multiples
    controller.resume()
    ros.wait_for(lambda: ns(clock.last.clock) >= held + 100_000_000, 10.0, "clock to resume")

    js = joints.last
    assert list(js.name) == ["ball_x", "ball_y", "yaw", "leg_1", "leg_2", "leg_3"]
    assert ns(js.header.stamp) % 5_000_000 == 0
    assert odom.last.header.frame_id == "map" and odom.last.child_frame_id == "base_footprint"
    ros.wait_for(lambda: scans.last is not None, 5.0, "a scan")
    assert len(scans.last.ranges) == 501 and scans.last.header.frame_id == "laser"

    status = Recorder(probe, String, "hw_sim/status", LATCHED)          # latched, late joiner
    ros.wait_for(lambda: status.last is not None, 5.0, "hw_sim/status")
    assert status.last.data == "ok"

    # services
    r = call(ros, probe, ResetSimulation, "hw_sim/reset",
             ResetSimulation.Request(x=1.0, y=0.7, yaw=0.0, roll=0.0, pitch=0.0, legs_down=True))
    assert r.success, r.message
    t_reset = ns(clock.last.clock)
    ros.wait_for(lambda: ns(odom.last.header.stamp) > t_reset + 20_000_000, 5.0, "odom after reset")
    assert odom.last.pose.pose.position.x == pytest.approx(1.0, abs=1e-3)
    bad = call(ros, probe, ApplyDisturbance, "hw_sim/apply_disturbance",
               ApplyDisturbance.Request(force_x=math.nan, force_y=0.0, duration=0.1, height=0.0))
    assert not bad.success and "finite" in bad.message
    good = call(ros, probe, ApplyDisturbance, "hw_sim/apply_disturbance",
                ApplyDisturbance.Request(force_x=10.0, force_y=0.0, duration=0.05, height=0.0))
    assert good.success
    # the push is reported while it acts (map frame), then a zero wrench when it ends
    ros.wait_for(lambda: pushes.last is not None and pushes.last.wrench.force.x == 0.0
                 and len(pushes.msgs) >= 2, 5.0, "the push to start and end")
    assert pushes.msgs[0].header.frame_id == "map" and pushes.msgs[0].wrench.force.x == 10.0
    assert 8 <= len(pushes.msgs) <= 12        # 0.05 s at 200 Hz, plus the closing zero
    # a circle 1 m ahead of the laser: the centre beam sees it
    laser_x = 1.0 + 0.2
    obstacle = DynamicObstacle(id="c1", shape=DynamicObstacle.CIRCLE, x=laser_x + 1.0, y=0.7,
                               radius=0.2)
    r = call(ros, probe, SetObstacles, "hw_sim/set_obstacles",
             SetObstacles.Request(obstacles=[obstacle]))
    assert r.success, r.message
    t_set = ns(clock.last.clock)
    ros.wait_for(lambda: ns(scans.last.header.stamp) > t_set, 5.0, "scan after set_obstacles")
    assert scans.last.ranges[250] == pytest.approx(0.8, abs=0.06)
    r = call(ros, probe, SetObstacles, "hw_sim/set_obstacles", SetObstacles.Request(
        obstacles=[DynamicObstacle(id="bad", shape=DynamicObstacle.CIRCLE, radius=-1.0)]))
    assert not r.success and "radius" in r.message

    # a non-finite command is refused and reported as an ERROR on diagnostics
    n_before = len(diags.msgs)
    controller.nan_next = True

    def refused():
        return any(s.name == "hw_sim: commands" and s.level == DiagnosticStatus.ERROR
                   and "refused" in s.message for m in diags.msgs[n_before:] for s in m.status)
    ros.wait_for(refused, 5.0, "diagnostics reporting the refused command")
    assert sim.sim.status == "ok"


def _run_once(ros, ticks):
    controller = TrivialController(ros, max_ticks=ticks)
    probe = ros.node("probe_det")
    odom = Recorder(probe, Odometry, "ground_truth/odom", 500)
    sim = make_sim(ros, **{"initial.legs_down": False, "initial.pitch": 0.01, "seed": 11})
    ros.wait_for(lambda: len(odom.msgs) >= ticks + 1, 30.0, "lockstep run")
    time.sleep(0.1)
    out = [(ns(m.header.stamp), m.pose.pose.position.x, m.pose.pose.position.y,
            m.twist.twist.linear.x) for m in odom.msgs[: ticks + 1]]
    for node in (sim, controller.node, probe):
        ros.executor.remove_node(node)
        ros.nodes.remove(node)
    time.sleep(0.2)                    # let the executor finish callbacks in flight
    for node in (sim, controller.node, probe):
        node.destroy_node()
    return out, sim.counts["lockstep_timeouts"]


def test_lockstep_runs_with_one_seed_are_identical(ros):
    a, ta = _run_once(ros, 80)
    b, tb = _run_once(ros, 80)
    assert ta == 0 and tb == 0
    assert [s for s, *_ in a] == [k * 5_000_000 for k in range(81)]
    assert a == b
    assert max(abs(x - a[0][1]) for _, x, _, _ in a) > 1e-4      # it did move


def test_lockstep_max_rate_bounds_simulated_time(ros):
    """A recorded lockstep graph runs at most ``lockstep_max_rate`` x real time, yet
    still tick by tick: each tick waits for its answer."""
    TrivialController(ros)
    probe = ros.node("probe_rate")
    clock = Recorder(probe, Clock, "clock", 100)
    sim = make_sim(ros, lockstep_max_rate=0.5)
    ros.wait_for(lambda: sim.started, 20.0, "time to start")
    wall0, sim0 = time.monotonic(), sim.sim.time
    time.sleep(1.5)
    rate = (sim.sim.time - sim0) / (time.monotonic() - wall0)
    assert 0.35 <= rate <= 0.55, rate
    assert sim.counts["lockstep_timeouts"] == 0 and sim.counts["late"] == 0
    assert clock.last is not None


def test_watchdog_in_real_time_mode(ros):
    """No ball command publisher at all, real-time mode: the watchdog fires after 50 ms
    of simulated time and shows on hw_sim/status and diagnostics."""
    probe = ros.node("probe_wd")
    status = Recorder(probe, String, "hw_sim/status", LATCHED)
    diags = Recorder(probe, DiagnosticArray, "diagnostics")
    # no controller: time starts after start_timeout, then the watchdog trips
    make_sim(ros, lockstep=False, real_time_factor=2.0, start_timeout=0.5,
             **{"initial.legs_down": True})
    ros.wait_for(lambda: status.last is not None and status.last.data == "watchdog", 10.0,
                 "watchdog status")
    ros.wait_for(lambda: any(s.name == "hw_sim: safety" and s.level == DiagnosticStatus.ERROR
                             and "watchdog" in s.message for m in diags.msgs for s in m.status),
                 5.0, "watchdog diagnostics")




def test_contacts_with_a_dynamic_obstacle_are_published(ros):
    from ballbot_msgs.msg import Contacts
    TrivialController(ros)
    probe = ros.node("probe_contacts")
    contacts = Recorder(probe, Contacts, "hw_sim/contacts", 200)
    clock = Recorder(probe, Clock, "clock", 100)
    make_sim(ros)
    ros.wait_for(lambda: clock.last is not None, 20.0, "the simulation to run")
    # a post rolling into the resting robot (at 0.5, 0.5) from +x at 0.5 m/s
    post = DynamicObstacle(id="post", shape=DynamicObstacle.CIRCLE, x=0.5 + 0.184 + 0.1 + 0.05,
                           y=0.5, radius=0.1, vx=-0.5)
    r = call(ros, probe, SetObstacles, "hw_sim/set_obstacles", SetObstacles.Request(obstacles=[post]))
    assert r.success, r.message
    ros.wait_for(lambda: any(m.contacts for m in contacts.msgs), 20.0, "a contact")
    msg = next(m for m in contacts.msgs if m.contacts)
    c = msg.contacts[0]
    assert msg.header.frame_id == "map" and c.obstacle == "post" and c.part == "body"
    assert c.normal.x == pytest.approx(-1.0, abs=0.05) and c.force.x < 0 and c.penetration > 0
    assert 0.6 < c.point.x < 0.75 and c.point.z > 0.2
    # the post taken away: one empty message ends the contact
    call(ros, probe, SetObstacles, "hw_sim/set_obstacles", SetObstacles.Request(obstacles=[]))
    ros.wait_for(lambda: contacts.msgs and not contacts.msgs[-1].contacts, 10.0, "contact end")
