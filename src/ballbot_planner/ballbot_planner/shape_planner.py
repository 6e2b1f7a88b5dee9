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
* shape map, ``shape_map``:
  - ``"thesis"`` (4.33): q_s(t) = q^c + W(t) K a(t), rates and accelerations from a', a''
    (and W', W'' for a blended per-phase W) analytically; K starts at K_qx (4.22/4.30).
  - ``"second_order"`` (the default; beyond the thesis): q_s = q^c + W (K a + K2 a''),
    rates and accelerations from a''' and a'''' (desired derivatives up to the 6th; the
    nonic and the degree-9 spline have them). Why: linearised at the origin,
    q_x'' = K_qs q_s + D2 q_s'' (D2 = -M_sux^-1 M_sus, the q_s' term vanishes), and the
    ball moves p'' = P_x q_x'' + P_s q_s'', so the ball acceleration is
    P_x (K_qs q_s + E q_s'') with E = D2 + P_x^-1 P_s. The thesis's q_s = K a therefore
    leaves the error P_x E K a'' in p'', i.e. a ball-position error P_x E K a(t)
    proportional to the desired acceleration (the non-minimum-phase zero dynamics:
    q_x''^p ~ a - (M_susu/M_sux) K a''). The stable (non-causal) inversion of the
    linear model is the series q_s = K a - K E K a'' + K E K E K a'''' - ...; its exact
    second-order term K2_0 = -K E W K (rows of each shape set: -K_j E W K, so
    K_qs W K2_0 = -E W K for the block weights of 4.2.7; a per-phase W uses for each
    set the average of W(t) weighted by that set's share) is the initial guess, and LM
    optimises K and K2 together. The residual drops from O(a) to O(a'') plus the
    nonlinear terms: SSE well below 1e-3 m^2 on all four models for Table 4.1's motion.
    Price: the planned shape rate starts at W K2 a'''(0), not 0 (a rest-to-rest nonic
    has p^(5)(0) != 0); the plan's own initial state accounts for it.
* predicted motion: q_x'' = Gamma(q_s, q_s', q_s'') (4.32) integrated twice from
  q_x(0) = P_x^-1 (p^d(0) - P_s q_s(0)), q_x'(0) likewise, so the predicted ball
  position p = P_x q_x + P_s q_s starts exactly on the desired one (exact for the ball
  position: no small-shape approximation x ~ r theta). The integration is fourth order
  (``quadrature``: the exact double integral of the piecewise-cubic interpolant of
  Gamma), so Gamma is only evaluated at *integration nodes*: the evaluation instants,
  refined to at least ``integration_intervals`` (100) intervals (for Table 4.1's 10 s
  motion: the 101 evaluation instants themselves); with a per-phase W or arm
  constraints every sample instant is a node.
* objective: the sum of squared ball-position errors (m^2) at the evaluation instants
  t = 0, sse_period, 2 sse_period, ... (default 0.1 s: the 101 points of Table 4.1's
  10 Hz collocation), the same SSE the collocation baseline minimises. The thesis's
  acceleration objective (4.34) is available as ``objective="acceleration"``.
* fast path (``residual``): per (model, shape map, free K rows, node layout) ONE
  compiled CasADi Function returns the residual vector and its Jacobian w.r.t. the free
  K (and K2) entries in one native call (Gamma mapped over the nodes, the double
  integration as a constant linear map), together with J^T J, J^T r and the LM step for
  the current damping; its cost is paid once (``prepare``, reported as set-up time; the
  C library is cached on disk). ``compile_layouts=False`` (the service) uses, for
  durations not prepared, a per-node compiled Function in a VM wrapper instead.
* optimisation: a small Levenberg-Marquardt loop in numpy over the entries of K (and
  K2) in the rows of the shape sets W uses (1-24 unknowns, nearly linear: typically one
  iteration, two native calls). The first evaluation is residual-only when the last
  plan of the same structure met the tolerance with its initial guess; a trial step
  the linear model predicts to meet the tolerance is evaluated residual-only. It stops as
  soon as SSE <= tolerance (Table 4.1: 1e-3 m^2), or at convergence: the Gauss-Newton
  model predicts, or an accepted step achieves, a decrease below function_tolerance
  (1 + objective) (default 1e-6), or max_iterations. With one shape set the thesis map
  cannot remove the leading error (proportional to p''^d(t)), so the single-set models
  converge above 1e-3 m^2 at 10 Hz with ``"thesis"``; the SSE reached is reported.
* output: the ``ShapePlan`` holds K, K2, the SSE and the fast path's predicted ball
  position at the evaluation instants (``eval_position``); the arrays on the sample grid
  (shape, predicted q_x, ball position/velocity/acceleration, desired) are computed on
  first access (one Gamma evaluation per sample, fourth-order integration), so a
  caller that needs only the gains or the evaluation instants does not pay for them.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np
from scipy.linalg.lapack import dposv as _posv

from ballbot_dynamics import shape
from ballbot_dynamics.compiled import compiled

from . import weights as wlib
from .quadrature import Quadrature
from .residual import ResidualFunction, n_derivatives, node_function
from .trajectories import AccelerationBoundError, Nonic, Sampled, TrajectoryError, derivatives

__all__ = ["ShapePlanner", "ShapePlan", "AccelerationBounds", "ArmConstraint", "PlanningError",
           "double_integral", "SHAPE_MAPS"]

SHAPE_MAPS = ("second_order", "thesis")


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


class ShapePlan:
    """A planned shape trajectory and the predicted feasible position trajectory.

    Always present: ``model, shape_names, position_names, shape_map, K`` (n_s, n_x)
    optimised K, ``K0`` its initial guess (K_qx at the origin), ``K2``/``K2_0`` the
    second-order gains (zeros for the thesis map), ``sse`` (m^2 at the evaluation
    instants), ``sse_initial`` (with the initial guess), ``tolerance``, ``iterations``,
    ``evaluations`` (native residual calls), ``solve_time`` (s), ``eval_index`` (sample
    indices of the evaluation instants), ``eval_t``, ``eval_position`` (the fast path's
    predicted ball position there, (N_e, n_x) m), ``node_index`` (the integration
    nodes), ``reason`` / ``message`` (why it stopped), ``sse_history``.

    On the sample grid, computed on first access: ``t`` (N,) s, ``qs, qsd, qsdd`` (N, n_s)
    planned shape (rad, rad/s, rad/s^2), ``qx, qxd, qxdd`` (N, n_x) predicted position
    variables, ``position, velocity, acceleration`` (N, n_x) predicted ball/cart motion
    (m, m/s, m/s^2), ``desired`` (N, n_x) desired position.
    """

    GRID_FIELDS = ("t", "qs", "qsd", "qsdd", "qx", "qxd", "qxdd", "position", "velocity",
                   "acceleration", "desired")

    def __init__(self, materialize=None, **fields):
        self.__dict__.update(fields)
        self.__dict__["_materialize"] = materialize

    def __getattr__(self, name):
        if name in ShapePlan.GRID_FIELDS:
            fill = self.__dict__.get("_materialize")
            if fill is not None:
                self.__dict__.update(fill())
                self.__dict__["_materialize"] = None
                return self.__dict__[name]
        raise AttributeError(name)

    @property
    def tolerance_met(self) -> bool:
        return self.sse <= self.tolerance

    @property
    def message(self) -> str:
        """Why the optimisation stopped and the SSE reached (formatted on access)."""
        met = "met" if self.sse <= self.tolerance else "NOT met"
        return (f"{self.shape_map} map: {self.reason}; SSE {self.sse:.3g} m^2 at "
                f"{len(self.eval_index)} instants (tolerance {self.tolerance:g}: {met}), "
                f"initial {self.sse_initial:.3g}")

    @property
    def max_error(self) -> float:
        return float(np.max(np.linalg.norm(self.position - self.desired, axis=1)))


def double_integral(a: np.ndarray, dt: float):
    """(v, p) with v(0) = p(0) = 0 along axis 0: trapezoidal v, exact p for a piecewise-
    linear a. Works on (N, ...) arrays. (A second-order reference; the planner itself
    integrates to fourth order with ``quadrature.Quadrature``.)"""
    inc_v = 0.5 * dt * (a[:-1] + a[1:])
    v = np.concatenate([np.zeros_like(a[:1]), np.cumsum(inc_v, axis=0)])
    inc_p = dt * v[:-1] + (dt * dt / 6.0) * (2.0 * a[:-1] + a[1:])
    p = np.concatenate([np.zeros_like(a[:1]), np.cumsum(inc_p, axis=0)])
    return v, p


class _MappedGamma:
    """Gamma over N samples (no derivatives): one native CasADi call via buffers."""

    def __init__(self, f: ca.Function, N: int, ns: int, nx: int):
        self.fmap = f.map(N)
        self._buf, self._eval = self.fmap.buffer()
        self.inputs = [np.zeros((N, ns)) for _ in range(3)]
        self.gamma = np.zeros((N, nx))
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))
        self._buf.set_res(0, memoryview(self.gamma))

    def __call__(self, qs, qsd, qsdd):
        self.inputs[0][:] = qs
        self.inputs[1][:] = qsd
        self.inputs[2][:] = qsdd
        self._eval()
        return self.gamma.copy()


@dataclass
class _Layout:
    key: tuple
    nodes: np.ndarray       # sample indices of the integration nodes
    eval_index: np.ndarray  # sample indices of the evaluation instants
    eval_pos: np.ndarray    # their positions in ``nodes``


@dataclass
class _Weights:
    """A validated weight schedule with what the planner derives from it."""

    schedule: wlib.PhaseSchedule
    rows: list              # shape rows the schedule ever uses
    set_blocks: list        # constant W: P_x W_jj per shape set (for the bound check)
    W: np.ndarray | None    # constant W, or None for a per-phase schedule
    K2_0: np.ndarray | None = None   # second-order initial gain for a constant W
    bound_blocks: np.ndarray | None = None   # stacked P_x W_jj^T of the used sets
    bound_limits: np.ndarray | None = None   # (0.9 bound_j)^2
    bound_gain: float = math.inf


class ShapePlanner:
    """Shape trajectory planner for one model (build once, plan many times).

    ``sample_period`` (s) is the planning grid (the output's); ``sse_period`` (s) the
    spacing of the instants at which the position SSE is evaluated (a multiple of the
    sample period); ``tolerance`` (m^2) the SSE stopping criterion; ``bounds`` the 4.2.6
    limits; ``shape_map`` ``"second_order"`` (default) or ``"thesis"`` (see the module
    docstring); ``integration_intervals`` the minimum number of integration intervals.
    ``native``: compile the residual Functions to C (default: when a compiler exists).
    ``compile_layouts``: compile a whole residual Function for every new node layout
    (duration) on first use (default); False: layouts not built by ``prepare`` use the
    per-node compiled Function with a VM wrapper (slower per call, no compile latency).
    """

    def __init__(self, model, sample_period: float = 0.01, sse_period: float = 0.1,
                 tolerance: float = 1e-3, max_iterations: int = 100,
                 bounds: AccelerationBounds | None = None, native: bool | None = None,
                 function_tolerance: float = 1e-6, shape_map: str = "second_order",
                 integration_intervals: int = 100, compile_layouts: bool = True):
        self.model = model
        self.sample_period = float(sample_period)
        self.sse_period = float(sse_period)
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.function_tolerance = function_tolerance
        self.shape_map = self._check_map(shape_map)
        self.integration_intervals = max(1, int(integration_intervals))
        self.native = native
        self.compile_layouts = bool(compile_layouts)
        self.bounds = bounds or AccelerationBounds()
        self.ns, self.nx = len(model.shape_idx), len(model.position_idx)
        self.shape_names = [model.q_names[int(i)] for i in model.shape_idx]
        self.position_names = [model.q_names[int(i)] for i in model.position_idx]
        self.set_names = wlib.shape_set_names(model)
        self.set_positions = wlib.set_positions(model)
        self.set_is_body = [set(s.tolist()) <= set(model.unactuated_idx.tolist())
                            for s in model.shape_sets]
        self.set_bounds = [self.bounds.body if b else self.bounds.arm for b in self.set_is_body]
        self.P_x, self.P_s = self._position_map(model)
        self.P_x_inv = np.linalg.inv(self.P_x)
        self.K0 = shape.K_qx(model)
        # linearisation at the origin: Gamma ~ K_qs q_s + D1 q_s' + D2 q_s''
        z = np.zeros(self.ns)
        _, D1, D2 = (np.asarray(j) for j in model.f_gamma_jacobian(z, z, z))
        self.D1, self.D2 = D1, D2
        #: ball-acceleration error per unit q_s'' in q_x units: p'' = P_x (K_qs q_s + E q_s'')
        self.E = D2 + self.P_x_inv @ self.P_s
        self._I_Pi = np.hstack([np.eye(self.nx), self.P_x_inv.T])
        self.K0.flags.writeable = False
        self.shape_names = tuple(self.shape_names)
        self.position_names = tuple(self.position_names)
        self._gamma_f = None
        self._maps: dict[int, _MappedGamma] = {}
        self._layouts: dict[tuple, _Layout] = {}
        self._residuals: dict[tuple, ResidualFunction] = {}
        self._bases: dict[tuple, dict] = {}
        self._weights: dict = {}
        self._quadratures: dict[int, Quadrature] = {}
        self._param_cache: dict = {}

    @staticmethod
    def _check_map(shape_map: str) -> str:
        if shape_map not in SHAPE_MAPS:
            raise PlanningError(f"shape_map must be one of {list(SHAPE_MAPS)}, got {shape_map!r}")
        return shape_map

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
            if self._gamma_f is None:
                # renamed: a C function called "gamma" clashes with the C library's gamma()
                args = [ca.SX.sym(n, self.ns) for n in ("qs", "qsd", "qsdd")]
                self._gamma_f = compiled(ca.Function(f"{self.model.name}_planner_gamma", args,
                                                     [self.model.f_gamma(*args)]), self.native)
            if len(self._maps) > 8:
                self._maps.clear()
            m = self._maps[N] = _MappedGamma(self._gamma_f, N, self.ns, self.nx)
        return m

    def _quadrature(self, N: int) -> Quadrature:
        q = self._quadratures.get(N)
        if q is None:
            if len(self._quadratures) > 8:
                self._quadratures.clear()
            q = self._quadratures[N] = Quadrature(np.arange(N))
        return q

    def _layout(self, N: int, stride: int, dense: bool) -> _Layout:
        key = (N, stride, dense)
        lay = self._layouts.get(key)
        if lay is None:
            idx = np.arange(0, N, stride)
            if idx[-1] != N - 1:
                idx = np.append(idx, N - 1)
            if dense:
                nodes = np.arange(N)
            else:
                target = max(1, (N - 1) // self.integration_intervals)
                sub = max(d for d in range(1, stride + 1) if stride % d == 0 and d <= target)
                nodes = np.union1d(np.arange(0, N, sub), idx)
            lay = self._layouts[key] = _Layout(key, nodes, idx, np.searchsorted(nodes, idx))
        return lay

    def _grid(self, duration: float):
        N = max(1, int(round(duration / self.sample_period))) + 1
        return N, duration / (N - 1)

    def _params(self, rows, shape_map):
        key = (tuple(rows), shape_map)
        params = self._param_cache.get(key)
        if params is not None:
            return params
        params = [(0, r, c) for r in rows for c in range(self.nx)]
        if shape_map == "second_order":
            params += [(1, r, c) for r in rows for c in range(self.nx)]
        params = self._param_cache[key] = tuple(params)
        return params

    def _residual(self, shape_map, params, lay: _Layout, whole: bool | None = None
                  ) -> ResidualFunction:
        key = (shape_map, params, lay.key)
        R = self._residuals.get(key)
        if whole is None:
            whole = self.compile_layouts
        if R is None or (whole and not R.whole):
            if len(self._residuals) > 16:
                self._residuals.pop(next(iter(self._residuals)))
            R = self._residuals[key] = ResidualFunction(
                self.model, self.P_x, self.P_s, shape_map, params, lay.nodes, lay.eval_pos,
                self.native, whole=whole)
        return R

    def prepare(self, durations: Sequence[float], weights=None, shape_map: str | None = None,
                arm_constraint: bool = False, node_functions: bool = False) -> None:
        """Build (compile or load) the residual Functions for these trajectory durations
        and this weight pattern ahead of time (the one-time set-up cost); with
        ``node_functions`` also the per-node Functions that unprepared durations use
        when ``compile_layouts`` is False."""
        form = self._check_map(shape_map or self.shape_map)
        info = self._weight_info(weights)
        if node_functions:
            for jac in (False, True):
                node_function(self.model, form, self._params(info.rows, form), self.ns,
                              self.nx, jac, self.native)
        for T in durations:
            N, h = self._grid(float(T))
            stride = max(1, int(round(self.sse_period / h)))
            dense = info.W is None or arm_constraint
            lay = self._layout(N, stride, dense)
            self._residual(form, self._params(info.rows, form), lay, whole=True)
            if dense:
                self._mapped(N)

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

    def _weight_info(self, weights, duration: float | None = None) -> _Weights:
        """Validated schedule (constant weights are validated once and cached)."""
        if weights is None:
            key = None
        elif isinstance(weights, wlib.PhaseSchedule):
            if not weights.is_constant:
                schedule = weights.validate(self.model, duration)
                return _Weights(schedule, self._rows(schedule), [], None)
            key = ("W", np.asarray(weights.weights[0], dtype=float).tobytes())
        else:
            W = np.asarray(weights, dtype=float)
            key = (W.ndim, W.tobytes())
        info = self._weights.get(key)
        if info is None:
            schedule = self.weight_schedule(weights).validate(self.model, duration)
            W = schedule.weights[0]
            blocks = [self.P_x @ W[np.ix_(pos, pos)] for pos in self.set_positions]
            # max_j lambda_max(block_j^T block_j) / (0.9 bound_j)^2 (the quick bound test)
            gain = max(float(np.linalg.norm(b, 2)) ** 2 / (0.9 * bound) ** 2
                       for b, bound in zip(blocks, self.set_bounds))
            if len(self._weights) > 32:
                self._weights.clear()
            info = self._weights[key] = _Weights(schedule, self._rows(schedule), blocks, W)
            info.bound_gain = gain
        return info

    def _rows(self, schedule):
        used = schedule.union()
        return [r for r in range(self.ns) if np.any(used[:, r] > 0)]

    def second_order_gain(self, W, Wn=None) -> np.ndarray:
        """K2_0 (n_s, n_x), the exact second-order term of the stable inversion of the
        linearised dynamics: rows of shape set j = -K_j E Wbar_j K (Wbar_j = W for a
        constant W; for per-node weights Wn (N, n_s, n_s) the average weighted by set
        j's share)."""
        K = self.K0
        if Wn is None:
            return -K @ self.E @ W @ K
        K2 = np.zeros_like(K)
        for pos in self.set_positions:
            share = np.einsum("nii->n", Wn[:, pos][:, :, pos])
            if share.sum() <= 0:
                continue
            Wbar = np.tensordot(share, Wn, axes=1) / share.sum()
            K2[pos] = -K[pos] @ self.E @ Wbar @ K
        return K2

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
             check_bounds: bool = True, function_tolerance: float | None = None,
             shape_map: str | None = None, initial=None) -> ShapePlan:
        """Plan the shape for ``desired`` (a trajectory object or a ``Sampled``).

        ``weights``: None (body only), a diagonal, a matrix, or a ``PhaseSchedule``.
        ``shape_map``: ``"second_order"`` / ``"thesis"`` (default: the planner's).
        ``initial``: (K, K2) (n_s, n_x) initial gains instead of (K_qx, K2_0) (e.g. a
        previous plan's; with ``optimize=False`` the plan for exactly these gains).
        Stops when SSE <= ``tolerance``, or when the Gauss-Newton model predicts, or an
        LM step achieves, a decrease below ``function_tolerance`` (1 + objective)
        (default 1e-6), or at ``max_iterations``.
        Raises PlanningError / AccelerationBoundError / WeightError for bad input.
        """
        start = time.perf_counter()
        form = self.shape_map if shape_map is None else self._check_map(shape_map)
        tol = self.tolerance if tolerance is None else float(tolerance)
        ftol = float(self.function_tolerance if function_tolerance is None else function_tolerance)
        max_it = self.max_iterations if max_iterations is None else int(max_iterations)
        if objective not in ("position", "acceleration"):
            raise PlanningError(f"objective must be 'position' or 'acceleration', got {objective!r}")
        nd = n_derivatives(form)
        kmax = 4 if form == "thesis" else 6              # desired derivatives 0..kmax
        ns, nx = self.ns, self.nx
        Pi, Px, Ps = self.P_x_inv, self.P_x, self.P_s
        sampled = isinstance(desired, Sampled)
        if sampled:
            t_fine = np.asarray(desired.t, dtype=float)
            N = t_fine.size
            if N < 2:
                raise PlanningError("a sampled desired trajectory needs >= 2 samples")
            h = float(t_fine[1] - t_fine[0])
            duration = float(t_fine[-1] - t_fine[0])
            if len(desired.derivatives) < kmax + 1:
                raise PlanningError(f"shape_map {form!r} needs derivatives 0..{kmax} of the "
                                    f"desired trajectory; the Sampled one has "
                                    f"{len(desired.derivatives)}")
        else:
            duration = float(desired.duration)
            N, h = self._grid(duration)
            t_fine = None
        constraint = arm_constraint if (arm_constraint is not None
                                        and len(arm_constraint.names) > 0) else None
        info = self._weight_info(weights, duration)
        schedule = info.schedule
        dense = info.W is None or constraint is not None
        stride = max(1, int(round(self.sse_period / h)))
        lay = self._layout(N, stride, dense)
        nodes = lay.nodes
        t_nodes = h * nodes
        # desired motion at the nodes: An (Nn, nd, nx) = a, a', a'' (q_x units) and, for
        # the second-order map, the K2 input b, b', b'' = a'', a^(3), a^(4); positions at the
        # evaluation instants pd (Ne, nx); p(0), p'(0) pv0 (2, nx)
        rows = [2, 3, 4] if form == "thesis" else [2, 3, 4, 4, 5, 6]
        bkey = (lay.key, h, form)
        ctx = self._bases.get(bkey)
        if ctx is None:
            if len(self._bases) > 16:
                self._bases.clear()
            ctx = self._bases[bkey] = {"eval_t": t_nodes[lay.eval_pos]}
        if isinstance(desired, Nonic) and desired.dim == nx:
            c = desired.coefficients
            if not math.isfinite(c.sum()):
                raise PlanningError("desired trajectory is not finite")
            Ball = ctx.get("Ball")
            if Ball is None:        # one basis: [a rows (Nn nd); eval positions; p(0); p'(0)]
                B = Nonic.basis(t_nodes, kmax)
                Bn = np.ascontiguousarray(np.swapaxes(B[rows], 0, 1)).reshape(-1, 10)
                Ball = ctx["Ball"] = np.vstack([Bn, B[0][lay.eval_pos], B[0][:1], B[1][:1]])
            Y = Ball @ (c @ self._I_Pi)                     # [ball units | q_x units]
            nn = nodes.size * nd
            An = Y[:nn, nx:].reshape(nodes.size, nd, nx)
            pd = Y[nn:-2, :nx]
            pv0 = Y[-2:, :nx]
        else:
            if sampled:
                X = np.stack([np.asarray(desired.derivatives[k], dtype=float).reshape(N, -1)[nodes]
                              for k in range(kmax + 1)])
            else:
                X = derivatives(desired, t_nodes, kmax)
            if X.shape[2] != nx:
                raise PlanningError(f"desired trajectory has {X.shape[2]} axes, model "
                                    f"{self.model.name} has {nx} position variables")
            if not np.all(np.isfinite(X)):
                raise PlanningError("desired trajectory is not finite")
            An = np.swapaxes(X[rows] @ Pi.T, 0, 1)
            pd = X[0][lay.eval_pos]
            pv0 = np.stack([X[0][0], X[1][0]])
        A0 = An[:, 0]
        if objective == "acceleration":
            desired_qxdd = An[:, 0].copy()

        # arm constraints (4.2.4): q_x''^ac = Gamma(q^c) with q_su = 0 (dense layout)
        qc = qcd = qcdd = None
        a_ac = None
        if constraint is not None:
            if t_fine is None:
                t_fine = np.linspace(0.0, duration, N)
            qc, qcd, qcdd, constrained = self._constraint_samples(constraint, t_fine)
            used = schedule.union()
            if np.any(used[:, constrained] > 0) or np.any(used[constrained, :] > 0):
                raise PlanningError("weights select a shape variable that arm_constraint "
                                    "prescribes; give it weight 0")
            a_ac = [self._mapped(N)(qc, qcd, qcdd)]
            for _ in range(2):
                a_ac.append(np.gradient(a_ac[-1], h, axis=0, edge_order=2))
            a_ac = np.stack(a_ac)
            An = An.copy()
            An[:, :3] -= np.swapaxes(a_ac[:, nodes], 0, 1)   # the K2 input b stays the
            A0 = An[:, 0]                                     # desired motion's a''
        if info.W is None:
            Wn, Wdn, Wddn = schedule.evaluate(t_nodes)
        else:
            Wn = Wdn = Wddn = None
        if check_bounds:
            if dense or info.W is None:
                self._check_bounds_fast(desired, t_nodes, A0, info, Wn, dense, N, duration)
            else:   # |a(t)|^2 <= n_x max_i a_i^2: a sufficient test, else the exact one
                peak = max(A0.max(), -A0.min())
                if nx * peak * peak * info.bound_gain > 1.0:
                    self._check_bounds_fast(desired, t_nodes, A0, info, Wn, dense, N, duration)
            for ts in ([] if schedule.blend_time > 0 else schedule.switch_times):
                k = int(np.argmin(np.abs(t_nodes - ts)))
                acc = float(np.linalg.norm(A0[k] @ Px.T))
                if acc > self.bounds.switch:
                    raise wlib.WeightError(
                        f"instantaneous weight switch at t = {ts:g} s where the desired ball "
                        f"acceleration is {acc:.3g} m/s^2 (> {self.bounds.switch:g}): switch at a "
                        "trim point (zero acceleration) or set a blend time")

        # free parameters: K (and K2) entries (r, c) of the rows of the shape sets W uses
        params = self._params(info.rows, form)
        npar = len(params)
        if form == "thesis":
            K2_0 = np.zeros_like(self.K0)
        elif info.W is not None:
            K2_0 = info.K2_0
            if K2_0 is None:
                K2_0 = info.K2_0 = self.second_order_gain(info.W)
        else:
            K2_0 = self.second_order_gain(None, Wn)
        R = self._residual(form, params, lay)
        K_init, K2_init = (self.K0, K2_0) if initial is None else (
            np.asarray(initial[0], dtype=float).reshape(ns, nx),
            np.asarray(initial[1], dtype=float).reshape(ns, nx) if initial[1] is not None
            else np.zeros((ns, nx)))
        if initial is None and R.theta0_for is info and info.W is not None:
            theta = R.theta0
        else:
            theta = np.concatenate([K_init[R.rows, R.cols], K2_init[R.rows, R.cols]])[:npar] \
                if npar else np.zeros(0)
            if initial is None:
                R.theta0, R.theta0_for = theta, info
        D = R.D
        D[:, :nd * nx] = An.reshape(-1, nd * nx)
        sl = R.layout
        static = (id(info), qc is None) if (info.W is not None and qc is None) else None
        if static is None or R.static != static:
            if info.W is None:
                D[:, sl["W"]] = np.swapaxes(Wn, 1, 2).reshape(-1, ns * ns)
                D[:, sl["Wd"]] = np.swapaxes(Wdn, 1, 2).reshape(-1, ns * ns)
                D[:, sl["Wdd"]] = np.swapaxes(Wddn, 1, 2).reshape(-1, ns * ns)
            else:
                D[:, sl["W"]] = info.W.T.ravel()
                D[:, sl["Wd"]] = 0.0
                D[:, sl["Wdd"]] = 0.0
            if qc is not None:
                D[:, sl["qc"]] = qc[nodes]
                D[:, sl["qcd"]] = qcd[nodes]
                D[:, sl["qcdd"]] = qcdd[nodes]
            else:
                D[:, sl["qc"].start:sl["qcdd"].stop] = 0.0
            R.static = static
        R.h[0] = h
        R.pd[:] = pd
        R.pv0[:] = pv0
        if objective == "acceleration":   # thesis (4.34) on the nodes, trapezoidal weights
            wq = np.zeros(nodes.size)
            dsn = np.diff(t_nodes)
            wq[:-1] += 0.5 * dsn
            wq[1:] += 0.5 * dsn
            sw = np.sqrt(wq)[:, None]
            PiPs = Pi @ Ps

        position = objective == "position"

        def evaluate(th, jacobian, lam=1e-3):
            """(cost, SSE, H, g, outputs): H = J^T J, g = J^T r (copies) when jacobian;
            outputs["step"] / ["predicted"]: the LM step for ``lam`` (position objective)."""
            out = R(th, jacobian, lam)
            if position:
                sse = float(out["cost"][0])
                if jacobian:
                    return sse, sse, out["H"].copy(), out["g"].copy(), out
                return sse, sse, None, None, out
            sse = float(out["cost"][0])
            r = (sw * (desired_qxdd - out["qsdd"] @ (Pi @ Ps).T - out["G"])).ravel()
            if not jacobian:
                return float(r @ r), sse, None, None, out
            dG = np.swapaxes(out["dG"], 1, 2)                   # (Nn, nx, np)
            dq = np.swapaxes(out["dqsdd"], 1, 2)                # (Nn, ns, np)
            J = (-sw[:, :, None] * (np.einsum("ij,njp->nip", PiPs, dq) + dG)).reshape(-1, npar)
            return float(r @ r), sse, J.T @ J, J.T @ r, out

        need_jac = optimize and npar > 0
        # residual-only first when the initial guess may meet the tolerance (it did the
        # last time for this problem structure); the accepted iterates do not depend on it
        cheap_first = not need_jac or (position and tol > 0 and R.guess_met)
        cost, sse, H, g, out = evaluate(theta, not cheap_first)
        rp = out["res"].copy()
        sse0 = sse
        R.guess_met = sse0 <= tol
        history = [sse0]
        iterations, evaluations = 0, 1
        reason = "initial guess (not optimised)"
        if need_jac:
            reason = None
            if sse <= tol:
                reason = "tolerance met by the initial guess"
            elif H is None:
                cost, sse, H, g, out = evaluate(theta, True)
                evaluations += 1
            lam = 1e-3
            lm = out if position else None     # the compiled LM step for lam (if any)
            while reason is None:
                if iterations >= max_it:
                    reason = f"stopped after max_iterations = {max_it}"
                    break
                dH = None
                first = True
                accepted = False
                while True:
                    fused = lm
                    if lm is not None:          # computed natively with this lam
                        step, predicted, bad = lm["step"].copy(), float(lm["predicted"][0]), False
                        lm = None
                    else:
                        if dH is None:
                            dH = H.diagonal()
                            dH = np.maximum(dH, 1e-12 * (1.0 + dH.max()))
                        # H + lam diag(H) is symmetric positive definite: Cholesky solve
                        _, step, bad = _posv(H + np.diag(lam * dH), -g)
                        # decrease predicted by the (damped) Gauss-Newton model
                        predicted = -float(2.0 * (g @ step) + step @ (H @ step)) if not bad else 0
                    if not bad and math.isfinite(predicted):
                        if first and predicted < ftol * (1.0 + cost):
                            accepted = None           # converged: no evaluation needed
                            break
                        trial = theta + step
                        lam_t = max(lam / 3.0, 1e-12)     # the damping after acceptance
                        if fused is not None:   # the trial was evaluated in the same call
                            cost_t = sse_t = float(fused["cost_t"][0])
                            H_t = g_t = None
                            out_t = {"res": fused["res_t"]}
                        else:
                            jac_t = not (position and cost - predicted <= tol)
                            cost_t, sse_t, H_t, g_t, out_t = evaluate(trial, jac_t, lam_t)
                            evaluations += 1
                        if cost_t < cost:             # False for nan
                            accepted = True
                            break
                    first = False
                    fused = None
                    lam *= 4.0
                    if lam > 1e12:
                        break
                if accepted is None:
                    reason = (f"LM converged after {iterations} iterations (predicted decrease "
                              f"{max(predicted, 0.0):.2g} < {ftol:g} (1 + objective))")
                    break
                iterations += 1
                if not accepted:
                    reason = "LM converged (no further decrease)"
                    break
                decrease = cost - cost_t
                prev_cost = cost
                theta, cost, sse, H, g = trial, cost_t, sse_t, H_t, g_t
                rp = out_t["res"].copy()
                lam = max(lam / 3.0, 1e-12)
                lm = out_t if (position and H is not None and lam == lam_t) else None
                history.append(sse)
                if sse <= tol:
                    reason = f"tolerance met after {iterations} LM iterations"
                    break
                if decrease < ftol * (1.0 + prev_cost):
                    reason = (f"LM converged after {iterations} iterations (objective decrease "
                              f"{decrease:.2g} < {ftol:g} (1 + objective))")
                    break
                if decrease <= 1e-12 * prev_cost or \
                        np.linalg.norm(step) < 1e-12 * (1 + np.linalg.norm(theta)):
                    reason = f"LM converged after {iterations} iterations"
                    break
                if H is None:
                    cost, sse, H, g, out = evaluate(theta, True, lam)
                    lm = out if position else None
                    evaluations += 1
        K = K_init.copy()
        K2 = K2_init.copy() if form == "second_order" else np.zeros_like(self.K0)
        nk = R.rows.size
        K[R.rows, R.cols] = theta[:nk]
        if npar > nk:
            K2[R.rows, R.cols] = theta[nk:]
        eval_position = R.pd - rp.reshape(-1, nx)

        def materialize():
            return self._grid_arrays(desired, N, h, duration, form, K, K2, schedule, info,
                                     (qc, qcd, qcdd, a_ac))

        return ShapePlan(
            materialize, model=self.model.name, shape_names=self.shape_names,
            position_names=self.position_names, shape_map=form, K=K, K0=self.K0,
            K2=K2, K2_0=K2_0, sse=sse, sse_initial=sse0, tolerance=tol, iterations=iterations,
            evaluations=evaluations, solve_time=time.perf_counter() - start,
            eval_index=lay.eval_index, eval_t=ctx["eval_t"], eval_position=eval_position,
            node_index=nodes, sse_history=history, reason=reason)

    def _check_bounds_fast(self, desired, t_nodes, A0, info: _Weights, Wn, dense, N, duration):
        """Bound check (4.2.6) at the nodes; a constant W whose node peak comes within 10 %
        of a bound is re-checked on the whole sample grid (a node spacing of <= 1 % of the
        duration under-estimates a smooth peak by far less)."""
        if dense or info.W is None:
            self.check_bounds(t_nodes, A0 @ self.P_x.T, Wn if Wn is not None else
                              np.broadcast_to(info.W, (t_nodes.size,) + info.W.shape))
            return
        if info.bound_blocks is None:
            active = [(b, bound) for b, bound in zip(info.set_blocks, self.set_bounds) if np.any(b)]
            info.bound_blocks = np.vstack([b for b, _ in active]).T         # (nx, k nx)
            info.bound_limits = np.repeat([(0.9 * bound) ** 2 for _, bound in active], 1)
        S = (A0 @ info.bound_blocks).reshape(A0.shape[0], -1, self.nx)
        near = bool(np.any((S * S).sum(axis=2).max(axis=0) > info.bound_limits))
        if near:
            t = np.linspace(0.0, duration, N)
            if isinstance(desired, Sampled):
                acc = np.asarray(desired.derivatives[2], dtype=float).reshape(N, -1)
            else:
                acc = np.asarray(desired.evaluate(t, 2), dtype=float).reshape(N, -1)
            self.check_bounds(t, acc, np.broadcast_to(info.W, (N,) + info.W.shape))

    def _grid_arrays(self, desired, N, h, duration, form, K, K2, schedule, info, cons) -> dict:
        """The plan on the sample grid: one Gamma evaluation per sample, 4th-order
        integration (consistent with the fast path's nodes to O(h_node^4))."""
        kmax = 4 if form == "thesis" else 6
        Pi, Px, Ps = self.P_x_inv, self.P_x, self.P_s
        if isinstance(desired, Sampled):
            t = np.asarray(desired.t, dtype=float)
            X = np.stack([np.asarray(desired.derivatives[k], dtype=float).reshape(N, -1)
                          for k in range(kmax + 1)])
        else:
            t = np.linspace(0.0, duration, N)
            key = ("grid", N, h)
            cache = self._bases.get(key)
            if cache is None:
                if len(self._bases) > 16:
                    self._bases.clear()
                cache = self._bases[key] = {}
            X = derivatives(desired, t, kmax, cache)
        A = X[2:] @ Pi.T                    # a .. a'''' of the desired motion
        qc, qcd, qcdd, a_ac = cons
        net = A[:3] - a_ac if a_ac is not None else A[:3]
        U = [net[0] @ K.T, net[1] @ K.T, net[2] @ K.T]
        if form == "second_order":
            U = [U[0] + A[2] @ K2.T, U[1] + A[3] @ K2.T, U[2] + A[4] @ K2.T]
        if info.W is not None:
            W = info.W
            qs, qsd, qsdd = U[0] @ W.T, U[1] @ W.T, U[2] @ W.T
        else:
            W, Wd, Wdd = schedule.evaluate(t)
            ev = lambda M, u: np.einsum("nij,nj->ni", M, u)  # noqa: E731
            qs = ev(W, U[0])
            qsd = ev(Wd, U[0]) + ev(W, U[1])
            qsdd = ev(Wdd, U[0]) + 2.0 * ev(Wd, U[1]) + ev(W, U[2])
        if qc is not None:
            qs, qsd, qsdd = qs + qc, qsd + qcd, qsdd + qcdd
        G = self._mapped(N)(qs, qsd, qsdd)
        vG, pG = self._quadrature(N).integrate(G, h)
        qx0 = Pi @ (X[0][0] - Ps @ qs[0])
        qxd0 = Pi @ (X[1][0] - Ps @ qsd[0])
        qxd = qxd0 + vG
        qx = qx0 + t[:, None] * qxd0 + pG
        return {"t": t, "qs": qs, "qsd": qsd, "qsdd": qsdd, "qx": qx, "qxd": qxd, "qxdd": G,
                "position": qx @ Px.T + qs @ Ps.T, "velocity": qxd @ Px.T + qsd @ Ps.T,
                "acceleration": G @ Px.T + qsdd @ Ps.T, "desired": X[0].copy()}
