"""The shape planner's residual: ball-position errors and their Jacobian, for any problem,
with nothing compiled per problem.

Split by what depends on the problem:

* Problem-independent, compiled once per model (``gamma_nodes``): Gamma and its
  Jacobian at one node, z = [q_s; q_s'; q_s''] (3 n_s) ->
  [q_x'' (n_x); d q_x'' / d z (n_x x 3 n_s, row-major)], and Gamma alone. Both are C
  with a loop over the nodes (``ballbot_dynamics.compiled.compiled_nodes``): one native
  call for any number of nodes, cached on disk (``build_cache``, run by
  ``./ballbot setup``), so a fresh process only loads them. They do not depend on the
  shape map either: the map only changes how the gains enter z, which is linear.
* Problem-dependent, built in numpy per request (``affine_shape``, ``ShapeResidual``):
  the node layout and its integration rows, the desired trajectory's derivatives at the
  nodes, and the affine map from the free gains theta (entries of K, then of K2) to
  the shape at the nodes, z(theta) = z_0 + S theta:

      q_s = q^c + W U,  q_s' = q^c' + W' U + W U',  q_s'' = q^c'' + W'' U + 2 W' U' + W U''

  with U = K a (+ K2 b) and its derivatives (b = a'' of the desired motion, the
  second-order map's input). The chain rule to the gains is d q_x''/d theta = J S per
  node (J from the compiled Jacobian).

The predicted ball position at the evaluation instants t_e,

    p^p(t_e) = (p^d(0) - P_s q_s(0)) + t_e (p^d'(0) - P_s q_s'(0)) + P_s q_s(t_e)
               + h^2 P_x (Lp q_x'')_e,

is affine in theta except for the double integral of q_x'' (``Quadrature.position_rows``,
the exact integral of the piecewise-cubic interpolant of Gamma), so a residual
evaluation is one native call plus a few matrix products; with the Jacobian, one
native call more expensive and one batched product J S. ``evaluate`` returns the cost,
the SSE (m^2) and, with the Jacobian, the Gauss-Newton H = J^T J and g = J^T r.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ballbot_dynamics import MODEL_NAMES, load_model
from ballbot_dynamics.compiled import compiled_nodes

__all__ = ["GammaNodes", "gamma_nodes", "build_cache", "FreeGains", "affine_shape",
           "ShapeResidual", "Evaluation", "n_derivatives"]


def n_derivatives(shape_map: str) -> int:
    """Acceleration inputs per node: a, a', a'' (thesis); a, a', a'' and b, b', b'' (second
    order: the input of the K2 term, b = a'' of the desired motion)."""
    return 3 if shape_map == "thesis" else 6


class GammaNodes:
    """Gamma at many nodes for one model: ``value(z)`` -> (N, n_x); ``with_jacobian(z)`` ->
    ((N, n_x), (N, n_x, 3 n_s)); z (N, 3 n_s) rows [q_s, q_s', q_s''] (rad, rad/s, rad/s^2)."""

    def __init__(self, model, native: bool | None = None):
        self.ns, self.nx = ns, nx = len(model.shape_idx), len(model.position_idx)
        z = ca.SX.sym("z", 3 * ns)
        G = model.f_gamma(z[:ns], z[ns:2 * ns], z[2 * ns:])
        J = ca.jacobian(G, z)
        # renamed: a C function called "gamma" clashes with the C library's gamma()
        value = ca.Function(f"{model.name}_planner_gamma_node", [z], [ca.densify(G)])
        jac = ca.Function(f"{model.name}_planner_gamma_jacobian_node", [z],
                          [ca.densify(ca.vertcat(G, ca.vec(J.T)))])
        self._value = compiled_nodes(value, native)
        self._jacobian = compiled_nodes(jac, native)

    @property
    def native(self) -> bool:
        return self._value.native and self._jacobian.native

    @property
    def libraries(self) -> list:
        """Paths of the compiled libraries in the disk cache (empty without a compiler)."""
        return [b.library for b in (self._value, self._jacobian) if b.library is not None]

    def value(self, z: np.ndarray) -> np.ndarray:
        return self._value(z)

    def with_jacobian(self, z: np.ndarray):
        out = self._jacobian(z)
        n = out.shape[0]
        return out[:, :self.nx], out[:, self.nx:].reshape(n, self.nx, 3 * self.ns)


_GAMMA_NODES: dict = {}


def gamma_nodes(model, native: bool | None = None) -> GammaNodes:
    """The model's ``GammaNodes`` (built or loaded once per process and model)."""
    key = (model.name, id(model), native)
    g = _GAMMA_NODES.get(key)
    if g is None:
        g = _GAMMA_NODES[key] = GammaNodes(model, native)
    return g


def build_cache(names=MODEL_NAMES) -> list:
    """Compile (or find) the node libraries of these models in the disk cache; returns
    their paths (empty without a C compiler). ``./ballbot setup`` runs it for every
    model (``python -m ballbot_planner.residual``)."""
    paths = []
    for name in names:
        paths += gamma_nodes(load_model(name)).libraries
    return paths


@dataclass(frozen=True, eq=False)
class FreeGains:
    """The free gains theta: the entries (``rows``, ``cols``) of K, then, for the
    second-order map, the same entries of K2. ``shape_rows`` (n_p,) is the shape row of
    each entry; ``input_columns`` (3, n_p) the columns of the map inputs (N_n, n_d n_x)
    each entry multiplies in U, U', U'' (a, a', a'' for K; b, b', b'' for K2).
    ``reached`` (n_r,) the shape variables the gains move (the rows W ever gives the
    chosen shape sets; the others stay at q^c) and ``z_columns`` (3 n_r,) their places in
    z = [q_s, q_s', q_s'']."""

    rows: np.ndarray
    cols: np.ndarray
    shape_rows: np.ndarray
    input_columns: np.ndarray
    reached: np.ndarray
    z_columns: np.ndarray

    @classmethod
    def of(cls, used_rows, reached, ns: int, nx: int, shape_map: str) -> "FreeGains":
        """All columns of the shape rows ``used_rows`` (those the weights select), moving
        the shape variables ``reached`` of ``ns``."""
        rows = np.repeat(np.asarray(used_rows, dtype=int), nx)
        cols = np.tile(np.arange(nx), len(used_rows))
        blocks = 2 if shape_map == "second_order" else 1
        which = np.repeat(np.arange(blocks), rows.size)
        c = np.tile(cols, blocks)
        input_columns = np.stack([(3 * which + k) * nx + c for k in range(3)])
        reached = np.asarray(reached, dtype=int)
        z_columns = (np.arange(3)[:, None] * ns + reached[None, :]).ravel()
        return cls(rows, cols, np.tile(rows, blocks), input_columns, reached, z_columns)

    @property
    def size(self) -> int:
        return self.shape_rows.size


def affine_shape(gains: FreeGains, A: np.ndarray, W, Wd=None, Wdd=None, constraint=None):
    """The shape at the nodes as z(theta) = base + gain @ theta, gain restricted to the
    shape variables the gains reach.

    ``A`` (N_n, n_d, n_x) the map inputs a, a', a'' (then b, b', b''), q_x units;
    ``W`` (n_s, n_s) constant weights, or (N_n, n_s, n_s) per node with ``Wd``, ``Wdd``
    its time derivatives; ``constraint`` None or (q^c, q^c', q^c'') each (N_n, n_s).
    Returns base (N_n, 3, n_s) or None (no constraint: zero) and gain (N_n, 3, n_r, n_p)
    (rows ``gains.reached``).
    """
    inputs = A.reshape(A.shape[0], -1)[:, gains.input_columns]       # (N_n, 3, n_p)
    rows, reached = gains.shape_rows, gains.reached
    W = np.asarray(W, dtype=float)
    if W.ndim == 2:
        gain = W[np.ix_(reached, rows)] * inputs[:, :, None, :]
    else:
        Wr, Wdr, Wddr = (M[:, reached][:, :, rows] for M in (W, Wd, Wdd))
        u, u1, u2 = (inputs[:, None, k] for k in range(3))          # (N_n, 1, n_p)
        gain = np.empty((A.shape[0], 3) + Wr.shape[1:])
        np.multiply(Wr, u, out=gain[:, 0])
        np.multiply(Wdr, u, out=gain[:, 1])
        gain[:, 1] += Wr * u1
        np.multiply(Wddr, u, out=gain[:, 2])
        gain[:, 2] += 2.0 * Wdr * u1
        gain[:, 2] += Wr * u2
    base = None if constraint is None else np.stack(
        [np.asarray(c, dtype=float) for c in constraint], axis=1)
    return base, gain


@dataclass
class Evaluation:
    """One residual evaluation: ``cost`` the objective, ``sse`` the position SSE (m^2),
    ``residual`` (N_e, n_x) p^d - p^p at the evaluation instants (m); with the Jacobian
    ``jacobian`` (N_e n_x or the acceleration rows, n_p) d r / d theta of the objective's
    residual, ``H`` = J^T J and ``g`` = J^T r."""

    cost: float
    sse: float
    residual: np.ndarray
    jacobian: np.ndarray | None = None
    H: np.ndarray | None = None
    g: np.ndarray | None = None


class ShapeResidual:
    """Ball-position errors at the evaluation instants as a function of the free gains.

    ``gamma`` the model's ``GammaNodes``; ``P_x``, ``P_s`` the position map; ``gains``
    the ``FreeGains``, ``base`` (or None), ``gain`` from ``affine_shape``; ``integration`` (N_e, N_n) rows of
    ``Quadrature``'s Lp at the evaluation instants (sample-index units), ``h`` (s) the
    sample period, ``t_eval`` (N_e,) s, ``eval_pos`` their positions among the nodes,
    ``pd`` (N_e, n_x) desired ball positions there, ``pv0`` (2, n_x) the desired position
    and velocity at t = 0. ``acceleration`` (optional): (target q_x'' (N_n, n_x), sqrt of
    the node weights (N_n, 1)) for the thesis's acceleration objective (4.34).
    """

    def __init__(self, gamma: GammaNodes, P_x, P_s, gains: FreeGains, base, gain, integration,
                 h: float, t_eval, eval_pos, pd, pv0, acceleration=None):
        self.gamma = gamma
        self.n_nodes, _, n_reached, self.npar = gain.shape
        self.ns = gamma.ns
        self.nx = P_x.shape[0]
        self.integration = integration
        #: the double integral's scale and the position map in one: p = P_x h^2 (Lp q_x'')
        self.P_x_h2 = np.asarray(P_x, dtype=float) * (h * h)
        self.base = None if base is None else base.reshape(self.n_nodes, 3 * self.ns)
        self.gain = gain.reshape(self.n_nodes, 3 * n_reached, self.npar)
        #: where the reached shape variables sit in z (None: all of them, in order)
        self.z_columns = None if n_reached == self.ns else gains.z_columns
        Ps = np.asarray(P_s, dtype=float)
        Ps_reached = Ps[:, gains.reached]
        t = np.asarray(t_eval, dtype=float)[:, None]
        # p^p minus the integral, affine in theta: offset (N_e, n_x) + slope (N_e, n_x, n_p)
        offset = pv0[0] + t * pv0[1]
        if base is not None:
            offset = offset + (base[eval_pos, 0] - base[0, 0]) @ Ps.T - t * (base[0, 1] @ Ps.T)
        self.slope = (np.matmul(Ps_reached, gain[eval_pos, 0] - gain[0, 0])
                      - t[:, :, None] * (Ps_reached @ gain[0, 1]))
        self.target = pd - offset
        self.acceleration = None
        if acceleration is not None:
            desired_qxdd, root_weights = acceleration
            PiPs = np.linalg.solve(P_x, Ps)
            self.acceleration = (np.asarray(desired_qxdd, dtype=float), root_weights, PiPs,
                                 PiPs[:, gains.reached])

    def shape(self, theta) -> np.ndarray:
        """z (N_n, 3 n_s) at the nodes for gains theta."""
        moved = self.gain @ theta
        if self.z_columns is None:
            return moved if self.base is None else moved + self.base
        z = np.zeros((self.n_nodes, 3 * self.ns)) if self.base is None else self.base.copy()
        z[:, self.z_columns] += moved
        return z

    def evaluate(self, theta, jacobian: bool) -> Evaluation:
        z = self.shape(theta)
        if not jacobian:
            G = self.gamma.value(z)
            residual = self.target - self.slope @ theta - (self.integration @ G) @ self.P_x_h2.T
            sse = float(np.vdot(residual, residual))
            if self.acceleration is None:
                return Evaluation(sse, sse, residual)
            r = self._acceleration_residual(z, G)
            return Evaluation(float(r @ r), sse, residual)
        G, J = self.gamma.with_jacobian(z)
        if self.z_columns is not None:
            J = J[:, :, self.z_columns]
        dG = np.matmul(J, self.gain)                                  # (N_n, n_x, n_p)
        residual = self.target - self.slope @ theta - (self.integration @ G) @ self.P_x_h2.T
        sse = float(np.vdot(residual, residual))
        integrated = (self.integration @ dG.reshape(self.n_nodes, -1)).reshape(-1, self.nx, self.npar)
        if self.acceleration is None:
            r = residual.ravel()
            Jr = -(self.slope + np.matmul(self.P_x_h2, integrated)).reshape(-1, self.npar)
        else:
            r = self._acceleration_residual(z, G)
            _, root_weights, _, PiPs_reached = self.acceleration
            n_reached = self.gain.shape[1] // 3
            dqsdd = self.gain[:, 2 * n_reached:]
            Jr = -(root_weights[:, :, None] * (np.matmul(PiPs_reached, dqsdd) + dG)
                   ).reshape(-1, self.npar)
        return Evaluation(float(r @ r), sse, residual, Jr, Jr.T @ Jr, Jr.T @ r)

    def _acceleration_residual(self, z, G) -> np.ndarray:
        desired_qxdd, root_weights, PiPs, _ = self.acceleration
        qsdd = z[:, 2 * self.ns:]
        return (root_weights * (desired_qxdd - qsdd @ PiPs.T - G)).ravel()


def main(argv=None) -> int:
    """Build the planner's compiled cache for the named models (default: all); prints
    each library's path on its own line."""
    import argparse
    parser = argparse.ArgumentParser(prog="python -m ballbot_planner.residual",
                                     description=main.__doc__)
    parser.add_argument("models", nargs="*", metavar="MODEL",
                        help=f"any of {', '.join(MODEL_NAMES)} (default: all)")
    models = parser.parse_args(argv).models or list(MODEL_NAMES)
    unknown = sorted(set(models) - set(MODEL_NAMES))
    if unknown:
        parser.error(f"unknown models {unknown}; known: {list(MODEL_NAMES)}")
    for path in build_cache(models):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
