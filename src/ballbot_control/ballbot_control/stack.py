"""The control stack as one closed-loop diagram (thesis Fig. 4.1), ROS-free.

``ControlStack.step(sensors) -> Commands`` runs one control period through the same
parts the ROS nodes run (``parts``), wired as the node graph wires them::

    sensors ──> estimator ──state──┬──> balance ──> ball currents
                  ^                ├──> outer loop ──lean command──> (held one period) ─┐
                  │                ├──> yaw ──> yaw torque                              │
                  │                ├──> legs ──> leg speeds, mode ──(held one period)───┤
                  │                └──> arms ──> arm torques                            │
                  └── mode ──────────────────────────────────────────────────────────────┘

Its state is explicit: each part's, plus the two signals that cross a period:

* ``angle_command``: the outer loop's lean command of the previous tick, which the
  balance controller tracks (``balance_controller.outer_loop_lag``; without the lag,
  as with the arms model, the outer loop runs first and the balance controller tracks
  the command of the same tick);
* ``mode``: the leg controller's mode after the previous tick (or after a request),
  which the estimator puts in the state the controllers act on.

Users' inputs are methods (``request_mode``, ``set_cmd_vel``, ``follow``,
``set_heading``, ``set_arm_trajectory``) and act from the next step. A node graph whose
messages are delivered in order within each period computes exactly this.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .balance import AngleCommand
from .estimator import EstimatedState
from .outer_loop import Reference
from .parts import (ArmPart, ArmTrajectory, BalancePart, EstimatorPart, LegPart, OuterPart,
                    Sensors, YawPart)

__all__ = ["ControlStack", "Commands", "NODES"]

#: the controller nodes of the stack, in the order a period runs them
NODES = ("state_estimator", "balance_controller", "outer_loop", "yaw_controller",
         "leg_controller", "arm_controller")


@dataclass
class Commands:
    """The actuators' commands for one control period (what hw_sim receives)."""
    stamp_ns: int
    currents: np.ndarray                # (4,) A: x+, x-, y+, y- rollers
    yaw_torque: float                   # N m
    leg_speeds: np.ndarray              # (3,) m/s, positive extends
    arm_torques: np.ndarray | None      # (4,) N m (arms model), else None
    state: EstimatedState = field(repr=False, default=None)    # what they were computed from
    angle_command: AngleCommand = field(repr=False, default=None)


class ControlStack:
    def __init__(self, estimator: EstimatorPart, balance: BalancePart, outer: OuterPart,
                 yaw: YawPart, legs: LegPart, arms: ArmPart | None = None):
        self.estimator, self.balance, self.outer = estimator, balance, outer
        self.yaw, self.legs, self.arms = yaw, legs, arms
        self.angle_command: AngleCommand | None = None      # the outer loop's, last tick
        self.angle_command_ns: int | None = None
        self.mode = legs.mode
        self.events: list[tuple[str, str]] = []             # (node, text) of the last step

    @classmethod
    def load(cls, model: str = "ballbot_3d", control_rate: float = 200.0,
             overrides: Mapping[str, Mapping[str, Any]] | None = None) -> "ControlStack":
        """Every part from its node's YAML, for ``model`` at ``control_rate`` Hz, with
        per-node ``overrides`` ({node: {parameter: value}}); the arm controller joins
        with the arms model."""
        overrides = {node: dict(v) for node, v in (overrides or {}).items()}
        unknown = sorted(set(overrides) - set(NODES))
        if unknown:
            raise KeyError(f"not control-stack nodes: {unknown}; known: {list(NODES)}")

        def cfg(node):
            return {"model": model, "control_rate": float(control_rate), **overrides.get(node, {})}
        arms = ArmPart.load(cfg("arm_controller")) if model == "ballbot_3d_arms" else None
        return cls(EstimatorPart.load(cfg("state_estimator")), BalancePart.load(cfg("balance_controller")),
                   OuterPart.load(cfg("outer_loop")), YawPart.load(cfg("yaw_controller")),
                   LegPart.load(cfg("leg_controller")), arms)

    @property
    def parts(self) -> dict:
        out = {"state_estimator": self.estimator, "balance_controller": self.balance,
               "outer_loop": self.outer, "yaw_controller": self.yaw,
               "leg_controller": self.legs}
        if self.arms is not None:
            out["arm_controller"] = self.arms
        return out

    # -- users' inputs -------------------------------------------------------------------
    def request_mode(self, mode: str) -> tuple[bool, str]:
        ok, message = self.legs.request(mode)
        self.mode = self.legs.mode
        return ok, message

    def set_cmd_vel(self, vx: float, vy: float, wz: float = 0.0) -> tuple[bool, str]:
        """cmd_vel (geometry_msgs/Twist linear.x, linear.y m/s, angular.z rad/s) as the
        leg controller, the outer loop and the yaw controller each take it: (taken, why
        not). The frame of (vx, vy) is the mode's (velocity: odom; teleop: heading)."""
        if not all(math.isfinite(v) for v in (vx, vy, wz)):
            self.outer.set_cmd_vel(vx, vy)
            self.yaw.set_yaw_rate(wz)
            return False, "non-finite cmd_vel ignored"
        taken, why = self.legs.cmd_vel()
        self.outer.set_cmd_vel(vx, vy)
        self.yaw.set_yaw_rate(wz)
        return taken, why

    def follow(self, reference: Reference, start_ns: int = 0,
               arms: ArmTrajectory | None = None) -> None:
        self.outer.set_reference(reference, start_ns, arms)

    def set_heading(self, heading: float) -> bool:
        return self.yaw.set_heading(heading)

    def set_arm_trajectory(self, trajectory: ArmTrajectory) -> None:
        if self.arms is None:
            raise ValueError("this control stack has no arm controller (model without arms)")
        self.arms.set_trajectory(trajectory)

    # -- the period ----------------------------------------------------------------------
    def step(self, sensors: Sensors) -> Commands:
        state = self.estimator.step(sensors, self.mode)
        if self.balance.lag_ns:
            command, stamp = self.angle_command, self.angle_command_ns
            currents = self.balance.step(state, command, stamp)
            lean = self.outer.step(state)
        else:
            lean = self.outer.step(state)
            currents = self.balance.step(state, lean, state.stamp_ns)
        self.angle_command, self.angle_command_ns = lean, state.stamp_ns
        torque = self.yaw.step(state)
        legs = self.legs.step(state, sensors.hw_status)
        self.mode = self.legs.mode
        arm_torques = None
        if self.arms is not None:
            if self.outer.arm_reference is not None:
                self.arms.set_trajectory(self.outer.arm_reference)
            arm_torques = self.arms.step(state)
        self.events = [(name, e) for name, part in self.parts.items() for e in part.events]
        return Commands(state.stamp_ns, currents, torque, legs, arm_torques, state, lean)
