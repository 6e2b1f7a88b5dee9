"""Occupancy grids for the policy library, ROS-free (thesis 5.3.1, 5.3.4).

``GridMap`` is the one grid type of the planner: ``occupied[row, col]`` (bool), row 0 at
the bottom, cell ``(row, col)`` covering ``[ox + col res, ox + (col + 1) res) x
[oy + row res, oy + (row + 1) res)`` in the map frame (m), like nav_msgs/OccupancyGrid
with an unrotated origin. ``as_grid_map`` accepts a ``GridMap``, a
nav_msgs/OccupancyGrid-like object (``data``, ``info.resolution``, ``info.width``,
``info.height``, ``info.origin``) or an object with a 2-D ``data`` array (-1 unknown,
0..100), ``resolution`` and ``origin`` ``(x, y[, yaw])`` such as the simulator's map.

``GridMap.resampled`` makes the aligned collision grid the library works on: a new cell
is occupied when any source cell it overlaps is occupied, or when it reaches outside the
source map, so a check on the coarse grid never misses an obstacle of the fine one.

``ScanOccupancy`` keeps the obstacles a laser sees on such a grid (the thesis's 0.1 m
grid): each scan adds ``hit_weight`` to the score of the cell where a beam ends and takes
``miss_weight`` from every cell a beam crosses before it; a cell becomes occupied when its
score reaches ``occupied_level`` and free again only when it falls to ``free_level``, so a
noisy return does not flicker. Cells of the static map never change, and a return within
``static_margin`` (m, centre to centre) of a static cell is the static map seen with
range noise and localization error (a wall's surface lies on a cell boundary, so half
its returns fall in the free cell in front of it): it scores nothing. ``integrate``
returns the cells that changed state, which the library turns into policies by look-up.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["GridMap", "MapFormatError", "as_grid_map", "ScanOccupancy", "CellChange",
           "LaserHysteresis"]

#: occupancy value (0..100) at and above which an OccupancyGrid cell is an obstacle
OCCUPIED_THRESHOLD = 50


class MapFormatError(ValueError):
    """A map given to the planner is malformed (the text says what is wrong)."""


def _finite_positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MapFormatError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise MapFormatError(f"{name} must be finite and > 0, got {value!r}")
    return v


@dataclass(frozen=True)
class GridMap:
    """An axis-aligned occupancy grid in the map frame (module doc)."""
    occupied: np.ndarray                 # (rows, cols) bool, row 0 at y = origin[1]
    resolution: float                    # m per cell
    origin: tuple[float, float]          # m, map-frame corner of cell (0, 0)

    def __post_init__(self):
        occ = np.asarray(self.occupied)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise MapFormatError(f"occupied must be a non-empty 2-D array, got shape {occ.shape}")
        if occ.dtype != bool:
            raise MapFormatError(f"occupied must be boolean, got dtype {occ.dtype}")
        object.__setattr__(self, "occupied", np.ascontiguousarray(occ))
        object.__setattr__(self, "resolution", _finite_positive(self.resolution, "resolution"))
        origin = tuple(float(v) for v in self.origin)
        if len(origin) != 2 or not all(math.isfinite(v) for v in origin):
            raise MapFormatError(f"origin must be two finite numbers (x, y), got {self.origin!r}")
        object.__setattr__(self, "origin", origin)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid (m)."""
        ox, oy = self.origin
        rows, cols = self.shape
        return ox, ox + cols * self.resolution, oy, oy + rows * self.resolution

    def cell_of(self, xy) -> np.ndarray:
        """(row, col) integer cells of map-frame points (..., 2); may lie outside the grid."""
        xy = np.asarray(xy, dtype=float)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.stack([row, col], -1)

    def contains(self, xy) -> np.ndarray:
        """Whether map-frame points (..., 2) lie on the grid."""
        rc = self.cell_of(xy)
        return ((rc[..., 0] >= 0) & (rc[..., 0] < self.shape[0])
                & (rc[..., 1] >= 0) & (rc[..., 1] < self.shape[1]))

    def cell_centers(self, rows, cols) -> np.ndarray:
        """Map-frame centres (m) of cells (rows, cols), (..., 2)."""
        x = self.origin[0] + (np.asarray(cols) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(rows) + 0.5) * self.resolution
        return np.stack([x, y], -1)

    def clearance(self) -> np.ndarray:
        """Distance (m) from each cell centre to the nearest occupied cell's centre
        (0 on occupied cells; cells outside the grid count as occupied)."""
        from scipy.ndimage import distance_transform_edt
        free = np.pad(~self.occupied, 1, constant_values=False)
        return distance_transform_edt(free)[1:-1, 1:-1] * self.resolution

    def obstacle_distance(self, xy, within: float) -> float:
        """Distance (m) from a map-frame point to the nearest occupied cell (its square,
        exactly), or inf if none lies within ``within``; off-grid counts as occupied."""
        x, y = (float(v) for v in xy)
        n = int(np.ceil(within / self.resolution)) + 1
        r0, c0 = self.cell_of((x, y))
        rows, cols = np.arange(r0 - n, r0 + n + 1), np.arange(c0 - n, c0 + n + 1)
        R, C = np.meshgrid(rows, cols, indexing="ij")
        off = (R < 0) | (R >= self.shape[0]) | (C < 0) | (C >= self.shape[1])
        occ = off.copy()
        occ[~off] = self.occupied[R[~off], C[~off]]
        if not occ.any():
            return math.inf
        lo_x = self.origin[0] + C[occ] * self.resolution
        lo_y = self.origin[1] + R[occ] * self.resolution
        dx = np.maximum(np.maximum(lo_x - x, x - lo_x - self.resolution), 0.0)
        dy = np.maximum(np.maximum(lo_y - y, y - lo_y - self.resolution), 0.0)
        dist = float(np.hypot(dx, dy).min())
        return dist if dist <= within else math.inf

    def resampled(self, resolution: float) -> "GridMap":
        """The conservative grid of cell size ``resolution`` whose origin is the largest
        multiple of it at or below this origin (module doc)."""
        res = _finite_positive(resolution, "resolution")
        ox, oy = (math.floor(v / res + 1e-9) * res for v in self.origin)
        x_min, x_max, y_min, y_max = self.extent
        cols = int(math.ceil((x_max - ox) / res - 1e-9))
        rows = int(math.ceil((y_max - oy) / res - 1e-9))
        r0, r1 = _overlap(oy, res, rows, self.origin[1], self.resolution)
        c0, c1 = _overlap(ox, res, cols, self.origin[0], self.resolution)
        H, W = self.shape
        integral = np.zeros((H + 1, W + 1), dtype=np.int64)
        integral[1:, 1:] = np.cumsum(np.cumsum(self.occupied, 0), 1)
        R0, R1 = np.clip(r0, 0, H)[:, None], np.clip(r1, 0, H)[:, None]
        C0, C1 = np.clip(c0, 0, W)[None, :], np.clip(c1, 0, W)[None, :]
        count = integral[R1, C1] - integral[R0, C1] - integral[R1, C0] + integral[R0, C0]
        outside = ((r0 < 0) | (r1 > H))[:, None] | ((c0 < 0) | (c1 > W))[None, :]
        return GridMap(occupied=(count > 0) | outside, resolution=res, origin=(ox, oy))

    def with_occupied(self, occupied: np.ndarray) -> "GridMap":
        return GridMap(occupied=np.asarray(occupied, bool), resolution=self.resolution,
                       origin=self.origin)


def _overlap(new_origin, new_res, count, old_origin, old_res):
    """Source index ranges [lo, hi) overlapped (with positive length) by each new cell."""
    lo = (new_origin + np.arange(count) * new_res - old_origin) / old_res
    hi = lo + new_res / old_res
    return (np.floor(lo + 1e-9).astype(np.int64), np.ceil(hi - 1e-9).astype(np.int64))


def _yaw_of_quaternion(q) -> float:
    x, y, z, w = (float(getattr(q, k)) for k in ("x", "y", "z", "w"))
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _from_values(values: np.ndarray, resolution, origin, unknown_is_occupied: bool,
                 where: str) -> GridMap:
    values = np.asarray(values)
    if values.ndim != 2:
        raise MapFormatError(f"{where}: data must be 2-D, got shape {values.shape}")
    if not np.issubdtype(values.dtype, np.integer):
        raise MapFormatError(f"{where}: data must be integers (-1 unknown, 0..100), got {values.dtype}")
    if values.size and (values.min() < -1 or values.max() > 100):
        raise MapFormatError(f"{where}: data values must lie in -1..100, got "
                             f"[{values.min()}, {values.max()}]")
    values = values.astype(np.int16)
    occupied = values >= OCCUPIED_THRESHOLD
    if unknown_is_occupied:
        occupied |= values < 0
    return GridMap(occupied=occupied, resolution=resolution, origin=origin)


def as_grid_map(source, unknown_is_occupied: bool = True) -> GridMap:
    """A ``GridMap`` from any of the accepted map forms (module doc).

    Unknown cells (-1) count as obstacles unless ``unknown_is_occupied`` is False. A
    rotated origin is refused: the library's lattice is axis-aligned with the map.
    """
    if isinstance(source, GridMap):
        return source
    info = getattr(source, "info", None)
    if info is not None:     # nav_msgs/OccupancyGrid
        where = "OccupancyGrid"
        width, height = int(info.width), int(info.height)
        data = np.asarray(source.data)
        if width <= 0 or height <= 0 or data.size != width * height:
            raise MapFormatError(f"{where}: {width} x {height} cells but {data.size} data values")
        pose = info.origin
        yaw = _yaw_of_quaternion(pose.orientation)
        if abs(yaw) > 1e-9:
            raise MapFormatError(f"{where}: a rotated origin (yaw {yaw:.4g} rad) is not supported")
        # MapMetaData.resolution is a float32: 0.05 arrives as 0.0500000007, which would
        # misalign every resampled cell edge; take the decimal it was written as
        resolution = float(str(np.float32(info.resolution)))
        return _from_values(data.reshape(height, width), resolution,
                            (pose.position.x, pose.position.y), unknown_is_occupied, where)
    data = getattr(source, "data", None)
    if data is not None and np.ndim(data) == 2 and hasattr(source, "resolution"):
        where = f"map {getattr(source, 'source', '') or type(source).__name__}"
        origin = tuple(source.origin)
        if len(origin) not in (2, 3):
            raise MapFormatError(f"{where}: origin must be (x, y) or (x, y, yaw), got {origin!r}")
        if len(origin) == 3 and abs(float(origin[2])) > 1e-9:
            raise MapFormatError(f"{where}: a rotated origin (yaw {origin[2]}) is not supported")
        return _from_values(np.asarray(data), source.resolution, origin[:2],
                            unknown_is_occupied, where)
    raise MapFormatError(f"cannot read a map from {type(source).__name__}: expected a GridMap, "
                         "an OccupancyGrid-like object or one with 2-D data, resolution, origin")


@dataclass(frozen=True)
class LaserHysteresis:
    """Score rule of ``ScanOccupancy`` (integer scores, module doc)."""
    hit_weight: int
    miss_weight: int
    occupied_level: int
    free_level: int
    max_level: int

    def __post_init__(self):
        for name in ("hit_weight", "miss_weight", "occupied_level", "max_level"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"laser hysteresis: {name} must be a positive integer")
        if not 0 <= self.free_level < self.occupied_level <= self.max_level:
            raise ValueError("laser hysteresis: need 0 <= free_level < occupied_level <= max_level, "
                             f"got {self.free_level}, {self.occupied_level}, {self.max_level}")


@dataclass
class CellChange:
    """Flat cell ids (``row * cols + col``) that became occupied and free in one update."""
    occupied: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    freed: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def __bool__(self) -> bool:
        return bool(self.occupied.size or self.freed.size)


class ScanOccupancy:
    """Dynamic obstacles from laser scans on ``grid`` (module doc); ``grid.occupied`` is
    the static map, which scans never change."""

    def __init__(self, grid: GridMap, hysteresis: LaserHysteresis, static_margin: float = 0.0):
        if not (math.isfinite(static_margin) and static_margin >= 0.0):
            raise ValueError(f"laser grid: static_margin must be finite and >= 0, got {static_margin!r}")
        self.grid = grid
        self.rule = hysteresis
        self.score = np.zeros(grid.shape, dtype=np.int16)
        self.dynamic = np.zeros(grid.shape, dtype=bool)
        #: cells whose returns belong to the static map (module doc)
        self.near_static = grid.occupied | (grid.clearance() <= static_margin + 1e-9) \
            if static_margin > 0 else grid.occupied.copy()

    @property
    def occupied(self) -> np.ndarray:
        """Static map or dynamic obstacle, (rows, cols) bool."""
        return self.grid.occupied | self.dynamic

    def integrate(self, ranges, angle_min: float, angle_increment: float, range_min: float,
                  range_max: float, sensor_pose) -> CellChange:
        """One scan from a sensor at ``sensor_pose`` = (x, y, yaw) (m, rad, map frame).

        Ranges follow sensor_msgs/LaserScan (REP 117): a finite value in
        [range_min, range_max) is a return; +inf means nothing within range_max (the
        whole beam is free); NaN, -inf and values below range_min are ignored.
        """
        x, y, yaw = (float(v) for v in sensor_pose)
        if not all(math.isfinite(v) for v in (x, y, yaw, angle_min, angle_increment)):
            raise ValueError(f"scan: sensor pose and angles must be finite, got {sensor_pose}")
        if not (0.0 <= range_min < range_max < math.inf):
            raise ValueError(f"scan: need 0 <= range_min < range_max < inf, got {range_min}, {range_max}")
        r = np.asarray(ranges, dtype=float).ravel()
        angles = yaw + angle_min + angle_increment * np.arange(r.size)
        hit = np.isfinite(r) & (r >= range_min) & (r < range_max)
        free_to = np.where(hit, r, np.where(np.isposinf(r), range_max, 0.0))
        hits = self._cells_at(x + r[hit] * np.cos(angles[hit]), y + r[hit] * np.sin(angles[hit]))
        misses = self._ray_cells(x, y, angles, free_to)
        misses = np.setdiff1d(misses, hits, assume_unique=True)
        return self._apply(hits, misses)

    def integrate_scan(self, scan, sensor_pose) -> CellChange:
        """``integrate`` from a sensor_msgs/LaserScan-like object."""
        return self.integrate(scan.ranges, scan.angle_min, scan.angle_increment,
                              scan.range_min, scan.range_max, sensor_pose)

    def set_dynamic(self, occupied: np.ndarray) -> CellChange:
        """Replace the dynamic obstacles outright (tests, simulated obstacles)."""
        new = np.asarray(occupied, bool) & ~self.grid.occupied
        if new.shape != self.grid.shape:
            raise ValueError(f"set_dynamic: expected shape {self.grid.shape}, got {new.shape}")
        change = CellChange(occupied=np.flatnonzero(new & ~self.dynamic),
                            freed=np.flatnonzero(self.dynamic & ~new))
        self.dynamic = new.copy()
        self.score = np.where(new, self.rule.max_level, 0).astype(np.int16)
        return change

    def _cells_at(self, px, py) -> np.ndarray:
        rc = self.grid.cell_of(np.stack([px, py], -1))
        rows, cols = self.grid.shape
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < rows) & (rc[:, 1] >= 0) & (rc[:, 1] < cols)
        return np.unique(rc[inside, 0] * cols + rc[inside, 1])

    def _ray_cells(self, x, y, angles, lengths) -> np.ndarray:
        """Cells crossed by the beams before their ends, sampled every half cell."""
        step = 0.5 * self.grid.resolution
        n = int(math.ceil(float(lengths.max(initial=0.0)) / step))
        if n == 0:
            return np.zeros(0, np.int64)
        s = (np.arange(n) + 0.5) * step
        keep = s[None, :] < lengths[:, None]
        px = x + s[None, :] * np.cos(angles)[:, None]
        py = y + s[None, :] * np.sin(angles)[:, None]
        return self._cells_at(px[keep], py[keep])

    def _apply(self, hits: np.ndarray, misses: np.ndarray) -> CellChange:
        rule, flat = self.rule, self.score.reshape(-1)
        static = self.grid.occupied.reshape(-1)
        hits = hits[~self.near_static.reshape(-1)[hits]]
        misses = misses[~static[misses]]
        flat[hits] = np.minimum(flat[hits] + rule.hit_weight, rule.max_level)
        flat[misses] = np.maximum(flat[misses] - rule.miss_weight, 0)
        dyn = self.dynamic.reshape(-1)
        touched = np.concatenate([hits, misses])
        was = dyn[touched]
        now = np.where(was, flat[touched] > rule.free_level, flat[touched] >= rule.occupied_level)
        dyn[touched] = now
        return CellChange(occupied=touched[now & ~was], freed=touched[was & ~now])
