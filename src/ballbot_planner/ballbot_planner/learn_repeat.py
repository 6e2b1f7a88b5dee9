"""Learn and repeat (thesis 3.6.4): record the path a person pushes the robot along,
then plan it through the shape planner for the outer loop to track. ROS-free.

* ``PathRecorder``: while the mode is ``learn`` it records the ball centre (odom frame)
  each time it has moved ``spacing`` from the last recorded point; a new learn episode
  starts a new path, leaving learn keeps the path.
* ``LearnedPath`` with ``save`` / ``load``: a YAML file (``frame``, ``points``: rows of
  [t s, x m, y m]); a malformed file raises ``PathFileError`` naming the problem.
* ``RepeatPlanner.plan(path, start)``: the motion to repeat the path from where the robot
  is (``start``, m, the path's frame). When it is farther than ``start_tolerance`` from
  the path's first point, the plan first goes back along the path reversed (a way known
  to be free), then follows it. The path is cut at its corners (a turn of more than
  ``corner_angle`` on the path simplified to ``simplify_tolerance``): the robot comes to
  rest at each corner, as the person who pushed it did, so the straight legs stay
  straight. Each leg is a degree-9 spline (``trajectories.Spline``) through points
  ``waypoint_spacing`` apart, timed by a smooth trapezoidal speed profile
  (``speed_profile``: ``speed``, peak acceleration ``accel``), and planned by the ``ShapePlanner``: the reference
  position is the desired one (the path), the lean the planned shape; the legs are
  joined in time
  (``reference.ReferenceArrays.join``). ``RepeatPlan.forward_start`` is the time at
  which the path itself starts (after the way back).
* ``LearnRepeat``: the two together as the shape_planner node and the closed loop run
  them: ``observe(t, x, y, mode)`` records while learning and returns a plan to track the
  first time it sees ``repeat`` (one plan per repeat episode).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .reference import ReferenceArrays
from .trajectories import Spline

__all__ = ["LearnedPath", "PathRecorder", "PathFileError", "RepeatConfig", "RepeatPlanner",
           "RepeatPlan", "LearnRepeat", "simplify", "path_deviation", "speed_profile"]

FILE_FORMAT = "ballbot learned path 1"
#: peak slope of the degree-9 smoothstep 126u^5 - 420u^6 + 540u^7 - 315u^8 + 70u^9
SMOOTHSTEP_PEAK_SLOPE = 630.0 / 256.0


def _smoothstep_integral(u) -> np.ndarray:
    """Integral from 0 to u of the degree-9 smoothstep (u clipped to [0, 1]; 1/2 at 1)."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u ** 6 * (21.0 - 60.0 * u + 67.5 * u ** 2 - 35.0 * u ** 3 + 7.0 * u ** 4)


class PathFileError(ValueError):
    """A learned-path file cannot be read or written (the text names file and problem)."""


@dataclass
class LearnedPath:
    """Ball-centre points of a learned path: ``t`` (N,) s since the recording started,
    ``xy`` (N, 2) m in ``frame``."""
    t: np.ndarray
    xy: np.ndarray
    frame: str = "odom"

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float).reshape(-1)
        self.xy = np.asarray(self.xy, dtype=float).reshape(-1, 2)
        if self.t.size != self.xy.shape[0]:
            raise ValueError(f"{self.t.size} times for {self.xy.shape[0]} points")
        if not (np.all(np.isfinite(self.t)) and np.all(np.isfinite(self.xy))):
            raise ValueError("a learned path must be finite")
        if np.any(np.diff(self.t) < 0):
            raise ValueError("learned path times must not decrease")

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def length(self) -> float:
        """Arc length (m)."""
        return float(np.sum(np.hypot(*np.diff(self.xy, axis=0).T))) if len(self) > 1 else 0.0

    def save(self, file) -> None:
        path = Path(file).expanduser()
        doc = {"format": FILE_FORMAT, "frame": self.frame,
               "points": [[round(float(t), 4), round(float(x), 5), round(float(y), 5)]
                          for t, (x, y) in zip(self.t, self.xy)]}
        try:
            path.write_text(yaml.safe_dump(doc, default_flow_style=None, sort_keys=False),
                            encoding="utf-8")
        except OSError as exc:
            raise PathFileError(f"learned path file {str(path)!r}: cannot write "
                                f"({exc.strerror or exc})") from None

    @classmethod
    def load(cls, file) -> "LearnedPath":
        path = Path(file).expanduser()
        where = f"learned path file {str(path)!r}"
        try:
            doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise PathFileError(f"{where}: cannot read ({exc.strerror or exc})") from None
        except yaml.YAMLError as exc:
            raise PathFileError(f"{where}: not valid YAML ({exc})") from None
        if not isinstance(doc, dict) or doc.get("format") != FILE_FORMAT:
            raise PathFileError(f"{where}: not a learned path (expected 'format: {FILE_FORMAT}')")
        frame, points = doc.get("frame"), doc.get("points")
        if not isinstance(frame, str) or not frame:
            raise PathFileError(f"{where}: 'frame' must name a frame, got {frame!r}")
        if (not isinstance(points, list) or len(points) < 2
                or any(not isinstance(p, list) or len(p) != 3 for p in points)):
            raise PathFileError(f"{where}: 'points' must be at least two rows of [t, x, y]")
        try:
            arr = np.array(points, dtype=float)
            return cls(arr[:, 0], arr[:, 1:], frame)
        except (TypeError, ValueError) as exc:
            raise PathFileError(f"{where}: {exc}") from None


class PathRecorder:
    """Records the ball path while the mode is ``learn`` (module doc)."""

    def __init__(self, spacing: float = 0.02):
        if not (math.isfinite(spacing) and spacing > 0):
            raise ValueError(f"record spacing must be > 0, got {spacing!r}")
        self.spacing = float(spacing)
        self.path: LearnedPath | None = None
        self._t: list[float] = []
        self._xy: list[tuple[float, float]] = []
        self._t0 = 0.0
        self.learning = False

    def update(self, t: float, x: float, y: float, mode: str) -> bool:
        """Take the state of one tick (s, m, odom); True when the path changed."""
        if mode != "learn":
            self.learning = False
            return False
        if not self.learning:                      # a new learn episode: a new path
            self.learning = True
            self._t0, self._t, self._xy = t, [0.0], [(x, y)]
            self.path = LearnedPath(self._t, self._xy)
            return True
        lx, ly = self._xy[-1]
        if math.hypot(x - lx, y - ly) < self.spacing:
            return False
        self._t.append(t - self._t0)
        self._xy.append((x, y))
        self.path = LearnedPath(self._t, self._xy)
        return True

    def set_path(self, path: LearnedPath) -> None:
        """Replace the path (loaded from a file); a learn episode in progress ends."""
        self.path, self.learning = path, False


# ------------------------------------------------------------------------------ geometry
def simplify(points: np.ndarray, tolerance: float) -> list[int]:
    """Indices of the Douglas-Peucker simplification of a polyline (first, last kept)."""
    pts = np.asarray(points, dtype=float)
    keep = {0, len(pts) - 1}
    stack = [(0, len(pts) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = pts[i], pts[j]
        d = b - a
        n = math.hypot(*d)
        seg = pts[i + 1:j] - a
        dist = np.abs(d[0] * seg[:, 1] - d[1] * seg[:, 0]) / n if n > 0 else np.hypot(*seg.T)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            keep.add(i + 1 + k)
            stack += [(i, i + 1 + k), (i + 1 + k, j)]
    return sorted(keep)


def _arc(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])


def _resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points along the polyline, evenly spaced by arc length (ends kept)."""
    s = _arc(points)
    n = max(1, int(math.ceil(s[-1] / spacing)))
    u = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(u, s, points[:, 0]), np.interp(u, s, points[:, 1])], 1)


def path_deviation(points, path) -> np.ndarray:
    """Distance (m) of each of ``points`` (M, 2) to the polyline ``path`` (N, 2)."""
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    A, B = np.asarray(path, dtype=float)[:-1], np.asarray(path, dtype=float)[1:]
    d = B - A
    L2 = np.maximum(np.sum(d * d, axis=1), 1e-18)
    w = np.clip(np.einsum("mk,nk->mn", P, d) - np.sum(A * d, axis=1), 0.0, None) / L2
    w = np.minimum(w, 1.0)
    closest = A[None, :, :] + w[:, :, None] * d[None, :, :]
    return np.min(np.linalg.norm(P[:, None, :] - closest, axis=2), axis=1)


def speed_profile(length: float, speed: float, accel: float) -> tuple[float, callable]:
    """Duration T (s) and arc length s(t) (m) of a smooth trapezoidal profile over
    ``length`` m: the speed rises to ``speed`` (m/s) along a degree-9 smoothstep (zero
    acceleration, jerk and snap at its ends, so a spline through points timed by it is
    as smooth) with peak acceleration ``accel`` (m/s^2), cruises, and falls the same
    way; a short length never reaches ``speed``."""
    v = speed
    ta = SMOOTHSTEP_PEAK_SLOPE * v / accel
    if length < v * ta:
        v = math.sqrt(length * accel / SMOOTHSTEP_PEAK_SLOPE)
        ta = length / v
    T = ta + length / v

    def s_of_t(t):
        t = np.asarray(t, dtype=float)
        up = v * ta * _smoothstep_integral(t / ta)
        down = length - v * ta * _smoothstep_integral((T - t) / ta)
        return np.where(t <= ta, up, np.where(t >= T - ta, down, 0.5 * v * ta + v * (t - ta)))
    return T, s_of_t


# ------------------------------------------------------------------------------ planning
@dataclass(frozen=True)
class RepeatConfig:
    speed: float                 # m/s, cruise speed of the repeat
    accel: float                 # m/s^2, of its trapezoidal timing
    waypoint_spacing: float      # m between spline waypoints
    corner_angle: float          # rad: a sharper turn is a corner (stop there)
    simplify_tolerance: float    # m, path simplification for finding corners
    min_leg: float               # m, shorter legs are dropped
    start_tolerance: float       # m: farther from the path's start, go back along it first


@dataclass
class RepeatPlan:
    reference: ReferenceArrays   # the motion to track (path frame)
    forward_start: float         # s: the path itself starts here (after the way back)
    legs: list = field(default_factory=list)   # (N_i, 2) waypoints of each planned leg
    message: str = ""


class RepeatPlanner:
    """Plans the repeat of a learned path with a ``ShapePlanner`` (module doc)."""

    def __init__(self, shape_planner, config: RepeatConfig):
        for name in ("speed", "accel", "waypoint_spacing", "simplify_tolerance"):
            value = getattr(config, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"repeat {name} must be > 0, got {value!r}")
        self.planner = shape_planner
        self.cfg = config

    def legs(self, points: np.ndarray) -> list[np.ndarray]:
        """The path cut at its corners: polylines (N_i, 2), each longer than min_leg."""
        pts = np.asarray(points, dtype=float)
        if len(pts) < 2:
            return []
        idx = simplify(pts, self.cfg.simplify_tolerance)
        cuts = [idx[0]]
        for a, b, c in zip(idx, idx[1:], idx[2:]):
            u, w = pts[b] - pts[a], pts[c] - pts[b]
            turn = abs(math.atan2(u[0] * w[1] - u[1] * w[0], float(u @ w)))
            if turn > self.cfg.corner_angle:
                cuts.append(b)
        cuts.append(idx[-1])
        legs = [pts[i:j + 1] for i, j in zip(cuts, cuts[1:])]
        return [leg for leg in legs if _arc(leg)[-1] >= self.cfg.min_leg]

    def _timing(self, length: float) -> tuple[float, callable]:
        """Duration and t(s), the inverse of ``speed_profile`` over ``length`` m."""
        T, s_of_t = speed_profile(length, self.cfg.speed, self.cfg.accel)
        t = np.linspace(0.0, T, 2001)
        s = s_of_t(t)
        return T, lambda arc: np.interp(arc, s, t)

    def plan_leg(self, leg: np.ndarray) -> ReferenceArrays:
        """One rest-to-rest leg through the shape planner; the reference position is the
        desired one (the learned path), the shape the planner's."""
        pts = _resample(leg, self.cfg.waypoint_spacing)
        s = _arc(pts)
        T, time_at = self._timing(float(s[-1]))
        times = time_at(s)
        times[0], times[-1] = 0.0, T
        desired = Spline(times, pts)
        return ReferenceArrays.from_plan(self.planner.plan(desired), desired)

    def plan(self, path: LearnedPath, start) -> RepeatPlan:
        """The repeat of ``path`` from ``start`` (x, y m); ValueError when there is no
        path to repeat."""
        if path is None or len(path) < 2 or path.length < self.cfg.min_leg:
            raise ValueError("no learned path to repeat (set_mode learn and push the robot "
                             "along a path first, or load one)")
        start = np.asarray(start, dtype=float).reshape(2)
        pts = path.xy
        forward = self.legs(pts)
        if not forward:
            raise ValueError(f"the learned path ({path.length:.2f} m) has no leg longer "
                             f"than {self.cfg.min_leg:g} m")
        back = []
        gap = float(np.hypot(*(pts[0] - start)))
        if gap > self.cfg.start_tolerance:
            # the way back: from where the robot is to the path's end if that is near,
            # then along the path reversed
            near_end = float(np.hypot(*(pts[-1] - start))) <= self.cfg.start_tolerance
            reverse = pts[::-1].copy()
            if near_end:
                reverse[0] = start
            else:
                reverse = np.vstack([start, reverse])
            back = self.legs(reverse)
        else:
            forward[0] = forward[0].copy()
            forward[0][0] = start                          # start from where it is
        refs = [self.plan_leg(leg) for leg in back + forward]
        forward_start = float(sum(r.duration for r in refs[:len(back)]))
        joined = ReferenceArrays.join(refs)
        message = (f"repeat: {len(forward)} legs, {path.length:.2f} m"
                   + (f" after {len(back)} legs back to the start" if back else "")
                   + f", {joined.duration:.1f} s")
        return RepeatPlan(joined, forward_start, back + forward, message)


class LearnRepeat:
    """Recorder and repeat planner as a node runs them (module doc)."""

    @classmethod
    def from_values(cls, values, shape_planner) -> "LearnRepeat":
        """From the shape_planner node's parameters (``learn.*``, ``repeat.*``) and the
        ``ShapePlanner`` of ``repeat.model``."""
        from ballbot_dynamics.config import build
        config = build(RepeatConfig, values, "repeat.", where="shape_planner")
        return cls(PathRecorder(values["learn.record_spacing"]), RepeatPlanner(shape_planner, config))

    def __init__(self, recorder: PathRecorder, planner: RepeatPlanner):
        self.recorder = recorder
        self.planner = planner
        self.repeating = False
        self.last_plan: RepeatPlan | None = None
        self.error = ""

    def observe(self, t: float, x: float, y: float, mode: str) -> RepeatPlan | None:
        """One state (s, m odom, mode): records while learning; the first state in
        ``repeat`` returns the plan to track (None otherwise; ``error`` says why not)."""
        self.recorder.update(t, x, y, mode)
        if mode != "repeat":
            self.repeating = False
            return None
        if self.repeating:
            return None
        self.repeating = True
        try:
            self.last_plan = self.planner.plan(self.recorder.path, (x, y))
            self.error = ""
        except ValueError as exc:
            self.last_plan, self.error = None, str(exc)
        return self.last_plan
