"""PID with anti-windup, saturation helpers and a discrete first-order low-pass (ROS-free).

All controllers here are sampled at a fixed period ``dt`` (the control period); the
caller passes ``dt`` every step so the same object works at 200 and 500 Hz.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["clamp", "saturate_norm", "rate_limit", "wrap_angle", "PID", "LowPass"]


def clamp(value: float, limit: float) -> float:
    """``value`` limited to [-limit, limit] (limit >= 0; inf means no limit)."""
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


def saturate_norm(vec, limit: float) -> np.ndarray:
    """``vec`` scaled down (direction kept) so that its Euclidean norm is at most ``limit``."""
    v = np.asarray(vec, dtype=float)
    n = math.hypot(*v) if v.shape == (2,) else float(np.linalg.norm(v))
    if n > limit > 0.0:
        return v * (limit / n)
    if limit <= 0.0:
        return np.zeros_like(v)
    return v.copy()


def rate_limit(previous: float, target: float, max_rate: float, dt: float) -> float:
    """Move from ``previous`` toward ``target`` by at most ``max_rate * dt``."""
    step = max_rate * dt
    return previous + clamp(target - previous, step)


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


@dataclass
class PID:
    """u = kp e + ki int(e) + kd de/dt (or kd * a measured rate), output-saturated.

    Anti-windup by conditional integration: the integral does not grow while the output
    is saturated in the direction of the error, and it is always clamped to
    ``integral_limit`` (in output units, i.e. |ki * integral| <= integral_limit).
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    output_limit: float = math.inf
    integral_limit: float = math.inf
    integral: float = field(default=0.0, init=False)
    _prev_error: float | None = field(default=None, init=False, repr=False)

    def reset(self, integral: float = 0.0) -> None:
        self.integral = integral
        self._prev_error = None

    def step(self, error: float, dt: float, error_rate: float | None = None) -> float:
        """One sample: ``error_rate`` (if given) replaces the finite difference of e."""
        if error_rate is None:
            error_rate = 0.0 if self._prev_error is None else (error - self._prev_error) / dt
        self._prev_error = error
        p_d = self.kp * error + self.kd * error_rate
        candidate = self.integral + error * dt
        if self.ki != 0.0:
            lim = self.integral_limit / abs(self.ki)
            candidate = clamp(candidate, lim)
        u_try = p_d + self.ki * candidate
        if abs(u_try) > self.output_limit and (u_try * error) > 0.0:
            pass  # saturated and the error would wind the integral further: hold it
        else:
            self.integral = candidate
        return clamp(p_d + self.ki * self.integral, self.output_limit)


@dataclass
class LowPass:
    """First-order low-pass y += a (x - y), a = dt / (tau + dt); tau = 0 passes through."""

    tau: float
    y: float | None = None

    def step(self, x: float, dt: float) -> float:
        if self.y is None or self.tau <= 0.0:
            self.y = x
        else:
            self.y += dt / (self.tau + dt) * (x - self.y)
        return self.y

    def reset(self) -> None:
        self.y = None
