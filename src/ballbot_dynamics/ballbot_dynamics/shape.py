"""Shape-accelerated structure (thesis 4.1-4.2) as functions of a Model.

Notation: q = [q_x (position_idx), q_s (shape_idx)], q_s split into actuated q_sa and
unactuated q_su (= the model's unactuated_idx). The dynamic constraints are the
unactuated rows (4.9/4.10):

    Phi = M_sux q_x'' + M_sus q_s'' + (C qd)_su + G_su = 0,

with (C qd)_su independent of q_x and q_x' (property (d)). Hence

    Gamma(q_s, q_s', q_s'')  = -M_sux^-1 (M_sus q_s'' + (C qd)_su + G_su)    (4.32)
    Gamma'(q_s) = Gamma(q_s, 0, 0) = -M_sux^-1 G_su                            (4.18)
    K_qs = dGamma'/dq_s at q_s = 0  (n_x x n_s, columns in shape_idx order)   (4.19)
    K_qx = K_qs^-1 (n_s = n_x, 4.22) or the decoupled inverse: for each shape set S,
           rows S of K_qx = (K_qs[:, S])^-1 (4.30), rows in shape_idx order.

A constant shape q_s = W K_qx q_x'' then produces (to first order) the constant position
acceleration q_x'' (4.23, 4.29). Units: q_x'' is in the position coordinates' units
(rad/s^2 of ball angle for the ballbots: the ball centre accelerates r q_x''; m/s^2 for
the cart). Arrays of states are accepted as (N, k) everywhere.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["build_functions", "dynamic_constraint", "gamma", "gamma_prime", "K_qs", "K_qx",
           "shape_for_acceleration", "gamma_map", "weight_matrix"]


def _place(model, x_part, s_part):
    """Full-length SX vector with position entries x_part and shape entries s_part."""
    entries = [None] * model.n
    for k, i in enumerate(model.position_idx):
        entries[int(i)] = x_part[k] if x_part is not None else ca.SX(0)
    for k, i in enumerate(model.shape_idx):
        entries[int(i)] = s_part[k]
    return ca.vertcat(*entries)


def _solve_small(A, b):
    """A x = b for the small, generally unsymmetric M_sux (n_x <= 2)."""
    if A.shape == (1, 1):
        return b / A[0, 0]
    return ca.solve(A, b)


def build_functions(model) -> dict:
    """CasADi Functions of the shape structure (cached on the Model by its properties)."""
    ns = len(model.shape_idx)
    u_rows = model.unactuated_idx.tolist()
    x_cols, s_cols = model.position_idx.tolist(), model.shape_idx.tolist()
    qs = ca.SX.sym("qs", ns)
    qsd = ca.SX.sym("qsd", ns)
    qsdd = ca.SX.sym("qsdd", ns)
    q = _place(model, None, qs)
    qd = _place(model, None, qsd)
    M = model.f_mass_matrix(q)
    bias = model.f_bias(q, qd)
    G = model.f_gravity(q)
    M_sux = M[u_rows, x_cols]
    M_sus = M[u_rows, s_cols]
    qxdd = -_solve_small(M_sux, ca.mtimes(M_sus, qsdd) + bias[u_rows])
    gprime = -_solve_small(M_sux, G[u_rows])
    d = ca.densify
    out = {
        "gamma": ca.Function("gamma", [qs, qsd, qsdd], [d(qxdd)], ["qs", "qsd", "qsdd"], ["qxdd"]),
        "gamma_jacobian": ca.Function(
            "gamma_jacobian", [qs, qsd, qsdd],
            [d(ca.jacobian(qxdd, qs)), d(ca.jacobian(qxdd, qsd)), d(ca.jacobian(qxdd, qsdd))],
            ["qs", "qsd", "qsdd"], ["d_qs", "d_qsd", "d_qsdd"]),
        "gamma_prime": ca.Function("gamma_prime", [qs], [d(gprime)], ["qs"], ["qxdd"]),
        "gamma_prime_jacobian": ca.Function("gamma_prime_jacobian", [qs],
                                            [d(ca.jacobian(gprime, qs))], ["qs"], ["K"]),
    }
    qa = ca.SX.sym("q", model.n)
    qda = ca.SX.sym("qd", model.n)
    qdda = ca.SX.sym("qdd", model.n)
    Ma = model.f_mass_matrix(qa)
    phi = ca.mtimes(Ma[u_rows, :], qdda) + model.f_bias(qa, qda)[u_rows]
    out["dynamic_constraint"] = ca.Function("dynamic_constraint", [qa, qda, qdda], [d(phi)],
                                            ["q", "qd", "qdd"], ["Phi"])
    return out


def _eval(model, f: ca.Function, *arrays):
    """Evaluate f on one state (1-D args -> 1-D result) or on (N, k) arrays (batched)."""
    arrays = [np.asarray(a, dtype=float) for a in arrays]
    if all(a.ndim == 1 for a in arrays):
        return np.asarray(f(*arrays)).ravel()
    return model.batch_function(f)(*[np.atleast_2d(a) for a in arrays])


def dynamic_constraint(model, q, qd, qdd) -> np.ndarray:
    """Phi (n_u,) (or (N, n_u)): residual of the unactuated equations (eqs. 4.9/4.10)."""
    return _eval(model, model.f_dynamic_constraint, q, qd, qdd)


def gamma(model, qs, qsd, qsdd) -> np.ndarray:
    """q_x'' (n_x,) (or (N, n_x)) produced by the shape trajectory (eq. 4.32)."""
    return _eval(model, model.f_gamma, qs, qsd, qsdd)


def gamma_prime(model, qs) -> np.ndarray:
    """q_x'' at constant shape q_s: -M_sux^-1 G_su (eq. 4.18)."""
    return _eval(model, model.f_gamma_prime, qs)


def K_qs(model) -> np.ndarray:
    """Jacobian of Gamma' at q_s = 0, (n_x, n_s), columns in shape_idx order (eq. 4.19)."""
    model.f_gamma_prime  # builds the shape Functions
    f = model._lazy["gamma_prime_jacobian"]
    return np.asarray(f(np.zeros(len(model.shape_idx))))


def K_qx(model) -> np.ndarray:
    """(n_s, n_x), rows in shape_idx order: K_qs^-1 (4.22) or the decoupled inverse (4.30)."""
    K = K_qs(model)
    nx, ns = K.shape
    if ns == nx:
        return np.linalg.inv(K)
    cols = {int(i): k for k, i in enumerate(model.shape_idx)}
    out = np.zeros((ns, nx))
    for shape_set in model.shape_sets:
        pos = [cols[int(i)] for i in shape_set]
        out[pos, :] = np.linalg.inv(K[:, pos])
    return out


def weight_matrix(model, weights=None) -> np.ndarray:
    """W = blockdiag over shape sets (n_s, n_s) from {set index: (n_x, n_x) or scalar}.

    Default: pure body motion (weight 1 on the unactuated set, 0 on the others).
    Set indices follow ``model.shape_sets``; the weights should sum to I (4.28).
    """
    ns, nx = len(model.shape_idx), len(model.position_idx)
    cols = {int(i): k for k, i in enumerate(model.shape_idx)}
    if weights is None:
        unact = set(model.unactuated_idx.tolist())
        weights = {j: 1.0 for j, s in enumerate(model.shape_sets) if set(s.tolist()) <= unact}
    W = np.zeros((ns, ns))
    for j, w in weights.items():
        pos = [cols[int(i)] for i in model.shape_sets[j]]
        W[np.ix_(pos, pos)] = np.broadcast_to(np.asarray(w, float) * np.eye(nx) if np.ndim(w) == 0
                                              else np.asarray(w, float), (nx, nx))
    return W


def shape_for_acceleration(model, qxdd, weights=None) -> np.ndarray:
    """Constant shape q_s = W K_qx q_x'' (4.23/4.30) for a constant acceleration (..., n_x)."""
    W = weight_matrix(model, weights)
    return np.asarray(qxdd, float) @ (W @ K_qx(model)).T


def gamma_map(model, N: int, parallelization: str = "serial") -> ca.Function:
    """f_gamma mapped over N points: inputs/outputs (n_s, N) / (n_x, N); differentiable."""
    key = ("gamma_map", int(N), parallelization)
    f = model._lazy.get(key)
    if f is None:
        f = model._lazy[key] = model.f_gamma.map(int(N), parallelization)
    return f
