"""The shape planner's compiled residual: ball-position errors and their Jacobian.

One CasADi Function per (model, shape map, free K rows, node layout) computes, in one
native call, everything a Levenberg-Marquardt iteration needs:

    inputs   theta (n_p,)   free entries of K (and K2 for the second-order map),
             D (n_d, N_n)   per node: a, a', a'' (, b, b', b''), W, W', W'', q^c, q^c', q^c''
             h              the sample period (s) of the planning grid (nodes are sample
                            indices, so the layout is duration-free)
             pd (n_x, N_e)  desired ball position at the evaluation instants
             pv0 (n_x, 2)   desired ball position and velocity at t = 0
    outputs  res (n_x, N_e) pd - p^p, the predicted ball-position error
             dpos (n_x, n_p N_e)  d p^p / d theta (column p + n_p e for instant e)
             G (n_x, N_n)   q_x'' = Gamma(q_s, q_s', q_s'') at the nodes
             qs, qsd, qsdd (n_s, N_n) the planned shape at the nodes
             dG (n_x n_p, N_n), dqsdd (n_s n_p, N_n)  (for the acceleration objective)
             cost           |res|^2 (the SSE), and with the Jacobian
             H, g           J^T J and J^T res for J = -d p^p / d theta (Gauss-Newton)
             step, predicted  the LM step -(H + lam diag(H))^-1 g for the input damping
                            lam and the decrease of the SSE the linear model predicts
             res_t, cost_t  the residual and SSE at theta + step (the fused trial)

The shape at a node is q_s = q^c + W U with U = K a (+ K2 b), U' = K a' (+ K2 b'),
U'' = K a'' (+ K2 b''), b = a'' of the desired motion (= a'' of the net acceleration
without arm constraints; with them the sampled constraint term is left out of the K2
input: its 4th derivative would be numerical noise): linear in theta. The predicted
ball position is

    p^p(t_e) = (p^d(0) - P_s q_s(0)) + t_e (p^d'(0) - P_s q_s'(0)) + P_s q_s(t_e)
               + h^2 P_x (Lp G^T)_e,

the double integral being the constant linear map Lp of ``Quadrature`` (the exact
integral of the piecewise-cubic interpolant of Gamma), applied to each column as its
banded O(N) recursion with constant weights (a dense constant matrix product is O(N^2)
and slow in generated C). Gamma and d Gamma / d theta come
from one SX Function per node (reverse-mode AD through the model's Gamma), mapped over
the nodes; the residual-only variant skips the derivatives (used when the initial guess
may already meet the tolerance). ``compiled`` turns both into C once (cached on disk).
With ``whole=False`` only the per-node Function is compiled (once per model, map and
free rows) and the per-layout wrapper runs in CasADi's virtual machine: a few tens of
microseconds slower per call, but a new duration costs no C compilation (the service
uses it for layouts it has not prepared).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ballbot_dynamics.compiled import compiled

from .quadrature import Quadrature

__all__ = ["ResidualFunction", "n_derivatives"]


def n_derivatives(shape_map: str) -> int:
    """Acceleration inputs per node: a, a', a'' (thesis); a, a', a'' and b, b', b'' (second
    order: the input of the K2 term, b = a'' of the desired motion)."""
    return 3 if shape_map == "thesis" else 6


def _sample_function(model, shape_map: str, params, ns: int, nx: int, jacobian: bool):
    nd = n_derivatives(shape_map)
    npar = len(params)
    th = ca.SX.sym("theta", npar)
    d = ca.SX.sym("d", nd * nx + 3 * ns * ns + 3 * ns)
    a = [d[k * nx:(k + 1) * nx] for k in range(nd)]
    o = nd * nx
    W, Wd, Wdd = (ca.reshape(d[o + k * ns * ns:o + (k + 1) * ns * ns], ns, ns) for k in range(3))
    o += 3 * ns * ns
    qc, qcd, qcdd = (d[o + k * ns:o + (k + 1) * ns] for k in range(3))
    K = ca.SX.zeros(ns, nx)
    K2 = ca.SX.zeros(ns, nx)
    for i, (which, r, c) in enumerate(params):
        if which == 0:
            K[r, c] = th[i]
        else:
            K2[r, c] = th[i]
    U = ca.mtimes(K, a[0])
    U1 = ca.mtimes(K, a[1])
    U2 = ca.mtimes(K, a[2])
    if nd == 6:
        U = U + ca.mtimes(K2, a[3])
        U1 = U1 + ca.mtimes(K2, a[4])
        U2 = U2 + ca.mtimes(K2, a[5])
    qs = qc + ca.mtimes(W, U)
    qsd = qcd + ca.mtimes(Wd, U) + ca.mtimes(W, U1)
    qsdd = qcdd + ca.mtimes(Wdd, U) + 2 * ca.mtimes(Wd, U1) + ca.mtimes(W, U2)
    G = model.f_gamma(qs, qsd, qsdd)
    outs = [G, qs, qsd, qsdd]
    if jacobian:
        outs += [ca.vec(ca.jacobian(G, th)), ca.vec(ca.jacobian(qs, th)),
                 ca.vec(ca.jacobian(qsd, th)), ca.vec(ca.jacobian(qsdd, th))]
    outs = [ca.densify(x) for x in outs]
    tag = "jac" if jacobian else "res"
    return ca.Function(f"{model.name}_{shape_map}_node_{tag}_{npar}", [th, d], outs)


_NODE_FUNCTIONS: dict = {}


def node_function(model, shape_map, params, ns, nx, jacobian, native):
    """The per-node Function compiled on its own (shared by all layouts of a model, map
    and free rows): the ``whole=False`` variant, whose per-layout wrapper runs in
    CasADi's virtual machine, so a new duration needs no C compilation."""
    key = (model.name, id(model), shape_map, tuple(params), bool(jacobian), native)
    f = _NODE_FUNCTIONS.get(key)
    if f is None:
        f = _NODE_FUNCTIONS[key] = compiled(
            _sample_function(model, shape_map, params, ns, nx, jacobian), native)
    return f


class ResidualFunction:
    """Residual (and Jacobian) of the ball-position errors for one layout (see module)."""

    def __init__(self, model, P_x, P_s, shape_map: str, params, nodes, eval_pos,
                 native: bool | None = None, whole: bool = True):
        self.ns, self.nx = ns, nx = P_s.shape[1], P_x.shape[0]
        self.params = list(params)
        self.npar = npar = len(self.params)
        k_entries = [(r, c) for w, r, c in self.params if w == 0]
        self.rows = np.array([r for r, _ in k_entries], dtype=int)   # K entries of theta
        self.cols = np.array([c for _, c in k_entries], dtype=int)   # (K2 entries follow)
        self.static = None          # tag of the constant part of D last written
        self.guess_met = True       # did the last initial guess meet the tolerance?
        self.theta0, self.theta0_for = None, None   # cached default initial guess
        self.nodes = np.asarray(nodes, dtype=int)
        self.eval_pos = np.asarray(eval_pos, dtype=int)       # positions in ``nodes``
        self.Nn, self.Ne = Nn, Ne = self.nodes.size, self.eval_pos.size
        self.nd = n_derivatives(shape_map)
        self.ndata = self.nd * nx + 3 * ns * ns + 3 * ns
        self.quadrature = Q = Quadrature(self.nodes)
        # the double integral a -> p at the evaluation instants, one column at a time: the
        # banded O(N) recursion of ``Quadrature`` with constant weights (sample-index units)
        g = ca.SX.sym("g", Nn)
        v, p = ca.SX(0), [ca.SX(0)]
        for k in range(Nn - 1):
            st = [int(j) for j in Q._gather[k]]
            inc_v = sum(float(Q.wv[k, i]) * g[j] for i, j in enumerate(st))
            inc_p = sum(float(Q.wp[k, i]) * g[j] for i, j in enumerate(st))
            p.append(p[-1] + float(Q.ds[k]) * v + inc_p)
            v = v + inc_v
        integ = ca.Function(f"{model.name}_planner_integral_{Nn}n_{Ne}e", [g],
                            [ca.vertcat(*[p[int(i)] for i in self.eval_pos])])
        s_e = ca.DM(self.nodes[self.eval_pos].astype(float)).T  # (1, Ne), sample-index units
        Px, Ps = ca.DM(P_x), ca.DM(P_s)
        name = f"{model.name}_{shape_map}_residual_{npar}p_{Nn}n_{Ne}e"

        def build(jacobian: bool):
            if whole:
                node_f = _sample_function(model, shape_map, self.params, ns, nx, jacobian)
            else:
                node_f = node_function(model, shape_map, self.params, ns, nx, jacobian, native)
            mapped = node_f.map(Nn)
            th = ca.MX.sym("theta", npar)
            D = ca.MX.sym("D", self.ndata, Nn)
            h = ca.MX.sym("h")
            pd = ca.MX.sym("pd", nx, Ne)
            pv0 = ca.MX.sym("pv0", nx, 2)
            lam = ca.MX.sym("lam")
            outs = mapped(ca.repmat(th, 1, Nn), D)
            G, QS, QSD, QSDD = outs[:4]
            t_e = h * s_e

            def residual(G, QS, QSD):
                IIG = integ(G.T).T                              # (nx, Ne)
                pos = (ca.repmat(pv0[:, 0] - ca.mtimes(Ps, QS[:, 0]), 1, Ne)
                       + ca.mtimes(pv0[:, 1] - ca.mtimes(Ps, QSD[:, 0]), t_e)
                       + ca.mtimes(Ps, QS[:, self.eval_pos.tolist()])
                       + h * h * ca.mtimes(Px, IIG))
                return pd - pos

            res = residual(G, QS, QSD)
            result = [res, G, QS, QSD, QSDD, ca.sumsqr(res)]
            names = ["res", "G", "qs", "qsd", "qsdd", "cost"]
            if jacobian:
                dG, dQS, dQSD, dQSDD = outs[4:]
                dIIG = ca.reshape(integ.map(nx * npar)(dG.T).T, nx, npar * Ne)
                dqs_e = ca.reshape(dQS[:, self.eval_pos.tolist()], ns, npar * Ne)
                dqs0 = ca.reshape(dQS[:, 0], ns, npar)
                dqsd0 = ca.reshape(dQSD[:, 0], ns, npar)
                tt = ca.repmat(ca.kron(t_e, ca.DM.ones(1, npar)), nx, 1)
                dpos = (h * h * ca.mtimes(Px, dIIG) + ca.mtimes(Ps, dqs_e)
                        - ca.repmat(ca.mtimes(Ps, dqs0), 1, Ne)
                        - tt * ca.repmat(ca.mtimes(Ps, dqsd0), 1, Ne))
                # Gauss-Newton normal equations: J = -d pos/d theta, rows (instant, axis)
                JT = -ca.reshape(dpos.T, npar, Ne * nx)
                H = ca.mtimes(JT, JT.T)
                g = ca.mtimes(JT, ca.vec(res.T))
                # the Levenberg-Marquardt step for the damping lam (Marquardt scaling with
                # a floored diagonal), LDL^T solve, and the decrease the model predicts
                dH = ca.diag(H)
                dH = ca.fmax(dH, 1e-12 * (1 + ca.mmax(dH)))
                step = -ca.solve(H + lam * ca.diag(dH), g, "ldl")
                predicted = -(2 * ca.dot(g, step) + ca.dot(step, ca.mtimes(H, step)))
                # fused trial: the residual at theta + step (no derivatives), so a
                # Gauss-Newton iteration that is accepted costs this one native call
                if whole:
                    node_r = _sample_function(model, shape_map, self.params, ns, nx, False)
                else:
                    node_r = node_function(model, shape_map, self.params, ns, nx, False, native)
                outs_t = node_r.map(Nn)(ca.repmat(th + step, 1, Nn), D)
                res_t = residual(outs_t[0], outs_t[1], outs_t[2])
                result += [dpos, dG, dQSDD, H, g, step, predicted, res_t, ca.sumsqr(res_t)]
                names += ["dpos", "dG", "dqsdd", "H", "g", "step", "predicted", "res_t", "cost_t"]
            args, arg_names = [th, D, h, pd, pv0], ["theta", "D", "h", "pd", "pv0"]
            if jacobian:
                args, arg_names = args + [lam], arg_names + ["lam"]
            f = ca.Function(name + ("_jac" if jacobian else "_res"), args, result, arg_names,
                            names)
            return compiled(f, native) if whole else f

        self.whole = whole
        self.theta = np.zeros(npar)
        self.D = np.zeros((Nn, self.ndata))                      # column-major (ndata, Nn)
        self.h = np.zeros(1)
        self.pd = np.zeros((Ne, nx))
        self.pv0 = np.zeros((2, nx))
        self.lam = np.zeros(1)
        self._calls = {}
        for jac in (False, True):
            f = build(jac)
            buf, ev = f.buffer()
            outs = {"res": np.zeros((Ne, nx)), "G": np.zeros((Nn, nx)), "qs": np.zeros((Nn, ns)),
                    "qsd": np.zeros((Nn, ns)), "qsdd": np.zeros((Nn, ns)), "cost": np.zeros(1)}
            if jac:
                outs["dpos"] = np.zeros((Ne, npar, nx))
                outs["dG"] = np.zeros((Nn, npar, nx))
                outs["dqsdd"] = np.zeros((Nn, npar, ns))
                outs["H"] = np.zeros((npar, npar))
                outs["g"] = np.zeros(npar)
                outs["step"] = np.zeros(npar)
                outs["predicted"] = np.zeros(1)
                outs["res_t"] = np.zeros((Ne, nx))
                outs["cost_t"] = np.zeros(1)
            for i, a in enumerate((self.theta, self.D, self.h, self.pd, self.pv0)
                                  + ((self.lam,) if jac else ())):
                buf.set_arg(i, memoryview(a))
            for i, key in enumerate(outs):
                buf.set_res(i, memoryview(outs[key]))
            self._calls[jac] = (buf, ev, outs, f)
        self.layout = self.slices()

    # data layout of one node row of D
    def slices(self):
        nx, ns, nd = self.nx, self.ns, self.nd
        o = nd * nx
        return {"a": [slice(k * nx, (k + 1) * nx) for k in range(nd)],
                "W": slice(o, o + ns * ns), "Wd": slice(o + ns * ns, o + 2 * ns * ns),
                "Wdd": slice(o + 2 * ns * ns, o + 3 * ns * ns),
                "qc": slice(o + 3 * ns * ns, o + 3 * ns * ns + ns),
                "qcd": slice(o + 3 * ns * ns + ns, o + 3 * ns * ns + 2 * ns),
                "qcdd": slice(o + 3 * ns * ns + 2 * ns, o + 3 * ns * ns + 3 * ns)}

    def __call__(self, theta, jacobian: bool, lam: float = 1e-3):
        """Evaluate at theta (D, h, pd, pv0 already filled). Returns the output dict
        (views into the buffers: copy what must survive the next call)."""
        self.theta[:] = theta
        self.lam[0] = lam
        buf, ev, outs, _ = self._calls[bool(jacobian)]
        ev()
        return outs
