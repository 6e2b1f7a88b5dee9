"""Connecting motions of the navigator: shape-planned rest-to-rest moves. ROS-free.

Beyond the thesis (whose robot waits in the backup controller when no policy's start
set holds its state), the navigator plans two kinds of short motions with the shape
planner (4.2) and runs them like policies:

* into a start set: a robot at rest at a state no valid start set covers moves to the
  centre of the nearest start set (at rest) of a policy that reaches the goal;
* onto the goal: a goal that is not the centre of a rest policy's goal set is reached
  exactly, by a move from that policy's end (its lattice point) to the goal.

A connecting motion is a maneuver primitive like the palette's own
(``primitives.maneuver``): a nonic (degree-9) rest-to-rest ball motion with the body
shape the planner plans for it, with the palette design's shape map and end blend
(``palette.yaml``: the second-order map with its K2 term faded at the ends), so shape,
rate and acceleration are exactly zero at both ends and the motion joins a rest trim
gracefully, and the feedforward keeps up with the motion as the palette's do. Its
duration is the shortest that keeps the peak speed and acceleration within
``max_speed`` and ``max_accel`` (and at least ``min_duration``).

Like a policy it has a domain: a tube about its reference, ``tube_velocity`` (m/s) wide
in velocity and in position ``tube_position`` (m) wide, narrowed to ``tube_end`` at its
two ends (the radius grows with the distance travelled from the start and shrinks with
the distance left to the end): at rest at its ends the robot is where the reference is,
and a connecting motion starts where the robot stands, which may be closer to an
obstacle than a policy's domain allows. The supervisor checks the domain while the
motion runs; and like a policy it is collision-checked: every point of the map within
the footprint radius plus the tube's radius of a point of its path must be free
(:func:`point_clearance`, exact distances to the occupied cells' squares).

Units: m, s, map frame (REP-103).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .primitives import maneuver
from .trajectories import Nonic

__all__ = ["ConnectConfig", "ConnectingMotion", "ConnectionPlanner", "point_clearance",
           "nonic_peaks"]


@dataclass(frozen=True)
class ConnectConfig:
    """``connect.*`` of navigator.yaml (module doc)."""
    max_speed: float            # m/s
    max_accel: float            # m/s^2
    min_duration: float         # s
    tube_position: float        # m
    tube_end: float             # m, the tube's position radius at both ends
    tube_velocity: float        # m/s
    max_distance: float         # m, farthest start set a connecting motion goes to
    candidates: int             # start sets tried per request, nearest (cheapest) first
    sample_period: float        # s

    def __post_init__(self):
        for name in ("max_speed", "max_accel", "min_duration", "tube_position", "tube_end",
                     "tube_velocity", "max_distance", "sample_period"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"connect.{name} must be finite and > 0, got {v!r}")
        if self.tube_end > self.tube_position:
            raise ValueError(f"connect.tube_end ({self.tube_end}) must not exceed "
                             f"connect.tube_position ({self.tube_position})")
        if int(self.candidates) < 1:
            raise ValueError(f"connect.candidates must be >= 1, got {self.candidates!r}")

    @classmethod
    def from_params(cls, p: dict) -> "ConnectConfig":
        return cls(**{f: (int if f == "candidates" else float)(p[f"connect.{f}"])
                      for f in cls.__dataclass_fields__})


def nonic_peaks() -> tuple[float, float]:
    """(peak speed, peak acceleration) of the unit rest-to-rest nonic (1 m in 1 s): the
    motion of length L in T seconds peaks at L/T and L/T^2 times these."""
    t = np.linspace(0.0, 1.0, 20001)
    unit = Nonic(1.0, (0.0,), (1.0,))
    return float(np.abs(unit.evaluate(t, 1)).max()), float(np.abs(unit.evaluate(t, 2)).max())


_PEAKS = nonic_peaks()


@dataclass
class ConnectingMotion:
    """A planned rest-to-rest motion in the map frame, arrays over N samples."""
    kind: str                   # "connect_start" | "connect_goal"
    t: np.ndarray               # (N,) s from its start
    position: np.ndarray        # (N, 2) m
    velocity: np.ndarray        # (N, 2) m/s
    acceleration: np.ndarray    # (N, 2) m/s^2
    body_angles: np.ndarray     # (N, 2) rad [roll, pitch]
    body_rates: np.ndarray      # (N, 2) rad/s
    body_accels: np.ndarray     # (N, 2) rad/s^2
    tube: np.ndarray            # (N,) m, the domain's position radius (module doc)
    tube_velocity: float        # m/s, the domain's velocity radius
    planner_sse: float          # m^2, the shape planner's fit of the ball motion

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def start(self) -> np.ndarray:
        return self.position[0]

    @property
    def end(self) -> np.ndarray:
        return self.position[-1]


class ConnectionPlanner:
    """Plans connecting motions with a ``ShapePlanner`` of the 3D model (body shape),
    shaped as the palette's maneuvers (``design``: palette.yaml's content by default)."""

    def __init__(self, shape_planner, config: ConnectConfig, design: dict | None = None):
        if tuple(shape_planner.shape_names) != ("phi_x", "phi_y"):
            raise ValueError(f"connecting motions need the body-only 3D model's planner "
                             f"(shape phi_x, phi_y), got {shape_planner.shape_names}")
        if design is None:
            from .palette import load_design
            design = load_design()
        self.shape_planner = shape_planner
        self.config = config
        self.shape_map = str(design["shape_map"])
        self.blend = float(design["shape_end_blend"])
        if config.min_duration < 2.0 * self.blend:
            raise ValueError(f"connect.min_duration ({config.min_duration} s) must be at least "
                             f"twice the palette's shape_end_blend ({self.blend} s)")

    def duration(self, distance: float) -> float:
        """Shortest duration (s) of a rest-to-rest nonic over ``distance`` (m) within
        the speed and acceleration limits, at least ``min_duration``, a whole number of
        sample periods."""
        c = self.config
        v_peak, a_peak = _PEAKS
        T = max(c.min_duration, v_peak * distance / c.max_speed,
                math.sqrt(a_peak * distance / c.max_accel))
        return math.ceil(T / c.sample_period - 1e-9) * c.sample_period

    def plan(self, kind: str, start, end, start_tube: float | None = None) -> ConnectingMotion:
        """The motion at rest from ``start`` to rest at ``end`` (x, y, map frame); the
        tube's radius at the start ``start_tube`` (m, default tube_end: e.g. less where
        the robot stands closer to an obstacle)."""
        a, b = np.asarray(start, float), np.asarray(end, float)
        if a.shape != (2,) or b.shape != (2,) or not np.all(np.isfinite([*a, *b])):
            raise ValueError(f"connecting motion: start and end must be finite (x, y), got {start}, {end}")
        T = self.duration(float(np.linalg.norm(b - a)))
        prim = maneuver(kind, self.shape_planner, T, b - a, 0.0, (0.0, 0.0), self.shape_map,
                        self.blend)
        pos = prim.position
        c = self.config
        travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))])
        r0 = c.tube_end if start_tube is None else min(float(start_tube), c.tube_end)
        tube = np.minimum(c.tube_position, np.minimum(r0 + travelled,
                                                       c.tube_end + travelled[-1] - travelled))
        return ConnectingMotion(kind, prim.t, pos + a, prim.velocity, prim.acceleration,
                                prim.body_angles, prim.body_rates, prim.body_accels,
                                tube, c.tube_velocity, float(prim.spec["planner_sse"]))


def point_clearance(occupied: np.ndarray, resolution: float, origin, points,
                    within: float) -> np.ndarray:
    """(M,) distance (m) from each of ``points`` (M, 2, map frame) to the nearest
    occupied cell's square of the grid (``occupied[row, col]``, row 0 at ``origin[1]``;
    cells off the grid count as occupied), inf where none lies within ``within``."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    ox, oy = (float(v) for v in origin)
    res = float(resolution)
    rows, cols = occupied.shape
    pad = int(math.ceil(within / res)) + 1
    c0 = int(math.floor((pts[:, 0].min() - ox) / res)) - pad
    c1 = int(math.floor((pts[:, 0].max() - ox) / res)) + pad
    r0 = int(math.floor((pts[:, 1].min() - oy) / res)) - pad
    r1 = int(math.floor((pts[:, 1].max() - oy) / res)) + pad
    R, C = np.meshgrid(np.arange(r0, r1 + 1), np.arange(c0, c1 + 1), indexing="ij")
    off = (R < 0) | (R >= rows) | (C < 0) | (C >= cols)
    occ = off.copy()
    occ[~off] = occupied[R[~off], C[~off]]
    if not occ.any():
        return np.full(len(pts), math.inf)
    lo_x = ox + C[occ] * res
    lo_y = oy + R[occ] * res
    dx = np.maximum(np.maximum(lo_x[None, :] - pts[:, :1], pts[:, :1] - lo_x[None, :] - res), 0.0)
    dy = np.maximum(np.maximum(lo_y[None, :] - pts[:, 1:], pts[:, 1:] - lo_y[None, :] - res), 0.0)
    d = np.hypot(dx, dy).min(axis=1)
    return np.where(d <= within, d, math.inf)
