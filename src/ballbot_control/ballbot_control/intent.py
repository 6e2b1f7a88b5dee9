"""Human-intent detection while keeping station (thesis 3.6.3), ROS-free.

A soft push displaces the robot a little and station keeping brings it back to the same
point. A hard push is read as the intent to move the robot: once the ball speed exceeds
``speed_threshold`` the outer loop stops resisting (stopping controller: velocity
control to zero) and, when the ball has stayed slower than ``settle_speed`` for
``settle_time``, keeps station at the new point.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["IntentDetector"]


class IntentDetector:
    def __init__(self, speed_threshold: float, settle_speed: float = 0.02,
                 settle_time: float = 0.5, enabled: bool = True):
        if speed_threshold <= 0 or settle_speed <= 0 or settle_time < 0:
            raise ValueError("intent thresholds must be positive")
        self.speed_threshold = float(speed_threshold)
        self.settle_speed = float(settle_speed)
        self.settle_time = float(settle_time)
        self.enabled = bool(enabled)
        self._slow_since: float | None = None
        self.pushes = 0

    def push_detected(self, v) -> bool:
        """True (once per push) when the ball speed says the robot is being moved."""
        if not self.enabled:
            return False
        if math.hypot(v[0], v[1]) > self.speed_threshold:
            self.pushes += 1
            self._slow_since = None
            return True
        return False

    def settled(self, t: float, v) -> bool:
        """True once the ball has been slow for ``settle_time``."""
        if math.hypot(v[0], v[1]) >= self.settle_speed:
            self._slow_since = None
            return False
        if self._slow_since is None:
            self._slow_since = t
        return t - self._slow_since >= self.settle_time
