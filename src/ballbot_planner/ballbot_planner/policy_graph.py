"""The gracefully-prepares graph, policy trees and dynamic replanning (thesis 5.3.2-5.3.4).

ROS-free. Nodes are the instances of a ``PolicyLibrary``; node i has an edge to node j
when the palette says policy(i) gracefully prepares policy(j) placed at i's end with
heading turned by r quarter turns (``palette.prepares``). Edges are found per template
(a policy at a heading), then expanded over the lattice with array arithmetic, and
stored as CSR arrays in both directions.

Costs: ``"time"`` (each policy's duration, s) or ``"length"`` (its path length, m).
Moving from node i to its successor costs i's own cost, so ``cost_to_goal[i]`` is the
time (or distance) of running i and every policy after it until the goal node starts.

* ``goal_node``: the trim instance whose goal set holds the goal state, nearest to it
  (Euclidean distance between the goal state and the goal set's centre in (x, y, x', y')).
* ``build_tree`` (Alg. 5.1, 5.2): Dijkstra from the goal over reversed edges, invalid
  nodes skipped; ``cost_to_goal`` and ``next_to_goal`` for every node (inf / -1 where
  the goal cannot be reached).
* ``Replanner`` (Alg. 5.3, 5.4): keeps the base tree (static map only). When the set of
  invalid nodes changes, the affected set U, every node whose base path to the goal
  passes an invalid node, is the union of the invalid nodes' base subtrees; it is read
  off a depth-first order of the base tree (each subtree is one contiguous slice). The
  tree is reset to the base tree and only U is re-solved, by Dijkstra over U with a
  virtual source joined to each valid node of U at the cost of its best valid successor
  outside U: exactly the costs a tree from scratch gives, in time proportional to U.
  Beyond the thesis, ``method="tight"`` narrows U to the nodes whose cost really rises
  (a node of U that keeps another optimal successor keeps its cost).
* ``SurveillancePlan``: a cyclic list of goals through constant-velocity trims, one tree
  per goal, checked so that each goal's node reaches the next goal.

All the Dijkstra runs use scipy.sparse.csgraph (C); nothing loops in Python per node or
edge.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import depth_first_order, dijkstra

from .instantiation import PolicyLibrary, _expand_ranges

__all__ = ["PolicyGraph", "PolicyTree", "Replanner", "RepairResult", "SurveillancePlan",
           "GoalError", "build_graph", "build_tree", "goal_node", "affected_nodes",
           "repair_tree", "COSTS"]

COSTS = ("time", "length")


class GoalError(ValueError):
    """A goal cannot be planned to; ``reason`` is one of ``not_finite``, ``outside_map``,
    ``in_obstacle``, ``not_covered`` (no trim's goal set holds the goal), ``goal_invalid``,
    ``unreachable`` (no path), ``start_not_covered`` (no start set holds the robot)."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


@dataclass
class PolicyGraph:
    """The gracefully-prepares graph over a library's nodes, as CSR arrays.

    ``succ_ptr, succ`` list each node's successors; ``pred_ptr, pred`` its predecessors.
    ``cost[kind]`` is the per-node cost (s or m) of leaving the node along any edge.
    """
    library: PolicyLibrary
    succ_ptr: np.ndarray
    succ: np.ndarray
    pred_ptr: np.ndarray
    pred: np.ndarray
    cost: dict[str, np.ndarray]
    seconds: float = 0.0
    _reversed: dict = field(default_factory=dict, repr=False)

    @property
    def size(self) -> int:
        return len(self.succ_ptr) - 1

    @property
    def edges(self) -> int:
        return int(self.succ.size)

    def successors(self, node: int) -> np.ndarray:
        return self.succ[self.succ_ptr[node]:self.succ_ptr[node + 1]]

    def predecessors(self, node: int) -> np.ndarray:
        return self.pred[self.pred_ptr[node]:self.pred_ptr[node + 1]]

    def forward_matrix(self) -> csr_matrix:
        """Row i lists i's successors (pattern only): fast row slicing for repairs."""
        if "forward" not in self._reversed:
            self._reversed["forward"] = csr_matrix(
                (np.ones(self.succ.size, np.int8), self.succ, self.succ_ptr), shape=(self.size, self.size))
        return self._reversed["forward"]

    def reversed_matrix(self, cost: str) -> csr_matrix:
        """Row j lists j's predecessors i with weight cost[i] (the Dijkstra graph)."""
        if cost not in self._reversed:
            self._reversed[cost] = csr_matrix(
                (self.cost[cost][self.pred], self.pred, self.pred_ptr), shape=(self.size, self.size))
        return self._reversed[cost]


def _template_successors(library: PolicyLibrary):
    """Per template, the (successor template, lattice step) pairs from ``prepares``: for
    (a, b, r) and each heading ra of a, a's template at ra is followed by b's at ra + r,
    one step of a's (rotated) displacement on."""
    tm = library.templates
    rel = np.asarray(library.palette.prepares, dtype=np.int64).reshape(-1, 3)
    ra = np.arange(4)
    ta = tm.of[rel[:, 0, None], ra[None, :]].ravel()
    tb = tm.of[rel[:, 1, None], (ra[None, :] + rel[:, 2, None]) % 4].ravel()
    rows = np.unique(np.column_stack([ta, tb, tm.step[ta]]), axis=0)
    ptr = np.zeros(len(tm) + 1, np.int64)
    np.cumsum(np.bincount(rows[:, 0], minlength=len(tm)), out=ptr[1:])
    return ptr, rows[:, 1], rows[:, 2:]


def _edges(library: PolicyLibrary) -> tuple[np.ndarray, np.ndarray]:
    """(succ_ptr, succ): every node's successors, from the template successors.

    Nodes of one (block, template) are consecutive ids in lattice order, so looking up
    all their successors at once (one flat gather in the library's padded node array)
    yields the edges already sorted by source.
    """
    ptr, succ_t, step = _template_successors(library)
    B, T, Nj, Ni = library.node_of.shape
    P = library.pad
    Njp, Nip = Nj + 2 * P, Ni + 2 * P
    flat = library.padded_nodes
    counts = np.zeros(library.size, np.int64)
    dsts = []
    for b in range(B):
        for t in range(T):
            nodes = library.node_of[b, t][library.node_of[b, t] >= 0]
            k = slice(ptr[t], ptr[t + 1])
            if nodes.size == 0 or ptr[t] == ptr[t + 1]:
                continue
            gi, gj = library.lattice[nodes, 0], library.lattice[nodes, 1]
            here = (b * T * Njp + (gj + P)) * Nip + gi + P
            offset = succ_t[k] * Njp * Nip + step[k, 1] * Nip + step[k, 0]
            dst = flat[here[:, None] + offset[None, :]]
            ok = (dst >= 0) & (dst != nodes[:, None])
            counts[nodes] = ok.sum(axis=1)
            dsts.append(dst[ok])
    succ_ptr = np.zeros(library.size + 1, np.int64)
    np.cumsum(counts, out=succ_ptr[1:])
    succ = np.concatenate(dsts).astype(np.int32) if dsts else np.zeros(0, np.int32)
    return succ_ptr, succ


def build_graph(library: PolicyLibrary) -> PolicyGraph:
    """The gracefully-prepares graph of ``library`` (module doc)."""
    import time
    t0 = time.perf_counter()
    n = library.size
    succ_ptr, succ = _edges(library)
    forward = csr_matrix((np.ones(succ.size, np.int8), succ, succ_ptr), shape=(n, n))
    backward = forward.tocsc()          # column j lists j's predecessors (linear time)
    policies = library.palette.policies
    duration = np.array([p.duration for p in policies])
    length = np.array([p.path_length for p in policies])
    cost = {"time": duration[library.policy], "length": length[library.policy]}
    return PolicyGraph(library, succ_ptr, succ, backward.indptr.astype(np.int64),
                       backward.indices.astype(np.int32), cost, seconds=time.perf_counter() - t0)


# ----------------------------------------------------------------------------------------
# goals


def check_goal_state(library: PolicyLibrary, state) -> np.ndarray:
    """The goal as a finite (4,) state on the map and clear of obstacles, else GoalError."""
    z = np.asarray(state, dtype=float).reshape(-1)
    if z.size == 2:
        z = np.concatenate([z, [0.0, 0.0]])
    if z.size != 4 or not np.all(np.isfinite(z)):
        raise GoalError("not_finite", f"goal {np.asarray(state).tolist()}: expected finite "
                                      "(x, y) or (x, y, vx, vy)")
    grid = library.grid
    if not grid.contains(z[:2]):
        x0, x1, y0, y1 = grid.extent
        raise GoalError("outside_map", f"goal ({z[0]:.3f}, {z[1]:.3f}) m is outside the map "
                                       f"[{x0:.2f}, {x1:.2f}] x [{y0:.2f}, {y1:.2f}] m")
    radius = library.config.footprint_radius
    if grid.obstacle_distance(z[:2], radius) < radius:
        raise GoalError("in_obstacle", f"goal ({z[0]:.3f}, {z[1]:.3f}) m is in an obstacle or "
                                       f"within the {radius:.3f} m footprint of one")
    return z


def goal_node(library: PolicyLibrary, state, valid: np.ndarray | None = None,
              kinds=None) -> int:
    """The trim node whose goal set holds ``state`` (x, y[, vx, vy]), nearest to it.

    ``kinds`` default: ``rest`` for a goal at rest, ``cruise`` for a moving one. Only
    nodes with ``valid[node]`` are considered when ``valid`` is given.
    """
    z = check_goal_state(library, state)
    if kinds is None:
        kinds = ("rest",) if np.hypot(z[2], z[3]) < 1e-9 else ("cruise",)
    nodes = library.nodes_containing(z, "goal", kinds=kinds, valid=valid)
    if nodes.size == 0:
        raise GoalError("not_covered", f"no valid {'/'.join(kinds)} policy's goal set holds the "
                                       f"goal {np.round(z, 4).tolist()}")
    dist = np.linalg.norm(library.goal_state(nodes) - z, axis=1)
    return int(nodes[np.argmin(dist)])


# ----------------------------------------------------------------------------------------
# trees


@dataclass
class PolicyTree:
    """A single-goal optimal policy tree: ``cost_to_goal`` (N,) (inf: no path) and
    ``next_to_goal`` (N,) (-1 at the goal and where there is no path).

    The goal may be reached at several nodes (``roots``, e.g. one per copy of the lattice
    when the spacing was halved, each entered at ``root_cost`` (s or m): the cost of what
    follows it to the exact goal); ``goal`` is the first of them."""
    goal: int
    cost_to_goal: np.ndarray
    next_to_goal: np.ndarray
    cost: str
    valid: np.ndarray                    # (N,) bool the tree was built for
    seconds: float = 0.0
    roots: np.ndarray | None = None      # (R,) goal nodes, default [goal]
    root_cost: np.ndarray | None = None  # (R,) their costs, default 0

    def __post_init__(self):
        if self.roots is None:
            self.roots = np.array([self.goal], np.int64)
        if self.root_cost is None:
            self.root_cost = np.zeros(len(self.roots))

    def reaches(self, node: int) -> bool:
        return bool(np.isfinite(self.cost_to_goal[node]))

    def path(self, node: int) -> list[int]:
        """Nodes from ``node`` to a goal node along ``next_to_goal`` ([] if no path)."""
        if not self.reaches(node):
            return []
        out = [int(node)]
        while self.next_to_goal[out[-1]] >= 0:
            out.append(int(self.next_to_goal[out[-1]]))
            if len(out) > len(self.next_to_goal):
                raise RuntimeError("policy tree has a cycle")
        return out


def _finish(dist: np.ndarray, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    nxt = np.where(pred < 0, -1, pred).astype(np.int64)
    nxt[~np.isfinite(dist)] = -1
    return dist, nxt


def build_tree(graph: PolicyGraph, goal, valid: np.ndarray | None = None,
               cost: str = "time", root_cost=None) -> PolicyTree:
    """Alg. 5.1 (all nodes valid) / 5.2 (``valid`` (N,) bool): Dijkstra from ``goal``
    over reversed edges, never through an invalid node. ``goal`` may be several nodes
    (the tree's ``roots``), each entered at ``root_cost`` (default 0): then Dijkstra
    starts from a virtual node joined to each at its cost."""
    import time
    t0 = time.perf_counter()
    if cost not in COSTS:
        raise ValueError(f"cost must be one of {COSTS}, got {cost!r}")
    n = graph.size
    valid = np.ones(n, bool) if valid is None else np.asarray(valid, bool)
    roots = np.atleast_1d(np.asarray(goal, np.int64))
    rc = np.zeros(roots.size) if root_cost is None else np.atleast_1d(np.asarray(root_cost, float))
    if roots.size == 0 or rc.shape != roots.shape or not np.all(np.isfinite(rc) & (rc >= 0)):
        raise ValueError(f"goal nodes {roots.tolist()} need as many finite costs >= 0, got {rc.tolist()}")
    keep = valid[roots]
    if not keep.any():
        raise GoalError("goal_invalid", f"goal node {int(roots[0])} is invalid (an obstacle covers it)"
                        if roots.size == 1 else "every goal node is invalid (obstacles cover them)")
    M = graph.reversed_matrix(cost)
    if not valid.all():
        data = np.where(valid[M.indices], M.data, np.inf)
        M = csr_matrix((data, M.indices, M.indptr), shape=M.shape)
    if roots.size == 1 and rc[0] == 0.0:
        dist, pred = dijkstra(M, directed=True, indices=int(roots[0]), return_predecessors=True)
    else:
        src = roots[keep]
        M = csr_matrix((np.concatenate([M.data, rc[keep]]), np.concatenate([M.indices, src]),
                        np.append(M.indptr, M.indptr[-1] + src.size)), shape=(n + 1, n + 1))
        dist, pred = dijkstra(M, directed=True, indices=n, return_predecessors=True)
        dist, pred = dist[:n], np.where(pred[:n] == n, -1, pred[:n])
    dist, nxt = _finish(dist, pred)
    return PolicyTree(int(roots[0]), dist, nxt, cost, valid.copy(), time.perf_counter() - t0,
                      roots, rc)


def affected_nodes(order: np.ndarray, position: np.ndarray, size: np.ndarray,
                   invalid: np.ndarray) -> np.ndarray:
    """Alg. 5.3: the nodes whose base path to the goal passes an ``invalid`` node, the
    invalid nodes included. ``order`` is a depth-first order of the base tree (children
    under their next_to_goal), ``position[i]`` node i's place in it (-1: not in the tree)
    and ``size[i]`` its subtree size, so each subtree is one slice of ``order``."""
    invalid = np.asarray(invalid, dtype=np.int64)
    pos = position[invalid]
    in_tree = pos >= 0
    slices = _expand_ranges(pos[in_tree], size[invalid[in_tree]])
    return np.unique(np.concatenate([order[slices], invalid[~in_tree]]))


def _best_exits(graph: PolicyGraph, nodes: np.ndarray, cost: np.ndarray, node_cost: np.ndarray,
                argmin: bool = True):
    """For each node u of ``nodes``: min over its successors v of w_u + cost[v] (inf when
    none is finite) and, with ``argmin``, the first successor reaching it (-1)."""
    rows = graph.forward_matrix()[nodes]          # C++ row slice
    ptr, dst = rows.indptr, rows.indices
    count = np.diff(ptr)
    exit_cost = cost[dst]
    best = np.full(nodes.size, np.inf)
    has = np.flatnonzero(count)
    if has.size:
        best[has] = np.minimum.reduceat(exit_cost, ptr[has])
    best += node_cost[nodes]
    if not argmin:
        return best, None
    src = np.repeat(np.arange(nodes.size), count)
    at = np.flatnonzero(np.isfinite(exit_cost) & (exit_cost + node_cost[nodes][src] == best[src]))
    first = at[np.flatnonzero(np.diff(src[at], prepend=-1))]      # src is sorted
    arg = np.full(nodes.size, -1, np.int64)
    arg[src[first]] = dst[first]
    return best, arg


def _reversed_subgraph(graph: PolicyGraph, nodes: np.ndarray, cost: str,
                       init: np.ndarray) -> csr_matrix:
    """The reversed graph on ``nodes`` (local ids 0..m-1: row v lists predecessors u with
    weight w_u) plus a source m joined to each node at ``init`` (where finite): rows
    sliced from the stored reversed matrix, columns outside ``nodes`` dropped."""
    m = nodes.size
    rows = graph.reversed_matrix(cost)[nodes]     # C++ row slice
    local = np.full(graph.size, -1, np.int32)
    local[nodes] = np.arange(m, dtype=np.int32)
    col = local[rows.indices]
    keep = col >= 0
    kept = np.concatenate([[0], np.cumsum(keep, dtype=np.int64)])
    reach = np.flatnonzero(np.isfinite(init))
    indptr = np.append(kept[rows.indptr], kept[-1] + reach.size)
    indices = np.concatenate([col[keep], reach.astype(np.int32)])
    data = np.concatenate([rows.data[keep], init[reach]])
    return csr_matrix((data, indices, indptr), shape=(m + 1, m + 1))


def repair_tree(graph: PolicyGraph, base: PolicyTree, U: np.ndarray, valid: np.ndarray,
                repoint: np.ndarray | None = None) -> PolicyTree:
    """Alg. 5.4: the base tree with the nodes ``U`` re-solved for ``valid`` (N,) bool.

    Every node outside U keeps its base cost (its base path avoids U, or it has another
    path of the same cost). A valid node of U starts from its best valid successor
    outside U; Dijkstra over U then settles the rest (module doc). ``repoint``: nodes
    outside U whose base successor is in U but whose cost does not change; they are
    pointed at their best successor.
    """
    import time
    t0 = time.perf_counter()
    cost = base.cost_to_goal.copy()
    nxt = base.next_to_goal.copy()
    cost[U] = np.inf
    nxt[U] = -1
    Uv = U[valid[U]]
    m = Uv.size
    node_cost = graph.cost[base.cost]
    if m:
        init, _ = _best_exits(graph, Uv, cost, node_cost, argmin=False)
        M = _reversed_subgraph(graph, Uv, base.cost, init)
        dist, pred = dijkstra(M, directed=True, indices=m, return_predecessors=True)
        dist, pred = dist[:m], pred[:m]
        ok = np.flatnonzero(np.isfinite(dist))
        cost[Uv[ok]] = dist[ok]
        inner = ok[pred[ok] != m]
        nxt[Uv[inner]] = Uv[pred[inner]]
        exits = ok[pred[ok] == m]                  # leave U straight away
        nxt[Uv[exits]] = _best_exits(graph, Uv[exits], cost, node_cost)[1]
    if repoint is not None and repoint.size:
        nxt[repoint] = _best_exits(graph, repoint, cost, node_cost)[1]
    return PolicyTree(base.goal, cost, nxt, base.cost, valid.copy(), time.perf_counter() - t0,
                      base.roots, base.root_cost)


class _TightEdges:
    """The optimal edges of a base tree, for finding the nodes whose cost really rises.

    An edge u -> v is *tight* when it lies on an optimal path: cost[u] = w_u + cost[v]
    (relative tolerance 1e-12) with w_u > 0, or it is u's base-tree edge. Tight edges
    form no cycle (cost falls along them, or they are tree edges). After some nodes
    become invalid, a node keeps its cost iff some tight successor keeps its cost and is
    valid; so the nodes that lose their last such successor, found level by level from
    the invalid nodes back along tight edges, are exactly the ones to re-solve
    (Ramalingam and Reps' dynamic shortest paths, 1996).
    """

    def __init__(self, graph: PolicyGraph, base: PolicyTree):
        n = graph.size
        cost, w = base.cost_to_goal, graph.cost[base.cost]
        v = np.repeat(np.arange(n), np.diff(graph.pred_ptr))
        u = graph.pred.astype(np.int64)
        finite = np.flatnonzero(np.isfinite(cost[u]) & np.isfinite(cost[v]))
        cu, cv = cost[u[finite]], cost[v[finite]]
        tight = np.zeros(u.size, bool)
        tight[finite] = (w[u[finite]] > 0) & (np.abs(cu - w[u[finite]] - cv) <= 1e-12 * np.maximum(1.0, cu))
        tight |= base.next_to_goal[u] == v
        keep = np.flatnonzero(tight)                  # grouped by v (CSC order)
        self.ptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(v[keep], minlength=n), out=self.ptr[1:])
        self.pred = u[keep]
        self.count = np.bincount(u[keep], minlength=n)
        self.count[base.roots] = np.iinfo(np.int64).max     # a goal node's cost is its own
        child = np.flatnonzero(base.next_to_goal >= 0)
        order = np.argsort(base.next_to_goal[child], kind="stable")
        self.child_ptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(base.next_to_goal[child], minlength=n), out=self.child_ptr[1:])
        self.child = child[order]

    def affected(self, invalid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nodes whose cost rises, invalid ones included; unaffected nodes whose base
        successor is among them)."""
        n = len(self.count)
        hit = np.zeros(n, bool)
        hit[invalid] = True
        lost = np.zeros(n, np.int64)
        parts, frontier = [invalid], invalid
        while frontier.size:
            c = self.ptr[frontier + 1] - self.ptr[frontier]
            p = self.pred[_expand_ranges(self.ptr[frontier], c)]
            p = p[~hit[p]]
            if p.size == 0:
                break
            cand, k = np.unique(p, return_counts=True)
            lost[cand] += k
            frontier = cand[lost[cand] >= self.count[cand]]
            hit[frontier] = True
            parts.append(frontier)
        A = np.concatenate(parts)
        c = self.child_ptr[A + 1] - self.child_ptr[A]
        kids = self.child[_expand_ranges(self.child_ptr[A], c)]
        return A, kids[~hit[kids]]


def _depth_first(tree: PolicyTree) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(order, position, subtree size) of the tree's nodes, children under their parent."""
    n = len(tree.next_to_goal)
    child = np.flatnonzero(tree.next_to_goal >= 0)
    parent = tree.next_to_goal[child]
    roots = tree.roots[np.isfinite(tree.cost_to_goal[tree.roots])]
    # the roots hang under a virtual node n, so the forest is one depth-first order
    children = csr_matrix((np.ones(child.size + roots.size),
                           (np.concatenate([parent, np.full(roots.size, n)]),
                            np.concatenate([child, roots]))), shape=(n + 1, n + 1))
    order = depth_first_order(children, n, directed=True, return_predecessors=False)[1:]
    position = np.full(n, -1, np.int64)
    position[order] = np.arange(order.size)
    depth = _depths(tree.next_to_goal)
    end = position.copy()                # last position inside each subtree
    by_depth = order[np.argsort(-depth[order], kind="stable")]
    levels = np.flatnonzero(np.diff(depth[by_depth])) + 1
    for group in np.split(by_depth, levels):
        group = group[tree.next_to_goal[group] >= 0]
        if group.size:
            np.maximum.at(end, tree.next_to_goal[group], end[group])
    size = np.where(position >= 0, end - position + 1, 0)
    return order, position, size


def _depths(nxt: np.ndarray) -> np.ndarray:
    """Edges from each node to the root of its tree (pointer doubling: ``depth[i]`` is
    kept equal to the number of edges from i to ``anc[i]``)."""
    n = len(nxt)
    anc = np.where(nxt >= 0, nxt, np.arange(n))
    depth = (nxt >= 0).astype(np.int64)
    while True:
        up = anc[anc]
        if np.array_equal(up, anc):
            return depth
        depth = depth + depth[anc]
        anc = up


@dataclass
class RepairResult:
    """One replanning update: the nodes that changed validity, U and the new tree."""
    tree: PolicyTree
    newly_invalid: np.ndarray
    newly_valid: np.ndarray
    affected: np.ndarray
    seconds: float


class Replanner:
    """Dynamic replanning for one goal on top of a base tree (static map).

    ``method="thesis"`` (default): Alg. 5.3 (U = the base subtrees of the invalid nodes)
    and Alg. 5.4 (Dijkstra over U). ``method="tight"``: only the nodes whose cost really
    rises are re-solved (``_TightEdges``), fewer when many paths tie in cost, at the
    price of a level-by-level search. Both give the costs of a tree from scratch.
    """

    METHODS = ("thesis", "tight")

    def __init__(self, graph: PolicyGraph, base: PolicyTree, method: str = "thesis"):
        if method not in self.METHODS:
            raise ValueError(f"method must be one of {self.METHODS}, got {method!r}")
        self.graph = graph
        self.base = base
        self.tree = base
        self.method = method
        self._prep = None

    def update(self, valid: np.ndarray) -> RepairResult:
        """The tree for node validity ``valid`` (N,) bool (a subset of the base's)."""
        import time
        t0 = time.perf_counter()
        valid = np.asarray(valid, bool)
        newly_invalid = np.flatnonzero(self.tree.valid & ~valid)
        newly_valid = np.flatnonzero(~self.tree.valid & valid)
        if newly_invalid.size == 0 and newly_valid.size == 0:
            return RepairResult(self.tree, newly_invalid, newly_valid, np.zeros(0, np.int64),
                                time.perf_counter() - t0)
        if self._prep is None:
            self._prep = (_TightEdges(self.graph, self.base) if self.method == "tight"
                          else _depth_first(self.base))
        invalid = np.flatnonzero(self.base.valid & ~valid)
        if self.method == "tight":
            U, repoint = self._prep.affected(invalid)
        else:
            U, repoint = affected_nodes(*self._prep, invalid), None
        self.tree = repair_tree(self.graph, self.base, U, valid, repoint)
        return RepairResult(self.tree, newly_invalid, newly_valid, U, time.perf_counter() - t0)


# ----------------------------------------------------------------------------------------
# surveillance


@dataclass
class SurveillancePlan:
    """Cyclic goals through constant-velocity trims: ``goal_nodes[k]`` (cruise nodes)
    and ``trees[k]`` towards goal k; after goal k's node the robot follows tree k+1."""
    goal_nodes: list[int]
    trees: list[PolicyTree]

    @classmethod
    def build(cls, graph: PolicyGraph, goals, valid: np.ndarray | None = None,
              cost: str = "time") -> "SurveillancePlan":
        """``goals``: (K, 4) moving states (x, y, vx, vy), K >= 2. GoalError if a goal has
        no cruise node or one leg of the cycle cannot be driven."""
        goals = np.asarray(goals, dtype=float)
        if goals.ndim != 2 or goals.shape[1] != 4 or len(goals) < 2:
            raise GoalError("not_finite", "surveillance needs at least two goals (x, y, vx, vy)")
        if np.any(np.hypot(goals[:, 2], goals[:, 3]) < 1e-9):
            raise GoalError("not_covered", "surveillance goals must move (constant-velocity trims)")
        lib = graph.library
        nodes = [goal_node(lib, g, valid=valid, kinds=("cruise",)) for g in goals]
        trees = [build_tree(graph, n, valid, cost) for n in nodes]
        for k, node in enumerate(nodes):
            nxt = (k + 1) % len(nodes)
            if not trees[nxt].reaches(node):
                raise GoalError("unreachable", f"surveillance: goal {k} ({goals[k, :2].tolist()}) "
                                               f"cannot reach goal {nxt} ({goals[nxt, :2].tolist()})")
        return cls(nodes, trees)

    def leg_after(self, k: int) -> int:
        return (k + 1) % len(self.goal_nodes)

    def cycle_cost(self) -> float:
        """Cost of one loop (s or m): goal k's node to goal k+1's, summed."""
        return float(sum(self.trees[self.leg_after(k)].cost_to_goal[n]
                         for k, n in enumerate(self.goal_nodes)))

