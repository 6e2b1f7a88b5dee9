"""outer_loop: station keeping, velocity control and trajectory tracking -> ``body_angle_cmd``.

Computes on ``ballbot_state`` of tick k and stamps ``body_angle_cmd`` k (every tick;
zero lean when not balancing, so the balance controller's pairing never waits); a
repeated ``ballbot_state`` of the last tick re-publishes that command without a step.
Mode -> law: standing_up / balance / sitting_down -> station keeping (with intent
detection in balance and station_keep); station_keep -> station keeping; velocity ->
``cmd_vel`` (zero after ``cmd_vel_timeout``); navigate -> ``reference_trajectory``
(station keeping when none is active). Leaving the velocity mode runs the stopping
controller and keeps station where the robot stops. A reference with planned arm
shapes is forwarded on ``arm_trajectory``.
"""
from __future__ import annotations

import time

import numpy as np
from ballbot_msgs.msg import BallbotState, BodyAngleCommand, ReferenceTrajectory
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Twist
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .. import lqr
from ..arms import ARM_JOINTS
from ..intent import IntentDetector
from ..loopstats import LoopStats
from ..outer_loop import ArmCompensation, OuterLimits, OuterLoop, Reference
from ..sync import OutputCache, Restarts
from .common import (count_publications, node_options, BALANCING_MODES, CONTROL_QOS, Diagnostics, declare, non_negative,
                     ns_to_stamp, positive, run, stamp_ns)

DESCRIPTIONS = {
    "control_rate": "Hz, control rate",
    "model": "ballbot_dynamics model linearized for the design (ballbot_3d or ballbot_3d_arms)",
    "design_file": "YAML of config/ with the LQR weights shared with balance_controller",
    "max_lean": "rad, saturation of the desired lean (norm of roll and pitch), station keeping and velocity",
    "max_lean_trajectory": "rad, saturation of planned lean plus compensation in trajectory tracking",
    "max_compensation": "rad, saturation of the trajectory-tracking feedback compensation",
    "max_position_error": "m, position error (station) / velocity integral clipped to this",
    "max_velocity": "m/s, cmd_vel speed limit",
    "max_accel": "m/s^2, acceleration limit of the velocity reference",
    "max_jerk": "m/s^3, jerk limit of the velocity reference",
    "velocity_gain": "1/s, rate at which the velocity reference approaches cmd_vel",
    "arm_compensation": "with an arms model: lean the body so the arms' static effect on the ball is cancelled",
    "cmd_vel_timeout": "s (simulated) without cmd_vel before the velocity command falls to zero",
    "intent.enabled": "hard-push intent detection while keeping station",
    "intent.speed_threshold": "m/s, ball speed above which a push moves the station point",
    "intent.settle_speed": "m/s, the robot counts as stopped below this speed",
    "intent.settle_time": "s, stopped this long: keep station at the new point",
    "diagnostics_period": "wall s between diagnostics messages",
}

STATION_MODES = ("standing_up", "balance", "station_keep", "sitting_down")


class OuterLoopNode(Node):
    def __init__(self, **kwargs):
        super().__init__("outer_loop", **node_options(kwargs))
        count_publications(self)  # before any publisher: counts every publish()
        p = declare(self, DESCRIPTIONS, {k: positive for k in (
            "control_rate", "max_lean", "max_lean_trajectory", "max_compensation",
            "max_position_error", "max_velocity", "max_accel", "max_jerk", "velocity_gain",
            "cmd_vel_timeout", "intent.speed_threshold", "intent.settle_speed",
            "diagnostics_period")} | {"intent.settle_time": non_negative})
        self.p = p
        self.period = 1.0 / p["control_rate"]
        design = lqr.design(p["model"], lqr.load_design(p["design_file"]), self.period)
        limits = OuterLimits(p["max_lean"], p["max_lean_trajectory"], p["max_compensation"],
                             p["max_position_error"], p["max_velocity"], p["max_accel"],
                             p["max_jerk"], p["velocity_gain"])
        self.intent = IntentDetector(p["intent.speed_threshold"], p["intent.settle_speed"],
                                     p["intent.settle_time"], p["intent.enabled"])
        self.loop = OuterLoop(design, limits, self.intent)
        self.comp = None
        if p["arm_compensation"] and p["model"] == "ballbot_3d_arms":
            from ballbot_dynamics import load_model
            self.comp = ArmCompensation(load_model(p["model"]))
        self.ref_has_arms = False
        self.stats = LoopStats(self.period)
        self.prev_mode = ""
        self.cmd_vel = np.zeros(2)
        self.cmd_vel_t: float | None = None       # sim s of the last cmd_vel (None: none yet)
        self.pending_ref: ReferenceTrajectory | None = None
        self.last_t = 0.0
        self.restarts = Restarts()
        self.last_events: list[str] = []
        self.cache = OutputCache()
        self.pub = self.create_publisher(BodyAngleCommand, "body_angle_cmd", CONTROL_QOS)
        self.pub_arm = self.create_publisher(JointTrajectory, "arm_trajectory", 10)
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, CONTROL_QOS)
        self.create_subscription(Twist, "cmd_vel", self._on_cmd_vel, 10)
        self.create_subscription(ReferenceTrajectory, "reference_trajectory", self._on_ref, 10)
        self.diag = Diagnostics(self, self.stats, p["diagnostics_period"], lambda: {
            "law": self.loop.mode, "station_x": float(self.loop.station[0]),
            "station_y": float(self.loop.station[1]), "saturated": self.loop.saturated,
            "pushes_detected": self.intent.pushes, "last_event": "; ".join(self.last_events)})

    def _on_cmd_vel(self, msg: Twist):
        self.cmd_vel = np.array([msg.linear.x, msg.linear.y], dtype=float)
        if not np.all(np.isfinite(self.cmd_vel)):
            self.cmd_vel = np.zeros(2)
            self.diag.warnings["cmd_vel"] = "non-finite cmd_vel ignored"
            return
        self.cmd_vel_t = self.last_t

    def _on_ref(self, msg: ReferenceTrajectory):
        if msg.header.frame_id not in ("", "odom"):
            self.diag.warnings["reference_frame"] = (
                f"reference in frame {msg.header.frame_id!r} tracked as odom (no map->odom "
                "transform available to the outer loop)")
        self.pending_ref = msg

    def _reference(self, msg: ReferenceTrajectory) -> Reference:
        pts = msg.points
        t = np.array([pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 for pt in pts])
        arr = lambda name: np.array([list(getattr(pt, name)) for pt in pts], dtype=float)
        return Reference(t, arr("position"), arr("velocity"), arr("acceleration"),
                         arr("body_angles"), arr("body_rates"), arr("body_accels"))

    def _forward_arms(self, msg: ReferenceTrajectory, t0_ns: int):
        jt = JointTrajectory()
        jt.header.stamp = ns_to_stamp(t0_ns)
        jt.header.frame_id = msg.header.frame_id
        jt.joint_names = list(ARM_JOINTS)
        for pt in msg.points:
            q = JointTrajectoryPoint()
            q.positions = [float(v) for v in pt.arm_angles]
            q.velocities = [float(v) for v in pt.arm_rates]
            q.time_from_start = Duration(sec=pt.time_from_start.sec, nanosec=pt.time_from_start.nanosec)
            jt.points.append(q)
        self.pub_arm.publish(jt)

    def _on_state(self, st: BallbotState):
        # the last tick again (hw_sim's tick-0 re-sends): the same answer, not a new step
        if self.cache.replay(stamp_ns(st.header.stamp), self.pub.publish):
            return
        t0 = time.perf_counter()
        k = stamp_ns(st.header.stamp)
        t = k * 1e-9
        if self.restarts.check(k, stamp_ns(st.odom_reset_stamp)):
            # a restarted simulator or hw_sim/reset: a new station point from here
            self.loop.off()
            self.prev_mode = ""
        self.last_t = t
        p = np.array([st.x, st.y])
        v = np.array([st.vx, st.vy])
        mode = st.mode
        prev = self.prev_mode
        loop = self.loop
        if mode not in BALANCING_MODES:
            loop.off()
        else:
            entering = prev not in BALANCING_MODES
            if mode in STATION_MODES:
                if entering:
                    loop.keep_station(p)
                elif prev in ("velocity", "navigate") and loop.mode in ("velocity", "trajectory"):
                    loop.stop(p, v)
                elif loop.mode == "off":
                    loop.keep_station(p)
            elif mode == "velocity":
                loop.start_velocity(p, v)
                fresh = self.cmd_vel_t is not None and t - self.cmd_vel_t <= self.p["cmd_vel_timeout"]
                loop.set_velocity(self.cmd_vel if fresh else np.zeros(2))
            elif mode == "navigate":
                if entering or loop.mode == "off":
                    loop.keep_station(p)
                elif loop.mode == "velocity":
                    loop.stop(p, v)
        if mode == "navigate" and self.pending_ref is not None:
            msg, self.pending_ref = self.pending_ref, None
            try:
                ref = self._reference(msg)
                start_ns = stamp_ns(msg.header.stamp) or k
                loop.follow(ref, start_ns * 1e-9)
                self.ref_has_arms = bool(msg.has_arms)
                self.diag.warnings.pop("reference", None)
                if msg.has_arms:
                    self._forward_arms(msg, start_ns)
            except ValueError as exc:
                self.diag.warnings["reference"] = f"rejected: {exc}"
        elif self.pending_ref is not None and mode != "navigate":
            self.diag.warnings["reference"] = f"reference ignored in mode {mode!r} (set_mode navigate)"
            self.pending_ref = None
        # intent detection only while holding station in the steady balancing modes
        self.intent.enabled = self.p["intent.enabled"] and mode in ("balance", "station_keep")
        offset = None
        if self.comp is not None and not (loop.mode == "trajectory" and self.ref_has_arms):
            offset = self.comp.lean(st.arm_position)
        cmd = loop.step(t, p, v, self.period, offset)
        if loop.events:
            self.last_events = loop.events
            for e in loop.events:
                self.get_logger().info(e)
        self.prev_mode = mode
        m = BodyAngleCommand()
        m.header.stamp = st.header.stamp
        m.header.frame_id = "odom"
        if cmd is not None:
            m.roll, m.pitch = cmd.roll, cmd.pitch
            m.roll_rate, m.pitch_rate = cmd.roll_rate, cmd.pitch_rate
            m.roll_accel, m.pitch_accel = cmd.roll_accel, cmd.pitch_accel
        self.pub.publish(m)
        self.cache.store(k, m)
        self.stats.tick(k, time.perf_counter() - t0)


def main(args=None):
    run(OuterLoopNode, args)


if __name__ == "__main__":
    main()
