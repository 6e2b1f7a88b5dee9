"""state_estimator: IMU + encoders -> ``odom`` and ``ballbot_state`` (parts.EstimatorPart).

Computes tick k from ``joint_states`` k with ``imu/data`` and ``hoof_contacts`` of the
same stamp (joined by stamp: ``tick_join``), the latest ``mode`` (leg_controller) and
``hw_sim/status``; stamps its outputs k. ``hoof_contacts.reset_stamp`` names the first
tick after a ``hw_sim/reset``: odom is re-anchored there. The mode in the state is the
leg controller's, overridden by ``fallen``/``watchdog`` (hw_sim, or the IMU missing for
``imu_timeout_periods``).
"""
from __future__ import annotations

import math
import time

from ballbot_msgs.msg import BallbotState, HoofContacts
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from ballbot_common import qos

from ..parts import EstimatorPart, Sensors
from ..tick_join import TickJoin
from .common import (CONTROL_RATE, ControllerNode, non_negative, positive, run, stamp_ns,
                     state_to_msg, steady_clock, to_stamp)

DESCRIPTIONS = {
    "control_rate": "Hz, control period of the sensor stream (for staleness and diagnostics)",
    "model": "ballbot_dynamics model whose parameters (ball radius r) are used",
    "velocity_filter_tau": "s, first-order low-pass time constant on the encoder rates (0: none)",
    "rate_filter_tau": "s, first-order low-pass time constant on the lean rates (0: none)",
    "yaw_rate_from_gyro": "true: yaw rate from the gyros; false: from the yaw encoder",
    "imu_timeout_periods": "control periods without a fresh IMU message before the state says watchdog",
    "sync_timeout": "wall s to wait for the IMU/hoof message of a tick (between processes)",
    "diagnostics_period": "wall s between diagnostics messages",
}
VALIDATORS = {"control_rate": CONTROL_RATE, "velocity_filter_tau": non_negative,
              "rate_filter_tau": non_negative, "imu_timeout_periods": positive,
              "sync_timeout": positive, "diagnostics_period": positive}


class StateEstimatorNode(ControllerNode):
    def __init__(self, **kwargs):
        super().__init__("state_estimator", DESCRIPTIONS, VALIDATORS, **kwargs)
        self.part = self.est = EstimatorPart.from_values(self.p)
        self.mode = ""
        self.hw_status = "ok"
        period_ns = int(round(1e9 * self.period))
        self.join = TickJoin({"imu": 0, "hoofs": 0}, self._on_tick, self.p["sync_timeout"],
                             alive_ns=self.p["imu_timeout_periods"] * period_ns)
        self.pub_state = self.create_publisher(BallbotState, "ballbot_state", qos.CONTROL)
        self.pub_odom = self.create_publisher(Odometry, "odom", qos.CONTROL)
        self.create_subscription(String, "mode", self._on_mode, qos.LATCHED)
        self.create_subscription(String, "hw_sim/status", self._on_status, qos.LATCHED)
        self.create_subscription(Imu, "imu/data", self._on_imu, qos.SENSOR)
        self.create_subscription(HoofContacts, "hoof_contacts", self._on_hoofs, qos.SENSOR)
        self.create_subscription(JointState, "joint_states", self._on_joints, qos.SENSOR)
        self.create_timer(self.p["sync_timeout"] / 2, lambda: self.join.poll(time.monotonic()),
                          clock=steady_clock())

    def _on_mode(self, msg):
        self.mode = msg.data

    def _on_status(self, msg):
        self.hw_status = msg.data

    def _on_imu(self, msg):
        self.join.companion("imu", stamp_ns(msg.header.stamp), msg)

    def _on_hoofs(self, msg):
        self.join.companion("hoofs", stamp_ns(msg.header.stamp), msg)

    def _on_joints(self, msg):
        self.join.trigger(stamp_ns(msg.header.stamp), msg, time.monotonic())

    def extra_diagnostics(self) -> dict:
        return {"mode": self.mode, "hw_status": self.hw_status}

    def _on_tick(self, tick):
        started = time.perf_counter()
        k = tick.stamp_ns
        js = tick.trigger
        joints = {}
        for i, name in enumerate(js.name):
            pos = js.position[i] if i < len(js.position) else 0.0
            vel = js.velocity[i] if i < len(js.velocity) else None
            joints[name] = (float(pos), None if vel is None else float(vel))
        imu = tick.companions["imu"]
        fresh = imu is not None and imu[0] == k
        hoofs = tick.companions["hoofs"]
        s = Sensors(k, None, None, joints, None if hoofs is None else tuple(hoofs[1].contact),
                    0 if hoofs is None else stamp_ns(hoofs[1].reset_stamp), self.hw_status)
        if fresh:
            q, w = imu[1].orientation, imu[1].angular_velocity
            s.orientation, s.angular_velocity = (q.x, q.y, q.z, q.w), (w.x, w.y, w.z)
        if not self.est.has_attitude(s):
            self.est.fault("imu", "no IMU data yet: no state published")
            self.tick_done(k, started)
            return
        state = self.est.step(s, self.mode)
        self.log_events(self.est.events)
        self.pub_state.publish(state_to_msg(state))
        if self.pub_odom.has_audience():
            self.pub_odom.publish(self._odometry(state))
        self.tick_done(k, started)

    @staticmethod
    def _odometry(s) -> Odometry:
        """``odom`` -> ``base_footprint`` (REP-105): pose in odom, twist in the child frame."""
        o = Odometry()
        o.header.stamp = to_stamp(s.stamp_ns)
        o.header.frame_id = "odom"
        o.child_frame_id = "base_footprint"
        o.pose.pose.position.x = s.x
        o.pose.pose.position.y = s.y
        o.pose.pose.orientation.z = math.sin(s.yaw / 2)
        o.pose.pose.orientation.w = math.cos(s.yaw / 2)
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        o.twist.twist.linear.x = c * s.vx + sn * s.vy
        o.twist.twist.linear.y = -sn * s.vx + c * s.vy
        o.twist.twist.angular.z = s.yaw_rate
        return o


def main(args=None):
    run(StateEstimatorNode, args)


if __name__ == "__main__":
    main()
