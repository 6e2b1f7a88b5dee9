"""Fourth-order double integration of sampled accelerations (the planner's q_x'' -> q_x).

The shape planner integrates the predicted acceleration q_x'' = Gamma(...) twice from
matching initial conditions. Between two nodes s_k < s_{k+1} the acceleration is
replaced by the cubic through four neighbouring nodes (k-1 .. k+2; one-sided at the
ends), and that cubic is integrated exactly:

    v_{k+1} = v_k + sum_i wv[k, i] a[j_k + i]
    p_{k+1} = p_k + (s_{k+1} - s_k) v_k + sum_i wp[k, i] a[j_k + i]

with wv = int l_i(s) ds and wp = int (s_{k+1} - s) l_i(s) ds over the segment (l_i the
Lagrange basis of the stencil j_k .. j_k + 3). The global error is O(h^4) (uniform
interior weights wv = h/24 (-1, 13, 13, -1)), so a 0.1 s node spacing is as accurate
for a 10 s motion as a 1 ms trapezoidal grid. Nodes may be non-uniform (the last
evaluation instant of a duration that is not a multiple of the SSE period).

``Quadrature(nodes)`` holds the weights for node positions in any unit (the planner
uses sample indices, so one set of weights serves every duration: velocities scale
with h, positions with h^2). ``integrate(a, h)`` works in O(N) on (N, ...) arrays;
``position_rows(rows)`` gives some rows of the linear map a -> p (the evaluation
instants of the planner's residual) in O(len(rows) N), without the dense N x N map.
"""
from __future__ import annotations

import numpy as np

__all__ = ["Quadrature"]


def _lagrange_weights(u: np.ndarray):
    """(wv, wp) for stencils u (k, w) in units of the segment length (the segment is
    [0, 1]): wv_i = int_0^1 l_i, wp_i = int_0^1 (1 - y) l_i for the Lagrange basis l_i
    of the stencil points, in closed form: l_i's numerator prod_{m != i} (y - u_m) is the
    stencil polynomial divided by (y - u_i) (synthetic division), its denominator that
    product at y = u_i."""
    k, w = u.shape
    full = np.zeros((k, w + 1))           # prod_m (y - u_m), coefficients from y^w down
    full[:, 0] = 1.0
    for m in range(w):
        full[:, 1:] -= u[:, m:m + 1] * full[:, :-1].copy()
    numerator = np.empty((k, w, w))       # (segment, i, coefficient from y^(w-1) down)
    numerator[:, :, 0] = 1.0
    for j in range(1, w):
        numerator[:, :, j] = full[:, j:j + 1] + u * numerator[:, :, j - 1]
    differences = u[:, :, None] - u[:, None, :] + np.eye(w)
    denominator = differences.prod(axis=2)
    powers = np.arange(w - 1, -1, -1)     # the degree of each coefficient
    mu_v = 1.0 / (powers + 1)                          # int_0^1 y^m
    mu_p = 1.0 / ((powers + 1) * (powers + 2))         # int_0^1 (1 - y) y^m
    return numerator @ mu_v / denominator, numerator @ mu_p / denominator


#: the stencils of uniformly spaced nodes (first segment, interior, last segment), in
#: segment lengths, and their weights: most segments of a planner layout are one of these
_UNIFORM = np.array([[0.0, 1.0, 2.0, 3.0], [-1.0, 0.0, 1.0, 2.0], [-2.0, -1.0, 0.0, 1.0]])
_UNIFORM_WEIGHTS = _lagrange_weights(_UNIFORM)


_STENCILS: dict = {}


def _stencil_weights(u: np.ndarray):
    """``_lagrange_weights`` of a few stencils, remembered by stencil (a planner's layouts
    repeat the same few non-uniform ones: the last, shorter segment of a duration)."""
    keys = [tuple(np.round(row, 12)) for row in u]
    missing = [k for k in dict.fromkeys(keys) if k not in _STENCILS]
    if missing:
        if len(_STENCILS) > 4096:
            _STENCILS.clear()
        wv, wp = _lagrange_weights(np.array(missing))
        _STENCILS.update({k: (v, p) for k, v, p in zip(missing, wv, wp)})
    return (np.array([_STENCILS[k][0] for k in keys]), np.array([_STENCILS[k][1] for k in keys]))


class Quadrature:
    def __init__(self, nodes):
        s = np.asarray(nodes, dtype=float).ravel()
        if s.size < 2 or np.any(np.diff(s) <= 0):
            raise ValueError("quadrature nodes must be >= 2 strictly increasing values")
        self.nodes = s
        n = s.size
        w = min(4, n)
        self.width = w
        segs = n - 1
        start = np.clip(np.arange(segs) - 1, 0, n - w)
        self._gather = start[:, None] + np.arange(w)[None, :]      # (segs, w)
        self.ds = np.diff(s)
        # the stencil in segment lengths; weights scale with D (wv) and D^2 (wp)
        u = (s[self._gather] - s[:-1, None]) / self.ds[:, None]   # (segs, w)
        uv, up = np.empty((segs, w)), np.empty((segs, w))
        general = np.ones(segs, dtype=bool)
        if w == 4:
            # equally spaced stencils are one of _UNIFORM, told apart by their first offset
            uniform = np.abs(np.diff(u, axis=1) - 1.0).max(axis=1) < 1e-9
            kind = np.rint(-u[uniform, 0]).astype(int)
            uv[uniform], up[uniform] = _UNIFORM_WEIGHTS[0][kind], _UNIFORM_WEIGHTS[1][kind]
            general = ~uniform
        if general.any():
            uv[general], up[general] = _stencil_weights(u[general])
        self.start = start
        self.wv = uv * self.ds[:, None]
        self.wp = up * (self.ds * self.ds)[:, None]

    def integrate(self, a: np.ndarray, h: float = 1.0):
        """(v, p) with v(0) = p(0) = 0 at the nodes for accelerations a (N, ...)."""
        a = np.asarray(a, dtype=float)
        stencil = a[self._gather]                                   # (segs, w, ...)
        extra = (slice(None), slice(None)) + (None,) * (a.ndim - 1)
        inc_v = np.sum(self.wv[extra] * stencil, axis=1) * h
        v = np.concatenate([np.zeros_like(a[:1]), np.cumsum(inc_v, axis=0)])
        ds = self.ds.reshape((-1,) + (1,) * (a.ndim - 1))
        inc_p = h * ds * v[:-1] + np.sum(self.wp[extra] * stencil, axis=1) * h * h
        p = np.concatenate([np.zeros_like(a[:1]), np.cumsum(inc_p, axis=0)])
        return v, p

    def matrices(self):
        """Dense (Lv, Lp), (N, N): v = h Lv a, p = h^2 Lp a at the nodes."""
        n = self.nodes.size
        Iv = np.zeros((n - 1, n))
        Ip = np.zeros((n - 1, n))
        rows = np.repeat(np.arange(n - 1), self.width)
        np.add.at(Iv, (rows, self._gather.ravel()), self.wv.ravel())
        np.add.at(Ip, (rows, self._gather.ravel()), self.wp.ravel())
        Lv = np.vstack([np.zeros((1, n)), np.cumsum(Iv, axis=0)])
        Lp = np.vstack([np.zeros((1, n)), np.cumsum(self.ds[:, None] * Lv[:-1] + Ip, axis=0)])
        return Lv, Lp

    def position_rows(self, rows) -> np.ndarray:
        """Rows ``rows`` (node positions) of Lp, (len(rows), N): p = h^2 Lp a.

        p at node K is the sum over segments k < K of (s_K - s_{k+1}) wv_k . a + wp_k . a
        (segment k's velocity increment carried to s_K, plus its position increment).
        A column j below the first stencil column of segment K receives every segment
        that touches it, so its entry is s_K FV_j - FM_j with the column sums FV (of wv)
        and FM (of s_{k+1} wv - wp); the few columns from there on get the segments
        k < K that touch them added one by one. O(len(rows) N), no N x N matrix."""
        rows = np.asarray(rows, dtype=int).ravel()
        n = self.nodes.size
        if rows.size and (rows.min() < 0 or rows.max() >= n):
            raise ValueError(f"position_rows: rows must lie in [0, {n - 1}]")
        moment = self.nodes[1:, None] * self.wv - self.wp          # (segs, w)
        cols = self._gather.ravel()
        FV = np.bincount(cols, self.wv.ravel(), n)
        FM = np.bincount(cols, moment.ravel(), n)
        s_K = self.nodes[rows]
        first = np.append(self.start, n)[rows]                  # first column of segment K
        out = np.where(np.arange(n) < first[:, None], np.multiply.outer(s_K, FV) - FM, 0.0)
        # segments k < K reach at most 5 segments back into columns >= first[K]
        k = (rows[:, None] - np.arange(1, 7)).ravel()
        e = np.repeat(np.arange(rows.size), 6)
        keep = k >= 0
        k, e = k[keep], e[keep]
        j = self._gather[k]                                        # (m, w)
        inside = j >= first[e, None]
        values = s_K[e, None] * self.wv[k] - moment[k]
        np.add.at(out, (np.broadcast_to(e[:, None], j.shape)[inside], j[inside]), values[inside])
        return out
