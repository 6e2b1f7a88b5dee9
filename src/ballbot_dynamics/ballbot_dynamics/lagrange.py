"""Generic Euler-Lagrange builder on CasADi symbols.

Given generalized coordinates q, velocities qd and the kinetic energy T(q, qd) and
potential energy V(q) as CasADi expressions, ``euler_lagrange`` returns

    M(q)        = d^2 T / d qd^2
    C(q, qd) qd = d/dq (dT/dqd) qd - dT/dq
    G(q)        = dV/dq

so that the forced equations of motion read ``M qdd + C qd + G = Q`` (eq. 3.1/3.2).
``coriolis_matrix`` gives a C(q, qd) built from Christoffel symbols (so that
dM/dt - 2C is skew), and ``spd_solve`` is the forward-dynamics solve used everywhere:
an unpivoted LDL^T factorisation, backward stable for the symmetric positive definite
M, instead of forming M^-1.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

__all__ = ["EulerLagrange", "euler_lagrange", "coriolis_matrix", "spd_solve", "time_derivative"]


@dataclass(frozen=True)
class EulerLagrange:
    """Symbolic terms of M(q) qdd + Cqd(q, qd) + G(q) = Q."""
    q: ca.SX
    qd: ca.SX
    T: ca.SX
    V: ca.SX
    M: ca.SX
    Cqd: ca.SX
    G: ca.SX


def time_derivative(expr, q, qd):
    """d/dt of expr(q) along qd (any shape; elementwise chain rule)."""
    expr = ca.SX(expr)
    rows, cols = expr.shape
    flat = ca.reshape(expr, rows * cols, 1)
    return ca.reshape(ca.jtimes(flat, q, qd), rows, cols)


def euler_lagrange(q: ca.SX, qd: ca.SX, T: ca.SX, V: ca.SX) -> EulerLagrange:
    """M, C qd and G of the Lagrangian T - V by symbolic differentiation."""
    dT_dqd = ca.gradient(T, qd)
    M = ca.jacobian(dT_dqd, qd)
    # Enforce exact symmetry: the two triangles are the same derivative taken in a
    # different order, equal mathematically but not always as expression graphs.
    M = 0.5 * (M + M.T)
    Cqd = ca.jtimes(dT_dqd, q, qd) - ca.gradient(T, q)
    G = ca.gradient(V, q)
    return EulerLagrange(q=q, qd=qd, T=T, V=V, M=M, Cqd=Cqd, G=G)


def coriolis_matrix(M: ca.SX, q: ca.SX, qd: ca.SX) -> ca.SX:
    """Christoffel-symbol C(q, qd): C qd equals euler_lagrange's Cqd, Mdot - 2C skew.

    C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i
         = 1/2 Mdot_kj + 1/2 (J - J^T)_kj,  J = d(M qd)/dq with qd held fixed.
    """
    Mdot = time_derivative(M, q, qd)
    J = ca.jacobian(ca.mtimes(M, qd), q)
    return 0.5 * Mdot + 0.5 * (J - J.T)


def spd_solve(M, b):
    """Solve M x = b for symmetric positive definite M (SX or MX, small n).

    Unpivoted LDL^T: for SPD matrices no pivoting is needed for stability, and the
    expression graph stays free of the n x n inverse. ``b`` may have several columns.
    """
    n = M.shape[0]
    L = [[None] * n for _ in range(n)]
    D = [None] * n
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k] * D[k]
        D[j] = s
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k] * D[k]
            L[i][j] = s / D[j]
    y = [None] * n
    for i in range(n):
        s = b[i, :]
        for k in range(i):
            s = s - L[i][k] * y[k]
        y[i] = s
    x = [None] * n
    for i in reversed(range(n)):
        s = y[i] / D[i]
        for k in range(i + 1, n):
            s = s - L[k][i] * x[k]
        x[i] = s
    return ca.vertcat(*x)
