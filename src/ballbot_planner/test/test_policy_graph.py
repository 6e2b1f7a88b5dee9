"""The gracefully-prepares graph, goal nodes, policy trees and dynamic replanning."""
import numpy as np
import pytest

from graph_fixtures import (assert_consistent_tree, bellman_ford, config, empty_room, find_node,
                            full_palette, random_room, small_palette)
from ballbot_planner.instantiation import build_templates, instantiate
from ballbot_planner.policy import Placement
from ballbot_planner.policy_graph import (GoalError, Replanner, SurveillancePlan, _depth_first,
                                          affected_nodes, build_graph, build_tree, goal_node,
                                          repair_tree)
from ballbot_planner.procedural_maps import fill_box, lab_like_map, random_box_map


@pytest.fixture(scope="module")
def lab():
    lib = instantiate(small_palette(), lab_like_map(), config())
    return lib, build_graph(lib)


def test_edges_are_exactly_the_gracefully_prepares_pairs_placed_end_to_start(lab):
    lib, graph = lab
    pal = lib.palette
    prepares = {}
    for a, b, r in pal.prepares:
        prepares.setdefault((a, b), set()).add(r)
    end = lib.goal_state(np.arange(lib.size))
    start = lib.start_state(np.arange(lib.size))
    expected = set()
    for i in range(lib.size):
        a = int(lib.policy[i])
        here = np.flatnonzero(np.all(np.abs(start - end[i]) < 1e-9, axis=1))
        for j in here:
            b = int(lib.policy[j])
            if j == i or (a, b) not in prepares:
                continue
            placed = lib.placement(j).position()
            for ra in range(4):
                mine = Placement(pal.policies[a], tuple(lib.origin[i]), ra).position()
                if not np.allclose(mine, lib.placement(i).position(), atol=1e-12):
                    continue
                if any(np.allclose(Placement(pal.policies[b], tuple(lib.origin[j]), ra + r).position(),
                                   placed, atol=1e-12) for r in prepares[(a, b)]):
                    expected.add((i, int(j)))
    got = {(i, int(j)) for i in range(lib.size) for j in graph.successors(i)}
    assert got == expected
    assert graph.edges == len(expected)
    preds = {(int(i), j) for j in range(lib.size) for i in graph.predecessors(j)}
    assert preds == got


@pytest.mark.parametrize("cost", ["time", "length"])
def test_trees_are_optimal_against_brute_force(cost):
    rng = np.random.default_rng(11)
    templates = build_templates(small_palette().policies, config())
    for seed in range(6):
        lib = instantiate(small_palette(), random_room(seed), config(), templates=templates)
        graph = build_graph(lib)
        rest = np.flatnonzero(lib.kind() == "rest")
        goal = int(rng.choice(rest))
        for invalid_share in (0.0, 0.1, 0.3):
            valid = rng.random(lib.size) >= invalid_share
            valid[goal] = True
            tree = build_tree(graph, goal, valid, cost)
            np.testing.assert_allclose(tree.cost_to_goal, bellman_ford(graph, goal, valid, cost),
                                       rtol=1e-12, atol=1e-12)
            assert_consistent_tree(graph, tree)
            assert not np.isfinite(tree.cost_to_goal[~valid]).any()
            node = int(rng.choice(np.flatnonzero(np.isfinite(tree.cost_to_goal))))
            path = tree.path(node)
            assert path[0] == node and path[-1] == goal
            assert sum(graph.cost[cost][path[:-1]]) == pytest.approx(tree.cost_to_goal[node])


def _all_simple_path_costs(graph, goal, valid, cost):
    """Cheapest simple path to the goal from every valid node, by enumerating them all."""
    best = np.full(graph.size, np.inf)
    w = graph.cost[cost]

    def walk(node, on_path, so_far):
        if node == goal:
            for n, c in on_path:
                best[n] = min(best[n], so_far - c)
            return
        for nxt in graph.successors(node):
            if valid[nxt] and all(nxt != n for n, _ in on_path):
                walk(int(nxt), on_path + [(int(nxt), so_far + w[node])], so_far + w[node])

    for start in np.flatnonzero(valid):
        walk(int(start), [(int(start), 0.0)], 0.0)
    best[goal] = 0.0
    return best


@pytest.mark.parametrize("cost", ["time", "length"])
def test_trees_equal_exhaustive_search_on_small_subgraphs(lab, cost):
    lib, graph = lab
    rng = np.random.default_rng(5)
    rest = np.flatnonzero(lib.kind() == "rest")
    longest = 0
    for _ in range(8):
        goal = int(rng.choice(rest))
        # a random backward-grown neighbourhood of the goal: many paths, some alternatives
        valid = np.zeros(lib.size, bool)
        valid[goal] = True
        frontier = [goal]
        while valid.sum() < 14 and frontier:
            node = frontier.pop(int(rng.integers(len(frontier))))
            for p in rng.permutation(graph.predecessors(node))[:3]:
                if not valid[p]:
                    valid[p] = True
                    frontier.append(int(p))
        tree = build_tree(graph, goal, valid, cost)
        np.testing.assert_allclose(tree.cost_to_goal, _all_simple_path_costs(graph, goal, valid, cost),
                                   rtol=1e-12, atol=1e-12)
        assert np.isfinite(tree.cost_to_goal).sum() >= 10
        longest = max(longest, max(len(tree.path(n)) for n in np.flatnonzero(valid)))
    assert longest >= 4


def test_goal_node_is_the_nearest_trim_whose_goal_set_holds_the_goal(lab):
    lib, graph = lab
    z = np.array([2.03, 1.98, 0.0, 0.0])
    node = goal_node(lib, z[:2])
    assert lib.kind([node])[0] == "rest"
    np.testing.assert_allclose(lib.origin[node], [2.0, 2.0])
    trims = np.flatnonzero(lib.kind() == "rest")
    dz = z - lib.goal_state(trims)
    G = lib.templates.goal_shape[lib.template[trims]]
    holding = trims[np.einsum("ni,nij,nj->n", dz, G, dz) <= 1.0]
    best = holding[np.argmin(np.linalg.norm(lib.goal_state(holding) - z, axis=1))]
    assert node == best
    moving = goal_node(lib, (2.5, 3.0, 0.5, 0.0))
    assert lib.kind([moving])[0] == "cruise"
    np.testing.assert_allclose(lib.goal_state(moving), [2.5, 3.0, 0.5, 0.0])
    valid = np.ones(lib.size, bool)
    valid[node] = False
    with pytest.raises(GoalError) as err:
        goal_node(lib, (2.0, 2.0), valid=valid)
    assert err.value.reason == "not_covered"


@pytest.mark.parametrize("goal, reason", [
    ((np.nan, 1.0), "not_finite"), ((1.0, 2.0, 3.0), "not_finite"), ((9.0, 1.0), "outside_map"),
    ((1.2, 2.2), "in_obstacle"), ((1.0, 2.65), "in_obstacle"), ((2.25, 2.75), "not_covered"),
])
def test_bad_goals_are_refused_with_their_reason(lab, goal, reason):
    lib, _ = lab
    with pytest.raises(GoalError) as err:
        goal_node(lib, goal)
    assert err.value.reason == reason, str(err.value)


def test_surveillance_cycles_through_cruise_trims_around_an_obstacle():
    pal = full_palette()
    grid = empty_room(5.0, 5.0)
    fill_box(grid.occupied, grid.resolution, grid.origin, 2.0, 2.0, 3.0, 3.0)
    lib = instantiate(pal, grid, config())
    graph = build_graph(lib)
    goals = [(2.0, 1.0, 0.5, 0.0), (4.0, 2.0, 0.0, 0.5), (3.0, 4.0, -0.5, 0.0), (1.0, 3.0, 0.0, -0.5)]
    plan = SurveillancePlan.build(graph, goals)
    assert [lib.kind([n])[0] for n in plan.goal_nodes] == ["cruise"] * 4
    for k, node in enumerate(plan.goal_nodes):
        path = plan.trees[plan.leg_after(k)].path(node)
        assert path[-1] == plan.goal_nodes[plan.leg_after(k)] and len(path) > 1
        xy = np.concatenate([lib.placement(n).position() for n in path])
        r, c = lib.grid.cell_of(xy).T
        assert not lib.grid.occupied[r, c].any()
    assert 0 < plan.cycle_cost() < 200
    with pytest.raises(GoalError) as err:
        SurveillancePlan.build(graph, [goals[0], (2.5, 2.5, 0.5, 0.0)])
    assert err.value.reason == "in_obstacle"
    with pytest.raises(GoalError):
        SurveillancePlan.build(graph, [goals[0]])


def test_affected_set_is_every_node_whose_base_path_passes_an_invalid_node(lab):
    lib, graph = lab
    base = build_tree(graph, goal_node(lib, (2.0, 2.0)))
    tour = _depth_first(base)
    rng = np.random.default_rng(4)
    for _ in range(10):
        invalid = rng.choice(lib.size, 5, replace=False)
        U = affected_nodes(*tour, invalid)
        brute = set(invalid.tolist())
        for n in np.flatnonzero(np.isfinite(base.cost_to_goal)):
            if set(base.path(n)) & set(invalid.tolist()):
                brute.add(int(n))
        assert set(U.tolist()) == brute


def _random_obstacle_cells(lib, rng, boxes):
    occ = np.zeros(lib.grid.shape, bool)
    x0, x1, y0, y1 = lib.grid.extent
    for _ in range(boxes):
        w, h = rng.uniform(0.1, 0.6, 2)
        x, y = rng.uniform(x0, x1 - w), rng.uniform(y0, y1 - h)
        fill_box(occ, lib.grid.resolution, lib.grid.origin, x, y, x + w, y + h)
    return np.flatnonzero(occ & ~lib.grid.occupied)


def test_repaired_tree_equals_a_tree_from_scratch_on_200_random_maps():
    """Property test: random rooms, goals and sequences of new obstacle sets, both
    replanning methods (the thesis's Alg. 5.3/5.4 and the narrowed affected set)."""
    templates = build_templates(small_palette().policies, config())
    rng = np.random.default_rng(2012)
    checked = 0
    for seed in range(200):
        lib = instantiate(small_palette(), random_room(seed), config(), templates=templates)
        rest = np.flatnonzero(lib.kind() == "rest")
        if rest.size == 0:
            continue
        graph = build_graph(lib)
        cost = "time" if seed % 2 else "length"
        base = build_tree(graph, int(rng.choice(rest)), cost=cost)
        replanners = [Replanner(graph, base, m) for m in Replanner.METHODS]
        for _ in range(3):
            cells = _random_obstacle_cells(lib, rng, int(rng.integers(1, 4)))
            valid = np.ones(lib.size, bool)
            valid[lib.nodes_covering(cells)] = False
            valid[base.goal] = True
            scratch = build_tree(graph, base.goal, valid, cost)
            for replanner in replanners:
                result = replanner.update(valid)
                np.testing.assert_allclose(result.tree.cost_to_goal, scratch.cost_to_goal,
                                           rtol=1e-12, atol=1e-12)
                assert_consistent_tree(graph, result.tree)
            tight, thesis = (r.update(valid).affected for r in replanners)
            assert set(tight.tolist()) <= set(thesis.tolist())
            checked += 1
    assert checked >= 3 * 190


def test_trees_with_several_goal_nodes_and_their_repairs_are_optimal():
    """A goal reached at one rest node per copy of a halved lattice, each entered at its
    own cost: trees and both repairs equal the multi-source optimum, also when obstacles
    invalidate some of the goal nodes."""
    rng = np.random.default_rng(5)
    checked = 0
    for seed in range(12):
        lib = instantiate(small_palette(), random_room(seed), config(), spacing=0.25)
        rest = np.flatnonzero(lib.kind() == "rest")
        roots = np.array([int(rng.choice(rest[lib.block[rest] == b])) for b in range(len(lib.blocks))
                          if (lib.block[rest] == b).any()])
        if roots.size < 2:
            continue
        graph = build_graph(lib)
        root_cost = rng.uniform(0.0, 2.0, roots.size)
        base = build_tree(graph, roots, cost="time", root_cost=root_cost)
        everywhere = np.ones(lib.size, bool)
        np.testing.assert_allclose(base.cost_to_goal, bellman_ford(
            graph, roots, everywhere, "time", root_cost), rtol=1e-12, atol=1e-12)
        assert_consistent_tree(graph, base)
        assert set(np.unique(lib.block[np.isfinite(base.cost_to_goal)])) == set(lib.block[roots])
        replanners = [Replanner(graph, base, m) for m in Replanner.METHODS]
        for _ in range(3):
            valid = np.ones(lib.size, bool)
            valid[lib.nodes_covering(_random_obstacle_cells(lib, rng, 3))] = False
            valid[roots[0]] = True                  # at least one goal node stays
            want = bellman_ford(graph, roots, valid, "time", root_cost)
            for replanner in replanners:
                tree = replanner.update(valid).tree
                np.testing.assert_allclose(tree.cost_to_goal, want, rtol=1e-12, atol=1e-12)
                assert_consistent_tree(graph, tree)
            checked += 1
    assert checked >= 24


def test_repair_with_nothing_invalid_is_the_base_tree(lab):
    lib, graph = lab
    base = build_tree(graph, goal_node(lib, (2.0, 2.0)))
    same = repair_tree(graph, base, np.zeros(0, np.int64), np.ones(lib.size, bool))
    assert np.array_equal(same.cost_to_goal, base.cost_to_goal)
    assert np.array_equal(same.next_to_goal, base.next_to_goal)


def test_invalid_goal_node_is_reported(lab):
    lib, graph = lab
    goal = goal_node(lib, (2.0, 2.0))
    valid = np.ones(lib.size, bool)
    valid[goal] = False
    with pytest.raises(GoalError) as err:
        build_tree(graph, goal, valid)
    assert err.value.reason == "goal_invalid"
    # a repair that invalidates the goal leaves nothing reaching it
    rep = Replanner(graph, build_tree(graph, goal))
    assert not np.isfinite(rep.update(valid).tree.cost_to_goal).any()


def test_large_random_map_repair_is_exact_and_touches_only_the_affected_nodes():
    pal = full_palette()
    lib = instantiate(pal, random_box_map(12.0, 12.0, 12, seed=9), config())
    graph = build_graph(lib)
    goal = goal_node(lib, (6.0, 6.0)) if lib.nodes_containing([6, 6, 0, 0], "goal").size else \
        int(np.flatnonzero(lib.kind() == "rest")[0])
    rep = Replanner(graph, build_tree(graph, goal), "thesis")
    rng = np.random.default_rng(0)
    cells = _random_obstacle_cells(lib, rng, 2)
    valid = np.ones(lib.size, bool)
    valid[lib.nodes_covering(cells)] = False
    valid[goal] = True
    result = rep.update(valid)
    scratch = build_tree(graph, goal, valid)
    np.testing.assert_allclose(result.tree.cost_to_goal, scratch.cost_to_goal, rtol=1e-12)
    changed = np.flatnonzero(result.tree.cost_to_goal != rep.base.cost_to_goal)
    assert set(changed.tolist()) <= set(result.affected.tolist())
    assert result.affected.size < lib.size
