"""Helpers for the planner experiments (thesis 1.4 and 4.3), ROS-free.

* ``Trapezoid``: a rest-to-rest trapezoidal-velocity motion (piecewise-constant, i.e.
  discontinuous, acceleration), with the planner's trajectory interface
  (``duration``, ``dim``, ``evaluate(t, k)``; derivatives >= 3 are zero almost
  everywhere: the Dirac impulses of the jerk at the switches are what the shape map
  cannot see, which is the point of the comparison).
* ``trapezoid_like``: the trapezoid with the same distance, duration and peak
  acceleration as a given nonic.
* ``piecewise_nonic`` / ``hold_move_hold``: C^4 arm constraint trajectories through
  goal configurations, and a hold / move / hold ball motion as spline waypoints.
* ``closed_loop``: the 1.4 simulation without ROS: the hw_sim ``Simulator`` core
  (nonlinear 3D model, friction, current saturation, drive Jacobian) closed with the
  ``ballbot_control`` cores exactly as the node graph wires them (``OuterLoop``
  trajectory law = planned shape + saturated PD compensation, ``BalanceController``
  using the outer loop's command of the previous tick, ``StateEstimator`` on the
  simulated IMU and quantized encoders, all with the nodes' configuration files).
  IMU noise is off by default (``imu_noise=False``) so that both profiles see the same,
  deterministic sensing; encoder quantization stays. Records the ball acceleration at
  the physics rate (from the integrator's velocity increments) and the ball motor
  torques actually applied. ``friction=False``: the frictionless model (hw_sim
  ``friction`` false) and no friction compensation in the balance controller.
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
    from .weights import smoothstep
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
    from .trajectories import Nonic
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


def closed_loop(plan, duration: float, settle: float = 0.5, rate: float = 200.0,
                physics_rate: int = 1000, t_start: float = 0.5,
                imu_noise: bool = False, friction: bool = True,
                hw_overrides: dict | None = None) -> ClosedLoopResult:
    """Track a ``ShapePlan`` (ballbot_3d) with the control cores on the Simulator core.

    The robot starts balancing at rest; the reference starts at ``t_start``; the run
    lasts ``t_start + duration + settle`` s. Controller settings are the nodes' config
    defaults (ballbot_control/config/*.yaml)."""
    from ballbot_control import lqr
    from ballbot_control.balance import BalanceController, BodyState
    from ballbot_control.estimator import StateEstimator
    from ballbot_control.outer_loop import OuterLimits, OuterLoop, Reference
    from ballbot_dynamics import drive, load_params
    from ballbot_common.node_params import node_defaults
    from ballbot_hw_sim.simulator import Simulator, default_config

    dt = 1.0 / rate
    cfg = default_config({"model": "ballbot_3d", "control_rate": int(rate),
                          "physics_rate": int(physics_rate), "initial.legs_down": False,
                          "initial.x": 0.0, "initial.y": 0.0, "lockstep": False,
                          "friction": bool(friction),
                          **({} if imu_noise else {"imu.orientation_noise": 0.0,
                                                   "imu.gyro_noise": 0.0,
                                                   "imu.accel_noise": 0.0}),
                          **(hw_overrides or {})})
    sim = Simulator(cfg, load_grid=False)
    bc = node_defaults("ballbot_control", "balance_controller")
    oc = node_defaults("ballbot_control", "outer_loop")
    ec = node_defaults("ballbot_control", "state_estimator")
    design = lqr.design("ballbot_3d", lqr.load_design(bc["design_file"]), dt,
                        outer_lag=bool(bc["outer_loop_lag"]))
    params = load_params("ballbot_3d")
    fv, fc = (bc["friction_viscous"], bc["friction_coulomb"]) if friction else (0.0, 0.0)
    bal = BalanceController(design, params, bc["max_current"], bc["integral_limit"], fv, fc,
                            bc["friction_smoothing"], bc["use_feedforward"],
                            bc["friction_torque_smoothing"])
    limits = OuterLimits(oc["max_lean"], oc["max_lean_trajectory"], oc["max_compensation"],
                         oc["max_position_error"], oc["max_velocity"], oc["max_accel"],
                         oc["max_jerk"], oc["velocity_gain"])
    outer = OuterLoop(design, limits, None)
    est = StateEstimator(float(params["r"]), ec["velocity_filter_tau"], ec["rate_filter_tau"],
                         ec["yaw_rate_from_gyro"])
    outer.keep_station(np.zeros(2))
    N = plan.t.size

    def xy(a):
        out = np.zeros((N, 2))
        out[:, :a.shape[1]] = a
        return out

    names = list(plan.shape_names)
    ang = np.zeros((N, 2)); rat = np.zeros((N, 2)); acc = np.zeros((N, 2))
    for k, nm in enumerate(names):
        j = {"phi_x": 0, "phi_y": 1}[nm]
        ang[:, j], rat[:, j], acc[:, j] = plan.qs[:, k], plan.qsd[:, k], plan.qsdd[:, k]
    ref = Reference(plan.t, xy(plan.position), xy(plan.velocity), xy(plan.acceleration),
                    ang, rat, acc)
    r = float(params["r"])
    pl = sim.plant
    ix, iy, px, py = pl.i_theta[0], pl.i_theta[1], pl.i_phi_x, pl.i_phi_y
    n_ctrl = int(round((t_start + duration + settle) * rate))
    sub = sim.substeps
    T_ph, P, V, A = [], [], [], []
    T_c, TQ, LC, L = [], [], [], []
    cmd_prev = None
    started = False
    lag = bool(bc["outer_loop_lag"])
    meas = sim.measurement
    for k in range(n_ctrl):
        t = k * dt
        joints = {n: (float(pp), float(vv)) for n, pp, vv in
                  zip(meas.joint_names, meas.joint_position, meas.joint_velocity)}
        s = est.update(meas.stamp_ns, meas.imu.orientation, meas.imu.angular_velocity, joints)
        p, v = np.array([s.x, s.y]), np.array([s.vx, s.vy])
        if not started and t >= t_start - 1e-9:
            outer.follow(ref, t)
            started = True
        cmd = outer.step(t, p, v, dt)
        use = (cmd_prev if lag else cmd) or cmd
        body = BodyState(s.roll, s.pitch, s.roll_rate, s.pitch_rate, s.theta_x_rate,
                         s.theta_y_rate)
        currents = bal.step(body, use, dt)
        cmd_prev = cmd
        sim.set_ball_currents(currents)
        q = sim.q
        T_c.append(t)
        LC.append((use.roll, use.pitch))
        L.append((q[px], q[py]))
        for _ in range(sub):
            sim.step(1)
            q, qd, qdd = sim.q, sim.qd, sim.qdd
            T_ph.append(sim.time)
            P.append((r * (q[ix] + q[py]), r * (q[iy] - q[px])))
            V.append((r * (qd[ix] + qd[py]), r * (qd[iy] - qd[px])))
            A.append((r * (qdd[ix] + qdd[py]), r * (qdd[iy] - qdd[px])))
        # the currents the simulator applied in this period (after its saturation)
        TQ.append(drive.currents_to_ball_torques(np.asarray(sim.applied["currents"]), params))
        # the sensors of the next control tick (Simulator.step_control without its
        # physics loop, which ran above one physics step at a time)
        meas = sim.measurement = sim._measure()
        if sim.status == "fallen":
            break
    return ClosedLoopResult(np.array(T_ph), np.array(P), np.array(V), np.array(A),
                            np.array(T_c), np.array(TQ), np.array(LC), np.array(L),
                            sim.status == "fallen")
