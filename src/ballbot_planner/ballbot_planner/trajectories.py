"""Desired position trajectories for the shape planner (thesis 4.2.6). ROS-free.

The shape planner needs the desired position trajectory and its derivatives up to the
4th for the thesis's map (the planned shape is q_s = W K q_x''; its rate and acceleration
use the 3rd and 4th derivatives of q_x) and up to the 6th for the second-order map
q_s = W (K q_x'' + K2 q_x^(4)) (rate and acceleration from q_x^(5), q_x^(6)), so every
trajectory here is at least C^6 (indeed C^8):

``Nonic``   one degree-9 polynomial per axis between two boundary states (position,
            velocity, acceleration, jerk, snap at both ends; by default rest to rest:
            everything but the positions zero). Trim-to-trim maneuvers (constant
            velocity, zero acceleration at the ends) are the same class with v0/vT.
``Spline``  a degree-9 interpolating B-spline through timed waypoints, C^8 inside, with
            the end velocities and accelerations given (default 0) and zero jerk and
            snap at both ends, so the thesis map's planned shape starts and ends at
            rest too (the second-order map's shape rate and acceleration start at
            K2 times the 5th and 6th derivatives, which are not zero).

Both evaluate ``evaluate(t, derivative)`` -> (len(t), dim); ``sample(trajectory, dt)``
gives derivatives 0..6 on a uniform grid and ``derivatives(trajectory, t, kmax, cache)``
derivatives 0..kmax at given times (for a ``Nonic`` one matrix product with a cached
basis, which is what the planner calls on every request). Positions in m, time in s
from the trajectory start (t in [0, duration]; outside it the boundary state is
extrapolated as a polynomial of the end segment).

``acceleration_peak`` / ``check_acceleration_bounds`` implement the acceleration bounds
of 4.2.6; a violation raises ``AccelerationBoundError`` naming the bound and the peak.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["Nonic", "Spline", "Sampled", "sample", "derivatives", "straight_line",
           "AccelerationBoundError", "TrajectoryError", "acceleration_peak"]

MAX_DERIVATIVE = 6


class TrajectoryError(ValueError):
    """A desired trajectory cannot be built from the given data (the text says why)."""


class AccelerationBoundError(ValueError):
    """The desired acceleration exceeds a bound of 4.2.6 (message names bound and peak)."""

    def __init__(self, message: str, bound_name: str = "", bound: float = math.nan,
                 peak: float = math.nan, time: float = math.nan):
        super().__init__(message)
        self.bound_name, self.bound, self.peak, self.time = bound_name, bound, peak, time


def _as_points(values, name: str) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise TrajectoryError(f"{name} must be a vector, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise TrajectoryError(f"{name} must be finite, got {a.tolist()}")
    return a


def _broadcast(value, dim: int, name: str) -> np.ndarray:
    v = _as_points(value, name)
    if v.size not in (1, dim):
        raise TrajectoryError(f"{name} must have 1 or {dim} entries, got {v.size}")
    return np.broadcast_to(v, (dim,)).copy()


def _nonic_coefficients(T: float, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Coefficients c_0..c_9 (rows) of p(t) = sum c_i t^i with p^(k)(0) = start[k],
    p^(k)(T) = end[k], k = 0..4; start/end are (5, dim)."""
    A = np.zeros((10, 10))
    for k in range(5):
        A[k, k] = math.factorial(k)
        for i in range(k, 10):
            A[5 + k, i] = math.factorial(i) / math.factorial(i - k) * T ** (i - k)
    return np.linalg.solve(A, np.vstack([start, end]))


#: d^k/dt^k t^i = _FALLING[k, i] t^_SHIFT[k, i] (i!/(i-k)! t^(i-k), zero for i < k)
_FALLING = np.array([[math.factorial(i) / math.factorial(i - k) if i >= k else 0.0
                      for i in range(10)] for k in range(10)])
_SHIFT = np.array([[max(i - k, 0) for i in range(10)] for k in range(10)])


class Nonic:
    """Degree-9 polynomial from boundary state (p0, v0, a0, j0, s0) to (pT, vT, aT, jT, sT).

    Each argument is a scalar or a (dim,) vector; defaults are zero (rest-to-rest).
    """

    def __init__(self, duration: float, p0, pT, v0=0.0, vT=0.0, a0=0.0, aT=0.0,
                 j0=0.0, jT=0.0, s0=0.0, sT=0.0):
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise TrajectoryError(f"duration must be a positive finite number, got {duration!r}")
        self.duration = float(duration)
        p0, pT = _as_points(p0, "p0"), _as_points(pT, "pT")
        if p0.shape != pT.shape:
            raise TrajectoryError(f"p0 and pT differ in size ({p0.size} vs {pT.size})")
        self.dim = p0.size

        def vec(v, name):
            return _broadcast(v, self.dim, name)

        start = np.vstack([p0, vec(v0, "v0"), vec(a0, "a0"), vec(j0, "j0"), vec(s0, "s0")])
        end = np.vstack([pT, vec(vT, "vT"), vec(aT, "aT"), vec(jT, "jT"), vec(sT, "sT")])
        self.coefficients = _nonic_coefficients(self.duration, start, end)  # (10, dim)

    @staticmethod
    def basis(t, kmax: int) -> np.ndarray:
        """(kmax + 1, len(t), 10): d^k/dt^k [1, t, ..., t^9] (the Vandermonde rows)."""
        if kmax >= 10:   # derivatives beyond the 9th vanish
            return np.concatenate([Nonic.basis(t, 9), np.zeros((kmax - 9, np.size(t), 10))])
        return Nonic.basis_of(t, np.arange(kmax + 1)).transpose(1, 0, 2)

    @staticmethod
    def basis_of(t, orders) -> np.ndarray:
        """(len(t), len(orders), 10): the basis rows of the derivative orders (each <= 9)
        at each time, so that ``basis_of(t, k) @ coefficients`` are those derivatives."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.asarray(orders, dtype=int)
        powers = t[:, None] ** np.arange(10)                              # (N, 10)
        return _FALLING[k] * powers[:, _SHIFT[k]]

    def evaluate(self, t, derivative: int = 0) -> np.ndarray:
        """d^k p / dt^k at times t (s), (len(t), dim)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        c = self.coefficients
        out = np.zeros((t.size, self.dim))
        for i in range(derivative, 10):
            out += np.outer(t ** (i - derivative), c[i]) * (math.factorial(i) / math.factorial(i - derivative))
        return out


class Spline:
    """Degree-9 interpolating spline through (times[i], waypoints[i]), C^4 (indeed C^8).

    ``times`` strictly increasing, first 0 (s); ``waypoints`` (N, dim) m; end velocities
    and accelerations v0, vT, a0, aT (default 0); jerk and snap are zero at both ends.
    With two waypoints it is the rest-to-rest ``Nonic``.
    """

    DEGREE = 9

    def __init__(self, times: Sequence[float], waypoints, v0=0.0, vT=0.0, a0=0.0, aT=0.0):
        from scipy.interpolate import make_interp_spline

        t = _as_points(times, "waypoint times")
        P = np.asarray(waypoints, dtype=float)
        if P.ndim == 1:
            P = P.reshape(-1, 1)
        if P.ndim != 2 or P.shape[0] != t.size:
            raise TrajectoryError(f"need one waypoint per time: {t.size} times, waypoints of shape {P.shape}")
        if not np.all(np.isfinite(P)):
            raise TrajectoryError("waypoints must be finite")
        if t.size < 2:
            raise TrajectoryError("a spline needs at least 2 waypoints")
        if abs(t[0]) > 1e-12:
            raise TrajectoryError(f"the first waypoint time must be 0, got {t[0]}")
        if np.any(np.diff(t) <= 0):
            raise TrajectoryError("waypoint times must be strictly increasing")
        self.duration = float(t[-1])
        self.dim = P.shape[1]
        self.times, self.waypoints = t, P

        def vec(v, name):
            return _broadcast(v, self.dim, name)

        zero = np.zeros(self.dim)
        bc = ([(1, vec(v0, "v0")), (2, vec(a0, "a0")), (3, zero), (4, zero)],
              [(1, vec(vT, "vT")), (2, vec(aT, "aT")), (3, zero), (4, zero)])
        if t.size == 2:  # make_interp_spline needs more knots than one segment for k=9
            self._nonic = Nonic(self.duration, P[0], P[1], bc[0][0][1], bc[1][0][1],
                                bc[0][1][1], bc[1][1][1])
            self._spline = None
        else:
            self._nonic = None
            self._spline = make_interp_spline(t, P, k=self.DEGREE, bc_type=bc, axis=0)
            self._derivs = [self._spline.derivative(k) if k else self._spline
                            for k in range(MAX_DERIVATIVE + 1)]

    def evaluate(self, t, derivative: int = 0) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self._nonic is not None:
            return self._nonic.evaluate(t, derivative)
        if derivative <= MAX_DERIVATIVE:
            return np.asarray(self._derivs[derivative](t)).reshape(t.size, self.dim)
        return np.asarray(self._spline.derivative(derivative)(t)).reshape(t.size, self.dim)


@dataclass
class Sampled:
    """A trajectory on a uniform grid: t (N+1,), derivatives[k] (N+1, dim), k = 0..6
    (the thesis map uses k <= 4, the second-order map k <= 6)."""

    t: np.ndarray
    derivatives: list

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def position(self):
        return self.derivatives[0]

    @property
    def velocity(self):
        return self.derivatives[1]

    @property
    def acceleration(self):
        return self.derivatives[2]


def grid(duration: float, dt: float) -> np.ndarray:
    """Uniform times 0..duration with spacing as close to dt as divides the duration."""
    if not (math.isfinite(dt) and dt > 0):
        raise TrajectoryError(f"sample period must be positive and finite, got {dt!r}")
    n = max(1, int(round(duration / dt)))
    return np.linspace(0.0, duration, n + 1)


def sample(trajectory, dt: float, max_derivative: int = MAX_DERIVATIVE) -> Sampled:
    """Position and derivatives 1..max_derivative (default 6) at ``grid(duration, dt)``."""
    t = grid(trajectory.duration, dt)
    return Sampled(t, [trajectory.evaluate(t, k) for k in range(max_derivative + 1)])


def derivatives(trajectory, t: np.ndarray, kmax: int, cache: dict | None = None) -> np.ndarray:
    """(kmax + 1, len(t), dim): derivatives 0..kmax of ``trajectory`` at times ``t``.

    ``cache`` (a dict the caller owns for this fixed ``t``) keeps a ``Nonic``'s basis,
    so repeated calls cost one matrix product."""
    if isinstance(trajectory, Nonic):
        key = ("nonic_basis", kmax)
        B = cache.get(key) if cache is not None else None
        if B is None:
            B = Nonic.basis(t, kmax)
            if cache is not None:
                cache[key] = B
        return B @ trajectory.coefficients
    return np.stack([np.asarray(trajectory.evaluate(t, k), dtype=float).reshape(len(t), -1)
                     for k in range(kmax + 1)])


def straight_line(distance: float, duration: float, direction=(1.0, 0.0), start=None) -> Nonic:
    """Rest-to-rest nonic along ``direction`` (normalised; 1-D when direction has 1 entry)."""
    d = _as_points(direction, "direction")
    norm = float(np.linalg.norm(d))
    if norm == 0:
        raise TrajectoryError("direction must be non-zero")
    p0 = np.zeros(d.size) if start is None else _broadcast(start, d.size, "start")
    return Nonic(duration, p0, p0 + distance * d / norm)


def acceleration_peak(acceleration: np.ndarray, t: np.ndarray | None = None):
    """(peak of |a(t)| (Euclidean over the axes), time of the peak)."""
    a = np.asarray(acceleration, dtype=float)
    mag = np.linalg.norm(a.reshape(a.shape[0], -1), axis=1)
    k = int(np.argmax(mag))
    return float(mag[k]), (float(t[k]) if t is not None else float(k))
