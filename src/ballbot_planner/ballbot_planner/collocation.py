"""Direct-collocation baseline of Table 4.1 (thesis 4.2.8) with CasADi Opti + IPOPT. ROS-free.

The problem, on the full equations of motion of a ``ballbot_dynamics`` model:

    min   sum_k |p(q_k) - p^d(t_k)|^2                     (m^2, k = 0..N; the SSE)
    s.t.  trapezoidal collocation of x = [q, qd] with the friction-free equations of
          motion at the N+1 nodes, u piecewise linear, either
          implicit (default): node accelerations qdd as variables and
            M(q) qdd + C(q, qd) qd + G(q) - B u = 0  (``f_mass_matrix``, ``f_bias``), or
          explicit: qdd = ``Model.f_forward_dynamics``(q, qd, u) substituted,
          q_0, qd_0 = the desired start state (q_s = 0, at the desired position/velocity),

with N = 100 intervals (Table 4.1: 100 points at 10 Hz), states q, qd and controls u
(the actuated generalized forces) unbounded, the implicit form because its exact
Hessian is far cheaper for the 8-DOF model (about 5x faster there), exact first and second derivatives by
CasADi's AD, IPOPT (MUMPS) with print_level 0. The same objective and the same
evaluation instants as the shape planner (``ShapePlanner`` with sse_period = T/N).
Stopping: IPOPT's own convergence (tol 1e-8, the default), or earlier through an
iteration callback as soon as an iterate is feasible (max constraint violation <=
``feasibility_tol``) and its SSE <= ``tolerance`` (default: the shape planner's configured
``sse_tolerance``, Table 4.1's 1e-3 m^2).

Fairness of the timing: ``CollocationPlanner(model, duration)`` builds the NLP of one
duration (symbolic graph, the Opti object and the IPOPT instance, reported as
``setup_time``: the per-problem set-up); ``solve`` sets the desired trajectory (an Opti
parameter) and a cold initial guess (the desired motion with zero shape and zero input,
never the previous solution) and solves (``solve_time``). A repeated problem (warm)
costs ``solve_time``, a new duration (cold) ``setup_time + solve_time``. The shape
planner's per-problem set-up (node layout, integration rows, shape map) is part of
every ``ShapePlanner.plan``, so its warm and cold times are both ``plan`` calls.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .trajectories import Sampled, grid

__all__ = ["CollocationPlanner", "CollocationResult"]


@dataclass
class CollocationResult:
    t: np.ndarray           # (N+1,) s
    q: np.ndarray           # (N+1, n)
    qd: np.ndarray
    u: np.ndarray           # (N+1, m)
    position: np.ndarray    # (N+1, n_x) m
    desired: np.ndarray
    sse: float              # m^2
    constraint_violation: float
    iterations: int
    status: str
    success: bool
    solve_time: float
    stopped_early: bool


class _EarlyStop(ca.Callback):
    """IPOPT iteration callback: request a stop once feasible with SSE <= tolerance."""

    def __init__(self, nx: int, ng: int, planner: "CollocationPlanner"):
        ca.Callback.__init__(self)
        self._nx, self._ng = nx, ng
        self.planner = planner
        self.construct("collocation_early_stop", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n in ("f",):
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self._nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self._ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        p = self.planner
        p._iter += 1
        names = ca.nlpsol_out()
        g = np.asarray(arg[names.index("g")]).ravel()
        viol = float(np.max(np.abs(g))) if g.size else 0.0   # all constraints are g == 0
        f = float(arg[names.index("f")])
        if p._active and viol <= p.feasibility_tol and f <= p._tolerance:
            p._stopped_early = True
            return [1]
        return [0]


class CollocationPlanner:
    """Trapezoidal direct collocation over N intervals for one model and duration."""

    def __init__(self, model, duration: float, intervals: int = 100, tolerance: float | None = None,
                 feasibility_tol: float = 1e-6, ipopt_tol: float = 1e-8, max_iter: int = 500,
                 early_stop: bool = True, formulation: str = "implicit", expand: bool = True):
        t0 = time.perf_counter()
        self.model = model
        self.N = int(intervals)
        self.duration = float(duration)
        self.t = grid(self.duration, self.duration / self.N)
        if tolerance is None:        # the shape planner's SSE tolerance (one configured value)
            from .shape_planner import planner_config
            tolerance = planner_config()["sse_tolerance"]
        self.tolerance = float(tolerance)
        self.feasibility_tol = float(feasibility_tol)
        n, m, N = model.n, model.m, self.N
        nx = len(model.position_idx)
        h = self.duration / N
        opti = ca.Opti()
        Q = opti.variable(n, N + 1)
        QD = opti.variable(n, N + 1)
        U = opti.variable(m, N + 1)
        Pd = opti.parameter(nx, N + 1)
        q0 = opti.parameter(n)
        qd0 = opti.parameter(n)
        if formulation == "explicit":
            QDD = model.f_forward_dynamics.map(N + 1)(Q, QD, U)
            self.QDD = None
        elif formulation == "implicit":
            QDD = self.QDD = opti.variable(n, N + 1)
            qs, qds, qdds, us = (ca.SX.sym(k, d) for k, d in (("q", n), ("qd", n), ("qdd", n), ("u", m)))
            eom = ca.Function("eom_residual", [qs, qds, qdds, us],
                              [ca.mtimes(model.f_mass_matrix(qs), qdds) + model.f_bias(qs, qds)
                               - ca.mtimes(ca.DM(model.B), us)])
            opti.subject_to(ca.vec(eom.map(N + 1)(Q, QD, QDD, U)) == 0)
        else:
            raise ValueError(f"formulation must be 'explicit' or 'implicit', got {formulation!r}")
        self.formulation = formulation
        opti.subject_to(ca.vec(Q[:, 1:] - Q[:, :-1] - 0.5 * h * (QD[:, 1:] + QD[:, :-1])) == 0)
        opti.subject_to(ca.vec(QD[:, 1:] - QD[:, :-1] - 0.5 * h * (QDD[:, 1:] + QDD[:, :-1])) == 0)
        opti.subject_to(Q[:, 0] - q0 == 0)
        opti.subject_to(QD[:, 0] - qd0 == 0)
        pos = model.f_position.map(N + 1)(Q)
        err = pos - Pd
        opti.minimize(ca.sumsqr(err))
        self._ng = 2 * n * N + 2 * n + (n * (N + 1) if formulation == "implicit" else 0)
        self._nv = (2 * n + m + (n if formulation == "implicit" else 0)) * (N + 1)
        self._iter = 0
        self._stopped_early = False
        self._active = False
        self._tolerance = self.tolerance
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "expand": expand,
                "ipopt.tol": ipopt_tol, "ipopt.max_iter": int(max_iter)}
        if early_stop:
            self._callback = _EarlyStop(self._nv, self._ng, self)
            opts["iteration_callback"] = self._callback
        opti.solver("ipopt", opts)
        self.opti, self.Q, self.QD, self.U, self.Pd, self.q0, self.qd0 = opti, Q, QD, U, Pd, q0, qd0
        self._pos_fn = model.f_position
        # position map (linear; same check as the shape planner) for the initial guess
        from .shape_planner import ShapePlanner
        self.P_x, self.P_s = ShapePlanner._position_map(model)
        # instantiate IPOPT once (what a repeated-use planner would keep)
        self._warm_up()
        self.setup_time = time.perf_counter() - t0

    def _warm_up(self):
        n, N = self.model.n, self.N
        nx = len(self.model.position_idx)
        self.opti.set_value(self.Pd, np.zeros((nx, N + 1)))
        self.opti.set_value(self.q0, np.zeros(n))
        self.opti.set_value(self.qd0, np.zeros(n))
        self._active = False
        try:
            self.opti.solve_limited() if hasattr(self.opti, "solve_limited") else self.opti.solve()
        except RuntimeError:
            pass

    def initial_guess(self, P: np.ndarray, V: np.ndarray):
        """Desired positions/velocities in q_x (P_x^-1 p), zero shape, zero input."""
        n, m, N = self.model.n, self.model.m, self.N
        Pi = np.linalg.inv(self.P_x)
        q = np.zeros((n, N + 1))
        qd = np.zeros((n, N + 1))
        q[self.model.position_idx] = (P @ Pi.T).T
        qd[self.model.position_idx] = (V @ Pi.T).T
        return q, qd, np.zeros((m, N + 1))

    def solve(self, desired, tolerance: float | None = None) -> CollocationResult:
        """Solve for a desired trajectory object (sampled at the N+1 nodes) or ``Sampled``."""
        start = time.perf_counter()
        if isinstance(desired, Sampled):
            if desired.t.size != self.N + 1:
                raise ValueError(f"need {self.N + 1} samples, got {desired.t.size}")
            P, V = desired.position, desired.velocity
        else:
            if abs(desired.duration - self.duration) > 1e-9:
                raise ValueError(f"collocation built for {self.duration} s, trajectory lasts "
                                 f"{desired.duration} s")
            P, V = desired.evaluate(self.t, 0), desired.evaluate(self.t, 1)
        opti = self.opti
        n = self.model.n
        A = desired.acceleration if isinstance(desired, Sampled) else desired.evaluate(self.t, 2)
        q, qd, u = self.initial_guess(P, V)
        qdd = np.zeros_like(q)
        qdd[self.model.position_idx] = (A @ np.linalg.inv(self.P_x).T).T
        opti.set_value(self.Pd, P.T)
        opti.set_value(self.q0, q[:, 0])
        opti.set_value(self.qd0, qd[:, 0])
        opti.set_initial(self.Q, q)
        opti.set_initial(self.QD, qd)
        opti.set_initial(self.U, u)
        if self.QDD is not None:
            opti.set_initial(self.QDD, qdd)
        self._tolerance = self.tolerance if tolerance is None else float(tolerance)
        self._iter = 0
        self._stopped_early = False
        self._active = True
        try:
            sol = opti.solve()
            stats = sol.stats()
            value = sol.value
            ok = True
        except RuntimeError:
            stats = opti.stats()
            value = opti.debug.value
            ok = False
        self._active = False
        Q = np.asarray(value(self.Q)).reshape(n, -1)
        QD = np.asarray(value(self.QD)).reshape(n, -1)
        U = np.asarray(value(self.U)).reshape(self.model.m, -1)
        elapsed = time.perf_counter() - start
        pos = np.asarray(self._pos_fn.map(self.N + 1)(Q)).reshape(-1, self.N + 1).T
        err = pos - P
        sse = float(np.sum(err ** 2))
        # constraint violation recomputed from the solution
        QDD = np.asarray(self.model.f_forward_dynamics.map(self.N + 1)(Q, QD, U))
        h = self.duration / self.N
        d1 = Q[:, 1:] - Q[:, :-1] - 0.5 * h * (QD[:, 1:] + QD[:, :-1])
        d2 = QD[:, 1:] - QD[:, :-1] - 0.5 * h * (QDD[:, 1:] + QDD[:, :-1])
        viol = float(max(np.max(np.abs(d1)), np.max(np.abs(d2)), np.max(np.abs(Q[:, 0] - q[:, 0])),
                         np.max(np.abs(QD[:, 0] - qd[:, 0]))))
        status = str(stats.get("return_status", ""))
        success = (ok or self._stopped_early) and viol <= max(self.feasibility_tol, 1e-6) * 10
        return CollocationResult(self.t.copy(), Q.T, QD.T, U.T, pos, P.copy(), sse, viol,
                                 int(stats.get("iter_count", self._iter)), status, bool(success),
                                 elapsed, self._stopped_early)
