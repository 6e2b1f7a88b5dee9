"""Helpers for the planner experiments (thesis 1.4 and 4.3), ROS-free (bringup: they
close the loop through the simulator and the control stack).

* ``Trapezoid``: a rest-to-rest trapezoidal-velocity motion (piecewise-constant, i.e.
  discontinuous, acceleration), with the planner's trajectory interface
  (``duration``, ``dim``, ``evaluate(t, k)``; derivatives >= 3 are zero almost
  everywhere: the Dirac impulses of the jerk at the switches are what the shape map
  cannot see, which is the point of the comparison).
* ``trapezoid_like``: the trapezoid with the same distance, duration and peak
  acceleration as a given nonic.
* ``piecewise_nonic`` / ``hold_move_hold``: C^4 arm constraint trajectories through
  goal configurations, and a hold / move / hold ball motion as spline waypoints.
* ``closed_loop``: the 1.4 simulation: a shape plan tracked in the one-process closed
  loop (``ballbot_bringup.closed_loop``: the Simulator and the ControlStack, as the
  node graph wires them), with the ball's acceleration at the physics rate and the
  ball motor torques actually applied.
* metrics: ``derivative``, ``peak``, ``tracking``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Trapezoid", "trapezoid_like", "piecewise_nonic", "hold_move_hold", "closed_loop",
           "derivative", "peak", "tracking", "moving_average"]


# ----------------------------------------------------------------------------- motions
class Trapezoid:
    """Rest-to-rest trapezoidal velocity from p0 to pT in ``duration`` s with
    acceleration phases of ``t_acc`` s (t_acc = duration / 2: bang-bang)."""

    def __init__(self, duration: float, p0, pT, t_acc: float):
        self.duration = float(duration)
        self.p0 = np.atleast_1d(np.asarray(p0, dtype=float))
        self.pT = np.atleast_1d(np.asarray(pT, dtype=float))
        self.dim = self.p0.size
        if not 0 < t_acc <= 0.5 * self.duration:
            raise ValueError(f"t_acc must lie in (0, duration/2], got {t_acc}")
        self.t_acc = float(t_acc)
        d = self.pT - self.p0
        # d = a t_acc (T - t_acc)
        self.a = d / (self.t_acc * (self.duration - self.t_acc))

    def evaluate(self, t, derivative: int = 0) -> np.ndarray:
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)[:, None]
        T, ta, a = self.duration, self.t_acc, self.a[None, :]
        s1 = t <= ta
        s3 = t >= T - ta
        s2 = ~(s1 | s3)
        vmax = a * ta
        if derivative == 0:
            p1 = 0.5 * a * t**2
            p2 = 0.5 * a * ta**2 + vmax * (t - ta)
            tr = T - t
            p3 = (self.pT - self.p0)[None, :] - 0.5 * a * tr**2
            return self.p0[None, :] + np.where(s1, p1, np.where(s2, p2, p3))
        if derivative == 1:
            return np.where(s1, a * t, np.where(s2, vmax, a * (T - t)))
        if derivative == 2:
            return np.where(s1, a, np.where(s2, 0.0, -a)) * np.ones_like(t)
        return np.zeros((t.shape[0], self.dim))


def trapezoid_like(nonic, p0, pT) -> Trapezoid:
    """The trapezoid with the nonic's distance, duration and peak acceleration."""
    T = float(nonic.duration)
    t = np.linspace(0.0, T, 20001)
    a_peak = float(np.max(np.linalg.norm(nonic.evaluate(t, 2), axis=1)))
    d = float(np.linalg.norm(np.asarray(pT, float) - np.asarray(p0, float)))
    # d = a ta (T - ta)  ->  ta = (T - sqrt(T^2 - 4 d / a)) / 2
    disc = T * T - 4.0 * d / a_peak
    ta = 0.5 * (T - math.sqrt(max(disc, 0.0)))
    return Trapezoid(T, p0, pT, ta)


def _smoothstep(s, k):
    from ballbot_planner.weights import smoothstep
    return smoothstep(s, k)


def piecewise_nonic(times, goals, dt: float = 0.01):
    """C^4 rest-to-rest transitions between goal configurations.

    ``times``: increasing (t_start, t_end) pairs, one per goal after the first;
    ``goals`` (G, k): goals[0] the start, goals[i] reached at times[i-1][1], held
    between transitions. Returns t (M,), values, rates, accels (M, k), on
    [0, times[-1][1] rounded up to dt]."""
    goals = np.asarray(goals, dtype=float)
    T = float(times[-1][1])
    t = np.arange(0.0, T + 0.5 * dt, dt)
    q = np.tile(goals[0], (t.size, 1))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    for (t0, t1), g0, g1 in zip(times, goals[:-1], goals[1:]):
        h = t1 - t0
        s = (t - t0) / h
        dg = (g1 - g0)[None, :]
        q += _smoothstep(s, 0)[:, None] * dg
        qd += (_smoothstep(s, 1) / h)[:, None] * dg
        qdd += (_smoothstep(s, 2) / h**2)[:, None] * dg
    return t, q, qd, qdd


def hold_move_hold(p0, p1, t_hold0: float, t_move: float, t_hold1: float, spacing: float = 0.25):
    """Waypoints (times, (N, 2) positions) of: rest at p0 for t_hold0, a rest-to-rest
    nonic to p1 in t_move, rest for t_hold1 (dense samples: the planner's C^4 spline
    through them reproduces the piecewise motion)."""
    from ballbot_planner.trajectories import Nonic
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    T = t_hold0 + t_move + t_hold1
    n = int(round(T / spacing))
    times = np.linspace(0.0, T, n + 1)
    nonic = Nonic(t_move, p0, p1)
    tau = np.clip(times - t_hold0, 0.0, t_move)
    return times, nonic.evaluate(tau, 0)


# ----------------------------------------------------------------------------- metrics
def derivative(y, dt: float):
    """Central differences (one-sided at the ends) along axis 0."""
    return np.gradient(np.asarray(y, dtype=float), dt, axis=0)


def moving_average(y, n: int):
    y = np.asarray(y, dtype=float)
    if n <= 1:
        return y
    k = np.ones(n) / n
    if y.ndim == 1:
        return np.convolve(y, k, mode="same")
    return np.stack([np.convolve(y[:, i], k, mode="same") for i in range(y.shape[1])], 1)


def peak(y) -> float:
    y = np.asarray(y, dtype=float)
    if y.ndim == 2:
        y = np.linalg.norm(y, axis=1)
    return float(np.max(np.abs(y))) if y.size else math.nan


def tracking(t, pos, t_ref, pos_ref, t0: float):
    """Position error of pos(t) (N, 2) vs the reference pos_ref(t_ref - t0) (held after
    the end): (error norm array over t, its RMS over the reference's duration, the
    error at the last sample)."""
    t = np.asarray(t, float)
    tau = np.clip(t - t0, t_ref[0], t_ref[-1])
    ref = np.stack([np.interp(tau, t_ref, pos_ref[:, i]) for i in range(pos_ref.shape[1])], 1)
    err = np.linalg.norm(pos - ref, axis=1)
    inside = (t >= t0) & (t <= t0 + t_ref[-1])
    rms = float(np.sqrt(np.mean(err[inside] ** 2))) if np.any(inside) else math.nan
    return err, rms, float(err[-1]), ref


# ----------------------------------------------------------------------------- 1.4
@dataclass
class ClosedLoopResult:
    t_phys: np.ndarray      # physics-rate times, s
    pos: np.ndarray         # (N, 2) ball centre, m (physics rate)
    vel: np.ndarray         # (N, 2) m/s
    acc: np.ndarray         # (N, 2) m/s^2 (mean over each physics step)
    t_ctrl: np.ndarray      # control-rate times, s
    torque: np.ndarray      # (M, 2) ball motor torques tau_x, tau_y, N m (applied in that period)
    lean_cmd: np.ndarray    # (M, 2) commanded [roll, pitch], rad
    lean: np.ndarray        # (M, 2) true [roll, pitch], rad
    fallen: bool


def reference_of_plan(plan):
    """The outer loop's Reference of a ``ShapePlan`` of ballbot_3d (planned body angles
    [roll, pitch] from the plan's shape phi_x, phi_y)."""
    from ballbot_control.outer_loop import Reference
    N = plan.t.size

    def xy(a):
        out = np.zeros((N, 2))
        out[:, :a.shape[1]] = a
        return out

    ang, rat, acc = np.zeros((N, 2)), np.zeros((N, 2)), np.zeros((N, 2))
    for k, nm in enumerate(plan.shape_names):
        j = {"phi_x": 0, "phi_y": 1}[nm]
        ang[:, j], rat[:, j], acc[:, j] = plan.qs[:, k], plan.qsd[:, k], plan.qsdd[:, k]
    return Reference(plan.t, xy(plan.position), xy(plan.velocity), xy(plan.acceleration),
                     ang, rat, acc)


def closed_loop(plan, duration: float, settle: float = 0.5, rate: float = 200.0,
                t_start: float = 0.5, imu_noise: bool = False, friction: bool = True,
                hw_overrides: dict | None = None) -> ClosedLoopResult:
    """Track a ``ShapePlan`` (ballbot_3d) in the one-process closed loop
    (``closed_loop.simulate``: the Simulator and the ControlStack with the nodes'
    configuration): the robot balances at rest, the reference starts at ``t_start``,
    the run lasts ``t_start + duration + settle`` s. IMU noise is off by default
    (``imu_noise``) so that two profiles see the same deterministic sensing (encoder
    quantization stays); ``friction=False``: the frictionless model and no friction
    compensation. Records the ball acceleration at the physics rate and the ball
    motor torques actually applied."""
    from ballbot_dynamics import drive, load_params
    from .closed_loop import Follow, Mode, make_simulator, simulate

    sim = make_simulator("ballbot_3d", rate, 0, imu_noise, friction, overrides=hw_overrides)
    log = simulate(t_start + duration + settle, sim=sim, record_physics=True, friction=friction,
                   events=[(0.0, Mode("navigate")), (t_start, Follow(reference_of_plan(plan)))])
    params = load_params("ballbot_3d")
    limit = sim.config.drive.max_current
    torque = np.array([drive.currents_to_ball_torques(np.clip(c, -limit, limit), params)
                       for c in log.currents])
    ph = log.physics
    return ClosedLoopResult(ph["t"], ph["position"], ph["velocity"], ph["acceleration"],
                            log.t, torque, log.lean_command,
                            np.stack([log.truth["roll"], log.truth["pitch"]], 1), log.fallen)
