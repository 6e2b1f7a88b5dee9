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
  refined to at least ``integration_intervals`` intervals (for Table 4.1's 10 s
  motion: the 101 evaluation instants themselves); with a per-phase W or arm
  constraints every sample instant is a node.
* objective: the sum of squared ball-position errors (m^2) at the evaluation instants
  t = 0, sse_period, 2 sse_period, ... (0.1 s: the 101 points of Table 4.1's 10 Hz
  collocation), the same SSE the collocation baseline minimises. The thesis's
  acceleration objective (4.34) is available as ``objective="acceleration"``.
* cold path (``residual``): nothing is compiled per problem. Gamma and its Jacobian at
  one node are compiled once per model (a C loop over any number of nodes, cached on
  disk and built by ``./ballbot setup``); what depends on the request (node layout,
  integration rows, the desired derivatives at the nodes, the affine map from the
  gains to the shape and the chain rule to them) is built in numpy per plan, so a
  duration never seen before costs what a repeated one does.
* optimisation (``levenberg_marquardt``): a small Levenberg-Marquardt loop over the
  entries of K (and K2) in the rows of the shape sets W uses (1-24 unknowns, nearly
  linear: typically one iteration, two native calls). Trial steps are evaluated
  residual-only (Gamma alone), the Jacobian only where a step is accepted and the
  search goes on; the first evaluation is residual-only too when the last plan of the
  same structure met the tolerance with its initial guess. It stops as soon as SSE <= tolerance (Table 4.1: 1e-3 m^2),
  or at convergence: the Gauss-Newton model predicts, or an accepted step achieves, a
  decrease below function_tolerance (1 + objective), or max_iterations. With one shape
  set the thesis map cannot remove the leading error (proportional to p''^d(t)), so the
  single-set models converge above 1e-3 m^2 at 10 Hz with ``"thesis"``; the SSE
  reached is reported.
* output: the ``ShapePlan`` holds K, K2, the SSE and the predicted ball position at the
  evaluation instants (``eval_position``); the arrays on the sample grid (shape,
  predicted q_x, ball position/velocity/acceleration, desired) are computed on first
  access (one Gamma evaluation per sample, fourth-order integration), so a caller that
  needs only the gains or the evaluation instants does not pay for them.

Parameters: every default (sample period, SSE period and tolerance, LM limits, bounds,
shape map, integration intervals) is read from ``config/shape_planner.yaml``, the file
the ``shape_planner`` node declares its parameters from; constructor arguments override.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from ballbot_common.node_params import node_defaults
from ballbot_dynamics import shape

from . import weights as wlib
from .quadrature import Quadrature
from .residual import (Evaluation, FreeGains, ShapeResidual, affine_shape, gamma_nodes,
                       n_derivatives)
from .trajectories import AccelerationBoundError, Nonic, Sampled, TrajectoryError, derivatives

__all__ = ["ShapePlanner", "ShapePlan", "AccelerationBounds", "ArmConstraint", "PlanningError",
           "double_integral", "SHAPE_MAPS", "planner_config", "levenberg_marquardt", "LMResult"]

SHAPE_MAPS = ("second_order", "thesis")
#: the nonic basis rows of p(0) and p'(0): the coefficients c_0 and c_1
_START_BASIS = np.eye(2, 10)
PACKAGE = "ballbot_planner"
CONFIG_NODE = "shape_planner"


def planner_config() -> dict:
    """The planner's parameters as in config/shape_planner.yaml (flattened)."""
    return node_defaults(PACKAGE, CONFIG_NODE)


class PlanningError(ValueError):
    """A request the planner cannot serve (message names the field or condition)."""


@dataclass
class AccelerationBounds:
    """Peak desired ball acceleration (m/s^2) each shape set may produce (4.2.6).

    ``body``: the unactuated (body) set (the configured bound corresponds to about 13.4
    deg of lean). ``arm``: each actuated (arm) set (the thesis's bound, an arm angle of
    about 85 deg; one arm of the Table A.1 model reaches 0.075 m/s^2 at 85 deg).
    ``switch``: the ball acceleration allowed at an instantaneous weight switch (a trim
    point). A set's share of the acceleration is W_j(t) a(t); the peak is the Euclidean
    norm over the axes. ``from_config`` reads the configured values.
    """

    body: float
    arm: float
    switch: float

    @classmethod
    def from_config(cls, config: dict | None = None) -> "AccelerationBounds":
        c = planner_config() if config is None else config
        return cls(float(c["acceleration_bound_body"]), float(c["acceleration_bound_arm"]),
                   float(c["switch_acceleration_tolerance"]))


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
    indices of the evaluation instants), ``eval_t``, ``eval_position`` (the residual's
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


# -- Levenberg-Marquardt -----------------------------------------------------------------
INITIAL_DAMPING = 1e-3
MAX_DAMPING = 1e12
MIN_DAMPING = 1e-12


@dataclass
class LMResult:
    """Outcome of ``levenberg_marquardt``: the gains ``theta``, the ``evaluation`` there,
    the initial SSE, the accepted ``iterations``, the residual ``evaluations`` (native
    calls), why it stopped and the SSE after each accepted step (``history``)."""

    theta: np.ndarray
    evaluation: Evaluation
    sse_initial: float
    iterations: int
    evaluations: int
    reason: str
    history: list

    @property
    def sse(self) -> float:
        return self.evaluation.sse


def _damped_step(evaluation: Evaluation, damping: float, scale: np.ndarray):
    """(step, predicted decrease) of the Marquardt-scaled damped Gauss-Newton model, or
    (None, 0) when H + damping diag(scale) is singular or the step not finite (H = J^T J
    is positive semi-definite and scale > 0, so the system is positive definite)."""
    H, g = evaluation.H, evaluation.g
    try:
        step = np.linalg.solve(H + np.diag(damping * scale), -g)
    except np.linalg.LinAlgError:
        return None, 0.0
    predicted = -float(2.0 * (g @ step) + step @ (H @ step))
    return (step, predicted) if math.isfinite(predicted) else (None, 0.0)


@dataclass
class _StepSearch:
    """Outcome of one damping search: ``status`` "converged" (the model's predicted
    decrease is negligible, nothing evaluated), "accepted" (``trial`` lowers the cost) or
    "stalled" (no damping up to MAX_DAMPING does)."""

    status: str
    step: np.ndarray | None
    predicted: float
    trial: Evaluation | None
    damping: float
    evaluations: int


def _search_step(evaluate, theta, current: Evaluation, damping: float,
                 function_tolerance: float) -> _StepSearch:
    """Damped steps from ``theta`` with damping, 4 damping, ... until one lowers the cost.
    Trials are evaluated without the Jacobian (a rejected trial then costs a fraction of
    a Jacobian evaluation); the caller evaluates it where a step is accepted."""
    scale = current.H.diagonal()
    scale = np.maximum(scale, 1e-12 * (1.0 + scale.max()))
    evaluations, first_try = 0, True
    while damping <= MAX_DAMPING:
        step, predicted = _damped_step(current, damping, scale)
        if step is not None:
            if first_try and predicted < function_tolerance * (1.0 + current.cost):
                return _StepSearch("converged", step, predicted, None, damping, evaluations)
            trial = evaluate(theta + step, False)
            evaluations += 1
            if trial.cost < current.cost:                     # False for nan
                return _StepSearch("accepted", step, predicted, trial, damping, evaluations)
        first_try = False
        damping *= 4.0
    return _StepSearch("stalled", None, 0.0, None, damping, evaluations)


def levenberg_marquardt(evaluate: Callable[[np.ndarray, bool], Evaluation], theta: np.ndarray,
                        tolerance: float, function_tolerance: float, max_iterations: int,
                        jacobian_first: bool = True) -> LMResult:
    """Minimise ``evaluate(theta, jacobian).cost`` from ``theta``.

    Marquardt-scaled damping, multiplied by 4 after a rejected trial and relaxed by
    Nielsen's rule after an accepted one. Stops when the SSE reaches ``tolerance``, when
    the damped Gauss-Newton model predicts (before any trial) or an accepted step
    achieves a decrease below ``function_tolerance`` (1 + cost), when no damping up to
    1e12 decreases the cost, or after ``max_iterations`` accepted steps. ``evaluate(theta, False)`` may omit the
    Jacobian (``H``, ``g`` None): trial steps are evaluated so, and the Jacobian only
    where a step is accepted and the search goes on. ``jacobian_first`` False: the first
    evaluation is residual-only too (worth it when the initial guess is expected to
    meet the tolerance).
    """
    current = evaluate(theta, jacobian_first)
    evaluations = 1
    sse_initial = current.sse
    history = [sse_initial]
    if current.sse <= tolerance:
        return LMResult(theta, current, sse_initial, 0, evaluations,
                        "tolerance met by the initial guess", history)
    if current.H is None:
        current = evaluate(theta, True)
        evaluations += 1
    damping = INITIAL_DAMPING
    iterations = 0
    while True:
        if iterations >= max_iterations:
            reason = f"stopped after max_iterations = {max_iterations}"
            break
        search = _search_step(evaluate, theta, current, damping, function_tolerance)
        evaluations += search.evaluations
        if search.status == "converged":
            reason = (f"LM converged after {iterations} iterations (predicted decrease "
                      f"{max(search.predicted, 0.0):.2g} < {function_tolerance:g} (1 + objective))")
            break
        iterations += 1
        if search.status == "stalled":
            reason = "LM converged (no further decrease)"
            break
        decrease, previous = current.cost - search.trial.cost, current.cost
        theta, current = theta + search.step, search.trial
        # Nielsen's update: relax the damping by how well the model predicted the decrease
        # (down to a third of it), which avoids the reject-accept alternation of a fixed /3
        gain = decrease / search.predicted if search.predicted > 0 else 0.0
        damping = max(search.damping * max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3), MIN_DAMPING)
        history.append(current.sse)
        if current.sse <= tolerance:
            reason = f"tolerance met after {iterations} LM iterations"
            break
        if decrease < function_tolerance * (1.0 + previous):
            reason = (f"LM converged after {iterations} iterations (objective decrease "
                      f"{decrease:.2g} < {function_tolerance:g} (1 + objective))")
            break
        if decrease <= 1e-12 * previous or \
                np.linalg.norm(search.step) < 1e-12 * (1 + np.linalg.norm(theta)):
            reason = f"LM converged after {iterations} iterations"
            break
        if current.H is None:
            current = evaluate(theta, True)
            evaluations += 1
    return LMResult(theta, current, sse_initial, iterations, evaluations, reason, history)


# -- planner --------------------------------------------------------------------------
@dataclass
class _Layout:
    """Where a grid of N samples is evaluated: node and evaluation-instant sample
    indices, and the integration rows Lp at the evaluation instants (sample units)."""

    key: tuple
    nodes: np.ndarray       # sample indices of the integration nodes
    eval_index: np.ndarray  # sample indices of the evaluation instants
    eval_pos: np.ndarray    # their positions in ``nodes``
    integration: np.ndarray  # (N_e, N_n): p(eval) = h^2 integration @ q_x''(nodes)


@dataclass
class _Weights:
    """A validated weight schedule with what the planner derives from it."""

    schedule: wlib.PhaseSchedule
    rows: list              # shape rows the schedule ever uses
    reached: list           # shape variables W ever maps those rows to
    set_blocks: list        # constant W: P_x W_jj per shape set (for the bound check)
    W: np.ndarray | None    # constant W, or None for a per-phase schedule
    K2_0: np.ndarray | None = None   # second-order initial gain for a constant W
    bound_blocks: np.ndarray | None = None   # stacked P_x W_jj^T of the used sets
    bound_limits: np.ndarray | None = None   # (0.9 bound_j)^2
    bound_gain: float = math.inf


@dataclass
class _Problem:
    """One request reduced to a residual in the free gains theta (K entries, then K2)."""

    form: str
    desired: object
    N: int                  # samples
    h: float                # s, sample period
    duration: float         # s
    layout: _Layout
    weights: _Weights
    constraint: tuple       # (q^c, q^c', q^c'', Gamma(q^c) and 2 derivatives) or Nones
    K_init: np.ndarray
    K2_init: np.ndarray
    K2_0: np.ndarray
    rows: np.ndarray        # (row, column) of the K entries in theta (K2 entries follow)
    cols: np.ndarray
    theta0: np.ndarray
    pd: np.ndarray          # (N_e, n_x) desired ball position at the evaluation instants
    eval_t: np.ndarray
    residual: ShapeResidual
    structure: tuple        # what the guess-met memory is keyed by

    def gains(self, theta):
        K = self.K_init.copy()
        K2 = self.K2_init.copy() if self.form == "second_order" else np.zeros_like(self.K_init)
        nk = self.rows.size
        K[self.rows, self.cols] = theta[:nk]
        if theta.size > nk:
            K2[self.rows, self.cols] = theta[nk:]
        return K, K2


class ShapePlanner:
    """Shape trajectory planner for one model (build once, plan many times).

    ``sample_period`` (s) is the planning grid (the output's); ``sse_period`` (s) the
    spacing of the instants at which the position SSE is evaluated (a multiple of the
    sample period); ``tolerance`` (m^2) the SSE stopping criterion; ``bounds`` the 4.2.6
    limits; ``shape_map`` ``"second_order"`` or ``"thesis"`` (see the module
    docstring); ``integration_intervals`` the minimum number of integration intervals;
    ``max_iterations`` and ``function_tolerance`` the LM limits. Every argument left
    None takes its value from config/shape_planner.yaml (``planner_config``).
    ``native``: run Gamma at the nodes as C (default: when a compiler exists; the
    library is compiled once per model into the disk cache, normally by
    ``./ballbot setup``, and loaded here).
    """

    def __init__(self, model, sample_period: float | None = None, sse_period: float | None = None,
                 tolerance: float | None = None, max_iterations: int | None = None,
                 bounds: AccelerationBounds | None = None, native: bool | None = None,
                 function_tolerance: float | None = None, shape_map: str | None = None,
                 integration_intervals: int | None = None):
        config = planner_config()

        def setting(value, key):
            return config[key] if value is None else value

        self.model = model
        self.sample_period = float(setting(sample_period, "default_sample_period"))
        self.sse_period = float(setting(sse_period, "sse_period"))
        self.tolerance = float(setting(tolerance, "sse_tolerance"))
        self.max_iterations = int(setting(max_iterations, "max_iterations"))
        self.function_tolerance = float(setting(function_tolerance, "function_tolerance"))
        self.shape_map = self._check_map(setting(shape_map, "shape_map"))
        self.integration_intervals = int(setting(integration_intervals, "integration_intervals"))
        for name, value in (("sample_period", self.sample_period),
                            ("sse_period", self.sse_period)):
            if not (math.isfinite(value) and value > 0):
                raise PlanningError(f"{name} must be positive and finite, got {value}")
        if not self.tolerance >= 0:
            raise PlanningError(f"tolerance must be >= 0, got {self.tolerance}")
        if self.integration_intervals < 1:
            raise PlanningError(f"integration_intervals must be >= 1, got {self.integration_intervals}")
        self.native = native
        self.bounds = bounds or AccelerationBounds.from_config(config)
        self.ns, self.nx = len(model.shape_idx), len(model.position_idx)
        self.shape_names = tuple(model.q_names[int(i)] for i in model.shape_idx)
        self.position_names = tuple(model.q_names[int(i)] for i in model.position_idx)
        self.set_names = wlib.shape_set_names(model)
        self.set_positions = wlib.set_positions(model)
        self.set_is_body = [set(s.tolist()) <= set(model.unactuated_idx.tolist())
                            for s in model.shape_sets]
        self.set_bounds = [self.bounds.body if b else self.bounds.arm for b in self.set_is_body]
        self.P_x, self.P_s = self._position_map(model)
        self.P_x_inv = np.linalg.inv(self.P_x)
        self.K0 = shape.K_qx(model)
        #: Gamma and its Jacobian at the nodes (compiled once per model, loaded from disk)
        self.gamma = gamma_nodes(model, native)
        # linearisation at the origin: Gamma ~ K_qs q_s + D1 q_s' + D2 q_s''
        _, J = self.gamma.with_jacobian(np.zeros((1, 3 * self.ns)))
        self.D1, self.D2 = J[0, :, self.ns:2 * self.ns], J[0, :, 2 * self.ns:]
        #: ball-acceleration error per unit q_s'' in q_x units: p'' = P_x (K_qs q_s + E q_s'')
        self.E = self.D2 + self.P_x_inv @ self.P_s
        self._I_Pi = np.hstack([np.eye(self.nx), self.P_x_inv.T])
        self.K0.flags.writeable = False
        self._layouts: dict[tuple, _Layout] = {}
        self._bases: dict[tuple, dict] = {}
        self._weights: dict = {}
        self._quadratures: dict[int, Quadrature] = {}
        self._free_gain_cache: dict = {}
        self._guess_met: dict[tuple, bool] = {}
        self._weight_info(None)     # the default (body-only) weights, validated once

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

    def _gamma(self, qs, qsd, qsdd) -> np.ndarray:
        """q_x'' = Gamma at each row of (N, n_s) shape arrays, (N, n_x)."""
        return self.gamma.value(np.hstack([qs, qsd, qsdd]))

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
            else:   # every sub-th sample (sub divides stride, so idx is among them) and the last
                target = max(1, (N - 1) // self.integration_intervals)
                sub = max(d for d in range(1, stride + 1) if stride % d == 0 and d <= target)
                nodes = np.arange(0, N, sub)
                if nodes[-1] != N - 1:
                    nodes = np.append(nodes, N - 1)
            eval_pos = np.searchsorted(nodes, idx)
            integration = Quadrature(nodes).position_rows(eval_pos)
            if len(self._layouts) > 64:
                self._layouts.clear()
            lay = self._layouts[key] = _Layout(key, nodes, idx, eval_pos, integration)
        return lay

    def _grid(self, duration: float):
        N = max(1, int(round(duration / self.sample_period))) + 1
        return N, duration / (N - 1)

    def _free_gains(self, info: _Weights, shape_map) -> FreeGains:
        key = (tuple(info.rows), tuple(info.reached), shape_map)
        gains = self._free_gain_cache.get(key)
        if gains is None:
            gains = self._free_gain_cache[key] = FreeGains.of(info.rows, info.reached, self.ns,
                                                             self.nx, shape_map)
        return gains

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
                return _Weights(schedule, *self._rows(schedule), [], None)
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
            info = self._weights[key] = _Weights(schedule, *self._rows(schedule), blocks, W)
            info.bound_gain = gain
        return info

    def _rows(self, schedule):
        """(the shape rows W ever selects, the shape variables W ever gives them to)."""
        used = schedule.union()
        rows = [r for r in range(self.ns) if np.any(used[:, r] > 0)]
        reached = [i for i in range(self.ns) if np.any(used[i, rows] > 0)]
        return rows, reached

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
        LM step achieves, a decrease below ``function_tolerance`` (1 + objective),
        or at ``max_iterations`` (defaults: the planner's).
        Raises PlanningError / AccelerationBoundError / WeightError for bad input.
        """
        start = time.perf_counter()
        tol = self.tolerance if tolerance is None else float(tolerance)
        ftol = float(self.function_tolerance if function_tolerance is None else function_tolerance)
        max_it = self.max_iterations if max_iterations is None else int(max_iterations)
        problem = self._problem(desired, weights, arm_constraint, shape_map, objective,
                                check_bounds, initial)
        R = problem.residual
        position = objective == "position"
        if optimize and R.npar > 0:
            # residual-only first when the initial guess may meet the tolerance (it did the
            # last time for this problem structure); the accepted iterates do not depend on it
            cheap_first = position and tol > 0 and self._guess_met.get(problem.structure, False)
            result = levenberg_marquardt(R.evaluate, problem.theta0, tol, ftol, max_it,
                                         jacobian_first=not cheap_first)
        else:
            first = R.evaluate(problem.theta0, False)
            result = LMResult(problem.theta0, first, first.sse, 0, 1,
                              "initial guess (not optimised)", [first.sse])
        self._guess_met[problem.structure] = result.sse_initial <= tol
        K, K2 = problem.gains(result.theta)

        def materialize():
            return self._grid_arrays(problem, K, K2)

        return ShapePlan(
            materialize, model=self.model.name, shape_names=self.shape_names,
            position_names=self.position_names, shape_map=problem.form, K=K, K0=self.K0,
            K2=K2, K2_0=problem.K2_0, sse=result.sse, sse_initial=result.sse_initial,
            tolerance=tol, iterations=result.iterations, evaluations=result.evaluations,
            solve_time=time.perf_counter() - start, eval_index=problem.layout.eval_index,
            eval_t=problem.eval_t, eval_position=problem.pd - result.evaluation.residual,
            node_index=problem.layout.nodes, sse_history=result.history, reason=result.reason)

    def residual(self, desired, weights=None, arm_constraint: ArmConstraint | None = None,
                 shape_map: str | None = None, objective: str = "position",
                 check_bounds: bool = True, initial=None):
        """(ShapeResidual, theta0): the residual ``plan`` minimises for this request, and
        the initial gains (for analysis and tests; see ``residual.ShapeResidual``)."""
        problem = self._problem(desired, weights, arm_constraint, shape_map, objective,
                                check_bounds, initial)
        return problem.residual, problem.theta0

    def _problem(self, desired, weights, arm_constraint, shape_map, objective, check_bounds,
                 initial) -> _Problem:
        """Validate a request and reduce it to the residual of its free gains (numpy
        only: the node layout, the desired motion at the nodes, the affine shape map)."""
        form = self.shape_map if shape_map is None else self._check_map(shape_map)
        if objective not in ("position", "acceleration"):
            raise PlanningError(f"objective must be 'position' or 'acceleration', got {objective!r}")
        N, h, duration, t_samples = self._sample_grid(desired, form)
        constraint = arm_constraint if (arm_constraint is not None
                                        and len(arm_constraint.names) > 0) else None
        info = self._weight_info(weights, duration)
        dense = info.W is None or constraint is not None
        stride = max(1, int(round(self.sse_period / h)))
        layout = self._layout(N, stride, dense)
        nodes = layout.nodes
        t_nodes = h * nodes
        A, pd, pv0, eval_t = self._desired_at_nodes(desired, layout, N, h, form)
        desired_qxdd = A[:, 0]
        terms = (None, None, None, None)
        if constraint is not None:
            terms, A = self._subtract_arm_constraint(constraint, info.schedule, t_samples, N,
                                                     duration, h, nodes, A)
        if info.W is None:
            Wn, Wdn, Wddn = info.schedule.evaluate(t_nodes)
        else:
            Wn = Wdn = Wddn = None
        if check_bounds:
            self._check_request_bounds(desired, t_nodes, A[:, 0], info, Wn, dense, N, duration)
        free = self._free_gains(info, form)
        K_init, K2_init, K2_0 = self._initial_gains(form, info, Wn, initial)
        rows, cols = free.rows, free.cols
        theta0 = np.concatenate([K_init[rows, cols], K2_init[rows, cols]])[:free.size]
        qc, qcd, qcdd, _ = terms
        base, gain = affine_shape(
            free, A, info.W if info.W is not None else Wn, Wdn, Wddn,
            None if qc is None else (qc[nodes], qcd[nodes], qcdd[nodes]))
        acceleration = None
        if objective == "acceleration":   # thesis (4.34) on the nodes, trapezoidal weights
            wq = np.zeros(nodes.size)
            dsn = np.diff(t_nodes)
            wq[:-1] += 0.5 * dsn
            wq[1:] += 0.5 * dsn
            acceleration = (desired_qxdd, np.sqrt(wq)[:, None])
        R = ShapeResidual(self.gamma, self.P_x, self.P_s, free, base, gain, layout.integration,
                          h, eval_t, layout.eval_pos, pd, pv0, acceleration)
        return _Problem(form, desired, N, h, duration, layout, info, terms, K_init, K2_init,
                        K2_0, rows, cols, theta0, pd, eval_t, R, (form, free, layout.key))

    def _sample_grid(self, desired, form):
        """(N, h, duration, sample times or None) of the planning grid of ``desired``."""
        kmax = 4 if form == "thesis" else 6
        if isinstance(desired, Sampled):
            t_samples = np.asarray(desired.t, dtype=float)
            N = t_samples.size
            if N < 2:
                raise PlanningError("a sampled desired trajectory needs >= 2 samples")
            if len(desired.derivatives) < kmax + 1:
                raise PlanningError(f"shape_map {form!r} needs derivatives 0..{kmax} of the "
                                    f"desired trajectory; the Sampled one has "
                                    f"{len(desired.derivatives)}")
            return N, float(t_samples[1] - t_samples[0]), float(t_samples[-1] - t_samples[0]), \
                t_samples
        duration = float(desired.duration)
        N, h = self._grid(duration)
        return N, h, duration, None

    def _desired_at_nodes(self, desired, layout: _Layout, N: int, h: float, form: str):
        """The desired motion at the nodes: A (N_n, n_d, n_x) = a, a', a'' (q_x units) and,
        for the second-order map, the K2 input b, b', b'' = a'', a^(3), a^(4); positions at
        the evaluation instants pd (N_e, n_x); p(0), p'(0) pv0 (2, n_x); the instants (s)."""
        nx, nd = self.nx, n_derivatives(form)
        kmax = 4 if form == "thesis" else 6              # desired derivatives 0..kmax
        rows = [2, 3, 4] if form == "thesis" else [2, 3, 4, 4, 5, 6]
        nodes = layout.nodes
        key = (layout.key, h, form)
        ctx = self._bases.get(key)
        if ctx is None:
            if len(self._bases) > 16:
                self._bases.clear()
            ctx = self._bases[key] = {"eval_t": h * nodes[layout.eval_pos]}
        if isinstance(desired, Nonic) and desired.dim == nx:
            c = desired.coefficients
            if not math.isfinite(c.sum()):
                raise PlanningError("desired trajectory is not finite")
            basis = ctx.get("basis")
            if basis is None:   # one basis: [a rows (N_n n_d); eval positions; p(0); p'(0)]
                t_eval = ctx["eval_t"]
                basis = ctx["basis"] = np.vstack([
                    Nonic.basis_of(h * nodes, rows).reshape(-1, 10),
                    Nonic.basis_of(t_eval, [0])[:, 0], _START_BASIS])
            Y = basis @ (c @ self._I_Pi)                     # [ball units | q_x units]
            nn = nodes.size * nd
            return (Y[:nn, nx:].reshape(nodes.size, nd, nx), Y[nn:-2, :nx], Y[-2:, :nx],
                    ctx["eval_t"])
        if isinstance(desired, Sampled):
            X = np.stack([np.asarray(desired.derivatives[k], dtype=float).reshape(N, -1)[nodes]
                          for k in range(kmax + 1)])
        else:
            X = derivatives(desired, h * nodes, kmax)
        if X.shape[2] != nx:
            raise PlanningError(f"desired trajectory has {X.shape[2]} axes, model "
                                f"{self.model.name} has {nx} position variables")
        if not np.all(np.isfinite(X)):
            raise PlanningError("desired trajectory is not finite")
        A = np.swapaxes(X[rows] @ self.P_x_inv.T, 0, 1)
        return A, X[0][layout.eval_pos], np.stack([X[0][0], X[1][0]]), ctx["eval_t"]

    def _subtract_arm_constraint(self, constraint: ArmConstraint, schedule, t_samples, N: int,
                                 duration: float, h: float, nodes, A):
        """Arm constraints (4.2.4): the prescribed arms' own q_x''^ac = Gamma(q^c) (q_su = 0)
        and its two derivatives leave the net a, a', a'' for the planned shape (the K2
        input b stays the desired motion's a''). Returns ((q^c, q^c', q^c'', Gamma terms
        (3, N, n_x)) on the sample grid, net A)."""
        if t_samples is None:
            t_samples = np.linspace(0.0, duration, N)
        qc, qcd, qcdd, constrained = self._constraint_samples(constraint, t_samples)
        used = schedule.union()
        if np.any(used[:, constrained] > 0) or np.any(used[constrained, :] > 0):
            raise PlanningError("weights select a shape variable that arm_constraint "
                                "prescribes; give it weight 0")
        a_ac = [self._gamma(qc, qcd, qcdd)]
        for _ in range(2):
            a_ac.append(np.gradient(a_ac[-1], h, axis=0, edge_order=2))
        a_ac = np.stack(a_ac)
        A = A.copy()
        A[:, :3] -= np.swapaxes(a_ac[:, nodes], 0, 1)
        return (qc, qcd, qcdd, a_ac), A

    def _check_request_bounds(self, desired, t_nodes, A0, info: _Weights, Wn, dense: bool,
                              N: int, duration: float) -> None:
        """The acceleration bounds of 4.2.6 and the trim-point rule of an instantaneous
        weight switch, on the net acceleration A0 (N_n, n_x) at the nodes."""
        if dense or info.W is None:
            self._check_bounds_fast(desired, t_nodes, A0, info, Wn, dense, N, duration)
        else:   # |a(t)|^2 <= n_x max_i a_i^2: a sufficient test, else the exact one
            peak = max(A0.max(), -A0.min())
            if self.nx * peak * peak * info.bound_gain > 1.0:
                self._check_bounds_fast(desired, t_nodes, A0, info, Wn, dense, N, duration)
        for ts in ([] if info.schedule.blend_time > 0 else info.schedule.switch_times):
            k = int(np.argmin(np.abs(t_nodes - ts)))
            acc = float(np.linalg.norm(A0[k] @ self.P_x.T))
            if acc > self.bounds.switch:
                raise wlib.WeightError(
                    f"instantaneous weight switch at t = {ts:g} s where the desired ball "
                    f"acceleration is {acc:.3g} m/s^2 (> {self.bounds.switch:g}): switch at a "
                    "trim point (zero acceleration) or set a blend time")

    def _initial_gains(self, form: str, info: _Weights, Wn, initial):
        """(K, K2, K2_0): the initial gains (K_qx and K2_0, or ``initial``) and K2_0."""
        ns, nx = self.ns, self.nx
        if form == "thesis":
            K2_0 = np.zeros_like(self.K0)
        elif info.W is not None:
            K2_0 = info.K2_0
            if K2_0 is None:
                K2_0 = info.K2_0 = self.second_order_gain(info.W)
        else:
            K2_0 = self.second_order_gain(None, Wn)
        if initial is None:
            return self.K0, K2_0, K2_0
        K = np.asarray(initial[0], dtype=float).reshape(ns, nx)
        K2 = (np.asarray(initial[1], dtype=float).reshape(ns, nx) if initial[1] is not None
              else np.zeros((ns, nx)))
        return K, K2, K2_0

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

    def _grid_arrays(self, problem: _Problem, K, K2) -> dict:
        """The plan on the sample grid: one Gamma evaluation per sample, 4th-order
        integration (consistent with the residual's nodes to O(h_node^4))."""
        desired, N, h, duration, form = (problem.desired, problem.N, problem.h,
                                         problem.duration, problem.form)
        info, schedule = problem.weights, problem.weights.schedule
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
        qc, qcd, qcdd, a_ac = problem.constraint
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
        G = self._gamma(qs, qsd, qsdd)
        vG, pG = self._quadrature(N).integrate(G, h)
        qx0 = Pi @ (X[0][0] - Ps @ qs[0])
        qxd0 = Pi @ (X[1][0] - Ps @ qsd[0])
        qxd = qxd0 + vG
        qx = qx0 + t[:, None] * qxd0 + pG
        return {"t": t, "qs": qs, "qsd": qsd, "qsdd": qsdd, "qx": qx, "qxd": qxd, "qxdd": G,
                "position": qx @ Px.T + qs @ Ps.T, "velocity": qxd @ Px.T + qsd @ Ps.T,
                "acceleration": G @ Px.T + qsdd @ Ps.T, "desired": X[0].copy()}
