"""Planar laser range finder: exact vectorized ray casting. ROS-free.

Static obstacles come from an occupancy grid. A ray starting in free space first
enters an occupied cell through an edge between an occupied and a non-occupied cell
of the map, so the grid is converted once into the set of such cell edges (merged
into maximal straight runs) and every ray is intersected with all of them at once:
the result is the exact distance to the first occupied cell (what an exact grid
traversal gives), not a sampled one. Unknown cells (-1) and the outside of the map
do not return. Dynamic obstacles are circles (ray-circle quadratic) and boxes (their
four sides as segments), also exact.

Readings beyond ``range_max`` are +inf, closer than ``range_min`` -inf (REP 117).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .maps import OccupancyMap

__all__ = ["LaserConfig", "grid_segments", "box_segments", "cast_rays", "Laser"]


@dataclass(frozen=True)
class LaserConfig:
    """The scanner (hw_sim.yaml ``laser``)."""
    rate: float                          # Hz, scans per second (divides the control rate)
    angle_min: float                     # rad, first beam relative to the laser's heading
    angle_max: float                     # rad, last beam
    angle_increment: float               # rad, beam spacing
    range_min: float                     # m, closer readings are -inf
    range_max: float                     # m, no return beyond (+inf)
    noise: float                         # m, standard deviation of Gaussian range noise

    @property
    def count(self) -> int:
        return int(round((self.angle_max - self.angle_min) / self.angle_increment)) + 1

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(self.count)


def _runs(mask: np.ndarray):
    """(line, start, stop) of the maximal runs of True along axis 1 of a 2-D mask."""
    padded = np.zeros((mask.shape[0], mask.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    diff = np.diff(padded, axis=1)
    lines_s, starts = np.nonzero(diff == 1)
    lines_e, stops = np.nonzero(diff == -1)
    return lines_s, starts, stops  # sorted row-major, so starts and stops pair up


def grid_segments(grid: OccupancyMap, threshold: int = 50) -> np.ndarray:
    """Edges between occupied and non-occupied cells inside the map, (S, 4) world x0 y0 x1 y1."""
    occ = grid.occupied(threshold)
    h, w = occ.shape
    segs = []
    # horizontal edges: between row i-1 and row i, at y = i (cell units), i = 1..h-1
    hmask = occ[1:, :] != occ[:-1, :]
    lines, starts, stops = _runs(hmask)
    y = (lines + 1).astype(float)
    segs.append(np.stack([starts.astype(float), y, stops.astype(float), y], axis=1))
    # vertical edges: between column j-1 and j, at x = j, j = 1..w-1
    vmask = (occ[:, 1:] != occ[:, :-1]).T
    lines, starts, stops = _runs(vmask)
    x = (lines + 1).astype(float)
    segs.append(np.stack([x, starts.astype(float), x, stops.astype(float)], axis=1))
    cells = np.concatenate(segs, axis=0) * grid.resolution
    ox, oy, yaw = grid.origin
    c, s = math.cos(yaw), math.sin(yaw)
    out = np.empty_like(cells)
    for k in (0, 2):
        out[:, k] = ox + c * cells[:, k] - s * cells[:, k + 1]
        out[:, k + 1] = oy + s * cells[:, k] + c * cells[:, k + 1]
    return out


def box_segments(cx, cy, yaw, size_x, size_y) -> np.ndarray:
    """The four sides (4, 4) of a box centred at (cx, cy) rotated by yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    hx, hy = 0.5 * size_x, 0.5 * size_y
    local = [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)]
    corners = [(cx + c * px - s * py, cy + s * px + c * py) for px, py in local]
    return np.array([[*corners[i], *corners[(i + 1) % 4]] for i in range(4)])


def cast_rays(origin: Sequence[float], angles: np.ndarray, segments: np.ndarray,
              circles: np.ndarray | None = None, chunk: int = 2048) -> np.ndarray:
    """Distance (m) along each ray (world angles) to the first segment or circle; inf if none.

    ``segments`` (S, 4) x0 y0 x1 y1, ``circles`` (C, 3) x y radius. A ray whose
    origin lies inside a circle returns 0.
    """
    ox, oy = float(origin[0]), float(origin[1])
    dx, dy = np.cos(angles), np.sin(angles)
    best = np.full(angles.shape, np.inf)
    if segments is not None and len(segments):
        for k in range(0, len(segments), chunk):
            seg = segments[k:k + chunk]
            px, py = seg[:, 0] - ox, seg[:, 1] - oy
            ex, ey = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
            den = dx[:, None] * ey[None, :] - dy[:, None] * ex[None, :]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (px * ey - py * ex)[None, :] / den
                u = (px[None, :] * dy[:, None] - py[None, :] * dx[:, None]) / den
            ok = (np.abs(den) > 1e-12) & (t >= 0.0) & (u >= -1e-12) & (u <= 1.0 + 1e-12)
            t = np.where(ok, t, np.inf)
            best = np.minimum(best, t.min(axis=1))
    if circles is not None and len(circles):
        cx = circles[:, 0] - ox
        cy = circles[:, 1] - oy
        rad = circles[:, 2]
        b = dx[:, None] * cx[None, :] + dy[:, None] * cy[None, :]   # projection of centre
        cc = cx * cx + cy * cy - rad * rad                            # > 0: origin outside
        disc = b * b - cc[None, :]
        with np.errstate(invalid="ignore"):
            root = np.sqrt(np.maximum(disc, 0.0))
        t_in = b - root
        hit = (disc >= 0.0) & (b + root >= 0.0)
        t = np.where(cc[None, :] <= 0.0, 0.0, np.where(hit & (t_in >= 0.0), t_in, np.inf))
        best = np.minimum(best, t.min(axis=1))
    return best


class Laser:
    """A laser scanner over a static map, with seeded range noise."""

    def __init__(self, config: LaserConfig, grid: OccupancyMap | None, seed: int = 0):
        self.config = config
        self.grid = grid
        self.static_segments = grid_segments(grid) if grid is not None else np.zeros((0, 4))
        self.rng = np.random.default_rng(seed)

    def reseed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def scan(self, x: float, y: float, heading: float, circles=None, boxes=None,
             noisy: bool = True) -> np.ndarray:
        """Ranges (count,) from the laser at (x, y) facing ``heading`` (map frame).

        ``circles``: (C, 3) x, y, radius; ``boxes``: iterable of (cx, cy, yaw, sx, sy).
        """
        cfg = self.config
        segs = self.static_segments
        if boxes is not None and len(boxes):
            segs = np.concatenate([segs] + [box_segments(*b) for b in boxes], axis=0)
        circ = None if circles is None or len(circles) == 0 else np.asarray(circles, float)
        ranges = cast_rays((x, y), heading + cfg.angles, segs, circ)
        if self.grid is not None and self.grid.is_occupied_at(x, y):
            ranges[:] = 0.0                      # the laser is inside an obstacle
        if noisy and cfg.noise > 0.0:
            ranges = ranges + cfg.noise * self.rng.standard_normal(ranges.shape)
        ranges = np.where(ranges > cfg.range_max, np.inf, ranges)
        ranges = np.where(ranges < cfg.range_min, -np.inf, ranges)
        return ranges
