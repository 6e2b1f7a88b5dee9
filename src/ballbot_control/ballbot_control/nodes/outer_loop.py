"""outer_loop: station keeping, velocity control and trajectory tracking -> ``body_angle_cmd``.

Computes on ``ballbot_state`` k through ``parts.OuterPart`` and stamps ``body_angle_cmd``
k (every tick; zero lean when not balancing). Inputs: ``cmd_vel`` (geometry_msgs/Twist,
linear x/y in m/s: in velocity mode in the odom frame, in teleop in the body's heading
frame, REP-103 / teleop_twist), ``reference_trajectory`` (tracked in navigate and repeat
modes; frame odom). A reference with planned arm shapes is forwarded on
``arm_trajectory``.
"""
from __future__ import annotations

import time

import numpy as np
from ballbot_msgs.msg import BallbotState, BodyAngleCommand, ReferenceTrajectory
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Twist
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ballbot_common import qos

from ..arms import ARM_JOINTS
from ..outer_loop import Reference
from ..parts import ArmTrajectory, OuterPart
from .common import (CONTROL_RATE, ControllerNode, in_range, non_negative, positive, run,
                     stamp_ns, state_from_msg, to_stamp)

DESCRIPTIONS = {
    "control_rate": "Hz, control rate",
    "model": "ballbot_dynamics model linearized for the design (ballbot_3d or ballbot_3d_arms)",
    "design_file": "YAML of config/ with the LQR weights shared with balance_controller",
    "max_lean": "rad, saturation of the desired lean (norm of roll and pitch), station keeping and velocity",
    "max_lean_trajectory": "rad, saturation of planned lean plus compensation in trajectory tracking",
    "max_compensation": "rad, saturation of the trajectory-tracking feedback compensation",
    "max_position_error": "m, position error (station) / velocity integral clipped to this",
    "max_velocity": "m/s, cmd_vel speed limit (may be set at run time)",
    "max_accel": "m/s^2, acceleration limit of the velocity reference (may be set at run time)",
    "max_jerk": "m/s^3, jerk limit of the velocity reference (may be set at run time)",
    "velocity_gain": "1/s, rate at which the velocity reference approaches cmd_vel",
    "station_integral_time": "s, integration time of the lean bias (the lean a ramp needs, learned from the station-keeping position error; added in every law); 0: off",
    "max_lean_bias": "rad, norm limit of the lean bias",
    "bias_band": "m, the lean bias integrates only while the ball is this close to the station point",
    "bias_max_speed": "m/s, ... and slower than this (settled at the station, not on the way to it)",
    "bias_from_legs": "when standing up, start the lean bias at the lean the floor slope measured by the legs needs",
    "arm_compensation": "with an arms model: lean the body so the arms' static effect on the ball is cancelled",
    "cmd_vel_timeout": "s (simulated) without cmd_vel before the velocity command falls to zero (velocity mode; teleop ends by leg_controller's teleop_timeout)",
    "learn_damping": "learn mode: lean = -learn_damping kd v, the velocity damping as a fraction of the velocity loop's kd (0: no damping)",
    "intent.enabled": "hard-push intent detection while keeping station",
    "intent.speed_threshold": "m/s, ball speed above which a push moves the station point",
    "intent.settle_speed": "m/s, the robot counts as stopped below this speed",
    "intent.settle_time": "s, stopped this long: keep station at the new point",
    "diagnostics_period": "wall s between diagnostics messages",
}
VALIDATORS = {"control_rate": CONTROL_RATE, **{k: positive for k in (
    "max_lean", "max_lean_trajectory", "max_compensation", "max_position_error",
    "velocity_gain", "cmd_vel_timeout", "intent.speed_threshold", "max_lean_bias", "bias_band",
    "bias_max_speed",
    "intent.settle_speed", "diagnostics_period")}, "intent.settle_time": non_negative,
    "max_velocity": in_range(0.01, 3.0), "max_accel": in_range(0.01, 5.0),
    "max_jerk": in_range(0.1, 50.0), "learn_damping": non_negative,
    "station_integral_time": non_negative}
#: limits a user may change at run time (``ros2 param set``), applied from the next tick
DYNAMIC_LIMITS = ("max_velocity", "max_accel", "max_jerk")


def reference_from_msg(msg: ReferenceTrajectory) -> tuple[Reference, ArmTrajectory | None]:
    """The reference (and its planned arms, if any); ValueError names what is wrong."""
    pts = msg.points
    t = np.array([pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 for pt in pts])
    arr = lambda name: np.array([list(getattr(pt, name)) for pt in pts], dtype=float)
    ref = Reference(t, arr("position"), arr("velocity"), arr("acceleration"),
                    arr("body_angles"), arr("body_rates"), arr("body_accels"))
    arms = None
    if msg.has_arms:
        arms = ArmTrajectory(list(ARM_JOINTS), t, arr("arm_angles"), arr("arm_rates"), 0)
    return ref, arms


class OuterLoopNode(ControllerNode):
    def __init__(self, **kwargs):
        dynamic = {name: (lambda v, name=name: setattr(self.outer.loop.lim, name, v))
                   for name in DYNAMIC_LIMITS}
        super().__init__("outer_loop", DESCRIPTIONS, VALIDATORS, dynamic=dynamic, **kwargs)
        self.part = self.outer = OuterPart.from_values(self.p)
        self.last_events: list[str] = []
        self.pub = self.create_publisher(BodyAngleCommand, "body_angle_cmd", qos.CONTROL)
        self.pub_arm = self.create_publisher(JointTrajectory, "arm_trajectory", 10)
        self.create_subscription(Twist, "cmd_vel", self._on_cmd_vel, 10)
        self.create_subscription(ReferenceTrajectory, "reference_trajectory", self._on_ref, 10)
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, qos.CONTROL)

    def extra_diagnostics(self) -> dict:
        loop = self.outer.loop
        return {"law": loop.mode, "station_x": float(loop.station[0]),
                "station_y": float(loop.station[1]), "saturated": loop.saturated,
                "pushes_detected": self.outer.intent.pushes,
                "last_event": "; ".join(self.last_events)}

    def _on_cmd_vel(self, msg: Twist):
        self.outer.set_cmd_vel(msg.linear.x, msg.linear.y)

    def _on_ref(self, msg: ReferenceTrajectory):
        if msg.header.frame_id not in ("", "odom"):
            self.warnings["reference_frame"] = (
                f"reference in frame {msg.header.frame_id!r} tracked as odom (no map->odom "
                "transform available to the outer loop)")
        try:
            ref, arms = reference_from_msg(msg)
        except ValueError as exc:
            self.outer.fault("reference", f"rejected: {exc}")
            self.get_logger().warning(f"reference_trajectory rejected: {exc}")
            return
        self.outer.set_reference(ref, stamp_ns(msg.header.stamp), arms)

    def _forward_arms(self, arms: ArmTrajectory):
        jt = JointTrajectory()
        jt.header.stamp = to_stamp(arms.start_ns)
        jt.joint_names = list(arms.names)
        for i, t in enumerate(arms.times):
            pt = JointTrajectoryPoint()
            pt.positions = [float(v) for v in arms.positions[i]]
            pt.velocities = [float(v) for v in arms.velocities[i]]
            ns = int(round(t * 1e9))
            pt.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            jt.points.append(pt)
        self.pub_arm.publish(jt)

    def _on_state(self, st: BallbotState):
        started = time.perf_counter()
        state = state_from_msg(st)
        cmd = self.outer.step(state)
        if self.outer.events:
            self.last_events = self.outer.events
            self.log_events(self.outer.events)
        if self.outer.arm_reference is not None:
            self._forward_arms(self.outer.arm_reference)
        m = BodyAngleCommand()
        m.header.stamp = st.header.stamp
        m.header.frame_id = "odom"
        m.roll, m.pitch = cmd.roll, cmd.pitch
        m.roll_rate, m.pitch_rate = cmd.roll_rate, cmd.pitch_rate
        m.roll_accel, m.pitch_accel = cmd.roll_accel, cmd.pitch_accel
        self.pub.publish(m)
        self.tick_done(state.stamp_ns, started)


def main(args=None):
    run(OuterLoopNode, args)


if __name__ == "__main__":
    main()
