"""arm_controller: computed torque (arms model) + PID per joint, tracking ``arm_trajectory``.

Computes on ``ballbot_state`` of tick k and stamps ``arm_cmd`` k (a repeated
``ballbot_state`` of the last tick re-publishes that command without a step). Holds the arm
positions of its first state until a ``trajectory_msgs/JointTrajectory`` arrives
(header stamp zero: start on receipt; else at that time); holds the last point after
the end. Not balancing (rest, fallen, watchdog): the arms hold where they are.
"""
from __future__ import annotations

import time

import numpy as np
from ballbot_msgs.msg import ArmCommand, BallbotState
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from ballbot_dynamics import load_model

from ..arms import ARM_JOINTS, ArmController, ArmGains, JointTrajectorySampler
from ..loopstats import LoopStats
from ..sync import OutputCache
from .common import (count_publications, node_options, CONTROL_QOS, Diagnostics, declare, non_negative,
                     positive, run, stamp_ns)

DESCRIPTIONS = {
    "control_rate": "Hz, control rate",
    "model": "ballbot_dynamics arms model for the computed-torque feedforward",
    "kp": "N m/rad, PID proportional gain per joint",
    "ki": "N m/(rad s), PID integral gain per joint",
    "kd": "N m s/rad, PID derivative gain per joint (on the rate error)",
    "max_torque": "N m, joint torque limit",
    "integral_limit": "N m, largest integral torque per joint",
    "feedforward": "use the computed-torque feedforward M_aa qdd_d + bias_a",
    "diagnostics_period": "wall s between diagnostics messages",
}


class ArmControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("arm_controller", **node_options(kwargs))
        count_publications(self)  # before any publisher: counts every publish()
        p = declare(self, DESCRIPTIONS, {
            **{k: positive for k in ("control_rate", "max_torque", "diagnostics_period")},
            **{k: non_negative for k in ("kp", "ki", "kd", "integral_limit")},
            "model": lambda v: True if v == "ballbot_3d_arms" else "must be ballbot_3d_arms"})
        self.p = p
        self.period = 1.0 / p["control_rate"]
        model = load_model(p["model"])
        self.names = list(model.q_names)
        self.ctrl = ArmController(model, ArmGains(p["kp"], p["ki"], p["kd"], p["max_torque"],
                                                  p["integral_limit"], p["feedforward"]))
        self.stats = LoopStats(self.period)
        self.sampler: JointTrajectorySampler | None = None
        self.t0 = 0.0
        self.pending: JointTrajectory | None = None
        self.hold: np.ndarray | None = None
        self.last_err = np.zeros(4)
        self.last_t = -1.0
        self.cache = OutputCache()
        self.pub = self.create_publisher(ArmCommand, "arm_cmd", CONTROL_QOS)
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, CONTROL_QOS)
        self.create_subscription(JointTrajectory, "arm_trajectory", self._on_traj, 10)
        self.diag = Diagnostics(self, self.stats, p["diagnostics_period"], lambda: {
            **{f"error_{n}_deg": float(np.degrees(e)) for n, e in zip(ARM_JOINTS, self.last_err)},
            "tracking": self.sampler is not None})

    def _on_traj(self, msg: JointTrajectory):
        self.pending = msg

    def _state_vectors(self, st: BallbotState):
        values = {"theta_x": (st.theta_x, st.theta_x_rate), "theta_y": (st.theta_y, st.theta_y_rate),
                  "phi_x": (st.roll, st.roll_rate), "phi_y": (st.pitch, st.pitch_rate)}
        for i, n in enumerate(ARM_JOINTS):
            values[n] = (st.arm_position[i], st.arm_velocity[i])
        q = np.array([values[n][0] for n in self.names])
        qd = np.array([values[n][1] for n in self.names])
        return q, qd

    def _on_state(self, st: BallbotState):
        # the last tick again (hw_sim's tick-0 re-sends): the same answer, not a new step
        if self.cache.replay(stamp_ns(st.header.stamp), self.pub.publish):
            return
        t0 = time.perf_counter()
        k = stamp_ns(st.header.stamp)
        t = k * 1e-9
        arm = np.array(st.arm_position, dtype=float)
        if t < self.last_t:
            self.sampler, self.hold = None, None
        self.last_t = t
        if self.hold is None:
            self.hold = arm.copy()
        if self.pending is not None:
            msg, self.pending = self.pending, None
            try:
                times = [pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 for pt in msg.points]
                pos = [list(pt.positions) for pt in msg.points]
                vel = [v for pt in msg.points for v in pt.velocities]
                start = self.sampler.sample(t - self.t0)[0] if self.sampler else self.hold
                self.sampler = JointTrajectorySampler(msg.joint_names, times, pos,
                                                      vel if vel else None, start)
                start_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                self.t0 = start_ns * 1e-9 if start_ns else t
                self.diag.warnings.pop("arm_trajectory", None)
            except (ValueError, IndexError) as exc:
                self.diag.warnings["arm_trajectory"] = f"rejected: {exc}"
        if self.sampler is not None:
            q_d, qd_d, qdd_d = self.sampler.sample(t - self.t0)
        else:
            q_d, qd_d, qdd_d = self.hold, np.zeros(4), np.zeros(4)
        q, qd = self._state_vectors(st)
        if st.mode in ("fallen", "watchdog"):
            tau = np.zeros(4)
            self.ctrl.reset()
        else:
            tau = self.ctrl.step(q, qd, q_d, qd_d, qdd_d, self.period)
        self.last_err = q_d - arm
        m = ArmCommand()
        m.header.stamp = st.header.stamp
        m.joint_names = list(ARM_JOINTS)
        m.effort = [float(v) for v in tau]
        self.pub.publish(m)
        self.cache.store(k, m)
        self.stats.tick(k, time.perf_counter() - t0)


def main(args=None):
    run(ArmControllerNode, args)


if __name__ == "__main__":
    main()
