"""yaw_controller: heading hold and heading commands -> ``yaw_cmd`` (parts.YawPart).

Computes on ``ballbot_state`` k and stamps ``yaw_cmd`` k (every tick; zero torque when
not balancing). The desired heading is the last ``heading_cmd`` (std_msgs/Float64, rad,
odom frame, continuous: current + 2 pi is a full turn); without one, the heading the
robot had when it started balancing, so the body does not yaw while it moves. In
teleop ``cmd_vel.angular.z`` (geometry_msgs/Twist, rad/s) is the yaw rate, limited to
``max_rate`` and reached at ``max_yaw_accel``.
"""
from __future__ import annotations

import time

from ballbot_msgs.msg import BallbotState, YawCommand
from geometry_msgs.msg import Twist
from std_msgs.msg import Float64

from ballbot_common import qos

from ..parts import YawPart
from .common import CONTROL_RATE, ControllerNode, non_negative, positive, run, state_from_msg

DESCRIPTIONS = {
    "control_rate": "Hz, control rate",
    "model": "ballbot_dynamics model whose body yaw inertia I_zz sets the gains",
    "extra_inertia": "kg m^2 added to I_zz (arms, payload)",
    "rate_bandwidth": "rad/s, crossover of the inner PI yaw-rate loop",
    "angle_bandwidth": "rad/s, bandwidth of the outer PD yaw-angle loop",
    "kd_angle": "outer-loop rate feedback (dimensionless, rad/s per rad/s)",
    "max_rate": "rad/s, saturation of the yaw-rate command (and of cmd_vel.angular.z in teleop)",
    "max_yaw_accel": "rad/s^2, teleop: the yaw-rate reference follows cmd_vel.angular.z at most this fast",
    "max_torque": "N m, yaw drive torque limit",
    "active_at_rest": "also hold the heading while resting on the legs",
    "diagnostics_period": "wall s between diagnostics messages",
}
VALIDATORS = {"control_rate": CONTROL_RATE, **{k: positive for k in (
    "rate_bandwidth", "angle_bandwidth", "max_rate", "max_yaw_accel", "max_torque",
    "diagnostics_period")},
    "extra_inertia": non_negative, "kd_angle": non_negative}


class YawControllerNode(ControllerNode):
    def __init__(self, **kwargs):
        super().__init__("yaw_controller", DESCRIPTIONS, VALIDATORS, **kwargs)
        self.part = self.yaw = YawPart.from_values(self.p)
        self.pub = self.create_publisher(YawCommand, "yaw_cmd", qos.CONTROL)
        self.create_subscription(Float64, "heading_cmd", lambda m: self.yaw.set_heading(m.data), 10)
        self.create_subscription(Twist, "cmd_vel", lambda m: self.yaw.set_yaw_rate(m.angular.z), 10)
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, qos.CONTROL)

    def extra_diagnostics(self) -> dict:
        h = self.yaw.heading
        return {"heading_desired": float("nan") if h is None else h,
                "rate_cmd": self.yaw.core.rate_cmd, "active": self.yaw.active}

    def _on_state(self, st: BallbotState):
        started = time.perf_counter()
        state = state_from_msg(st)
        m = YawCommand()
        m.header.stamp = st.header.stamp
        m.torque = float(self.yaw.step(state))
        self.pub.publish(m)
        self.tick_done(state.stamp_ns, started)


def main(args=None):
    run(YawControllerNode, args)


if __name__ == "__main__":
    main()
