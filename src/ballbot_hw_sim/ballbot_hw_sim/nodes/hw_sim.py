"""hw_sim: the simulated ballbot hardware as a ROS 2 node (thin layer over Simulator).

Publishes (relative names): ``clock``; per control period ``imu/data`` (frame
``imu_link``), ``joint_states``, ``hoof_contacts`` (with ``reset_stamp`` = the stamp of the first tick
after the latest ``hw_sim/reset``, 0 before any; the state estimator re-anchors odom at
that tick), ``ground_truth/odom`` (frame ``map``, child ``base_link``: the ball centre
with the body heading) and ``ground_truth/state`` (ballbot_msgs/BallbotState, the true
state, frame ``map``, for evaluation only);
``scan`` at ``laser.rate`` (frame ``laser``); ``hw_sim/status`` (``ok`` | ``watchdog`` |
``fallen``, transient-local) on change; ``diagnostics`` every ``diagnostics_period``
simulated seconds and at once on errors. Subscribes ``ball_motor_cmd``, ``yaw_cmd``,
``leg_cmd``, ``arm_cmd``. Services ``hw_sim/apply_disturbance``, ``hw_sim/reset``,
``hw_sim/set_obstacles``.

Time (docs/architecture.md): the node's own timers run on the steady clock (it makes
simulated time, so it never follows ``clock`` itself). Real-time mode advances control
periods to keep simulated time = ``real_time_factor`` x wall time. Lockstep mode: after
publishing tick k it advances only when every ``lockstep_topics`` topic that has a
publisher delivered a message stamped >= k, or after ``lockstep_timeout`` wall seconds
(counted, reported). At tick 0 it waits up to ``lockstep_start_timeout`` for publishers
of all lockstep topics and for their first answer (and, with
``lockstep_start_with_observer``, for a subscriber of ``ground_truth/state``),
republishing the tick-0 sensors every 0.1 s so late-discovered controllers get them.
"""
from __future__ import annotations

import math
import time

from ballbot_msgs.msg import (ArmCommand, BallbotState, BallMotorCommand, HoofContacts,
                              LegCommand, YawCommand)
from ballbot_msgs.srv import ApplyDisturbance, ResetSimulation, SetObstacles
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState, LaserScan
from std_msgs.msg import String

from ballbot_common.node_params import declare_from_config
from ballbot_common.discovery import publisher_count_cache
from ballbot_common.node_main import run
from ballbot_common.publication_counter import count_publications, has_audience

from ..command_book import CommandBook

from ..maps import MapError
from ..obstacles import Obstacle
from ..sensors import quaternion_from_euler
from ..simulator import MODELS, Simulator

PACKAGE = "ballbot_hw_sim"
COMMAND_TOPICS = ("ball_motor_cmd", "yaw_cmd", "leg_cmd", "arm_cmd")

#: sensors and commands: reliable, depth 10 (lockstep must not lose a message)
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

DESCRIPTIONS = {
    "model": "ballbot_dynamics model to integrate: ballbot_3d or ballbot_3d_arms (adds the arm joints)",
    "map": "map for the laser: a name in ballbot_hw_sim/maps (lab, empty, corridor) or a Nav2 map YAML path",
    "seed": "seed of the IMU and laser noise; lockstep with the same seed gives identical results",
    "physics_rate": "Hz, fixed RK4 integration rate (multiple of control_rate, divides 1e9)",
    "control_rate": "Hz, rate of sensor messages and command periods",
    "real_time_factor": "real-time mode: simulated seconds per wall second",
    "lockstep": "true: advance a control period only when its commands arrived (see lockstep_topics)",
    "lockstep_topics": "command topics waited for in lockstep (those that have a publisher)",
    "lockstep_timeout": "wall s to wait for a tick's commands before going on with the last ones",
    "lockstep_start_timeout": "wall s to wait at tick 0 for publishers of all lockstep topics and their first answer",
    "lockstep_start_with_observer": "lockstep: also wait at tick 0 (within lockstep_start_timeout) until ground_truth/state has a subscriber, so an evaluation records from the first tick",
    "clock_rate": "Hz of simulated time at which clock is published (0 = every control period); "
                  "use_sim_time nodes see time advance in these steps",
    "lockstep_lag_topics": "lockstep: command topics applied one control period late (the command "
                           "stamped k-1 at tick k), so their controllers run beside the "
                           "balance loop instead of on its critical path",
    "lockstep_pace": "lockstep only: 0 = as fast as the graph answers; > 0 = also never faster than "
                     "this many simulated seconds per wall second (watchable, still deterministic)",
    "friction": "apply the model's ball friction (Coulomb D_c + viscous D_v, eq. 3.6)",
    "coulomb_smoothing": "rad/s, tanh width replacing sign() in the Coulomb friction (numerical; 0 = exact sign)",
    "diagnostics_period": "simulated s between periodic diagnostics messages",
    "initial.x": "m, map frame, initial ball centre x",
    "initial.y": "m, map frame, initial ball centre y",
    "initial.yaw": "rad, map frame, initial heading (drive unit and body)",
    "initial.roll": "rad, initial body roll",
    "initial.pitch": "rad, initial body pitch (positive leans towards +x)",
    "initial.legs_down": "true: start at rest on the legs; false: start balancing (legs up)",
    "drive.max_current": "A, current limit of each of the four ball-drive roller motors",
    "drive.body_reaction": "apply the drive's second-order body-row reaction J_phi^T tau (drive_jacobian_full)",
    "yaw.max_torque": "N m, yaw motor torque limit",
    "yaw.viscous": "N m s/rad, yaw bearing viscous friction",
    "yaw.coulomb": "N m, yaw bearing Coulomb friction",
    "yaw.smoothing": "rad/s, tanh width of the yaw Coulomb friction",
    "legs.azimuths": "rad, body-frame azimuth of legs 1..3 (leg 1 front)",
    "legs.attach_radius": "m, distance of a leg screw's top from the body axis",
    "legs.attach_height": "m, height of the leg screw tops above the ball centre along the body axis",
    "legs.splay": "rad, screw axis angle outwards from the body axis",
    "legs.max_length": "m, leg screw travel (position at full extension)",
    "legs.max_speed": "m/s, leg screw speed limit",
    "legs.stall_force": "N, vertical hoof force at which an extending leg motor stalls",
    "legs.stiffness": "N/m, hoof-floor contact stiffness",
    "legs.damping": "N s/m, hoof-floor contact damping",
    "legs.switch_travel": "m, a hoof switch closes when the hoof is within this of the floor",
    "legs.deploy_speed": "m/s, leg extension speed when the watchdog deploys the legs",
    "arms.lower": "rad, lower joint limits of arm_left_1, arm_left_2, arm_right_1, arm_right_2",
    "arms.upper": "rad, upper joint limits (same order)",
    "arms.max_torque": "N m, arm joint torque limit",
    "arms.limit_stiffness": "N m/rad, joint-limit stop stiffness",
    "arms.limit_damping": "N m s/rad, joint-limit stop damping",
    "safety.watchdog_timeout": "simulated s without a ball motor command before motors are cut and legs deployed",
    "safety.fall_angle": "rad, body lean from vertical beyond which the robot has fallen (motors off, latched)",
    "disturbance.max_force": "N, largest accepted hw_sim/apply_disturbance force",
    "disturbance.max_duration": "s, longest accepted disturbance",
    "disturbance.max_height": "m, highest accepted disturbance point above the ball centre",
    "imu.height": "m, IMU position above the ball centre on the body axis",
    "imu.orientation_noise": "rad, std of the filtered roll/pitch/yaw",
    "imu.orientation_bias": "rad, bias of roll, pitch, yaw",
    "imu.gyro_noise": "rad/s, std of the body rates",
    "imu.gyro_bias": "rad/s, bias of the body rates (x, y, z)",
    "imu.accel_noise": "m/s^2, std of the specific force",
    "imu.accel_bias": "m/s^2, bias of the specific force (x, y, z)",
    "encoders.ball_resolution": "rad, ball encoder quantum (joints ball_x, ball_y)",
    "encoders.yaw_resolution": "rad, absolute yaw encoder quantum",
    "encoders.leg_resolution": "m, leg position quantum",
    "encoders.arm_resolution": "rad, arm joint encoder quantum",
    "laser.rate": "Hz, scan rate (divides control_rate)",
    "laser.angle_min": "rad, first beam relative to the heading",
    "laser.angle_max": "rad, last beam",
    "laser.angle_increment": "rad, beam spacing",
    "laser.range_min": "m, closer readings are -inf",
    "laser.range_max": "m, no return beyond (+inf)",
    "laser.noise": "m, std of the range noise",
    "laser.height": "m, scan plane above the floor",
    "laser.forward": "m, laser ahead of the body axis",
}


def _pos(v):
    return True if v > 0 else "must be > 0"


def _nonneg(v):
    return True if v >= 0 else "must be >= 0"


def _len(n):
    def validate(v):
        return True if len(v) == n else f"must have {n} entries"
    return validate


VALIDATORS = {
    "model": lambda v: True if v in MODELS else f"must be one of {MODELS}",
    "physics_rate": lambda v: True if v > 0 and 1_000_000_000 % v == 0 else "must be > 0 and divide 1e9",
    "control_rate": _pos, "real_time_factor": _pos, "lockstep_timeout": _pos,
    "lockstep_start_timeout": _nonneg,
    "lockstep_lag_topics": lambda v: True if set(v) <= set(COMMAND_TOPICS) - {"ball_motor_cmd"} else f"only {sorted(set(COMMAND_TOPICS) - {'ball_motor_cmd'})}",
    "clock_rate": _nonneg,
    "lockstep_pace": _nonneg,
    "lockstep_topics": lambda v: True if set(v) <= set(COMMAND_TOPICS) else f"only {COMMAND_TOPICS}",
    "seed": _nonneg, "coulomb_smoothing": _nonneg, "diagnostics_period": _pos,
    "drive.max_current": _pos, "yaw.max_torque": _pos, "yaw.viscous": _nonneg,
    "yaw.coulomb": _nonneg, "yaw.smoothing": _pos,
    "legs.azimuths": _len(3), "legs.attach_radius": _pos, "legs.attach_height": _pos,
    "legs.splay": lambda v: True if 0 <= v < math.pi / 2 else "must be in [0, pi/2)",
    "legs.max_length": _pos, "legs.max_speed": _pos, "legs.stall_force": _pos,
    "legs.stiffness": _pos, "legs.damping": _nonneg, "legs.switch_travel": _nonneg,
    "legs.deploy_speed": _pos, "arms.lower": _len(4), "arms.upper": _len(4),
    "arms.max_torque": _pos, "arms.limit_stiffness": _nonneg, "arms.limit_damping": _nonneg,
    "safety.watchdog_timeout": _pos,
    "safety.fall_angle": lambda v: True if 0 < v < math.pi / 2 else "must be in (0, pi/2)",
    "disturbance.max_force": _pos, "disturbance.max_duration": _pos, "disturbance.max_height": _pos,
    "imu.orientation_noise": _nonneg, "imu.orientation_bias": _len(3), "imu.gyro_noise": _nonneg,
    "imu.gyro_bias": _len(3), "imu.accel_noise": _nonneg, "imu.accel_bias": _len(3),
    "encoders.ball_resolution": _nonneg, "encoders.yaw_resolution": _nonneg,
    "encoders.leg_resolution": _nonneg, "encoders.arm_resolution": _nonneg,
    "laser.rate": _pos, "laser.angle_increment": _pos, "laser.range_min": _nonneg,
    "laser.range_max": _pos, "laser.noise": _nonneg, "laser.height": _pos,
}


def ns_to_time(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def time_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class HwSimNode(Node):
    def __init__(self, **kwargs):
        super().__init__("hw_sim", **kwargs)
        count_publications(self)  # before any publisher: counts every publish()
        p = declare_from_config(self, PACKAGE, DESCRIPTIONS, VALIDATORS)
        if p["laser.angle_max"] <= p["laser.angle_min"]:
            raise ValueError("parameter 'laser.angle_max' must exceed 'laser.angle_min'")
        if p["physics_rate"] % p["control_rate"]:
            raise ValueError("parameter 'physics_rate' must be a multiple of 'control_rate'")
        self.p = p
        self.closing = False
        self.sim = Simulator(p)
        self.lockstep = bool(p["lockstep"])
        # arm_cmd means nothing to a model without arms: never wait for it there
        self.lockstep_topics = [t for t in p["lockstep_topics"]
                                if t != "arm_cmd" or self.sim.has_arms]

        # clock every clock_every control periods (clock_rate 0: every period)
        self.clock_every = 1 if p["clock_rate"] <= 0 else max(1, int(round(p["control_rate"] / p["clock_rate"])))
        self.pub_clock = self.create_publisher(ClockMsg, "clock", QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_imu = self.create_publisher(Imu, "imu/data", SENSOR_QOS)
        self.pub_joints = self.create_publisher(JointState, "joint_states", SENSOR_QOS)
        self.pub_hoofs = self.create_publisher(HoofContacts, "hoof_contacts", SENSOR_QOS)
        self.pub_scan = self.create_publisher(LaserScan, "scan", SENSOR_QOS)
        self.pub_odom = self.create_publisher(Odometry, "ground_truth/odom", SENSOR_QOS)
        self.pub_truth = self.create_publisher(BallbotState, "ground_truth/state", SENSOR_QOS)
        self.pub_status = self.create_publisher(String, "hw_sim/status", LATCHED_QOS)
        # every tick: the stamp of the first tick after the latest reset (0: none), so the
        # estimator re-anchors at exactly that tick whatever order DDS delivers topics in
        self.reset_stamp_ns = 0
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        # The push being applied (map frame, at the body), for bags and plots.
        self.pub_push = self.create_publisher(WrenchStamped, "hw_sim/disturbance", 10)
        self.pushing = False

        self.subs = {
            "ball_motor_cmd": self.create_subscription(BallMotorCommand, "ball_motor_cmd",
                                                       self._on_ball, SENSOR_QOS),
            "yaw_cmd": self.create_subscription(YawCommand, "yaw_cmd", self._on_yaw, SENSOR_QOS),
            "leg_cmd": self.create_subscription(LegCommand, "leg_cmd", self._on_legs, SENSOR_QOS),
            "arm_cmd": self.create_subscription(ArmCommand, "arm_cmd", self._on_arms, SENSOR_QOS),
        }
        # asked per command message: a cached graph query (0.2 s: a controller that
        # appears is waited for soon)
        self.has_publishers = {t: publisher_count_cache(self, sub.topic_name, every=0.2)
                               for t, sub in self.subs.items()}
        # per-period command bookkeeping; lockstep: lag topics applied one period late
        self.book = CommandBook(COMMAND_TOPICS, self.lockstep_topics,
                                p["lockstep_lag_topics"] if self.lockstep else (),
                                self.sim.control_period_ns, self.has_publishers)
        self.create_service(ApplyDisturbance, "hw_sim/apply_disturbance", self._srv_disturbance)
        self.create_service(ResetSimulation, "hw_sim/reset", self._srv_reset)
        self.create_service(SetObstacles, "hw_sim/set_obstacles", self._srv_obstacles)

        # diagnostics bookkeeping (the loop's timing: self.book)
        self.counts = {"refused": 0, "saturated": 0, "lockstep_timeouts": 0}
        self.window = {"error": [], "warn": []}
        self.last_diag_tick = -10**12
        self.last_status = None
        self.wall_start = time.monotonic()
        self.sim_start = self.sim.time

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.started = not self.lockstep
        self.created = time.monotonic()
        self.wait_start = self.created
        self.last_republish = self.created
        self.rt_anchor = (time.monotonic(), self.sim.control_tick)
        # lockstep: the timer only paces, times out and re-sends tick 0
        period = (0.002 if p["lockstep_pace"] > 0 else 0.01) if self.lockstep else max(0.001, min(0.005, 1.0 / p["control_rate"] / p["real_time_factor"]))
        self.max_catchup = max(20, int(4 * period * p["real_time_factor"] * p["control_rate"]))
        self.timer = self.create_timer(period, self._on_timer, clock=steady)
        self._publish_tick()
        self.get_logger().info(
            f"hw_sim: model {p['model']}, map {p['map']!r}, physics {p['physics_rate']} Hz, "
            f"control {p['control_rate']} Hz, {'lockstep' if self.lockstep else 'real time x%g' % p['real_time_factor']}")

    def destroy_node(self):
        self.closing = True
        self.timer.cancel()
        return super().destroy_node()

    # -- commands ----------------------------------------------------------------------
    def _count(self, result) -> None:
        if not result.accepted:
            self.counts["refused"] += 1
        elif result.saturated:
            self.counts["saturated"] += 1

    def _command(self, topic: str, msg, apply) -> None:
        """Apply a command now, or (lockstep, a ``lockstep_lag_topics`` topic) keep it
        for the control period after the one it answers (``CommandBook.due``)."""
        result = self.book.received(topic, time_to_ns(msg.header.stamp), msg, apply)
        if result is not None:
            self._count(result)
        self._collect_events()
        if self.lockstep:
            self._try_advance()

    def _on_ball(self, msg: BallMotorCommand) -> None:
        self._command("ball_motor_cmd", msg, lambda m: self.sim.set_ball_currents(list(m.currents)))

    def _on_yaw(self, msg: YawCommand) -> None:
        self._command("yaw_cmd", msg, lambda m: self.sim.set_yaw_torque(m.torque))

    def _on_legs(self, msg: LegCommand) -> None:
        self._command("leg_cmd", msg, lambda m: self.sim.set_leg_velocities(list(m.velocity)))

    def _on_arms(self, msg: ArmCommand) -> None:
        self._command("arm_cmd", msg, lambda m: self.sim.set_arm_torques(list(m.joint_names),
                                                                         list(m.effort)))

    # -- time ---------------------------------------------------------------------------
    def _try_advance(self) -> None:
        now = time.monotonic()
        if not self.started:
            all_there = all(self.has_publishers[t]() for t in self.lockstep_topics)
            # every controller must have answered tick 0 itself: the run starts the same way
            observed = not self.p["lockstep_start_with_observer"] or self.pub_truth.get_subscription_count() > 0
            if not (all_there and observed and self.book.ready(self.sim.stamp_ns, lag=False)) \
                    and now - self.created < self.p["lockstep_start_timeout"]:
                if now - self.last_republish > 0.1:
                    self.last_republish = now
                    self._publish_tick(republish=True)
                return
            self.started = True
            self.wait_start = now
            self.pace_anchor = (now, self.sim.control_tick)
            self.get_logger().info(
                f"lockstep: starting after {now - self.created:.2f} s; lockstep topics with "
                f"publishers: {[t for t in self.lockstep_topics if self.has_publishers[t]()]}")
        pace = self.p["lockstep_pace"]
        if pace > 0.0:
            anchor_wall, anchor_tick = self.pace_anchor
            allowed = anchor_tick + (now - anchor_wall) * pace * self.p["control_rate"]
            if self.sim.control_tick >= allowed:
                self.wait_start = max(self.wait_start, now)  # waiting for the wall clock, not for commands
                return
        if self.book.ready(self.sim.stamp_ns):
            self._advance()
        elif now - self.wait_start > self.p["lockstep_timeout"]:
            self.counts["lockstep_timeouts"] += 1
            missing = self.book.missing(self.sim.stamp_ns)
            self.window["warn"].append(f"lockstep: no {missing} for tick {self.sim.control_tick} "
                                       f"within {self.p['lockstep_timeout']} s; went on")
            self._advance()

    def _on_timer(self) -> None:
        if self.closing:
            return
        if self.lockstep:
            self._try_advance()
            return
        now = time.monotonic()
        anchor_wall, anchor_tick = self.rt_anchor
        target = anchor_tick + int((now - anchor_wall) * self.p["real_time_factor"] * self.p["control_rate"])
        behind = target - self.sim.control_tick
        if behind > self.max_catchup:          # cannot keep up: do not spiral, re-anchor
            self.window["warn"].append(f"real time: {behind} control periods behind; re-anchored")
            self.rt_anchor = (now, self.sim.control_tick)
            behind = 1
        for _ in range(max(0, behind)):
            self._advance()

    def _advance(self) -> None:
        for msg, apply in self.book.due(self.sim.stamp_ns):
            self._count(apply(msg))
        self.book.integrating(self.sim.stamp_ns)
        try:
            self.sim.step_control()
        except FloatingPointError as exc:
            self.get_logger().error(f"{exc}; resetting to the initial state")
            self.window["error"].append(str(exc))
            p = self.p
            self.sim.reset(p["initial.x"], p["initial.y"], p["initial.yaw"], p["initial.roll"],
                           p["initial.pitch"], p["initial.legs_down"])
            self.reset_stamp_ns = self.sim.stamp_ns     # published next, from the reset state
        self.wait_start = time.monotonic()
        self._collect_events()
        self._publish_tick()

    # -- publishing ---------------------------------------------------------------------
    def _collect_events(self) -> None:
        for level, text in self.sim.take_events():
            if level in self.window:
                self.window[level].append(text)

    def _publish_tick(self, republish: bool = False) -> None:
        sim, m = self.sim, self.sim.measurement
        stamp = ns_to_time(m.stamp_ns)
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = stamp, "imu_link"
        q = m.imu.orientation
        imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = q
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = (
            float(v) for v in m.imu.angular_velocity)
        imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = (
            float(v) for v in m.imu.linear_acceleration)
        on, gn, an = (self.p["imu.orientation_noise"], self.p["imu.gyro_noise"], self.p["imu.accel_noise"])
        imu.orientation_covariance = _diag3(on ** 2)
        imu.angular_velocity_covariance = _diag3(gn ** 2)
        imu.linear_acceleration_covariance = _diag3(an ** 2)
        self.pub_imu.publish(imu)

        hoofs = HoofContacts()
        hoofs.header.stamp = stamp
        hoofs.contact = [bool(c) for c in m.hoof_contact]
        hoofs.reset_stamp = ns_to_time(self.reset_stamp_ns)
        self.pub_hoofs.publish(hoofs)
        js = JointState()
        js.header.stamp = stamp
        js.name = m.joint_names
        js.position = [float(v) for v in m.joint_position]
        js.velocity = [float(v) for v in m.joint_velocity]
        js.effort = [float(v) for v in m.joint_effort]
        self.pub_joints.publish(js)
        self.book.sensors_sent(m.stamp_ns)
        # the estimator's three inputs go first: they start the tick's critical path
        if not republish and m.tick % self.clock_every == 0:
            self.pub_clock.publish(ClockMsg(clock=stamp))
        if has_audience(self.pub_truth) or has_audience(self.pub_odom):
            self._publish_truth(stamp, m.truth)
        if m.scan is not None:
            self._publish_scan(stamp, m.scan)
        if republish:
            return
        self._publish_push(stamp)
        status = sim.status
        changed = status != self.last_status
        if changed:
            self.pub_status.publish(String(data=status))
            self.last_status = status
        period_ticks = int(round(self.p["diagnostics_period"] * self.p["control_rate"]))
        if changed or self.window["error"] or m.tick - self.last_diag_tick >= period_ticks:
            self._publish_diagnostics(stamp)
            self.last_diag_tick = m.tick

    def _publish_truth(self, stamp, t: dict) -> None:
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = stamp, "map"
        odom.child_frame_id = "base_link"
        odom.pose.pose.position.x, odom.pose.pose.position.y = float(t["x"]), float(t["y"])
        odom.pose.pose.position.z = float(t["z"])
        qx, qy, qz, qw = quaternion_from_euler(0.0, 0.0, float(t["heading"]))
        o = odom.pose.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        c, s = math.cos(t["heading"]), math.sin(t["heading"])
        odom.twist.twist.linear.x = float(c * t["vx"] + s * t["vy"])      # base_link frame
        odom.twist.twist.linear.y = float(-s * t["vx"] + c * t["vy"])
        odom.twist.twist.angular.z = float(t["yaw_rate"])
        self.pub_odom.publish(odom)
        st = BallbotState()
        st.header.stamp, st.header.frame_id = stamp, "map"
        st.x, st.y, st.vx, st.vy = float(t["x"]), float(t["y"]), float(t["vx"]), float(t["vy"])
        # lean in the drive-unit frame; its heading is the reset yaw (map frame)
        st.roll, st.pitch = t["roll"], t["pitch"]
        st.roll_rate, st.pitch_rate = t["roll_rate"], t["pitch_rate"]
        st.yaw, st.yaw_rate = float(t["heading"]), float(t["yaw_rate"])
        st.theta_x, st.theta_y = t["theta_x"], t["theta_y"]
        st.theta_x_rate, st.theta_y_rate = t["theta_x_rate"], t["theta_y_rate"]
        st.leg_position = [float(v) for v in t["legs"]]
        st.hoof_contact = [bool(v) for v in t["hoof_contact"]]
        if "arms" in t:
            st.arm_position = [float(v) for v in t["arms"]]
            st.arm_velocity = [float(v) for v in t["arm_rates"]]
        st.mode = {"ok": "", "watchdog": BallbotState.MODE_WATCHDOG,
                   "fallen": BallbotState.MODE_FALLEN}[self.sim.status]
        self.pub_truth.publish(st)

    def _publish_scan(self, stamp, ranges) -> None:
        cfg = self.sim.laser.config
        scan = LaserScan()
        scan.header.stamp, scan.header.frame_id = stamp, "laser"
        scan.angle_min, scan.angle_max = cfg.angle_min, cfg.angle_min + cfg.angle_increment * (cfg.count - 1)
        scan.angle_increment = cfg.angle_increment
        scan.time_increment = 0.0          # all beams at the stamp (no motion skew modelled)
        scan.scan_time = 1.0 / self.p["laser.rate"]
        scan.range_min, scan.range_max = cfg.range_min, cfg.range_max
        scan.ranges = ranges.astype(float).tolist()
        self.pub_scan.publish(scan)

    def _publish_diagnostics(self, stamp) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = stamp
        errors, warns = self.window["error"], self.window["warn"]
        cmd = DiagnosticStatus(name="hw_sim: commands", hardware_id="ballbot_sim")
        cmd_errors = [e for e in errors if "refused" in e]
        cmd_warns = [w for w in warns if "saturated" in w]
        if cmd_errors:
            cmd.level, cmd.message = DiagnosticStatus.ERROR, cmd_errors[-1]
        elif cmd_warns:
            cmd.level, cmd.message = DiagnosticStatus.WARN, cmd_warns[-1]
        else:
            cmd.level, cmd.message = DiagnosticStatus.OK, "commands ok"
        cmd.values = [KeyValue(key="refused_total", value=str(self.counts["refused"])),
                      KeyValue(key="saturated_total", value=str(self.counts["saturated"])),
                      KeyValue(key="refused_since_last", value=str(len(cmd_errors))),
                      KeyValue(key="saturated_since_last", value=str(len(cmd_warns)))]
        safety = DiagnosticStatus(name="hw_sim: safety", hardware_id="ballbot_sim")
        status = self.sim.status
        safety_msgs = [e for e in errors if "watchdog" in e or "fallen" in e]
        if status == "ok":
            safety.level, safety.message = DiagnosticStatus.OK, "ok"
        else:
            safety.level = DiagnosticStatus.ERROR
            safety.message = safety_msgs[-1] if safety_msgs else status
        safety.values = [KeyValue(key="status", value=status),
                         KeyValue(key="lean_deg", value=f"{math.degrees(self.sim.lean_angle()):.3f}"),
                         KeyValue(key="watchdog_timeout", value=str(self.p["safety.watchdog_timeout"])),
                         KeyValue(key="fall_angle", value=str(self.p["safety.fall_angle"]))]
        timing = DiagnosticStatus(name="hw_sim: timing", hardware_id="ballbot_sim")
        wall = time.monotonic() - self.wall_start
        rtf = (self.sim.time - self.sim_start) / wall if wall > 0 else 0.0
        other = [w for w in warns if "saturated" not in w] + [e for e in errors if e not in cmd_errors
                                                              and e not in safety_msgs]
        timing.level = DiagnosticStatus.WARN if other else DiagnosticStatus.OK
        timing.message = other[-1] if other else "ok"
        timing.values = [KeyValue(key="mode", value="lockstep" if self.lockstep else "real_time"),
                         KeyValue(key="sim_time", value=f"{self.sim.time:.3f}"),
                         KeyValue(key="achieved_real_time_factor", value=f"{rtf:.3f}"),
                         KeyValue(key="lockstep_timeouts", value=str(self.counts["lockstep_timeouts"])),
                         KeyValue(key="ball_cmd_periods", value=str(self.book.periods)),
                         KeyValue(key="ball_cmd_late", value=str(self.book.late))]
        # the controllers' round trip (sensors out -> ball command in), wall ms
        timing.values += [KeyValue(key=f"ball_cmd_latency_{k}_ms", value=f"{v:.3f}")
                          for k, v in self.book.latency_ms().items()]
        msg.status = [cmd, safety, timing]
        self.pub_diag.publish(msg)
        self.window = {"error": [], "warn": []}

    def _publish_push(self, stamp) -> None:
        """The active push every control period, and one zero wrench when it ends."""
        active = self.sim.push_ticks_left > 0
        if not active and not self.pushing:
            return
        msg = WrenchStamped()
        msg.header.stamp, msg.header.frame_id = stamp, "map"
        if active:
            msg.wrench.force.x, msg.wrench.force.y = self.sim.push_force_map
        self.pub_push.publish(msg)
        self.pushing = active

    # -- services -----------------------------------------------------------------------
    def _srv_disturbance(self, request, response):
        result = self.sim.apply_disturbance(request.force_x, request.force_y, request.duration,
                                            request.height)
        response.success, response.message = result.accepted, result.message
        return response

    def _srv_reset(self, request, response):
        result = self.sim.reset(request.x, request.y, request.yaw, request.roll, request.pitch,
                                request.legs_down)
        response.success, response.message = result.accepted, result.message
        if result.accepted:
            # the next tick published is the first one integrated from the reset state
            self.reset_stamp_ns = self.sim.stamp_ns + self.sim.control_period_ns
            self.book.drop_lagged()     # commands for the old state must not reach the new one
            self._collect_events()
            if self.sim.status != self.last_status:
                self.pub_status.publish(String(data=self.sim.status))
                self.last_status = self.sim.status
        return response

    def _srv_obstacles(self, request, response):
        try:
            obstacles = [Obstacle(id=o.id, shape=int(o.shape), x=o.x, y=o.y, yaw=o.yaw,
                                  radius=o.radius, size_x=o.size_x, size_y=o.size_y,
                                  vx=o.vx, vy=o.vy) for o in request.obstacles]
        except (TypeError, ValueError) as exc:
            response.success, response.message = False, f"set_obstacles: {exc}"
            return response
        result = self.sim.set_obstacles(obstacles)
        response.success, response.message = result.accepted, result.message
        return response


def _diag3(v: float):
    return [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]


def main(args=None) -> None:
    run(HwSimNode, args, user_errors=(MapError, ValueError))


if __name__ == "__main__":
    main()
