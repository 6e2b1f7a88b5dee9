"""The dynamic-constraint-based shape trajectory planner (thesis 4.2). ROS-free.

Works on any ``ballbot_dynamics`` Model with the shape-accelerated structure, using only
the model's shape Functions (``f_gamma``, ``f_gamma_jacobian``, ``shape.K_qx``) and its
position map ``f_position``; no equations of motion are derived here.

Coordinates. The planner works in the model's position variables q_x (cart position;
ball angles theta for the ballbots). The desired trajectory is given as the *ball (or
cart) position* p^d(t) in m. Every model's position map is linear,
p = P_x q_x + P_s q_s (planar ballbot: x = r (theta + phi); 3D: x = r (theta_x + phi_y),
y = r (theta_y - phi_x); cart-pole: p = x); the planner checks this. Then:

* map input (4.28/4.33): a(t) = P_x^-1 p''^d(t), the desired acceleration in q_x units
  (for the ballbots the thesis's q_x'' ~ x''/r); with arm constraints (4.2.4) the net
  a(t) - Gamma(q^c(t)) with q_su = 0 (4.36, 4.37).
* planned shape: q_s(t) = q^c(t) + W(t) K a(t), rates and accelerations from a', a''
  (and W', W'' for a blended per-phase W) analytically.
* predicted motion: q_x'' = Gamma(q_s, q_s', q_s'') (4.32) integrated twice on the
  sample grid (trapezoidal velocity, piecewise-linear acceleration for the position)
  from q_x(0) = P_x^-1 (p^d(0) - P_s q_s(0)), q_x'(0) likewise, so the predicted
  ball position p = P_x q_x + P_s q_s starts exactly on the desired one. This is exact
  for the ball position (no small-shape approximation x ~ r theta).
* objective: the sum of squared ball-position errors (m^2) at the evaluation instants
  t = 0, sse_period, 2 sse_period, ... (default 0.1 s: the 101 points of Table 4.1's
  10 Hz collocation), the same SSE the collocation baseline minimises. The thesis's
  acceleration objective (4.34) is available as ``objective="acceleration"``.
* optimisation: Levenberg-Marquardt over the entries of K_qx in the rows of the shape
  sets W uses, from K_qx at the origin (4.22/4.30), with the exact Jacobian (chain
  rule through the mapped CasADi Gamma Jacobian, one vectorised native call per
  iteration). It stops as soon as SSE <= tolerance (Table 4.1: 1e-3 m^2), or at LM
  convergence: an accepted step lowers the objective by less than
  function_tolerance (1 + objective) (default 1e-6), or max_iterations. With one
  shape set the map q_s = K a cannot remove the leading
  non-minimum-phase error (proportional to p''^d(t)), so the single-set models
  converge above 1e-3 m^2 at 10 Hz; the SSE reached is reported, never hidden.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np

from ballbot_dynamics import shape
from ballbot_dynamics.compiled import compiled

from . import weights as wlib
from .trajectories import AccelerationBoundError, Sampled, TrajectoryError, sample

__all__ = ["ShapePlanner", "ShapePlan", "AccelerationBounds", "ArmConstraint", "PlanningError",
           "double_integral"]


class PlanningError(ValueError):
    """A request the planner cannot serve (message names the field or condition)."""


@dataclass
class AccelerationBounds:
    """Peak desired ball acceleration (m/s^2) each shape set may produce (4.2.6).

    ``body``: the unactuated (body) set, about 2 m/s^2 (13.4 deg of lean). ``arm``: each
    actuated (arm) set, 0.082 m/s^2 (the thesis's bound, an arm angle of about 85 deg;
    one arm of the Table A.1 model reaches 0.075 m/s^2 at 85 deg). A set's share of the
    acceleration is W_j(t) a(t); the peak is the Euclidean norm over the axes.
    """

    body: float = 2.0
    arm: float = 0.082
    #: ball acceleration (m/s^2) allowed at an instantaneous weight switch (a trim point)
    switch: float = 0.005


@dataclass
class ArmConstraint:
    """Prescribed trajectories of some actuated shape variables (4.2.4).

    ``names`` coordinate names of the model (e.g. ["arm_left_1", "arm_right_1"]);
    ``time`` (M,) s from the plan start, covering [0, duration]; ``values``, ``rates``,
    ``accels`` (M, len(names)) rad, rad/s, rad/s^2 (rates/accels default: numerical
    derivatives of the values).
    """

    names: Sequence[str]
    time: np.ndarray
    values: np.ndarray
    rates: np.ndarray | None = None
    accels: np.ndarray | None = None


@dataclass
class ShapePlan:
    """A planned shape trajectory and the predicted feasible position trajectory."""

    model: str
    shape_names: list
    position_names: list
    t: np.ndarray                 # (N,) s
    qs: np.ndarray                # (N, n_s) planned shape, rad
    qsd: np.ndarray
    qsdd: np.ndarray
    qx: np.ndarray                # (N, n_x) predicted position variables
    qxd: np.ndarray
    qxdd: np.ndarray
    position: np.ndarray          # (N, n_x) predicted ball/cart position, m
    velocity: np.ndarray
    acceleration: np.ndarray
    desired: np.ndarray           # (N, n_x) desired position, m
    K: np.ndarray                 # (n_s, n_x) optimised K_qx
    K0: np.ndarray                # K_qx at the origin
    sse: float                    # m^2 at the evaluation instants
    sse_initial: float            # with K0
    tolerance: float
    iterations: int
    evaluations: int
    solve_time: float
    eval_index: np.ndarray
    message: str = ""
    sse_history: list = field(default_factory=list)

    @property
    def tolerance_met(self) -> bool:
        return self.sse <= self.tolerance

    @property
    def max_error(self) -> float:
        return float(np.max(np.linalg.norm(self.position - self.desired, axis=1)))


def double_integral(a: np.ndarray, dt: float):
    """(v, p) with v(0) = p(0) = 0 along axis 0: trapezoidal v, exact p for a piecewise-
    linear a. Works on (N, ...) arrays."""
    inc_v = 0.5 * dt * (a[:-1] + a[1:])
    v = np.concatenate([np.zeros_like(a[:1]), np.cumsum(inc_v, axis=0)])
    inc_p = dt * v[:-1] + (dt * dt / 6.0) * (2.0 * a[:-1] + a[1:])
    p = np.concatenate([np.zeros_like(a[:1]), np.cumsum(inc_p, axis=0)])
    return v, p


class _MappedGamma:
    """Gamma and its Jacobian over N samples: one native CasADi call via buffers."""

    def __init__(self, f: ca.Function, N: int, ns: int, nx: int):
        self.N, self.ns, self.nx = N, ns, nx
        self.fmap = f.map(N)
        self._buf, self._eval = self.fmap.buffer()
        self.inputs = [np.zeros((N, ns)) for _ in range(3)]
        self.gamma = np.zeros((N, nx))
        self.jac = np.zeros((N, 3 * ns, nx))
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))
        self._buf.set_res(0, memoryview(self.gamma))
        self._buf.set_res(1, memoryview(self.jac))

    def __call__(self, qs, qsd, qsdd):
        self.inputs[0][:] = qs
        self.inputs[1][:] = qsd
        self.inputs[2][:] = qsdd
        self._eval()
        # jac[k] is the column-major (nx, 3 ns) Jacobian of sample k stored as (3 ns, nx)
        return self.gamma.copy(), np.swapaxes(self.jac, 1, 2).copy()


class ShapePlanner:
    """Shape trajectory planner for one model (build once, plan many times).

    ``sample_period`` (s) is the planning grid; ``sse_period`` (s) the spacing of the
    instants at which the position SSE is evaluated (a multiple of the sample period);
    ``tolerance`` (m^2) the SSE stopping criterion; ``bounds`` the 4.2.6 limits.
    ``native``: compile the Gamma Functions to C (default: when a compiler exists).
    """

    def __init__(self, model, sample_period: float = 0.01, sse_period: float = 0.1,
                 tolerance: float = 1e-3, max_iterations: int = 100,
                 bounds: AccelerationBounds | None = None, native: bool | None = None,
                 function_tolerance: float = 1e-6):
        self.model = model
        self.sample_period = float(sample_period)
        self.sse_period = float(sse_period)
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.function_tolerance = function_tolerance
        self.bounds = bounds or AccelerationBounds()
        self.ns, self.nx = len(model.shape_idx), len(model.position_idx)
        self.shape_names = [model.q_names[int(i)] for i in model.shape_idx]
        self.position_names = [model.q_names[int(i)] for i in model.position_idx]
        self.set_names = wlib.shape_set_names(model)
        self.set_positions = wlib.set_positions(model)
        self.set_is_body = [set(s.tolist()) <= set(model.unactuated_idx.tolist())
                            for s in model.shape_sets]
        self.P_x, self.P_s = self._position_map(model)
        self.P_x_inv = np.linalg.inv(self.P_x)
        self.K0 = shape.K_qx(model)
        ns, nx = self.ns, self.nx
        qs, qsd, qsdd = (ca.SX.sym(s, ns) for s in ("qs", "qsd", "qsdd"))
        g = model.f_gamma(qs, qsd, qsdd)
        d_qs, d_qsd, d_qsdd = model.f_gamma_jacobian(qs, qsd, qsdd)
        f = ca.Function(f"{model.name}_gamma_with_jacobian", [qs, qsd, qsdd],
                        [g, ca.vec(ca.horzcat(d_qs, d_qsd, d_qsdd))])
        self._f = compiled(f, native)
        self._maps: dict[int, _MappedGamma] = {}

    # -- set-up -----------------------------------------------------------------
    @staticmethod
    def _position_map(model):
        q = model.q_sym
        p = model.f_position(q)
        J = ca.jacobian(p, q)
        if ca.depends_on(J, q):
            raise PlanningError(f"model {model.name}: the position map is not linear in q")
        J = np.asarray(ca.Function("J", [q], [ca.densify(J)])(np.zeros(model.n)))
        P_x, P_s = J[:, model.position_idx], J[:, model.shape_idx]
        if P_x.shape[0] != P_x.shape[1] or abs(np.linalg.det(P_x)) < 1e-12:
            raise PlanningError(f"model {model.name}: position map not invertible in q_x")
        return P_x, P_s

    def _mapped(self, N: int) -> _MappedGamma:
        m = self._maps.get(N)
        if m is None:
            if len(self._maps) > 8:
                self._maps.clear()
            m = self._maps[N] = _MappedGamma(self._f, N, self.ns, self.nx)
        return m

    def prepare(self, durations: Sequence[float]) -> None:
        """Build the mapped Functions for these trajectory durations ahead of time."""
        for T in durations:
            self._mapped(max(1, int(round(T / self.sample_period))) + 1)

    # -- helpers ------------------------------------------------------------------
    def weight_schedule(self, weights=None) -> wlib.PhaseSchedule:
        """None: body only; (n_s,) diagonal; (n_s, n_s) matrix; or a PhaseSchedule."""
        if weights is None:
            return wlib.PhaseSchedule.constant(wlib.body_only(self.model))
        if isinstance(weights, wlib.PhaseSchedule):
            return weights
        W = np.asarray(weights, dtype=float)
        if W.ndim == 1:
            return wlib.PhaseSchedule.constant(wlib.from_diagonal(self.model, W))
        return wlib.PhaseSchedule.constant(W)

    def _constraint_samples(self, c: ArmConstraint, t: np.ndarray):
        ns, N = self.ns, t.size
        qc, qcd, qcdd = np.zeros((N, ns)), np.zeros((N, ns)), np.zeros((N, ns))
        constrained = np.zeros(ns, bool)
        if c is None or len(c.names) == 0:
            return qc, qcd, qcdd, constrained
        names = list(c.names)
        tc = np.asarray(c.time, dtype=float).ravel()
        k = len(names)
        if len(set(names)) != k:
            raise PlanningError("arm_constraint.shape_names has duplicates")
        for nm in names:
            if nm not in self.shape_names:
                raise PlanningError(f"arm_constraint: {nm!r} is not a shape variable of "
                                    f"{self.model.name} ({self.shape_names})")
            i = self.model.q_names.index(nm)
            if i in set(self.model.unactuated_idx.tolist()):
                raise PlanningError(f"arm_constraint: {nm!r} is unactuated; only actuated "
                                    "shape variables (arms) can be prescribed")
        if tc.size < 2 or np.any(np.diff(tc) <= 0) or not np.all(np.isfinite(tc)):
            raise PlanningError("arm_constraint.time must have >= 2 finite, increasing entries")

        def table(a, what):
            if a is None:
                return None
            a = np.asarray(a, dtype=float)
            if a.size != tc.size * k:
                raise PlanningError(f"arm_constraint.{what} must have {tc.size} x {k} = "
                                    f"{tc.size * k} entries, got {a.size}")
            a = a.reshape(tc.size, k)
            if not np.all(np.isfinite(a)):
                raise PlanningError(f"arm_constraint.{what} must be finite")
            return a

        vals = table(c.values, "values")
        if vals is None:
            raise PlanningError("arm_constraint.values missing")
        rates = table(c.rates, "rates")
        accels = table(c.accels, "accels")
        if tc[0] > t[0] + 1e-9 or tc[-1] < t[-1] - 1e-9:
            raise PlanningError(f"arm_constraint.time must cover [0, {t[-1]:g}] s, "
                                f"covers [{tc[0]:g}, {tc[-1]:g}]")
        if rates is None:
            rates = np.gradient(vals, tc, axis=0, edge_order=2 if tc.size > 2 else 1)
        if accels is None:
            accels = np.gradient(rates, tc, axis=0, edge_order=2 if tc.size > 2 else 1)
        for j, nm in enumerate(names):
            col = self.shape_names.index(nm)
            constrained[col] = True
            qc[:, col] = np.interp(t, tc, vals[:, j])
            qcd[:, col] = np.interp(t, tc, rates[:, j])
            qcdd[:, col] = np.interp(t, tc, accels[:, j])
        return qc, qcd, qcdd, constrained

    def check_bounds(self, t, ball_accel, W) -> None:
        """Raise AccelerationBoundError if a shape set's share exceeds its bound.

        ``ball_accel`` (N, n_x) desired (net) ball acceleration, m/s^2; W (N, n_s, n_s)."""
        A = ball_accel @ self.P_x_inv.T          # q_x units
        for j, pos in enumerate(self.set_positions):
            Wj = W[:, pos][:, :, pos]            # (N, nx, nx)
            share = np.einsum("nij,nj->ni", Wj, A) @ self.P_x.T
            mag = np.linalg.norm(share, axis=1)
            k = int(np.argmax(mag))
            if self.set_is_body[j]:
                bound, bname = self.bounds.body, "acceleration_bound_body"
            else:
                bound, bname = self.bounds.arm, "acceleration_bound_arm"
            if mag[k] > bound * (1 + 1e-9):
                raise AccelerationBoundError(
                    f"desired motion too fast: the {self.set_names[j]} shape set must produce "
                    f"a peak ball acceleration of {mag[k]:.4g} m/s^2 (at t = {t[k]:.2f} s), "
                    f"above the {bname} of {bound:g} m/s^2", bname, bound, float(mag[k]), float(t[k]))

    # -- planning -------------------------------------------------------------------
    def plan(self, desired, weights=None, arm_constraint: ArmConstraint | None = None,
             optimize: bool = True, tolerance: float | None = None,
             max_iterations: int | None = None, objective: str = "position",
             check_bounds: bool = True, function_tolerance: float | None = None) -> ShapePlan:
        """Plan the shape for ``desired`` (a trajectory object or a ``Sampled``).

        ``weights``: None (body only), a diagonal, a matrix, or a ``PhaseSchedule``.
        Stops when SSE <= ``tolerance``, or when an LM step lowers the objective by less
        than ``function_tolerance`` (1 + objective) (default 1e-6), or at convergence.
        Raises PlanningError / AccelerationBoundError / WeightError for bad input.
        """
        start = time.perf_counter()
        tol = self.tolerance if tolerance is None else float(tolerance)
        if function_tolerance is None:
            function_tolerance = self.function_tolerance
        ftol = float(function_tolerance)
        max_it = self.max_iterations if max_iterations is None else int(max_iterations)
        if objective not in ("position", "acceleration"):
            raise PlanningError(f"objective must be 'position' or 'acceleration', got {objective!r}")
        S = desired if isinstance(desired, Sampled) else sample(desired, self.sample_period)
        t = S.t
        N = t.size
        dt = float(t[1] - t[0])
        X = [np.asarray(d, dtype=float).reshape(N, -1) for d in S.derivatives]
        if X[0].shape[1] != self.nx:
            raise PlanningError(f"desired trajectory has {X[0].shape[1]} axes, model "
                                f"{self.model.name} has {self.nx} position variables")
        if not all(np.all(np.isfinite(x)) for x in X):
            raise PlanningError("desired trajectory is not finite")
        ns, nx = self.ns, self.nx
        schedule = self.weight_schedule(weights).validate(self.model, float(t[-1]))
        W, Wd, Wdd = schedule.evaluate(t)
        mapped = self._mapped(N)

        # arm constraints (4.2.4): q_x''^ac = Gamma(q^c) with q_su = 0
        qc, qcd, qcdd, constrained = self._constraint_samples(arm_constraint, t)
        Pi = self.P_x_inv
        A = [X[k] @ Pi.T for k in (2, 3, 4)]         # desired q_x'', ''', '''' (q_x units)
        if constrained.any():
            used = schedule.union()
            if np.any(used[:, constrained] > 0) or np.any(used[constrained, :] > 0):
                raise PlanningError("weights select a shape variable that arm_constraint "
                                    "prescribes; give it weight 0")
            a_ac = mapped(qc, qcd, qcdd)[0]
            a_ac1 = np.gradient(a_ac, dt, axis=0, edge_order=2)
            a_ac2 = np.gradient(a_ac1, dt, axis=0, edge_order=2)
            A = [A[0] - a_ac, A[1] - a_ac1, A[2] - a_ac2]
        if check_bounds:
            self.check_bounds(t, A[0] @ self.P_x.T, W)
            for ts in ([] if schedule.blend_time > 0 else schedule.switch_times):
                k = int(np.argmin(np.abs(t - ts)))
                acc = float(np.linalg.norm(A[0][k] @ self.P_x.T))
                if acc > self.bounds.switch:
                    raise wlib.WeightError(
                        f"instantaneous weight switch at t = {ts:g} s where the desired ball "
                        f"acceleration is {acc:.3g} m/s^2 (> {self.bounds.switch:g}): switch at a "
                        "trim point (zero acceleration) or set a blend time")

        # free parameters: K entries (r, c) of the rows of the shape sets W uses
        used = schedule.union()
        rows = [r for r in range(ns) if np.any(used[:, r] > 0)]
        params = [(r, c) for r in rows for c in range(nx)]
        npar = len(params)
        ri = np.array([p[0] for p in params], dtype=int)
        ci = np.array([p[1] for p in params], dtype=int)
        # q_s = qc + Bq theta (linear in the K entries theta); Bq (N, ns, npar)
        Bq = W[:, :, ri] * A[0][:, None, ci]
        Bqd = Wd[:, :, ri] * A[0][:, None, ci] + W[:, :, ri] * A[1][:, None, ci]
        Bqdd = (Wdd[:, :, ri] * A[0][:, None, ci] + 2.0 * Wd[:, :, ri] * A[1][:, None, ci]
                + W[:, :, ri] * A[2][:, None, ci])
        stride = max(1, int(round(self.sse_period / dt)))
        idx = np.arange(0, N, stride)
        if idx[-1] != N - 1:
            idx = np.append(idx, N - 1)
        Ps, Px = self.P_s, self.P_x
        tcol = t[:, None]
        base = X[0][0] + tcol * X[1][0]              # (N, nx)

        def evaluate(theta, jacobian=True):
            qs = qc + Bq @ theta
            qsd = qcd + Bqd @ theta
            qsdd = qcdd + Bqdd @ theta
            G, J3 = mapped(qs, qsd, qsdd)
            out = {"qs": qs, "qsd": qsd, "qsdd": qsdd, "G": G}
            vG, pG = double_integral(G, dt)
            pos = base + (qs - qs[0] - tcol * qsd[0]) @ Ps.T + pG @ Px.T
            out["pG"], out["vG"], out["pos"] = pG, vG, pos
            if objective == "position":
                res = (X[0][idx] - pos[idx]).ravel()
            else:  # thesis (4.34): q_x''^d - q_x''^p, with q_x''^d = P_x^-1 (p'' - P_s q_s'')
                res = (np.sqrt(dt) * ((X[2] - qsdd @ Ps.T) @ Pi.T - G)).ravel()
            out["res"] = res
            if jacobian and npar:
                dG = (np.matmul(J3[:, :, :ns], Bq) + np.matmul(J3[:, :, ns:2 * ns], Bqd)
                      + np.matmul(J3[:, :, 2 * ns:], Bqdd))          # (N, nx, npar)
                if objective == "position":
                    _, pdG = double_integral(dG, dt)
                    dpos = (np.einsum("ij,njp->nip", Ps, Bq[idx] - Bq[0] - tcol[idx, :, None] * Bqd[0])
                            + np.einsum("ij,njp->nip", Px, pdG[idx]))
                    out["jac"] = -dpos.reshape(-1, npar)
                else:
                    dres = -np.einsum("ij,njp->nip", Pi @ Ps, Bqdd) - dG
                    out["jac"] = (np.sqrt(dt) * dres).reshape(-1, npar)
            return out

        def sse_of(out):
            if objective == "position":
                r = out["res"]
            else:
                r = (X[0][idx] - out["pos"][idx]).ravel()
            return float(r @ r)

        theta = self.K0[ri, ci].copy()
        cur = evaluate(theta, jacobian=optimize and npar > 0)
        sse0 = sse_of(cur)
        history = [sse0]
        iterations, evaluations = 0, 1
        reason = "K_qx at the origin (not optimised)"
        if optimize and npar:
            reason = None
            if sse0 <= tol:
                reason = "tolerance met by K_qx at the origin"
            lam = None
            cost = float(cur["res"] @ cur["res"])
            while reason is None:
                if iterations >= max_it:
                    reason = f"stopped after max_iterations = {max_it}"
                    break
                J, r = cur["jac"], cur["res"]
                H = J.T @ J
                g = J.T @ r
                D = np.maximum(np.diag(H), 1e-12 * max(1.0, float(np.max(np.diag(H)))))
                if lam is None:
                    lam = 1e-3
                accepted = False
                while not accepted:
                    try:
                        step = np.linalg.solve(H + lam * np.diag(D), -g)
                    except np.linalg.LinAlgError:
                        step = None
                    if step is not None and np.all(np.isfinite(step)):
                        trial = evaluate(theta + step)
                        evaluations += 1
                        new_cost = float(trial["res"] @ trial["res"])
                        if np.isfinite(new_cost) and new_cost < cost:
                            accepted = True
                            break
                    lam *= 4.0
                    if lam > 1e12:
                        break
                iterations += 1
                if not accepted:
                    reason = "LM converged (no further decrease)"
                    break
                decrease = cost - new_cost
                prev_cost = cost
                theta, cur, cost = theta + step, trial, new_cost
                lam = max(lam / 3.0, 1e-12)
                sse = sse_of(cur)
                history.append(sse)
                if sse <= tol:
                    reason = f"tolerance met after {iterations} LM iterations"
                elif decrease < ftol * (1.0 + prev_cost):
                    reason = (f"LM converged after {iterations} iterations (objective decrease "
                              f"{decrease:.2g} < {ftol:g} (1 + objective))")
                elif decrease <= 1e-12 * prev_cost or \
                        np.linalg.norm(step) < 1e-12 * (1 + np.linalg.norm(theta)):
                    reason = f"LM converged after {iterations} iterations"
        K = self.K0.copy()
        K[ri, ci] = theta
        qs, qsd, qsdd, G = cur["qs"], cur["qsd"], cur["qsdd"], cur["G"]
        qx0 = Pi @ (X[0][0] - Ps @ qs[0])
        qxd0 = Pi @ (X[1][0] - Ps @ qsd[0])
        qxd = qxd0 + cur["vG"]
        qx = qx0 + tcol * qxd0 + cur["pG"]
        position = cur["pos"]
        velocity = qxd @ Px.T + qsd @ Ps.T
        acceleration = G @ Px.T + qsdd @ Ps.T
        sse = sse_of(cur)
        met = "met" if sse <= tol else "NOT met"
        message = (f"{reason}; SSE {sse:.3g} m^2 at {idx.size} instants (tolerance {tol:g}: {met}), "
                   f"initial {sse0:.3g}")
        return ShapePlan(self.model.name, list(self.shape_names), list(self.position_names), t,
                         qs, qsd, qsdd, qx, qxd, G.copy(), position, velocity, acceleration,
                         X[0].copy(), K, self.K0.copy(), sse, sse0, tol, iterations, evaluations,
                         time.perf_counter() - start, idx, message, history)
