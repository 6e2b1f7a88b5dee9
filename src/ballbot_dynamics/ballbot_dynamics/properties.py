"""Numerical check of the shape-accelerated balancing properties (a)-(i) (thesis 4.1.2).

``check_shape_accelerated(model)`` never raises; it returns a report with one entry per
property (pass/fail, the measured value, a detail string) and ``report.ok``. Structural
properties are checked symbolically (CasADi ``depends_on``) and numerically at random
states; rank conditions by singular values relative to the matrix's own scale.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import shape

__all__ = ["PropertyResult", "ShapeAcceleratedReport", "check_shape_accelerated"]

TITLES = {
    "a": "number of unactuated variables equals number of position variables",
    "b": "shape variables come in shape sets of n_x variables",
    "c": "G independent of the position variables",
    "d": "C(q, qd) qd (and M) independent of q_x and qd_x",
    "e": "linearization at the origin controllable",
    "f": "unstable zero dynamics at the origin",
    "g": "locally strong inertial coupling (M_sux invertible near the origin)",
    "h": "dG_su/dq_s exists, invertible w.r.t. every shape set at the origin",
    "i": "d(M_sux^-1 G_su)/dq_s exists, invertible w.r.t. every shape set at the origin",
}


@dataclass
class PropertyResult:
    key: str
    title: str
    passed: bool
    value: object
    detail: str = ""


@dataclass
class ShapeAcceleratedReport:
    model: str
    results: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(r.passed for r in self.results.values()) and len(self.results) == len(TITLES)

    def __getitem__(self, key) -> PropertyResult:
        return self.results[key]

    def __str__(self):
        lines = [f"shape-accelerated properties of {self.model}: {'OK' if self.ok else 'FAILED'}"]
        for r in self.results.values():
            lines.append(f"  ({r.key}) {'pass' if r.passed else 'FAIL'}  {r.title}: {r.detail}")
        return "\n".join(lines)


def _sigma_min_rel(A) -> tuple[float, np.ndarray]:
    A = np.atleast_2d(np.asarray(A, float))
    s = np.linalg.svd(A, compute_uv=False)
    if s.size == 0 or not np.all(np.isfinite(s)):
        return 0.0, s
    return (float(s[-1] / s[0]) if s[0] > 0 else 0.0), s


def _guard(key, fn):
    try:
        return fn()
    except Exception as exc:  # a broken model must give a failed entry, not an exception
        return PropertyResult(key, TITLES[key], False, None, f"error: {exc!r}")


def check_shape_accelerated(model, neighborhood: float = 0.2, samples: int = 40,
                            tol: float = 1e-8, seed: int = 0) -> ShapeAcceleratedReport:
    """Check properties (a)-(i) for ``model``; ``neighborhood`` (rad) bounds |q_s| for (g)."""
    rng = np.random.default_rng(seed)
    report = ShapeAcceleratedReport(model.name)
    n = model.n
    xi, si = model.position_idx, model.shape_idx
    ui, ai = model.unactuated_idx, model.actuated_idx
    nx, ns, nu = len(xi), len(si), len(ui)
    cols = {int(i): k for k, i in enumerate(si)}

    def a():
        return PropertyResult("a", TITLES["a"], nu == nx, (nu, nx), f"n_u = {nu}, n_x = {nx}")

    def b():
        sets = [set(s.tolist()) for s in model.shape_sets]
        union = set().union(*sets) if sets else set()
        disjoint = sum(len(s) for s in sets) == len(union)
        sizes = all(len(s) == nx for s in sets)
        pure = all(s <= set(ui.tolist()) or s <= set(ai.tolist()) for s in sets)
        n_unact_sets = sum(1 for s in sets if s <= set(ui.tolist()))
        covers = union == set(si.tolist()) and set(ui.tolist()) <= union
        in_M = set(i for i in range(n)
                   if ca.depends_on(ca.vec(model.M_expr), model.q_sym[i]))
        shape_ok = in_M <= set(si.tolist())
        ok = disjoint and sizes and pure and covers and n_unact_sets == 1 and shape_ok
        return PropertyResult("b", TITLES["b"], ok, [s.tolist() for s in model.shape_sets],
                              f"sets {[sorted(s) for s in sets]}, disjoint={disjoint}, size n_x={sizes}, "
                              f"each all-actuated or all-unactuated={pure}, one unactuated set="
                              f"{n_unact_sets == 1}, cover q_s={covers}, M depends on {sorted(in_M)}")

    def _numeric_independence(f, with_qd):
        worst = 0.0
        for _ in range(samples // 4 + 1):
            q = rng.uniform(-0.5, 0.5, n)
            qd = rng.uniform(-1, 1, n)
            q2, qd2 = q.copy(), qd.copy()
            q2[xi] += rng.uniform(-10, 10, nx)
            if with_qd:
                qd2[xi] += rng.uniform(-10, 10, nx)
            args1 = (q, qd) if with_qd else (q,)
            args2 = (q2, qd2) if with_qd else (q2,)
            v1, v2 = np.asarray(f(*args1)), np.asarray(f(*args2))
            worst = max(worst, float(np.max(np.abs(v1 - v2)) / (1.0 + np.max(np.abs(v1)))))
        return worst

    def c():
        sym = ca.depends_on(model.G_expr, model.q_sym[xi.tolist()])
        num = _numeric_independence(model.f_gravity, False)
        return PropertyResult("c", TITLES["c"], (not sym) and num < 1e-12, num,
                              f"symbolic dependence={sym}, max relative change {num:.1e}")

    def d():
        # Dependence on q_x is structurally absent; the qd_x terms of C qd cancel only
        # numerically (they come from both d/dt dT/dqd and dT/dq), so that part is
        # checked through the exact Jacobian d(C qd)/d(qd_x) at random states.
        xl = xi.tolist()
        sym_c = ca.depends_on(model.Cqd_expr, model.q_sym[xl])
        sym_m = ca.depends_on(ca.vec(model.M_expr), model.q_sym[xl])
        jac = ca.Function("dc", [model.q_sym, model.qd_sym], [ca.densify(ca.jacobian(
            model.Cqd_expr, ca.vertcat(model.q_sym[xl], model.qd_sym[xl])))])
        worst_jac = 0.0
        for _ in range(samples // 4 + 1):
            q = rng.uniform(-0.5, 0.5, n)
            qd = rng.uniform(-1, 1, n)
            worst_jac = max(worst_jac, float(np.max(np.abs(np.asarray(jac(q, qd))))))
        num = _numeric_independence(model.f_coriolis, True)
        ok = (not sym_c) and (not sym_m) and num < 1e-12 and worst_jac < 1e-12
        return PropertyResult("d", TITLES["d"], ok, max(num, worst_jac),
                              f"symbolic dependence on q_x: Cqd={sym_c}, M={sym_m}; "
                              f"max |d(C qd)/d(q_x, qd_x)| = {worst_jac:.1e}; max relative change {num:.1e}")

    def e():
        A, B = model.linearize()
        N = A.shape[0]
        B = B.reshape(N, -1)
        worst = np.inf
        for lam in np.linalg.eigvals(A):
            # rank deficiency shows as a zero N-th singular value of [A - lam I, B]
            s = np.linalg.svd(np.hstack([A - lam * np.eye(N), B]), compute_uv=False)
            worst = min(worst, float(s[N - 1] / max(s[0], 1e-300)))
        return PropertyResult("e", TITLES["e"], worst > tol, worst,
                              "PBH test: min over eigenvalues of sigma_N/sigma_1 of "
                              f"[A - lam I, B] = {worst:.2e}")

    def f():
        qs = ca.SX.sym("qs", ns)
        q = shape._place(model, None, qs)
        M = model.f_mass_matrix(q)
        G = model.f_gravity(q)
        su = [cols[int(i)] for i in ui]
        Z = ca.solve(M[ui.tolist(), ui.tolist()], G[ui.tolist()])
        J = np.asarray(ca.Function("z", [qs], [ca.densify(ca.jacobian(Z, qs[su]))])(np.zeros(ns)))
        ev = np.linalg.eigvals(J)
        sym_ev = np.linalg.eigvalsh(0.5 * (J + J.T))
        ok = bool(np.all(ev.real < 0) and np.all(sym_ev < 0))
        return PropertyResult("f", TITLES["f"], ok, ev.real.tolist(),
                              "eigenvalues of d(M_susu^-1 G_su)/dq_su at 0: "
                              f"{np.round(ev, 4).tolist()} (must be < 0)")

    def g():
        worst = np.inf
        rank_ok = True
        for k in range(samples + 1):
            q = np.zeros(n)
            if k:
                q[si] = rng.uniform(-neighborhood, neighborhood, ns)
            M = model.mass_matrix(q)
            rel, _ = _sigma_min_rel(M[np.ix_(ui, xi)])
            worst = min(worst, rel)
            s = np.linalg.svd(np.hstack([M[np.ix_(ui, xi)], M[np.ix_(ui, ai)]]), compute_uv=False)
            rank_ok &= bool(s[nu - 1] > tol * s[0])
        ok = worst > tol and rank_ok
        return PropertyResult("g", TITLES["g"], ok, worst,
                              f"min sigma_min/sigma_max of M_sux over the origin and {samples} shapes "
                              f"|q_s| <= {neighborhood} rad: {worst:.3e}; "
                              f"rank [M_sux, M_susa] = n_u: {rank_ok}")

    def _per_set(key, J):
        J = np.asarray(J, float)
        if not np.all(np.isfinite(J)):
            return PropertyResult(key, TITLES[key], False, None, "Jacobian not finite at the origin")
        scale = max(float(np.max(np.abs(J))), 1e-300)
        values, ok = [], True
        for s in model.shape_sets:
            block = J[:, [cols[int(i)] for i in s]]
            sv = np.linalg.svd(block, compute_uv=False)
            values.append(float(sv[-1]))
            ok &= bool(sv[-1] > tol * scale) and block.shape[0] == block.shape[1]
        return PropertyResult(key, TITLES[key], ok, values,
                              "sigma_min per shape set " + ", ".join(
                                  f"{s.tolist()}: {v:.4g}" for s, v in zip(model.shape_sets, values)))

    def h():
        qs = ca.SX.sym("qs", ns)
        G = model.f_gravity(shape._place(model, None, qs))[ui.tolist()]
        J = ca.Function("jg", [qs], [ca.densify(ca.jacobian(G, qs))])(np.zeros(ns))
        return _per_set("h", J)

    def i():
        return _per_set("i", -shape.K_qs(model))

    for key, fn in zip("abcdefghi", (a, b, c, d, e, f, g, h, i)):
        report.results[key] = _guard(key, fn)
    return report
