"""A planned motion as the outer loop tracks it: sampled arrays (ROS-free).

``ReferenceArrays`` holds what a ballbot_msgs/ReferenceTrajectory carries, sample by
sample: the ball position, velocity and acceleration (m, m/s, m/s^2, x and y in the
trajectory's frame) and the planned shape: body lean [roll phi_x, pitch phi_y] (rad)
with its rates and accelerations, arm angles [left_1, left_2, right_1, right_2] (rad)
and rates. ``from_plan`` reads a ``ShapePlan`` (any model: a planar model leans in the
x-z plane, its lean is the pitch); ``join`` puts plans one after the other in time.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["ReferenceArrays", "BODY_INDEX", "ARM_NAMES"]

#: shape variable -> index in body_angles ([roll, pitch]); planar models lean in pitch
BODY_INDEX = {"phi_x": 0, "phi_y": 1, "phi": 1}
ARM_NAMES = ("arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2")


@dataclass
class ReferenceArrays:
    t: np.ndarray               # (N,) s from the start
    position: np.ndarray        # (N, 2) m
    velocity: np.ndarray        # (N, 2) m/s
    acceleration: np.ndarray    # (N, 2) m/s^2
    body_angles: np.ndarray     # (N, 2) rad [roll, pitch]
    body_rates: np.ndarray      # (N, 2) rad/s
    body_accels: np.ndarray     # (N, 2) rad/s^2
    arm_angles: np.ndarray      # (N, 4) rad
    arm_rates: np.ndarray       # (N, 4) rad/s
    has_arms: bool = False

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @classmethod
    def from_plan(cls, plan, desired=None) -> "ReferenceArrays":
        """The arrays of a ``ShapePlan``: its predicted ball motion and planned shape,
        or with ``desired`` (the plan's desired trajectory) the desired ball motion and
        the planned shape."""
        N, nx = plan.position.shape
        motion = (plan.position, plan.velocity, plan.acceleration) if desired is None else \
            tuple(np.asarray(desired.evaluate(plan.t, k)).reshape(N, nx) for k in range(3))

        def xy(a):
            out = np.zeros((N, 2))
            out[:, :nx] = a
            return out

        body = [np.zeros((N, 2)) for _ in range(3)]
        arms = [np.zeros((N, 4)) for _ in range(2)]
        has_arms = False
        for k, name in enumerate(plan.shape_names):
            if name in BODY_INDEX:
                j = BODY_INDEX[name]
                for out, src in zip(body, (plan.qs, plan.qsd, plan.qsdd)):
                    out[:, j] = src[:, k]
            elif name in ARM_NAMES:
                j, has_arms = ARM_NAMES.index(name), True
                for out, src in zip(arms, (plan.qs, plan.qsd)):
                    out[:, j] = src[:, k]
        return cls(np.asarray(plan.t, float).copy(), *(xy(a) for a in motion), *body, *arms,
                   has_arms)

    @classmethod
    def join(cls, parts: Sequence["ReferenceArrays"]) -> "ReferenceArrays":
        """``parts`` one after the other: each starts in time where the previous one
        ends (the junction sample once, the later part's)."""
        if not parts:
            raise ValueError("nothing to join")
        fields = ("position", "velocity", "acceleration", "body_angles", "body_rates",
                  "body_accels", "arm_angles", "arm_rates")
        t, out, offset = [], {f: [] for f in fields}, 0.0
        for i, p in enumerate(parts):
            last = len(p.t) if i == len(parts) - 1 else len(p.t) - 1
            t.append(p.t[:last] + offset)
            for f in fields:
                out[f].append(getattr(p, f)[:last])
            offset += p.duration
        return cls(np.concatenate(t), *(np.concatenate(out[f]) for f in fields),
                   any(p.has_arms for p in parts))
