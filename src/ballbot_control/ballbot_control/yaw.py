"""Yaw controller core (thesis 3.5), ROS-free.

Outer loop: PD on the yaw angle and rate giving a saturated rate command,
``r_d = sat(r_ff + kp_angle (psi_d - psi) - kd_angle (psi' - r_ff), max_rate)`` with the
desired heading's rate ``r_ff`` as feedforward (teleoperation; 0 for a fixed heading); inner loop: PI on the
yaw rate giving the yaw-drive torque, ``tau = sat(kp_rate (r_d - psi') + ki_rate int, max_torque)``.
Angles are continuous (not wrapped): a heading command of psi + 2 pi is a full turn.
Gains follow from the body's yaw inertia and the two loop bandwidths (``from_bandwidths``).
"""
from __future__ import annotations

from dataclasses import dataclass

from .pid import PID, clamp

__all__ = ["YawGains", "YawController"]


@dataclass(frozen=True)
class YawGains:
    kp_angle: float      # 1/s
    kd_angle: float      # dimensionless
    kp_rate: float       # N m s/rad
    ki_rate: float       # N m/rad
    max_rate: float      # rad/s
    max_torque: float    # N m

    @classmethod
    def from_bandwidths(cls, inertia: float, rate_bandwidth: float, angle_bandwidth: float,
                        kd_angle: float, max_rate: float, max_torque: float) -> "YawGains":
        """Inner PI: crossover ``rate_bandwidth`` on J psi'' = tau, integral corner at a
        quarter of it; outer P: ``angle_bandwidth`` (rad/s) on the rate-controlled yaw."""
        kp_rate = inertia * rate_bandwidth
        return cls(angle_bandwidth * (1.0 + kd_angle), kd_angle, kp_rate,
                   kp_rate * rate_bandwidth / 4.0, max_rate, max_torque)


class YawController:
    def __init__(self, gains: YawGains):
        self.g = gains
        self.rate_pid = PID(gains.kp_rate, gains.ki_rate, 0.0, gains.max_torque,
                            0.5 * gains.max_torque)
        self.rate_cmd = 0.0

    def reset(self) -> None:
        self.rate_pid.reset()
        self.rate_cmd = 0.0

    def step(self, yaw: float, yaw_rate: float, yaw_desired: float, dt: float,
             rate_ff: float = 0.0) -> float:
        g = self.g
        self.rate_cmd = clamp(rate_ff + g.kp_angle * (yaw_desired - yaw)
                              - g.kd_angle * (yaw_rate - rate_ff), g.max_rate)
        return self.rate_pid.step(self.rate_cmd - yaw_rate, dt, error_rate=0.0)
