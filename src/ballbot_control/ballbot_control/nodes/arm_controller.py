"""arm_controller: computed torque (arms model) + PID per joint, tracking ``arm_trajectory``.

Computes on ``ballbot_state`` k through ``parts.ArmPart`` and stamps ``arm_cmd`` k.
Holds the arm positions of its first state until a ``trajectory_msgs/JointTrajectory``
arrives (header stamp zero: start on receipt; else at that time); holds the last point
after the end. In the safe modes (fallen, watchdog) the torques are zero.
"""
from __future__ import annotations

import time

import numpy as np
from ballbot_msgs.msg import ArmCommand, BallbotState
from trajectory_msgs.msg import JointTrajectory

from ..arms import ARM_JOINTS
from ..parts import ArmPart, ArmTrajectory
from ballbot_common import qos
from .common import CONTROL_RATE, ControllerNode, non_negative, positive, run, stamp_ns, state_from_msg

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
VALIDATORS = {"control_rate": CONTROL_RATE, "max_torque": positive, "diagnostics_period": positive,
              **{k: non_negative for k in ("kp", "ki", "kd", "integral_limit")},
              "model": lambda v: True if v == "ballbot_3d_arms" else "must be ballbot_3d_arms"}


def trajectory_from_msg(msg: JointTrajectory) -> ArmTrajectory:
    times = np.array([pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 for pt in msg.points])
    pos = np.array([list(pt.positions) for pt in msg.points], dtype=float)
    vel = [v for pt in msg.points for v in pt.velocities]
    vel = np.array(vel, dtype=float).reshape(pos.shape) if len(vel) == pos.size and vel else None
    return ArmTrajectory(list(msg.joint_names), times, pos, vel, stamp_ns(msg.header.stamp))


class ArmControllerNode(ControllerNode):
    def __init__(self, **kwargs):
        super().__init__("arm_controller", DESCRIPTIONS, VALIDATORS, **kwargs)
        self.part = self.arms = ArmPart.from_values(self.p)
        self.pub = self.create_publisher(ArmCommand, "arm_cmd", qos.CONTROL)
        self.create_subscription(JointTrajectory, "arm_trajectory", self._on_traj, 10)
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, qos.CONTROL)

    def extra_diagnostics(self) -> dict:
        return {**{f"error_{n}_deg": float(np.degrees(e)) for n, e in zip(ARM_JOINTS, self.arms.last_error)},
                "tracking": self.arms.sampler is not None}

    def _on_traj(self, msg: JointTrajectory):
        try:
            self.arms.set_trajectory(trajectory_from_msg(msg))
        except ValueError as exc:
            self.arms.fault("arm_trajectory", f"rejected: {exc}")

    def _on_state(self, st: BallbotState):
        started = time.perf_counter()
        state = state_from_msg(st)
        tau = self.arms.step(state)
        m = ArmCommand()
        m.header.stamp = st.header.stamp
        m.joint_names = list(ARM_JOINTS)
        m.effort = [float(v) for v in tau]
        self.pub.publish(m)
        self.tick_done(state.stamp_ns, started)


def main(args=None):
    run(ArmControllerNode, args)


if __name__ == "__main__":
    main()
