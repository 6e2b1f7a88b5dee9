"""yaw_controller: heading hold and heading commands -> ``yaw_cmd`` (thesis 3.5).

Computes on ``ballbot_state`` of tick k and stamps ``yaw_cmd`` k (every tick, zero torque
when not balancing); a repeated ``ballbot_state`` of the last tick re-publishes that
command without a step. The desired heading is the last ``heading_cmd`` (rad, odom frame,
continuous: current + 2 pi is a full turn); without one, the heading held is the one
the robot had when it started balancing, so the body does not yaw while it moves.
"""
from __future__ import annotations

import math
import time

from ballbot_msgs.msg import BallbotState, YawCommand
from rclpy.node import Node
from std_msgs.msg import Float64

from ballbot_dynamics import load_params

from ..loopstats import LoopStats
from ..sync import OutputCache, Restarts
from ..yaw import YawController, YawGains
from .common import (count_publications, node_options, BALANCING_MODES, CONTROL_QOS, Diagnostics, declare, non_negative,
                     positive, run, stamp_ns)

DESCRIPTIONS = {
    "control_rate": "Hz, control rate",
    "model": "ballbot_dynamics model whose body yaw inertia I_zz sets the gains",
    "extra_inertia": "kg m^2 added to I_zz (arms, payload)",
    "rate_bandwidth": "rad/s, crossover of the inner PI yaw-rate loop",
    "angle_bandwidth": "rad/s, bandwidth of the outer PD yaw-angle loop",
    "kd_angle": "outer-loop rate feedback (dimensionless, rad/s per rad/s)",
    "max_rate": "rad/s, saturation of the yaw-rate command",
    "max_torque": "N m, yaw drive torque limit",
    "active_at_rest": "also hold the heading while resting on the legs",
    "diagnostics_period": "wall s between diagnostics messages",
}


class YawControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("yaw_controller", **node_options(kwargs))
        count_publications(self)  # before any publisher: counts every publish()
        p = declare(self, DESCRIPTIONS, {k: positive for k in (
            "control_rate", "rate_bandwidth", "angle_bandwidth", "max_rate", "max_torque",
            "diagnostics_period")} | {"extra_inertia": non_negative, "kd_angle": non_negative})
        self.p = p
        self.period = 1.0 / p["control_rate"]
        inertia = load_params(p["model"])["I_zz"] + p["extra_inertia"]
        self.gains = YawGains.from_bandwidths(inertia, p["rate_bandwidth"], p["angle_bandwidth"],
                                              p["kd_angle"], p["max_rate"], p["max_torque"])
        self.ctrl = YawController(self.gains)
        self.stats = LoopStats(self.period)
        self.heading: float | None = None
        self.commanded: float | None = None
        self.active = False
        self.restarts = Restarts()
        self.cache = OutputCache()
        self.pub = self.create_publisher(YawCommand, "yaw_cmd", CONTROL_QOS)
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, CONTROL_QOS)
        self.create_subscription(Float64, "heading_cmd", self._on_heading, 10)
        self.diag = Diagnostics(self, self.stats, p["diagnostics_period"], lambda: {
            "heading_desired": float("nan") if self.heading is None else self.heading,
            "rate_cmd": self.ctrl.rate_cmd, "active": self.active})

    def _on_heading(self, msg: Float64):
        if math.isfinite(msg.data):
            self.commanded = float(msg.data)
            self.heading = self.commanded
        else:
            self.diag.warnings["heading_cmd"] = "non-finite heading ignored"

    def _on_state(self, st: BallbotState):
        # the last tick again (hw_sim's tick-0 re-sends): the same answer, not a new step
        if self.cache.replay(stamp_ns(st.header.stamp), self.pub.publish):
            return
        t0 = time.perf_counter()
        k = stamp_ns(st.header.stamp)
        if self.restarts.check(k, stamp_ns(st.odom_reset_stamp)):
            # a restarted simulator or hw_sim/reset: forget the old heading
            self.heading = None
            self.commanded = None
            self.active = False
            self.ctrl.reset()
        active = st.mode in BALANCING_MODES or (self.p["active_at_rest"] and st.mode == "rest")
        if active and not self.active:
            self.ctrl.reset()
            if self.commanded is None:
                self.heading = st.yaw
        if active and self.heading is None:
            self.heading = st.yaw
        self.active = active
        torque = 0.0
        if active:
            torque = self.ctrl.step(st.yaw, st.yaw_rate, self.heading, self.period)
        m = YawCommand()
        m.header.stamp = st.header.stamp
        m.torque = float(torque)
        self.pub.publish(m)
        self.cache.store(k, m)
        self.stats.tick(k, time.perf_counter() - t0)


def main(args=None):
    run(YawControllerNode, args)


if __name__ == "__main__":
    main()
