"""balance_controller: desired body angles -> the four roller currents on ``ball_motor_cmd``.

Computes tick k when ``ballbot_state`` of stamp k and, while an outer loop publishes,
``body_angle_cmd`` of stamp k-1 (``outer_loop_lag``; else k) are in, paired by exact
stamp (sync.py: at tick 0 with the lag there is none, whatever arrived); stamps the
command k. A repeated ``ballbot_state`` of the last tick re-publishes its command
without stepping the controller. Outputs zero currents (and
resets its integrators) unless the mode is a balancing mode. Safe states, reported on
``diagnostics``: mode watchdog/fallen (stale IMU, hw_sim watchdog) -> zero currents;
no ``ballbot_state`` for ``stale_periods`` -> zero currents; stale ``body_angle_cmd`` ->
balance upright in place of the outer loop's lean.
"""
from __future__ import annotations

import time

from ballbot_msgs.msg import BallbotState, BallMotorCommand, BodyAngleCommand
from rclpy.node import Node

from ballbot_dynamics import load_params

from .. import lqr
from ..balance import AngleCommand, BalanceController, BodyState
from ..loopstats import LoopStats
from ..pid import clamp
from ..sync import OutputCache, Restarts, TickSync
from .common import (count_publications, node_options, BALANCING_MODES, CONTROL_QOS, Diagnostics, declare, non_negative,
                     ns_to_stamp, positive, publisher_count_cache, run, stamp_ns, steady_timer)

DESCRIPTIONS = {
    "control_rate": "Hz, control rate; the LQR cascade is verified at this sampling period",
    "model": "ballbot_dynamics model linearized for the design (ballbot_3d or ballbot_3d_arms)",
    "design_file": "YAML of config/ with the LQR weights shared with outer_loop",
    "max_current": "A, per roller motor current limit",
    "integral_limit": "N m, largest ball torque from the integral term, per plane",
    "friction_viscous": "fraction (0..1) of the model's viscous drive friction D_v compensated",
    "friction_coulomb": "fraction (0..1) of the model's Coulomb drive friction D_c compensated",
    "friction_smoothing": "rad/s, tanh width (ball rate) of the Coulomb compensation",
    "friction_torque_smoothing": "N m, tanh width (feedback torque) of the Coulomb compensation while the ball sticks",
    "use_feedforward": "add the model feedforward (phi_d'' - a phi_d)/b of the desired lean",
    "max_lean_command": "rad, safety clamp of the incoming desired roll/pitch",
    "stale_periods": "control periods without ballbot_state (or body_angle_cmd) before the safe state",
    "sync_timeout": "wall s to wait for the body_angle_cmd of a tick before using the last one",
    "start_timeout": "wall s the first tick waits for body_angle_cmd, even before its publisher is "
                     "discovered (the graph then starts the same way whatever the discovery order)",
    "outer_loop_lag": "true: tick k uses body_angle_cmd of tick k-1 (outer loop off the critical path); false: of tick k",
    "diagnostics_period": "wall s between diagnostics messages",
}


class BalanceControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("balance_controller", **node_options(kwargs))
        count_publications(self)  # before any publisher: counts every publish()
        p = declare(self, DESCRIPTIONS, {
            "control_rate": positive, "max_current": positive, "integral_limit": non_negative,
            "friction_viscous": non_negative, "friction_coulomb": non_negative,
            "friction_smoothing": positive, "friction_torque_smoothing": positive,
            "max_lean_command": positive,
            "stale_periods": positive, "sync_timeout": positive, "start_timeout": positive,
            "diagnostics_period": positive})
        self.p = p
        self.period = 1.0 / p["control_rate"]
        self.period_ns = int(round(self.period * 1e9))
        weights = lqr.load_design(p["design_file"])
        lag = bool(p["outer_loop_lag"])
        try:
            self.design = lqr.design(p["model"], weights, self.period, outer_lag=lag)
        except ValueError as exc:
            if not lag:
                raise
            # a one-period-old outer command destabilizes this model at this rate: pair
            # with the outer loop's command of the same tick instead (still deterministic)
            self.get_logger().warning(f"{exc}; using body_angle_cmd of the same tick")
            lag = False
            self.design = lqr.design(p["model"], weights, self.period, outer_lag=False)
        self.outer_lag = lag
        params = load_params(p["model"])
        self.ctrl = BalanceController(self.design, params, p["max_current"], p["integral_limit"],
                                      p["friction_viscous"], p["friction_coulomb"],
                                      p["friction_smoothing"], p["use_feedforward"],
                                      p["friction_torque_smoothing"])
        for axis, d in self.design.items():
            self.get_logger().info(
                f"{axis} plane: inner k_angle={d.inner.k_angle:.1f} k_rate={d.inner.k_rate:.1f} "
                f"k_int={d.inner.k_int:.1f} N m/rad; outer kp={d.outer.kp:.4f} rad/m "
                f"kd={d.outer.kd:.4f} rad s/m; sampled spectral radius {d.spectral_radius:.5f}")
        self.stats = LoopStats(self.period)
        self.last_cmd: BodyAngleCommand | None = None
        self.last_cmd_ns: int | None = None
        self.last_state_ns: int | None = None
        self.last_state_wall = time.monotonic()
        self.safe = ""
        self.restarts = Restarts()
        self.pub = self.create_publisher(BallMotorCommand, "ball_motor_cmd", CONTROL_QOS)
        # the outer loop's command of the previous tick: it runs in parallel with this node
        # (one period of delay in the slow outer loop, verified in lqr.verify_cascade)
        self.cache = OutputCache()
        # waited for while discovery sees the outer loop or its commands keep coming
        self.sync = TickSync(["cmd"], p["sync_timeout"], self._on_tick,
                             lag_ns={"cmd": self.period_ns if self.outer_lag else 0},
                             on_repeat=self._on_repeat, start_timeout=p["start_timeout"],
                             recent_ns=int(p["stale_periods"] * self.period_ns))
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, CONTROL_QOS)
        self.sub_cmd = self.create_subscription(BodyAngleCommand, "body_angle_cmd", self._on_cmd,
                                                CONTROL_QOS)
        self.has_outer = publisher_count_cache(self, self.sub_cmd.topic_name)
        self.poll = steady_timer(self, max(p["sync_timeout"] / 2, 0.001), self._poll)
        self.watchdog = self.create_timer(self.period * p["stale_periods"], self._watchdog)
        self.diag = Diagnostics(self, self.stats, p["diagnostics_period"], self._extra)

    def _extra(self):
        return {"safe_state": self.safe or "none", "saturated": self.ctrl.saturated,
                "torque_x": float(self.ctrl.last_torques[0]),
                "torque_y": float(self.ctrl.last_torques[1])}

    def _on_cmd(self, msg):
        self.sync.companion("cmd", stamp_ns(msg.header.stamp), msg)

    def _on_state(self, msg):
        self.sync.set_active("cmd", self.has_outer())
        self.sync.trigger(stamp_ns(msg.header.stamp), msg, time.monotonic())

    def _poll(self):
        self.sync.poll(time.monotonic())

    def _publish(self, stamp: int, currents) -> BallMotorCommand:
        m = BallMotorCommand()
        m.header.stamp = ns_to_stamp(stamp)
        m.header.frame_id = "drive_unit"
        m.currents = [float(c) for c in currents]
        self.pub.publish(m)
        return m

    def _on_repeat(self, k):
        """ballbot_state of the last tick again (hw_sim's tick-0 re-sends): same answer."""
        self.cache.replay(k, self.pub.publish)

    def _watchdog(self):
        """No ballbot_state for stale_periods of (simulated) time: zero currents."""
        now = self.get_clock().now().nanoseconds
        if self.last_state_ns is None or now <= self.last_state_ns:
            return
        if now - self.last_state_ns > self.p["stale_periods"] * self.period_ns:
            self.safe = "no ballbot_state"
            self.stats.set_fault("state", f"no ballbot_state for {(now - self.last_state_ns) * 1e-9:.3f} s:"
                                 " currents off")
            self.ctrl.reset()
            k = (now // self.period_ns) * self.period_ns
            self._publish(k, [0.0] * 4)

    def _on_tick(self, tick):
        t0 = time.perf_counter()
        st: BallbotState = tick.trigger
        k = tick.stamp_ns
        self.last_state_ns = k
        self.stats.set_fault("state", None)
        cmd_msg = tick.companions.get("cmd")
        cmd = AngleCommand()
        stale_cmd = cmd_msg is None or (k - stamp_ns(cmd_msg.header.stamp)) > \
            (self.p["stale_periods"] + int(self.outer_lag)) * self.period_ns
        # none due yet (the tick before the outer loop's first command): not a fault
        none_due = cmd_msg is None and "cmd" not in tick.stale
        if self.has_outer() and stale_cmd and not none_due:
            self.stats.set_fault("body_angle_cmd", "outer loop silent: balancing upright")
        else:
            self.stats.set_fault("body_angle_cmd", None)
        if cmd_msg is not None and not stale_cmd:
            lim = self.p["max_lean_command"]
            cmd = AngleCommand(clamp(cmd_msg.roll, lim), clamp(cmd_msg.pitch, lim),
                               cmd_msg.roll_rate, cmd_msg.pitch_rate, cmd_msg.roll_accel,
                               cmd_msg.pitch_accel)
        if self.restarts.check(k, stamp_ns(st.odom_reset_stamp)):
            self.ctrl.reset()            # a new start (hw_sim/reset): integrators from zero
        if st.mode in BALANCING_MODES:
            self.safe = ""
            body = BodyState(st.roll, st.pitch, st.roll_rate, st.pitch_rate, st.theta_x_rate,
                             st.theta_y_rate)
            currents = self.ctrl.step(body, cmd, self.period)
        else:
            self.safe = f"mode {st.mode or 'unknown'}: currents off" if st.mode in (
                "watchdog", "fallen") else ""
            if st.mode in ("watchdog", "fallen"):
                self.stats.set_fault("mode", self.safe)
            else:
                self.stats.set_fault("mode", None)
            self.ctrl.reset()
            currents = [0.0] * 4
        self.cache.store(k, self._publish(k, currents))
        self.stats.tick(k, time.perf_counter() - t0)


def main(args=None):
    run(BalanceControllerNode, args)


if __name__ == "__main__":
    main()
