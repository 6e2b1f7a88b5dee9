"""hw_sim: the simulated ballbot hardware as a ROS 2 node (a thin layer over Simulator).

Publishes (relative names): ``clock``; every control period ``imu/data`` (frame
``imu_link``), ``hoof_contacts`` (with ``reset_stamp``: the first tick after the latest
``hw_sim/reset``, 0 before any; the estimator re-anchors odom there) and
``joint_states``, in that order, then ``ground_truth/odom`` (frame ``map``, child
``base_footprint``) and ``ground_truth/state`` (BallbotState, frame ``map``; for
evaluation only) when someone listens; ``scan`` at ``laser.rate`` (frame ``laser``);
``hw_sim/status`` (``ok`` | ``watchdog`` | ``fallen``, transient-local) on change, before
that tick's sensors; ``hw_sim/disturbance`` (the push being applied); ``hw_sim/contacts``
(ballbot_msgs/Contacts, frame ``map``: the body's and the ball's contacts with the map's
walls and the dynamic obstacles, every period while touching and once empty when it
ends); ``diagnostics``.
Subscribes ``ball_motor_cmd``, ``yaw_cmd``, ``leg_cmd``, ``arm_cmd`` (each applied from
the next period it arrives in; refused and reported when invalid). Services
``hw_sim/apply_disturbance``, ``hw_sim/reset``, ``hw_sim/set_obstacles``.

Time: hw_sim makes simulated time (its own timers run on the steady clock). Sensors of
tick k go out, the controllers answer with commands stamped k, and the period k -> k+1
is integrated with them.

* Real time: tick k is due at wall time ``k / (control_rate x real_time_factor)`` from
  the start. A period whose ball command (stamped k) had not arrived when it was
  integrated is *late*; a tick published more than a period after it was due (the
  process fell behind) is a *deadline miss*; both are counted in diagnostics.
* Lockstep: tick k+1 is integrated once the ball command stamped k has arrived, or
  after ``lockstep_timeout`` wall seconds (then with the last command; counted and
  reported), and never faster than ``lockstep_max_rate`` simulated seconds per wall
  second (0: no limit). A recording sets it (``./ballbot launch ... record:=``): a
  recorder in another process takes a few thousand messages a second, and a lockstep
  graph in one process publishes many more; beyond that a bag would lose messages.
* The start, in both modes: time stays at tick 0 until the graph is connected: a
  ``ball_motor_cmd`` publisher and a subscriber on each ``start_subscribers`` topic,
  then ``start_settle`` s (the discovery of the last node to join costs every process
  CPU; in the per-process layout it tripped the 50 ms watchdog), then the answer to tick
  0's sensors (re-sent every 0.1 s: DDS drops what is sent before a subscription has
  matched), at most ``start_timeout`` wall seconds. So a graph of separate processes
  starts in whatever order they come up, and the watchdog does not trip before the
  controllers could answer.

With hw_sim and the controllers in one process (the real-time layout) the controllers
answer inside the sensors' publish (``ballbot_common.node``), so every period's
commands are there when it is integrated, in real time as in lockstep.
"""
from __future__ import annotations

import math
import os
import time

from ballbot_msgs.msg import (ArmCommand, BallbotState, BallMotorCommand, Contact, Contacts,
                              HoofContacts, LegCommand, YawCommand)
from ballbot_msgs.srv import ApplyDisturbance, ResetSimulation, SetObstacles
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState, LaserScan
from std_msgs.msg import String

from ballbot_common import qos
from ballbot_common.node import WAIT_ENV, BallbotNode
from ballbot_common.node_main import run
from ballbot_common.stamps import stamp_ns, to_stamp
from ballbot_dynamics.config import in_range, length, non_negative, one_of, positive

from ..maps import MapError
from ..obstacles import Obstacle
from ..sensors import quaternion_from_euler
from ..sim_config import MODELS, SimConfig
from ..simulator import Simulator

PACKAGE = "ballbot_hw_sim"

DESCRIPTIONS = {
    "model": "ballbot_dynamics model to integrate: ballbot_3d or ballbot_3d_arms (adds the arm joints)",
    "map": "map for the laser and the collisions: a name in ballbot_hw_sim/maps (lab, empty, corridor, lab_ramp: the lab on a 4 deg ramp) or a Nav2 map YAML path (optionally with incline, incline_direction)",
    "seed": "seed of the IMU and laser noise; lockstep with the same seed gives identical results",
    "physics_rate": "Hz, fixed RK4 integration rate (multiple of control_rate, divides 1e9)",
    "control_rate": "Hz, rate of sensor messages and command periods",
    "real_time_factor": "real-time mode: simulated seconds per wall second",
    "lockstep": "true: advance tick k only once the ball command answering tick k arrived (deterministic, as fast as the controllers answer)",
    "lockstep_timeout": "wall s to wait for a tick's ball command before going on with the last one (counted, reported)",
    "lockstep_max_rate": "lockstep: at most this many simulated s per wall s (0: as fast as the controllers answer); a recording sets it so the recorder keeps up",
    "start_timeout": "wall s time waits at tick 0 for a ball_motor_cmd publisher, a subscriber on each start_subscribers topic, and the answer to tick 0",
    "start_subscribers": "topics that need a subscriber before tick 0 is published (e.g. ground_truth/state for an evaluation from the first tick)",
    "start_settle": "wall s tick 0 waits once connected, so the DDS discovery of the last node to join (which costs every process CPU) is over before the watchdog counts",
    "clock_rate": "Hz of simulated time at which clock is published (0 = every control period); "
                  "use_sim_time nodes see time advance in these steps",
    "friction": "apply the model's ball friction (Coulomb D_c + viscous D_v, eq. 3.6)",
    "coulomb_smoothing": "rad/s, tanh width replacing sign() in the Coulomb friction (numerical; 0 = exact sign)",
    "diagnostics_period": "simulated s between periodic diagnostics messages",
    "floor.incline": "rad, floor inclined by this (0 to 5 deg = 0.0873): a ramp; 0: the map YAML's incline (flat without)",
    "floor.incline_direction": "rad, map frame: the direction in which the inclined floor rises",
    "initial.x": "m, map frame, initial ball centre x",
    "initial.y": "m, map frame, initial ball centre y",
    "initial.yaw": "rad, map frame, initial heading (drive unit and body)",
    "initial.roll": "rad, initial body roll from the vertical",
    "initial.pitch": "rad, initial body pitch from the vertical (positive leans towards +x)",
    "initial.legs_down": "true: start at rest on the legs; false: start balancing (legs up)",
    "drive.body_reaction": "apply the drive's second-order body-row reaction J_phi^T tau (drive_jacobian_full)",
    "yaw.viscous": "N m s/rad, yaw bearing viscous friction",
    "yaw.coulomb": "N m, yaw bearing Coulomb friction",
    "yaw.smoothing": "rad/s, tanh width of the yaw Coulomb friction",
    "legs.stiffness": "N/m, hoof-floor contact stiffness",
    "legs.damping": "N s/m, hoof-floor contact damping",
    "legs.switch_travel": "m, a hoof switch closes when the hoof is within this of the floor",
    "legs.deploy_speed": "m/s, leg extension speed when the watchdog deploys the legs",
    "arms.limit_stiffness": "N m/rad, joint-limit stop stiffness",
    "arms.limit_damping": "N m s/rad, joint-limit stop damping",
    "safety.watchdog_timeout": "simulated s without a ball motor command before motors are cut and legs deployed",
    "safety.command_timeout": "simulated s without a yaw, leg or arm command before that actuator is stopped (zero torque or speed), reported",
    "safety.fall_angle": "rad, body lean from vertical beyond which the robot has fallen (motors off, latched)",
    "disturbance.max_force": "N, largest accepted hw_sim/apply_disturbance force",
    "disturbance.max_duration": "s, longest accepted disturbance",
    "disturbance.max_height": "m, highest accepted disturbance point above the ball centre",
    "contacts.enabled": "the body and the ball collide with the map's walls and the dynamic obstacles (spring-damper with friction; hw_sim/contacts)",
    "contacts.stiffness": "N/m, obstacle contact spring",
    "contacts.damping": "N s/m, obstacle contact damper (only while penetrating, never pulling)",
    "contacts.friction": "Coulomb friction coefficient of the robot on an obstacle",
    "contacts.friction_smoothing": "m/s, sliding speed at which the friction reaches its Coulomb value",
    "contacts.margin": "m, obstacles this far beyond touching become contact planes for the control period",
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
}


VALIDATORS = {
    "model": one_of(*MODELS),
    "physics_rate": lambda v: True if v > 0 and 1_000_000_000 % v == 0 else "must be > 0 and divide 1e9",
    "control_rate": in_range(10.0, 2000.0), "real_time_factor": in_range(0.01, 100.0),
    "lockstep_timeout": positive, "start_timeout": non_negative, "start_settle": non_negative,
    "lockstep_max_rate": non_negative,
    "clock_rate": non_negative, "seed": non_negative, "coulomb_smoothing": non_negative,
    "diagnostics_period": positive, "floor.incline": in_range(0.0, math.radians(5.0)),
    "yaw.viscous": non_negative, "yaw.coulomb": non_negative, "yaw.smoothing": positive,
    "legs.stiffness": positive, "legs.damping": non_negative, "legs.switch_travel": non_negative,
    "legs.deploy_speed": positive, "arms.limit_stiffness": non_negative,
    "arms.limit_damping": non_negative, "safety.watchdog_timeout": positive,
    "safety.command_timeout": positive,
    "safety.fall_angle": lambda v: True if 0 < v < math.pi / 2 else "must be in (0, pi/2)",
    "disturbance.max_force": positive, "disturbance.max_duration": positive,
    "disturbance.max_height": positive,
    "contacts.stiffness": positive, "contacts.damping": non_negative,
    "contacts.friction": non_negative, "contacts.friction_smoothing": positive,
    "contacts.margin": non_negative,
    "imu.orientation_noise": non_negative, "imu.orientation_bias": length(3),
    "imu.gyro_noise": non_negative, "imu.gyro_bias": length(3), "imu.accel_noise": non_negative,
    "imu.accel_bias": length(3),
    "encoders.ball_resolution": non_negative, "encoders.yaw_resolution": non_negative,
    "encoders.leg_resolution": non_negative, "encoders.arm_resolution": non_negative,
    "laser.rate": positive, "laser.angle_increment": positive, "laser.range_min": non_negative,
    "laser.range_max": positive, "laser.noise": non_negative,
}

#: wall s a lockstep callback integrates at most before it lets the executor serve
#: services and outside messages
LOCKSTEP_SLICE = 0.02

STEADY = ClockType.STEADY_TIME


class _Latency:
    """Wall time from a tick's sensors out to its ball command in (the controllers'
    round trip): p50, p99 and max over each diagnostics period."""

    def __init__(self):
        self.sent: tuple[int, float] | None = None
        self.samples: list[float] = []

    def sensors_sent(self, k: int) -> None:
        self.sent = (k, time.monotonic())

    def answered(self, k: int) -> None:
        if self.sent is not None and self.sent[0] == k:
            self.samples.append(time.monotonic() - self.sent[1])
            self.sent = None

    def summary_ms(self) -> dict[str, float]:
        lat, self.samples = sorted(self.samples), []
        if not lat:
            return {"p50": math.nan, "p99": math.nan, "max": math.nan}
        q = lambda p: 1e3 * lat[min(len(lat) - 1, int(p * (len(lat) - 1) + 0.5))]  # noqa: E731
        return {"p50": q(0.5), "p99": q(0.99), "max": 1e3 * lat[-1]}


class HwSimNode(BallbotNode):
    def __init__(self, **kwargs):
        super().__init__("hw_sim", **kwargs)
        p = self.p = self.declare_config(PACKAGE, DESCRIPTIONS, VALIDATORS)
        self.sim = Simulator(SimConfig.from_params(p))
        self.lockstep = bool(p["lockstep"])
        rate = self.sim.control_rate
        self.clock_every = 1 if p["clock_rate"] <= 0 else max(1, int(round(rate / p["clock_rate"])))
        # reliable sensors in lockstep (no tick may be lost) and while recording (a bag
        # must lose nothing); best effort otherwise, as ROS's sensor-data profile
        recording = bool(os.environ.get(WAIT_ENV))
        sensor_qos = qos.sensor_profile(self.lockstep or recording)
        self.pub_clock = self.create_publisher(ClockMsg, "clock", qos.CONTROL)
        self.pub_status = self.create_publisher(String, "hw_sim/status", qos.LATCHED)
        self.pub_imu = self.create_publisher(Imu, "imu/data", sensor_qos)
        self.pub_hoofs = self.create_publisher(HoofContacts, "hoof_contacts", sensor_qos)
        self.pub_joints = self.create_publisher(JointState, "joint_states", sensor_qos)
        self.pub_scan = self.create_publisher(LaserScan, "scan", sensor_qos)
        self.pub_odom = self.create_publisher(Odometry, "ground_truth/odom", qos.CONTROL)
        self.pub_truth = self.create_publisher(BallbotState, "ground_truth/state", qos.CONTROL)
        self.pub_push = self.create_publisher(WrenchStamped, "hw_sim/disturbance", 10)
        self.pub_contacts = self.create_publisher(Contacts, "hw_sim/contacts", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_subscription(BallMotorCommand, "ball_motor_cmd", self._on_ball, qos.CONTROL,
                                 on_rejected=self._on_ball_rejected)
        self.create_subscription(YawCommand, "yaw_cmd", self._on_yaw, qos.CONTROL)
        self.create_subscription(LegCommand, "leg_cmd", self._on_legs, qos.CONTROL)
        self.create_subscription(ArmCommand, "arm_cmd", self._on_arms, qos.CONTROL)
        self.create_service(ApplyDisturbance, "hw_sim/apply_disturbance", self._srv_disturbance)
        self.create_service(ResetSimulation, "hw_sim/reset", self._srv_reset)
        self.create_service(SetObstacles, "hw_sim/set_obstacles", self._srv_obstacles)

        self.reset_stamp_ns = 0              # first tick after the latest reset (0: none)
        self.ball_cmd_ns = -1                # stamp of the newest ball command received
        self.counts = {"refused": 0, "saturated": 0, "lockstep_timeouts": 0, "periods": 0,
                       "late": 0, "deadline_misses": 0}
        self.window = {"error": [], "warn": []}
        self.latency = _Latency()
        self.last_diag_tick = -10**12
        self.last_status = None
        self.pushing = False
        self.touching = False                # contacts published last tick
        self.started = False                 # time runs (tick 0 answered, or given up)
        self.tick0_sent: float | None = None  # wall time tick 0 was last sent
        self.connected_at: float | None = None  # wall time the graph was first seen connected
        self.in_tick = False                 # publishing a tick: commands arrive inside
        self.created = self.wait_start = self.wall_start = time.monotonic()
        self.sim_start = self.sim.time
        self.rt_anchor = (0.0, 0)            # (wall, tick) the real-time schedule counts from
        period = 0.005 if self.lockstep else max(0.001, min(0.005, 1.0 / rate / p["real_time_factor"]))
        self.timer = self.create_timer(period, self._on_timer, clock=Clock(clock_type=STEADY))
        self.kick = self.create_guard_condition(self._run_lockstep)
        self.get_logger().info(
            f"hw_sim: model {p['model']}, map {p['map']!r}, physics {p['physics_rate']} Hz, "
            f"control {rate} Hz, {'lockstep' if self.lockstep else 'real time x%g' % p['real_time_factor']}")

    # -- commands ----------------------------------------------------------------------
    def _count(self, result) -> None:
        if not result.accepted:
            self.counts["refused"] += 1
        elif result.saturated:
            self.counts["saturated"] += 1
        self._collect_events()

    def _on_ball(self, msg: BallMotorCommand) -> None:
        """A refused command still answers its tick (lockstep goes on with the currents
        held; the watchdog counts only valid commands)."""
        self._count(self.sim.set_ball_currents(list(msg.currents)))
        self._answered(msg)

    def _on_ball_rejected(self, msg: BallMotorCommand, problem: str) -> None:
        """A command the input check refused (BallbotNode): counted and reported as
        refused; it answers its tick unless its stamp is what is wrong."""
        self.counts["refused"] += 1
        self.window["error"].append(f"ball_motor_cmd refused: {problem}")
        if not problem.startswith("header."):
            self._answered(msg)

    def _answered(self, msg: BallMotorCommand) -> None:
        k = stamp_ns(msg.header.stamp)
        self.ball_cmd_ns = max(self.ball_cmd_ns, k)
        self.latency.answered(k)
        if not self.started and not self.in_tick:
            self._starting(time.monotonic())
        if self.lockstep and not self.in_tick:
            self._run_lockstep()

    def _on_yaw(self, msg: YawCommand) -> None:
        self._count(self.sim.set_yaw_torque(msg.torque))

    def _on_legs(self, msg: LegCommand) -> None:
        self._count(self.sim.set_leg_velocities(list(msg.velocity)))

    def _on_arms(self, msg: ArmCommand) -> None:
        self._count(self.sim.set_arm_torques(list(msg.joint_names), list(msg.effort)))

    # -- time ---------------------------------------------------------------------------
    def _connected(self) -> bool:
        """A ball_motor_cmd publisher and every start_subscribers topic subscribed."""
        if self.count_publishers("ball_motor_cmd") == 0:
            return False
        return all(self.count_subscribers(t) > 0 for t in self.p["start_subscribers"])

    def _starting(self, now: float) -> None:
        """Tick 0 (module doc): published once connected, re-sent until answered."""
        late = now - self.created >= self.p["start_timeout"]
        if self.tick0_sent is None:
            if self.connected_at is None and self._connected():
                self.connected_at = now
            settled = self.connected_at is not None and now - self.connected_at >= self.p["start_settle"]
            if late or settled:
                self._publish_tick()
                self.tick0_sent = now
        elif now - self.tick0_sent >= 0.1 and self.ball_cmd_ns < 0:
            self._publish_tick()
            self.tick0_sent = now
        if self.tick0_sent is not None and (self.ball_cmd_ns >= 0 or late):
            if self.ball_cmd_ns < 0:
                self.window["warn"].append(f"no answer to tick 0 within {self.p['start_timeout']} "
                                           "s; time runs anyway")
            self.started = True
            self.rt_anchor = (now, self.sim.control_tick)
            self.wait_start = now

    def _on_timer(self) -> None:
        now = time.monotonic()
        if not self.started:
            self._starting(now)
            return
        if self.lockstep:
            self._run_lockstep()
            return
        anchor_wall, anchor_tick = self.rt_anchor
        due = anchor_tick + int((now - anchor_wall) * self.p["real_time_factor"] * self.sim.control_rate)
        behind = due - self.sim.control_tick
        if behind > 1:
            self.counts["deadline_misses"] += behind - 1
        if behind > max(20, self.sim.control_rate // 10):   # cannot keep up: re-anchor
            self.window["warn"].append(f"real time: {behind} control periods behind; re-anchored")
            self.rt_anchor = (now, self.sim.control_tick)
            behind = 1
        for _ in range(max(0, behind)):
            self._advance()

    def _run_lockstep(self) -> None:
        """Advance while each tick's ball command is in (a slice of wall time at most)."""
        if not self.started or self.in_tick:
            return
        t_end = time.monotonic() + LOCKSTEP_SLICE
        while True:
            now = time.monotonic()
            answered = self.ball_cmd_ns >= self.sim.stamp_ns
            if not answered and now - self.wait_start <= self.p["lockstep_timeout"]:
                return                       # waiting: the command's arrival calls again
            if self._ahead_of_max_rate(now):
                return                       # the steady timer goes on when the wall clock allows
            if now > t_end:
                self.kick.trigger()          # go on after the executor's other work
                return
            if not answered:
                self.counts["lockstep_timeouts"] += 1
                self.window["warn"].append(
                    f"lockstep: no ball_motor_cmd for tick {self.sim.control_tick} within "
                    f"{self.p['lockstep_timeout']} s; went on")
            self._advance()

    def _ahead_of_max_rate(self, now: float) -> bool:
        """Lockstep faster than ``lockstep_max_rate`` x real time (0: never)."""
        rate = self.p["lockstep_max_rate"]
        if rate <= 0.0:
            return False
        anchor_wall, anchor_tick = self.rt_anchor
        return self.sim.control_tick - anchor_tick >= (now - anchor_wall) * rate * self.sim.control_rate

    def _advance(self) -> None:
        """Integrate the period from the current tick and publish the next tick."""
        self.counts["periods"] += 1
        if self.ball_cmd_ns < self.sim.stamp_ns:
            self.counts["late"] += 1
        try:
            self.sim.step_control()
        except FloatingPointError as exc:
            self.get_logger().error(f"{exc}; resetting to the initial state")
            self.window["error"].append(str(exc))
            i = self.sim.config.initial
            self.sim.reset(i.x, i.y, i.yaw, i.roll, i.pitch, i.legs_down)
            self.reset_stamp_ns = self.sim.stamp_ns
        self._publish_tick()
        self.wait_start = time.monotonic()

    # -- publishing ---------------------------------------------------------------------
    def _collect_events(self) -> None:
        """Warnings and errors go to diagnostics; contacts and a fall are also logged."""
        for level, text in self.sim.take_events():
            if level in self.window:
                self.window[level].append(text)
            if level == "info":
                self.get_logger().info(text)
            elif text.startswith("fallen"):
                self.get_logger().error(text)

    def _publish_tick(self) -> None:
        """The tick's status (if changed), sensors, then what observers take."""
        sim, m = self.sim, self.sim.measurement
        self._collect_events()
        status = sim.status
        changed = status != self.last_status
        if changed:
            self.pub_status.publish(String(data=status))
            self.last_status = status
        stamp = to_stamp(m.stamp_ns)
        if m.tick % self.clock_every == 0:
            self.pub_clock.publish(ClockMsg(clock=stamp))
        self.latency.sensors_sent(m.stamp_ns)
        self.in_tick = True
        try:
            self.pub_imu.publish(self._imu(stamp, m))
            hoofs = HoofContacts()
            hoofs.header.stamp = stamp
            hoofs.contact = [bool(c) for c in m.hoof_contact]
            hoofs.reset_stamp = to_stamp(self.reset_stamp_ns)
            self.pub_hoofs.publish(hoofs)
            js = JointState()
            js.header.stamp = stamp
            js.name = m.joint_names
            js.position = [float(v) for v in m.joint_position]
            js.velocity = [float(v) for v in m.joint_velocity]
            js.effort = [float(v) for v in m.joint_effort]
            self.pub_joints.publish(js)
        finally:
            self.in_tick = False
        if self.pub_truth.has_audience() or self.pub_odom.has_audience():
            self._publish_truth(stamp, m.truth)
        if m.scan is not None:
            self._publish_scan(stamp, m.scan)
        self._publish_push(stamp)
        self._publish_contacts(stamp)
        period_ticks = int(round(self.p["diagnostics_period"] * sim.control_rate))
        if changed or self.window["error"] or m.tick - self.last_diag_tick >= period_ticks:
            self._publish_diagnostics(stamp)
            self.last_diag_tick = m.tick

    def _imu(self, stamp, m) -> Imu:
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = stamp, "imu_link"
        q = m.imu.orientation
        imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = q
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = (
            float(v) for v in m.imu.angular_velocity)
        imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = (
            float(v) for v in m.imu.linear_acceleration)
        c = self.sim.config.imu
        imu.orientation_covariance = _diag3(c.orientation_noise ** 2)
        imu.angular_velocity_covariance = _diag3(c.gyro_noise ** 2)
        imu.linear_acceleration_covariance = _diag3(c.accel_noise ** 2)
        return imu

    def _publish_truth(self, stamp, t: dict) -> None:
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = stamp, "map"
        odom.child_frame_id = "base_footprint"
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
        cmd_errors = [e for e in errors if "refused" in e or "silent" in e]
        cmd_warns = [w for w in warns if "saturated" in w]
        rejected = self.rejection_summary()
        if cmd_errors:
            cmd.level, cmd.message = DiagnosticStatus.ERROR, cmd_errors[-1]
        elif rejected:
            cmd.level, cmd.message = DiagnosticStatus.WARN, f"inputs rejected: {rejected}"
        elif cmd_warns:
            cmd.level, cmd.message = DiagnosticStatus.WARN, cmd_warns[-1]
        else:
            cmd.level, cmd.message = DiagnosticStatus.OK, "commands ok"
        cmd.values = [KeyValue(key="refused_total", value=str(self.counts["refused"])),
                      KeyValue(key="saturated_total", value=str(self.counts["saturated"])),
                      KeyValue(key="refused_since_last", value=str(len(cmd_errors))),
                      KeyValue(key="saturated_since_last", value=str(len(cmd_warns))),
                      KeyValue(key="inputs_rejected_total",
                               value=str(sum(n for n, _ in self.input_rejections.values())))]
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
                         KeyValue(key="ball_cmd_periods", value=str(self.counts["periods"])),
                         KeyValue(key="ball_cmd_late", value=str(self.counts["late"])),
                         KeyValue(key="deadline_misses", value=str(self.counts["deadline_misses"]))]
        # the controllers' round trip (sensors out -> ball command in), wall ms
        timing.values += [KeyValue(key=f"ball_cmd_latency_{k}_ms", value=f"{v:.3f}")
                          for k, v in self.latency.summary_ms().items()]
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

    def _publish_contacts(self, stamp) -> None:
        """The contacts every control period while touching, one empty message after."""
        contacts = self.sim.contacts
        if not contacts and not self.touching:
            return
        msg = Contacts()
        msg.header.stamp, msg.header.frame_id = stamp, "map"
        for c in contacts:
            m = Contact(part=c["part"], obstacle=c["obstacle"], penetration=c["penetration"])
            m.point.x, m.point.y, m.point.z = c["point"]
            m.normal.x, m.normal.y = c["normal"]
            m.force.x, m.force.y, m.force.z = c["force"]
            msg.contacts.append(m)
        self.pub_contacts.publish(msg)
        self.touching = bool(contacts)

    # -- services -----------------------------------------------------------------------
    def destroy_node(self):
        self.timer.cancel()
        return super().destroy_node()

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
