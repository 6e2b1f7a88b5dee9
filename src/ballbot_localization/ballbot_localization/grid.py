"""An occupancy grid as nav_msgs/OccupancyGrid carries it (ROS-free).

``data`` is (height, width) int8, row-major with cell (0, 0) at ``origin`` (the map-frame
pose (x, y, yaw) of that cell's outer corner), values -1 (unknown) or 0..100 (occupancy
probability in percent). A cell is occupied at or above ``occupied_threshold``, free at
or below ``free_threshold``, unknown otherwise (Nav2's map server writes 100, 0, -1).
Malformed grids raise ``GridError`` naming the problem.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["GridError", "Grid"]


class GridError(ValueError):
    """The occupancy grid is malformed or cannot be used; the text says why."""


@dataclass(frozen=True)
class Grid:
    data: np.ndarray                     # (height, width) int8
    resolution: float                    # m per cell
    origin: tuple[float, float, float]   # map-frame pose of cell (0, 0)'s corner
    occupied_threshold: int = 65
    free_threshold: int = 25

    def __post_init__(self):
        data = np.asarray(self.data)
        if data.ndim != 2 or data.size == 0:
            raise GridError(f"occupancy grid must be a non-empty 2-D array, got shape {data.shape}")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise GridError(f"occupancy grid resolution must be > 0, got {self.resolution!r}")
        if len(self.origin) != 3 or not all(math.isfinite(v) for v in self.origin):
            raise GridError(f"occupancy grid origin must be three finite numbers, got {self.origin!r}")
        bad = (data < -1) | (data > 100)
        if np.any(bad):
            raise GridError(f"occupancy grid has {int(bad.sum())} cells outside -1..100")
        if not 0 <= self.free_threshold < self.occupied_threshold <= 100:
            raise GridError("need 0 <= free_threshold < occupied_threshold <= 100")
        object.__setattr__(self, "data", data.astype(np.int8))
        object.__setattr__(self, "origin", tuple(float(v) for v in self.origin))

    @classmethod
    def from_message(cls, width: int, height: int, resolution: float, origin, data,
                     **thresholds) -> "Grid":
        """From OccupancyGrid fields: ``origin`` (x, y, yaw), ``data`` the flat list."""
        flat = np.asarray(data, dtype=np.int16)
        if width <= 0 or height <= 0 or flat.size != width * height:
            raise GridError(f"occupancy grid of {width} x {height} cells has {flat.size} values")
        return cls(flat.reshape(height, width), float(resolution), tuple(origin), **thresholds)

    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        return int(self.data.shape[1])

    @property
    def occupied(self) -> np.ndarray:
        return self.data >= self.occupied_threshold

    @property
    def free(self) -> np.ndarray:
        return (self.data >= 0) & (self.data <= self.free_threshold)

    def world_to_cell(self, x, y):
        """Float cell coordinates (col, row) of map-frame points (cell (i, j) spans
        [j, j + 1) x [i, i + 1))."""
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = np.asarray(x, float) - ox, np.asarray(y, float) - oy
        return (c * dx + s * dy) / self.resolution, (-s * dx + c * dy) / self.resolution

    def cell_to_world(self, col, row):
        """Map-frame points of float cell coordinates (the inverse of world_to_cell)."""
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        u, v = np.asarray(col, float) * self.resolution, np.asarray(row, float) * self.resolution
        return ox + c * u - s * v, oy + s * u + c * v

    def is_free_at(self, x, y) -> np.ndarray:
        """Whether each map-frame point lies in a free cell (outside the grid: no)."""
        col, row = self.world_to_cell(x, y)
        j, i = np.floor(col).astype(int), np.floor(row).astype(int)
        inside = (i >= 0) & (i < self.height) & (j >= 0) & (j < self.width)
        out = np.zeros(np.shape(inside), dtype=bool)
        out[inside] = self.free[i[inside], j[inside]]
        return out
