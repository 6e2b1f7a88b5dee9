"""Shared fixtures of the policy-graph tests: small stand-in palettes and maps, and
brute-force references (written for clarity, not speed)."""
from __future__ import annotations

import functools

import numpy as np

from ballbot_planner.instantiation import LibraryConfig
from ballbot_planner.procedural_maps import random_box_map
from ballbot_planner.synthetic_palette import synthetic_palette

#: a palette small enough for hundreds of libraries in a test, with rest, cruise,
#: start/stop, turns both ways and rest-to-rest steps
SMALL = ("rest", "cruise_slow", "start_slow", "stop_slow", "turn_slow_l", "turn_slow_r",
         "step_x", "step_diag")


@functools.lru_cache(maxsize=None)
def small_palette():
    return synthetic_palette(names=SMALL)


@functools.lru_cache(maxsize=None)
def full_palette():
    return synthetic_palette()


def config(**overrides) -> LibraryConfig:
    return LibraryConfig.from_config(**overrides)


def empty_room(width: float, height: float, resolution: float = 0.05):
    return random_box_map(width, height, 0, 0, resolution=resolution)


def find_node(library, policy_name: str, xy, quarter_turns: int) -> int:
    """The node of a policy at a start point and heading, or -1."""
    p = library.palette.index(policy_name)
    hit = np.flatnonzero((library.policy == p) & (library.quarter_turns == quarter_turns)
                         & np.all(np.isclose(library.origin, xy), axis=1))
    return int(hit[0]) if hit.size else -1


def bellman_ford(graph, goal, valid: np.ndarray, cost: str, root_cost=None) -> np.ndarray:
    """Cost to goal by relaxing every edge until nothing changes: the definition of the
    optimum over all walks through valid nodes, independent of any Dijkstra. ``goal``
    may be several nodes, each entered at ``root_cost`` (default 0)."""
    n = graph.size
    w = graph.cost[cost]
    roots = np.atleast_1d(np.asarray(goal, np.int64))
    rc = np.zeros(roots.size) if root_cost is None else np.asarray(root_cost, float)
    live = valid[roots] if roots.size > 1 else np.ones(1, bool)
    dist = np.full(n, np.inf)
    dist[roots[live]] = rc[live]
    src = np.repeat(np.arange(n), np.diff(graph.succ_ptr))
    dst = graph.succ.astype(np.int64)
    ok = valid[src] & valid[dst]
    src, dst = src[ok], dst[ok]
    for _ in range(n):
        cand = np.full(n, np.inf)
        np.minimum.at(cand, src, w[src] + dist[dst])
        new = np.minimum(dist, cand)
        new[roots[live]] = rc[live]
        if np.array_equal(new, dist):
            return dist
        dist = new
    raise AssertionError("no fixed point: negative cycle?")


def assert_consistent_tree(graph, tree):
    """next_to_goal is a valid edge and costs add up along it for every reachable node."""
    reach = np.flatnonzero(np.isfinite(tree.cost_to_goal))
    live = tree.roots[tree.valid[tree.roots]]
    assert np.array_equal(tree.cost_to_goal[live], tree.root_cost[tree.valid[tree.roots]])
    assert np.all(tree.next_to_goal[tree.roots] == -1)
    others = reach[~np.isin(reach, tree.roots)]
    nxt = tree.next_to_goal[others]
    assert np.all(nxt >= 0) and tree.valid[others].all() and tree.valid[nxt].all()
    for i, j in zip(others, nxt):
        assert j in graph.successors(i)
    np.testing.assert_allclose(tree.cost_to_goal[others],
                               graph.cost[tree.cost][others] + tree.cost_to_goal[nxt],
                               rtol=1e-12, atol=1e-12)
    assert np.all(tree.next_to_goal[~np.isfinite(tree.cost_to_goal)] == -1)


def random_room(seed: int):
    rng = np.random.default_rng(seed)
    w, h = rng.choice([2.5, 3.0, 3.5]), rng.choice([2.5, 3.0, 3.5])
    return random_box_map(float(w), float(h), int(rng.integers(0, 4)), seed, resolution=0.05)
