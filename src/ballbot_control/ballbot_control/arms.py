"""Arm controller core: trajectory sampling and computed torque + PID per joint (ROS-free).

The arms model (``ballbot_3d_arms``, q = [theta_x, theta_y, arm_left_1, arm_left_2,
arm_right_1, arm_right_2, phi_x, phi_y]) gives, at the measured q and qd,

    tau = M_aa(q) qdd_d + M_ab(q) qdd_other + bias_a(q, qd) + PID(e)

with the arm rows ``a``; the other coordinates' accelerations are not measured and are
taken as zero (the body is balanced near rest). PID per joint on e = q_d - q (the rate
term on the measured rate error), saturated to ``max_torque``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pid import clamp

__all__ = ["ARM_JOINTS", "JointTrajectorySampler", "ArmController"]

ARM_JOINTS = ("arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2")


class JointTrajectorySampler:
    """Piecewise cubic Hermite interpolation of a JointTrajectory for the four arm joints.

    ``times`` (N,) s from the start, ``positions`` (N, k) for ``names`` (subset of
    ARM_JOINTS); missing velocities are estimated (zero at the ends, central differences
    inside). ``start`` (4,) the current arm positions: if the first point is later than
    0, the motion starts there. Joints not named hold ``start``.
    """

    def __init__(self, names, times, positions, velocities=None, start=None):
        names = list(names)
        for n in names:
            if n not in ARM_JOINTS:
                raise ValueError(f"unknown arm joint {n!r}; expected {list(ARM_JOINTS)}")
        if len(set(names)) != len(names):
            raise ValueError("duplicate joint names in the arm trajectory")
        t = np.asarray(times, dtype=float)
        P = np.asarray(positions, dtype=float).reshape(len(t), len(names))
        if len(t) == 0:
            raise ValueError("arm trajectory without points")
        if np.any(np.diff(t) <= 0) or t[0] < 0:
            raise ValueError("arm trajectory times must be >= 0 and increasing")
        if not np.all(np.isfinite(P)):
            raise ValueError("arm trajectory positions not finite")
        start = np.zeros(4) if start is None else np.asarray(start, dtype=float)
        self.idx = [ARM_JOINTS.index(n) for n in names]
        full = np.tile(start, (len(t), 1))
        full[:, self.idx] = P
        V = None
        if velocities is not None and len(velocities) == len(t) * len(names) and len(names):
            V = np.zeros_like(full)
            V[:, self.idx] = np.asarray(velocities, dtype=float).reshape(len(t), len(names))
        if t[0] > 0:
            t = np.concatenate([[0.0], t])
            full = np.vstack([start, full])
            if V is not None:
                V = np.vstack([np.zeros(4), V])
        if V is None:
            V = np.zeros_like(full)
            if len(t) > 2:
                V[1:-1] = (full[2:] - full[:-2]) / (t[2:] - t[:-2])[:, None]
        self.t, self.P, self.V = t, full, V

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def sample(self, tau: float):
        """(q, qd, qdd) (4,) each at time ``tau`` from the start (held after the end)."""
        t, P, V = self.t, self.P, self.V
        if tau <= t[0] or len(t) == 1:
            return P[0].copy(), np.zeros(4), np.zeros(4)
        if tau >= t[-1]:
            return P[-1].copy(), np.zeros(4), np.zeros(4)
        k = int(np.searchsorted(t, tau) - 1)
        h = t[k + 1] - t[k]
        s = (tau - t[k]) / h
        p0, p1, m0, m1 = P[k], P[k + 1], V[k] * h, V[k + 1] * h
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        a00, a10, a01, a11 = 12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2
        q = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
        qd = (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) / h
        qdd = (a00 * p0 + a10 * m0 + a01 * p1 + a11 * m1) / h**2
        return q, qd, qdd


@dataclass
class ArmGains:
    """Per-joint gains (arm_controller.yaml)."""
    kp: float                  # N m/rad
    ki: float                  # N m/(rad s)
    kd: float                  # N m s/rad
    max_torque: float          # N m
    integral_limit: float      # N m
    feedforward: bool          # computed-torque feedforward


class ArmController:
    def __init__(self, model, gains: ArmGains):
        names = list(model.q_names)
        self.model = model
        self.arm_idx = [names.index(n) for n in ARM_JOINTS]
        self.g = gains
        self.integral = np.zeros(4)

    def reset(self):
        self.integral = np.zeros(4)

    def feedforward(self, q_full, qd_full, qdd_arm) -> np.ndarray:
        M = self.model.mass_matrix(q_full)
        bias = self.model.bias(q_full, qd_full)
        a = self.arm_idx
        return M[np.ix_(a, a)] @ np.asarray(qdd_arm, dtype=float) + bias[a]

    def step(self, q_full, qd_full, q_d, qd_d, qdd_d, dt: float) -> np.ndarray:
        q_full = np.asarray(q_full, dtype=float)
        qd_full = np.asarray(qd_full, dtype=float)
        q = q_full[self.arm_idx]
        qd = qd_full[self.arm_idx]
        e = np.asarray(q_d) - q
        ed = np.asarray(qd_d) - qd
        g = self.g
        ff = self.feedforward(q_full, qd_full, qdd_d) if g.feedforward else np.zeros(4)
        fb = g.kp * e + g.kd * ed
        tau = ff + fb + g.ki * self.integral
        lim = g.integral_limit / max(g.ki, 1e-9)
        for i in range(4):
            if abs(tau[i]) < g.max_torque or tau[i] * e[i] < 0:
                self.integral[i] = clamp(self.integral[i] + e[i] * dt, lim)
        tau = ff + fb + g.ki * self.integral
        return np.clip(tau, -g.max_torque, g.max_torque)
