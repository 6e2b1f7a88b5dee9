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
        # local coordinate x = s - s_k; l_i(x) = sum_m C[i, m] x^m with C = V^-1, V[j, m] = x_j^m
        x = s[start[:, None] + np.arange(w)[None, :]] - s[:-1, None]      # (segs, w)
        m = np.arange(w)
        V = x[:, :, None] ** m[None, None, :]                             # (segs, w, w)
        dlt = np.diff(s)[:, None]
        mu_v = dlt ** (m + 1) / (m + 1)                                   # int_0^D x^m
        mu_p = dlt ** (m + 2) / ((m + 1) * (m + 2))                       # int_0^D (D - x) x^m
        VT = np.swapaxes(V, 1, 2)
        wv = np.linalg.solve(VT, mu_v[:, :, None])[:, :, 0]
        wp = np.linalg.solve(VT, mu_p[:, :, None])[:, :, 0]
        self.start, self.wv, self.wp = start, wv, wp
        self.ds = np.diff(s)
        self._gather = start[:, None] + np.arange(w)[None, :]      # (segs, w)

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
        """Rows ``rows`` (increasing node positions) of Lp, (len(rows), N): p = h^2 Lp a.

        p at node K is sum over segments k < K of (s_K - s_{k+1}) wv_k . a + wp_k . a
        (the velocity increment of segment k carried to s_K, plus its own position
        increment): each segment is scattered into the block of the first row it
        precedes, and a cumulative sum over the rows completes the sums."""
        rows = np.asarray(rows, dtype=int).ravel()
        n = self.nodes.size
        if rows.size and (np.any(np.diff(rows) < 0) or rows[0] < 0 or rows[-1] >= n):
            raise ValueError("position_rows: rows must be increasing node positions")
        segments = np.arange(n - 1)
        block = np.searchsorted(rows, segments, side="right")      # first row after segment k
        flat = (block[:, None] * n + self._gather).ravel()
        size = (rows.size + 1) * n

        def scatter(weights):
            return np.bincount(flat, weights.ravel(), size).reshape(rows.size + 1, n)[:-1]

        s_next = self.nodes[1:, None]
        velocity = np.cumsum(scatter(self.wv), axis=0)
        moment = np.cumsum(scatter(self.wv * s_next - self.wp), axis=0)
        return self.nodes[rows, None] * velocity - moment
