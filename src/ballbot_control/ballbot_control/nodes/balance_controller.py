"""balance_controller: desired body angles -> the four roller currents on ``ball_motor_cmd``.

Computes tick k from ``ballbot_state`` k and the ``body_angle_cmd`` due for it (stamped
k-1 with ``outer_loop_lag``, else k; joined by stamp, ``tick_join``) through
``parts.BalancePart``, and stamps the command k. Safe states, reported on
``diagnostics``: zero currents unless the mode is a balancing one; a stale lean command
is replaced by upright. (When the estimate stops, so do the commands, and hw_sim's
watchdog takes over: motors off, legs down.)
"""
from __future__ import annotations

import time

from ballbot_msgs.msg import BallbotState, BallMotorCommand, BodyAngleCommand

from ballbot_common import qos

from ..balance import AngleCommand
from ..parts import BalancePart
from ..tick_join import TickJoin
from ballbot_dynamics.config import one_of

from .common import (CONTROL_RATE, ControllerNode, non_negative, positive, run, stamp_ns,
                     state_from_msg, steady_clock, to_stamp)

DESCRIPTIONS = {
    "control_rate": "Hz, control rate; the LQR cascade is verified at this sampling period",
    "model": "ballbot_dynamics model linearized for the design (ballbot_3d or ballbot_3d_arms)",
    "design_file": "YAML of config/ with the LQR weights shared with outer_loop",
    "integral_limit": "N m, largest ball torque from the integral term, per plane",
    "friction_viscous": "fraction (0..1) of the model's viscous drive friction D_v compensated",
    "friction_coulomb": "fraction (0..1) of the model's Coulomb drive friction D_c compensated",
    "friction_smoothing": "rad/s, tanh width (ball rate) of the Coulomb compensation",
    "friction_torque_smoothing": "N m, tanh width (feedback torque) of the Coulomb compensation while the ball sticks",
    "use_feedforward": "add the model feedforward (phi_d'' - a phi_d)/b of the desired lean",
    "max_lean_command": "rad, safety clamp of the incoming desired roll/pitch",
    "stale_periods": "control periods a body_angle_cmd may be older than due before balancing upright",
    "sync_timeout": "wall s to wait for the body_angle_cmd due for a tick (between processes)",
    "outer_loop_lag": "on: tick k uses body_angle_cmd of tick k-1 (the outer loop beside the balance loop); off: of tick k; auto: on if the cascade is stable with that delay",
    "diagnostics_period": "wall s between diagnostics messages",
}
VALIDATORS = {"control_rate": CONTROL_RATE, "integral_limit": non_negative,
              "friction_viscous": non_negative, "friction_coulomb": non_negative,
              "friction_smoothing": positive, "friction_torque_smoothing": positive,
              "max_lean_command": positive, "stale_periods": positive, "sync_timeout": positive,
              "diagnostics_period": positive, "outer_loop_lag": one_of("on", "off", "auto")}


class BalanceControllerNode(ControllerNode):
    def __init__(self, **kwargs):
        super().__init__("balance_controller", DESCRIPTIONS, VALIDATORS, **kwargs)
        self.part = self.ctrl = BalancePart.from_values(self.p)
        self.get_logger().info(self.ctrl.lag_reason)
        for axis, d in self.ctrl.design.items():
            self.get_logger().info(
                f"{axis} plane: k_angle {d.inner.k_angle:.1f} N m/rad, k_rate {d.inner.k_rate:.1f}, "
                f"outer kp {d.outer.kp:.3f} rad/m, kd {d.outer.kd:.3f}; sampled cascade "
                f"spectral radius {d.spectral_radius:.5f}")
        period_ns = self.ctrl.period_ns
        self.join = TickJoin({"cmd": self.ctrl.lag_ns}, self._on_tick, self.p["sync_timeout"],
                             alive_ns=self.p["stale_periods"] * period_ns)
        self.pub = self.create_publisher(BallMotorCommand, "ball_motor_cmd", qos.CONTROL)
        self.create_subscription(BodyAngleCommand, "body_angle_cmd", self._on_cmd, qos.CONTROL)
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, qos.CONTROL)
        self.create_timer(self.p["sync_timeout"] / 2, lambda: self.join.poll(time.monotonic()),
                          clock=steady_clock())

    def extra_diagnostics(self) -> dict:
        t = self.ctrl.core.last_torques
        return {"safe_state": self.ctrl.safe or "none", "saturated": self.ctrl.core.saturated,
                "torque_x": float(t[0]), "torque_y": float(t[1])}

    def _on_cmd(self, msg):
        self.join.companion("cmd", stamp_ns(msg.header.stamp), msg)

    def _on_state(self, msg):
        self.join.trigger(stamp_ns(msg.header.stamp), msg, time.monotonic())

    def _on_tick(self, tick):
        started = time.perf_counter()
        state = state_from_msg(tick.trigger)
        due = tick.companions["cmd"]
        command = None
        if due is not None:
            m = due[1]
            command = AngleCommand(m.roll, m.pitch, m.roll_rate, m.pitch_rate, m.roll_accel,
                                   m.pitch_accel)
        currents = self.ctrl.step(state, command, None if due is None else due[0])
        out = BallMotorCommand()
        out.header.stamp = to_stamp(tick.stamp_ns)
        out.header.frame_id = "drive_unit"
        out.currents = [float(c) for c in currents]
        self.pub.publish(out)
        self.tick_done(tick.stamp_ns, started)


def main(args=None):
    run(BalanceControllerNode, args)


if __name__ == "__main__":
    main()
