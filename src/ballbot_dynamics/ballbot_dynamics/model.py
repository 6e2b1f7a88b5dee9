"""The Model: a Lagrangian system compiled to CasADi Functions with numeric wrappers.

Equations of motion (eq. 3.2):  M(q) qdd + C(q, qd) qd + G(q) + D(qd) = B u
with u the m actuated generalized forces (B a constant 0/1 selection matrix), and
D the optional friction on the ``friction_idx`` coordinates (the ball angles, the
cart position): D_i = D_c sign(qd_i) + D_v qd_i (eq. 3.6).
"""
from __future__ import annotations

import types
from typing import Sequence

import casadi as ca
import numpy as np

from .compiled import compiled
from .fastcall import BatchFunction, FastFunction
from .lagrange import coriolis_matrix, euler_lagrange, spd_solve

__all__ = ["Model"]


def _idx(values) -> np.ndarray:
    return np.asarray(list(values), dtype=int)


class Model:
    """A shape-accelerated Lagrangian model (see package docstring for the four models).

    Attributes (SI units; q in rad or m as named by ``q_names``):
      name, n, m, q_names, params (read-only mapping), B (n x m),
      position_idx, shape_idx, actuated_idx, unactuated_idx, shape_sets, friction_idx,
      q_sym, qd_sym, u_sym, M_expr, Cqd_expr, G_expr, T_expr, V_expr (CasADi SX),
      f_mass_matrix (q)->M, f_bias (q,qd)->Cqd+G, f_gravity (q)->G, f_coriolis (q,qd)->Cqd,
      f_coriolis_matrix (q,qd)->C, f_energy (q,qd)->(T,V),
      f_forward_dynamics (q,qd,u)->qdd, f_forward_dynamics_friction (q,qd,u)->qdd,
      f_linearization (q,qd,u)->(A,B) friction-free, f_position (q)->Cartesian position,
      f_mass_moment (q)->sum of m_i p_i over the point masses and bodies (kg m, model
      frame; the 3D ballbots: z g is V, so a uniform gravity g_vec acts on q through
      its Jacobian: Q = (d f_mass_moment / dq)^T g_vec), None for the planar models.
    Shape-planner Functions (built on first use): f_gamma, f_gamma_jacobian,
    f_gamma_prime, f_dynamic_constraint (see ballbot_dynamics.shape).
    Numeric methods are not re-entrant per buffer but are lock-protected.
    """

    def __init__(self, name: str, q_names: Sequence[str], q: ca.SX, qd: ca.SX, T: ca.SX,
                 V: ca.SX, *, actuated_idx, position_idx, shape_sets, friction_idx,
                 params: dict, position_expr: ca.SX | None = None,
                 friction_coefficients: tuple[float, float, float] | None = None,
                 mass_moment_expr: ca.SX | None = None):
        self.name = name
        self.q_names = list(q_names)
        self.n = len(self.q_names)
        self.params = types.MappingProxyType(dict(params))
        self.actuated_idx = _idx(actuated_idx)
        self.unactuated_idx = _idx(i for i in range(self.n) if i not in set(self.actuated_idx))
        self.position_idx = _idx(position_idx)
        self.shape_idx = _idx(i for i in range(self.n) if i not in set(self.position_idx))
        self.shape_sets = [_idx(s) for s in shape_sets]
        self.friction_idx = _idx(friction_idx)
        self.m = len(self.actuated_idx)
        self.B = np.zeros((self.n, self.m))
        self.B[self.actuated_idx, np.arange(self.m)] = 1.0

        el = euler_lagrange(q, qd, T, V)
        self.q_sym, self.qd_sym = q, qd
        self.u_sym = ca.SX.sym("u", self.m)
        self.T_expr, self.V_expr = T, V
        self.M_expr, self.Cqd_expr, self.G_expr = el.M, el.Cqd, el.G

        if friction_coefficients is None:
            friction_coefficients = (params.get("D_c", 0.0), params.get("D_v", 0.0),
                                     params.get("coulomb_smoothing", 0.0))
        self._Dc, self._Dv, self._eps = (float(c) for c in friction_coefficients)

        u = self.u_sym
        bias = el.Cqd + el.G
        Bu = ca.mtimes(ca.DM(self.B), u)
        qdd = spd_solve(el.M, Bu - bias)
        qdd_f = spd_solve(el.M, Bu - bias - self._friction_expr(qd))
        _cse = getattr(ca, "cse", lambda e: e)

        def cse(e):  # dense outputs: the numeric wrappers read fixed-size buffers
            return _cse(ca.densify(e))

        self.f_mass_matrix = ca.Function("mass_matrix", [q], [cse(el.M)], ["q"], ["M"])
        self.f_bias = ca.Function("bias", [q, qd], [cse(bias)], ["q", "qd"], ["bias"])
        self.f_gravity = ca.Function("gravity", [q], [cse(el.G)], ["q"], ["G"])
        self.f_coriolis = ca.Function("coriolis", [q, qd], [cse(el.Cqd)], ["q", "qd"], ["Cqd"])
        self.f_energy = ca.Function("energy", [q, qd], [ca.densify(T), ca.densify(V)],
                                    ["q", "qd"], ["T", "V"])
        self.f_forward_dynamics = ca.Function("forward_dynamics", [q, qd, u], [cse(qdd)],
                                              ["q", "qd", "u"], ["qdd"])
        self.f_forward_dynamics_friction = ca.Function(
            "forward_dynamics_friction", [q, qd, u], [cse(qdd_f)], ["q", "qd", "u"], ["qdd"])
        x = ca.vertcat(q, qd)
        xdot = ca.vertcat(qd, qdd)
        self.f_linearization = ca.Function(
            "linearization", [q, qd, u], [cse(ca.jacobian(xdot, x)), cse(ca.jacobian(xdot, u))],
            ["q", "qd", "u"], ["A", "B"])
        if position_expr is None:
            position_expr = q[self.position_idx.tolist()]
        self.f_position = ca.Function("position", [q], [ca.densify(position_expr)], ["q"], ["p"])
        self.f_mass_moment = None if mass_moment_expr is None else ca.Function(
            "mass_moment", [q], [ca.densify(mass_moment_expr)], ["q"], ["mp"])

        self._fast = {}
        self._batch = {}
        self._lazy = {}
        self._rk4 = {}

    # -- friction -----------------------------------------------------------------
    def _friction_expr(self, qd):
        D = ca.SX.zeros(self.n)
        for i in self.friction_idx:
            v = qd[int(i)]
            sgn = ca.tanh(v / self._eps) if self._eps > 0 else ca.sign(v)
            D[int(i)] = self._Dc * sgn + self._Dv * v
        return D

    def friction(self, qd) -> np.ndarray:
        """D(qd) (n,): Coulomb + viscous on ``friction_idx`` only, zero elsewhere."""
        qd = np.asarray(qd, dtype=float)
        D = np.zeros(qd.shape)
        v = qd[..., self.friction_idx]
        sgn = np.tanh(v / self._eps) if self._eps > 0 else np.sign(v)
        D[..., self.friction_idx] = self._Dc * sgn + self._Dv * v
        return D

    # -- numeric evaluation -------------------------------------------------------
    # Hot paths evaluated through native code when a C compiler is available.
    _COMPILED = ("f_forward_dynamics", "f_forward_dynamics_friction")

    def _numeric(self, key):
        f = getattr(self, key)
        return compiled(f) if key in self._COMPILED else f

    def _call(self, key, *args):
        fast = self._fast.get(key)
        if fast is None:
            fast = self._fast[key] = FastFunction(self._numeric(key))
        return fast(*args)

    def mass_matrix(self, q) -> np.ndarray:
        """M(q), (n, n), symmetric positive definite."""
        return self._call("f_mass_matrix", q)

    def bias(self, q, qd) -> np.ndarray:
        """C(q, qd) qd + G(q), (n,); friction not included."""
        return self._call("f_bias", q, qd)

    def gravity(self, q) -> np.ndarray:
        """G(q) = dV/dq, (n,)."""
        return self._call("f_gravity", q)

    def coriolis(self, q, qd) -> np.ndarray:
        """C(q, qd) qd, (n,)."""
        return self._call("f_coriolis", q, qd)

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """Christoffel C(q, qd), (n, n); C qd = coriolis(q, qd), Mdot - 2C skew."""
        return self._call("f_coriolis_matrix", q, qd)

    @property
    def f_coriolis_matrix(self) -> ca.Function:
        f = self._lazy.get("coriolis_matrix")
        if f is None:
            C = coriolis_matrix(self.M_expr, self.q_sym, self.qd_sym)
            f = self._lazy["coriolis_matrix"] = ca.Function(
                "coriolis_matrix", [self.q_sym, self.qd_sym], [ca.densify(C)], ["q", "qd"], ["C"])
        return f

    def energy(self, q, qd) -> tuple[float, float]:
        """(kinetic, potential) energy in J; V = 0 with the body CoM at the ball centre height."""
        T, V = self._call("f_energy", q, qd)
        return float(T[0]), float(V[0])

    def position(self, q) -> np.ndarray:
        """Cartesian position (m) of the cart / ball centre: (1,) planar, (2,) = (x, y) in 3D."""
        return self._call("f_position", q)

    def forward_dynamics(self, q, qd, u, friction: bool = False) -> np.ndarray:
        """qdd (n,) solving M qdd = B u - C qd - G (- D(qd) if friction)."""
        key = "f_forward_dynamics_friction" if friction else "f_forward_dynamics"
        return self._call(key, q, qd, u)

    def forward_dynamics_batch(self, Q, QD, U, friction: bool = False) -> np.ndarray:
        """Vectorized forward dynamics: Q, QD (N, n), U (N, m) -> QDD (N, n)."""
        key = "f_forward_dynamics_friction" if friction else "f_forward_dynamics"
        batch = self._batch.get(key)
        if batch is None:
            batch = self._batch[key] = BatchFunction(self._numeric(key))
        return batch(Q, QD, U)

    def batch_function(self, f: ca.Function, chunk: int = 4096) -> BatchFunction:
        """Cached BatchFunction of any of this model's column-vector Functions."""
        key = ("custom", f.name(), chunk)
        batch = self._batch.get(key)
        if batch is None:
            batch = self._batch[key] = BatchFunction(f, chunk=chunk)
        return batch

    def linearize(self, q0=None, qd0=None, u0=None, friction: bool = False):
        """(A, B) of xdot = f(x, u), x = [q, qd], at (q0, qd0, u0) (default: upright, at rest).

        With ``friction`` the viscous term is included (the Coulomb term has no
        derivative at rest and is left out).
        """
        q0 = np.zeros(self.n) if q0 is None else np.asarray(q0, float)
        qd0 = np.zeros(self.n) if qd0 is None else np.asarray(qd0, float)
        u0 = np.zeros(self.m) if u0 is None else np.asarray(u0, float)
        A, B = self._call("f_linearization", q0, qd0, u0)
        B = B.reshape(2 * self.n, self.m)
        if friction and self._Dv > 0:
            Minv_D = np.zeros((self.n, self.n))
            Minv_D[:, self.friction_idx] = np.linalg.solve(
                self.mass_matrix(q0), np.eye(self.n)[:, self.friction_idx]) * self._Dv
            A = A.copy()
            A[self.n:, self.n:] -= Minv_D
        return A, B

    # -- symbolic handles ---------------------------------------------------------
    def symbolic_forward_dynamics(self, q, qd, u, friction: bool = False):
        """qdd as an SX/MX expression of the given symbols (e.g. for collocation)."""
        f = self.f_forward_dynamics_friction if friction else self.f_forward_dynamics
        return f(q, qd, u)

    def rk4_step_function(self, dt: float, friction: bool = True, substeps: int = 1,
                          native: bool | None = None) -> ca.Function:
        """Compiled fixed-step RK4 map (x, u) -> x_next, x = [q, qd] (2n), u held over dt.

        One SX Function for the whole step (``substeps`` RK4 stages of dt/substeps), so
        a simulator makes one call per step. ``native`` (default: when a C compiler is
        available) compiles it to C (see compiled.py); ``native=False`` keeps the
        differentiable SX Function.
        """
        key = (float(dt), bool(friction), int(substeps), native)
        f = self._rk4.get(key)
        if f is not None:
            return f
        n = self.n
        fd = self.f_forward_dynamics_friction if friction else self.f_forward_dynamics
        x = ca.SX.sym("x", 2 * n)
        u = ca.SX.sym("u", self.m)

        def rhs(xx):
            return ca.vertcat(xx[n:], fd(xx[:n], xx[n:], u))

        h = float(dt) / substeps
        xk = x
        for _ in range(substeps):
            k1 = rhs(xk)
            k2 = rhs(xk + 0.5 * h * k1)
            k3 = rhs(xk + 0.5 * h * k2)
            k4 = rhs(xk + h * k3)
            xk = xk + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        tag = f"{int(round(dt * 1e9))}ns_{'fr' if friction else 'nofr'}_{substeps}"
        f = ca.Function(f"{self.name}_rk4_{tag}", [x, u], [ca.densify(xk)], ["x", "u"], ["x_next"])
        f = compiled(f, native)
        self._rk4[key] = f
        return f

    def rk4_step(self, x, u, dt: float, friction: bool = True) -> np.ndarray:
        """Numeric x_next (2n,) of rk4_step_function(dt, friction) without DM overhead."""
        key = ("rk4", float(dt), bool(friction))
        fast = self._fast.get(key)
        if fast is None:
            fast = self._fast[key] = FastFunction(self.rk4_step_function(dt, friction))
        return fast(x, u)

    # -- shape-accelerated structure (built on first use, see shape.py) -------------
    def _shape_function(self, key):
        f = self._lazy.get(key)
        if f is None:
            from . import shape
            self._lazy.update(shape.build_functions(self))
            f = self._lazy[key]
        return f

    @property
    def f_gamma(self) -> ca.Function:
        """(qs, qsd, qsdd) -> q_x'' (eq. 4.32); columns of an (n_s, N) input are mapped."""
        return self._shape_function("gamma")

    @property
    def f_gamma_jacobian(self) -> ca.Function:
        """(qs, qsd, qsdd) -> (d qxdd/d qs, d qxdd/d qsd, d qxdd/d qsdd)."""
        return self._shape_function("gamma_jacobian")

    @property
    def f_gamma_prime(self) -> ca.Function:
        """qs -> -M_sux^-1 G_su (eq. 4.18)."""
        return self._shape_function("gamma_prime")

    @property
    def f_dynamic_constraint(self) -> ca.Function:
        """(q, qd, qdd) -> Phi, the unactuated rows of M qdd + C qd + G (eqs. 4.9/4.10)."""
        return self._shape_function("dynamic_constraint")

    def __repr__(self):
        return f"Model({self.name!r}, n={self.n}, m={self.m}, q={self.q_names})"
