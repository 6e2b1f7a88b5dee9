"""state_estimator: IMU + encoders -> ``odom`` and ``ballbot_state`` (CONTRACT 2, 3).

Computes tick k when ``joint_states`` and ``imu/data`` of stamp k (and ``hoof_contacts``
when published) are in (lockstep pairing, see sync.py), and stamps its outputs k; a
repeated ``joint_states`` of the last tick re-publishes that tick's outputs without
updating the estimate. ``hoof_contacts.reset_stamp`` names the first tick after a
``hw_sim/reset``: the estimate restarts (odom re-anchored) at that tick.
The mode in ``ballbot_state`` is the leg controller's ``mode``, overridden by
``fallen``/``watchdog`` from ``hw_sim/status``, and by ``watchdog`` when the IMU has been
stale for ``imu_timeout_periods`` periods (the controllers then go to their safe state).
"""
from __future__ import annotations

import math
import time

from ballbot_msgs.msg import BallbotState, HoofContacts
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from ballbot_common.publication_counter import has_audience
from ballbot_dynamics import load_params

from ..estimator import StateEstimator
from ..loopstats import LoopStats
from ..sync import OutputCache, TickSync
from .common import (count_publications, node_options, CONTROL_QOS, LATCHED_QOS, Diagnostics, declare, non_negative, ns_to_stamp,
                     positive, publisher_count_cache, run, stamp_ns, steady_timer)

DESCRIPTIONS = {
    "control_rate": "Hz, control period of the sensor stream (for staleness and diagnostics)",
    "model": "ballbot_dynamics model whose parameters (ball radius r) are used",
    "velocity_filter_tau": "s, first-order low-pass time constant on the encoder rates (0: none)",
    "rate_filter_tau": "s, first-order low-pass time constant on the lean rates (0: none)",
    "yaw_rate_from_gyro": "true: yaw rate from the gyros; false: from the yaw encoder",
    "imu_timeout_periods": "control periods without a fresh IMU message before the state says watchdog",
    "sync_timeout": "wall s to wait for the IMU/hoof message of a tick before computing without it",
    "start_timeout": "wall s the first tick waits for the IMU and hoof messages, even "
                     "before their publishers are discovered (the same start whatever the order)",
    "diagnostics_period": "wall s between diagnostics messages",
}


class StateEstimatorNode(Node):
    def __init__(self, **kwargs):
        super().__init__("state_estimator", **node_options(kwargs))
        count_publications(self)  # before any publisher: counts every publish()
        p = declare(self, DESCRIPTIONS, {
            "control_rate": positive, "velocity_filter_tau": non_negative,
            "rate_filter_tau": non_negative, "imu_timeout_periods": positive,
            "sync_timeout": positive, "start_timeout": positive, "diagnostics_period": positive})
        self.p = p
        self.period = 1.0 / p["control_rate"]
        r = load_params(p["model"])["r"]
        self.est = StateEstimator(r, p["velocity_filter_tau"], p["rate_filter_tau"],
                                  p["yaw_rate_from_gyro"])
        self.stats = LoopStats(self.period)
        self.mode = ""
        self.hw_status = "ok"
        self.last_imu_ns: int | None = None
        self.cache = OutputCache()
        self.sync = TickSync(["imu", "hoofs"], p["sync_timeout"], self._on_tick,
                             on_repeat=self._on_repeat, start_timeout=p["start_timeout"],
                             recent_ns=int(p["imu_timeout_periods"] * self.period * 1e9))
        self.pub_state = self.create_publisher(BallbotState, "ballbot_state", CONTROL_QOS)
        self.pub_odom = self.create_publisher(Odometry, "odom", CONTROL_QOS)
        self.sub_js = self.create_subscription(JointState, "joint_states", self._on_joints, CONTROL_QOS)
        self.sub_imu = self.create_subscription(Imu, "imu/data", self._on_imu, CONTROL_QOS)
        self.sub_hoof = self.create_subscription(HoofContacts, "hoof_contacts", self._on_hoofs, CONTROL_QOS)
        self.create_subscription(String, "mode", self._on_mode, LATCHED_QOS)
        self.create_subscription(String, "hw_sim/status", self._on_status, LATCHED_QOS)
        self.has_hoofs = publisher_count_cache(self, self.sub_hoof.topic_name)
        self.poll = steady_timer(self, max(p["sync_timeout"] / 2, 0.001), self._poll)
        self.diag = Diagnostics(self, self.stats, p["diagnostics_period"],
                                lambda: {"mode": self._mode(), "hw_status": self.hw_status})

    # ---------------------------------------------------------------- inputs
    def _on_mode(self, msg):
        self.mode = msg.data

    def _on_status(self, msg):
        self.hw_status = msg.data

    def _on_imu(self, msg):
        k = stamp_ns(msg.header.stamp)
        self.sync.companion("imu", k, msg)

    def _on_hoofs(self, msg):
        self.sync.companion("hoofs", stamp_ns(msg.header.stamp), msg)

    def _on_joints(self, msg):
        self.sync.set_active("imu", True)   # the IMU is required: its absence is a fault
        self.sync.set_active("hoofs", self.has_hoofs())
        self.sync.trigger(stamp_ns(msg.header.stamp), msg, time.monotonic())

    def _poll(self):
        self.sync.poll(time.monotonic())

    def _mode(self) -> str:
        if self.hw_status in ("fallen", "watchdog"):
            return self.hw_status
        if "imu" in self.stats.faults:
            return BallbotState.MODE_WATCHDOG
        return self.mode

    # ---------------------------------------------------------------- the tick
    def _on_repeat(self, k):
        """joint_states of the last tick again (hw_sim's tick-0 re-sends): same answer."""
        self.cache.replay(k, self.pub_state.publish, self.pub_odom.publish)

    def _on_tick(self, tick):
        t0 = time.perf_counter()
        k = tick.stamp_ns
        js = tick.trigger
        joints = {}
        for i, name in enumerate(js.name):
            pos = js.position[i] if i < len(js.position) else 0.0
            vel = js.velocity[i] if i < len(js.velocity) else None
            joints[name] = (float(pos), None if vel is None else float(vel))
        imu = tick.companions.get("imu")
        if imu is not None and "imu" not in tick.stale:
            self.last_imu_ns = k
        stale_periods = math.inf if self.last_imu_ns is None else (k - self.last_imu_ns) * 1e-9 / self.period
        if self.last_imu_ns is not None and k < self.last_imu_ns:
            stale_periods = 0.0                      # reset: time went back
            self.last_imu_ns = k
        if stale_periods > self.p["imu_timeout_periods"]:
            self.stats.set_fault("imu", "no IMU data for "
                                 + ("ever" if math.isinf(stale_periods) else f"{stale_periods:.0f} periods")
                                 + ": state reports watchdog")
        else:
            self.stats.set_fault("imu", None)
        if imu is not None:
            q = imu.orientation
            quat = (q.x, q.y, q.z, q.w)
            w = imu.angular_velocity
            gyro = (w.x, w.y, w.z)
        else:
            quat, gyro = (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0)
        hoofs = tick.companions.get("hoofs")
        # the reset marker travels with the hoof switches (HoofContacts.reset_stamp)
        reset_ns = stamp_ns(hoofs.reset_stamp) if hoofs is not None else None
        if self.est.reanchor_due(k, reset_ns):
            self.get_logger().info(f"hw_sim/reset: odom re-anchored at t = {k * 1e-9:.3f} s")
        s = self.est.update(k, quat, gyro, joints, list(hoofs.contact) if hoofs is not None else None,
                            reset_ns=reset_ns)
        stamp = ns_to_stamp(k)
        mode = self._mode()
        m = BallbotState()
        m.header.stamp = stamp
        m.header.frame_id = "odom"
        for name in ("x", "y", "vx", "vy", "roll", "pitch", "roll_rate", "pitch_rate", "yaw",
                     "yaw_rate", "theta_x", "theta_y", "theta_x_rate", "theta_y_rate"):
            setattr(m, name, float(getattr(s, name)))
        m.leg_position = [float(v) for v in s.leg_position]
        m.hoof_contact = [bool(v) for v in s.hoof_contact]
        m.arm_position = [float(v) for v in s.arm_position]
        m.arm_velocity = [float(v) for v in s.arm_velocity]
        m.mode = mode
        if self.est.anchor_reset_ns is not None:
            m.odom_reset_stamp = ns_to_stamp(self.est.anchor_reset_ns)
        self.pub_state.publish(m)
        o = self._odometry(stamp, s) if has_audience(self.pub_odom) else None
        if o is not None:
            self.pub_odom.publish(o)
        self.cache.store(k, m, o)
        self.stats.tick(k, time.perf_counter() - t0)


    @staticmethod
    def _odometry(stamp, s) -> Odometry:
        """``odom`` -> ``base_link`` (REP-105): pose in odom, twist in the child frame."""
        o = Odometry()
        o.header.stamp = stamp
        o.header.frame_id = "odom"
        o.child_frame_id = "base_link"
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
