"""Dynamic obstacles for scenarios: circles and boxes moving at constant velocity. ROS-free.

They are seen by the laser only (no physical contact with the robot). Positions are
given at the simulation time of the request and extrapolated linearly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Obstacle", "ObstacleSet", "CIRCLE", "BOX"]

CIRCLE = 0
BOX = 1


@dataclass(frozen=True)
class Obstacle:
    id: str
    shape: int            # CIRCLE or BOX
    x: float              # m, map frame, at time t0
    y: float
    yaw: float = 0.0      # rad (boxes)
    radius: float = 0.0   # m (circles)
    size_x: float = 0.0   # m (boxes)
    size_y: float = 0.0
    vx: float = 0.0       # m/s
    vy: float = 0.0
    t0: float = 0.0       # s, simulation time of x, y

    def validate(self) -> None:
        """Raise ValueError naming the obstacle and the problem."""
        name = f"obstacle {self.id!r}"
        values = dict(x=self.x, y=self.y, yaw=self.yaw, radius=self.radius,
                      size_x=self.size_x, size_y=self.size_y, vx=self.vx, vy=self.vy)
        for key, value in values.items():
            if not math.isfinite(value):
                raise ValueError(f"{name}: {key} must be finite, got {value!r}")
        if self.shape == CIRCLE:
            if self.radius <= 0.0:
                raise ValueError(f"{name}: a circle needs radius > 0, got {self.radius}")
        elif self.shape == BOX:
            if self.size_x <= 0.0 or self.size_y <= 0.0:
                raise ValueError(f"{name}: a box needs size_x, size_y > 0, got "
                                 f"{self.size_x}, {self.size_y}")
        else:
            raise ValueError(f"{name}: shape must be 0 (circle) or 1 (box), got {self.shape}")

    def position(self, t: float) -> tuple[float, float]:
        dt = t - self.t0
        return self.x + self.vx * dt, self.y + self.vy * dt


class ObstacleSet:
    """The current dynamic obstacles; ``replace`` validates all before changing any."""

    def __init__(self):
        self.obstacles: list[Obstacle] = []

    def replace(self, obstacles: list[Obstacle]) -> None:
        ids = [o.id for o in obstacles]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"duplicate obstacle ids: {duplicates}")
        for o in obstacles:
            o.validate()
        self.obstacles = list(obstacles)

    def circles(self, t: float) -> np.ndarray:
        """(C, 3): x, y, radius of the circles at time t."""
        rows = [(*o.position(t), o.radius) for o in self.obstacles if o.shape == CIRCLE]
        return np.array(rows, float).reshape(-1, 3)

    def boxes(self, t: float) -> list[tuple[float, float, float, float, float]]:
        """(cx, cy, yaw, size_x, size_y) of the boxes at time t."""
        return [(*o.position(t), o.yaw, o.size_x, o.size_y)
                for o in self.obstacles if o.shape == BOX]

    def __len__(self) -> int:
        return len(self.obstacles)
