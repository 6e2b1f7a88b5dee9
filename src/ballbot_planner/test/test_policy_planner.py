"""The navigator's planning API end to end: goals, starts, laser scans and repairs."""
import numpy as np
import pytest

from graph_fixtures import assert_consistent_tree, small_palette
from ballbot_dynamics.robot import load_robot
from ballbot_planner.policy_graph import GoalError, build_tree
from ballbot_planner.policy_planner import PolicyPlanner
from ballbot_planner.procedural_maps import fill_box, lab_like_map

ANGLES = np.linspace(-np.pi / 2, np.pi / 2, 501)


def _scan(truth, pose, max_range=5.6):
    """Ranges a 180-degree laser at ``pose`` (x, y, yaw) measures on a ground-truth grid
    (marched every 5 mm; inf when nothing is hit)."""
    s = np.arange(0.02, max_range, 0.005)
    ang = pose[2] + ANGLES
    px = pose[0] + s[None, :] * np.cos(ang)[:, None]
    py = pose[1] + s[None, :] * np.sin(ang)[:, None]
    rc = truth.cell_of(np.stack([px, py], -1))
    inside = truth.contains(np.stack([px, py], -1))
    hit = np.zeros(px.shape, bool)
    hit[inside] = truth.occupied[rc[..., 0][inside], rc[..., 1][inside]]
    hit |= ~inside
    first = np.where(hit.any(axis=1), s[np.argmax(hit, axis=1)], np.inf)
    return first, float(ANGLES[0]), float(ANGLES[1] - ANGLES[0]), 0.02, max_range


@pytest.fixture()
def planner():
    return PolicyPlanner.from_config(small_palette(), lab_like_map())


def test_defaults_come_from_the_config_and_the_robot_description(planner):
    assert planner.library.config.footprint_radius == load_robot().body_radius == 0.184
    assert planner.library.grid.resolution == 0.1 and planner.library.spacing == 0.5
    assert planner.cost == "time"


def test_goal_start_and_next_to_goal(planner):
    tree = planner.set_goal((2.0, 2.0))
    assert planner.tree is tree and tree.reaches(tree.goal)
    start = planner.best_start([1.0, 1.0, 0.02, -0.01])
    assert start is not None
    covering = planner.covering_nodes([1.0, 1.0, 0.02, -0.01])
    assert start in covering
    assert tree.cost_to_goal[start] == tree.cost_to_goal[covering].min()
    node, steps = start, 0
    while node != tree.goal:
        node = planner.next_to_goal(node)
        steps += 1
    assert steps == len(tree.path(start)) - 1
    assert planner.best_start([3.4, 0.1, 0.0, 0.0]) is None      # no start set holds it
    assert planner.start_node([1.0, 1.0, 0.02, -0.01]) == start
    with pytest.raises(GoalError) as err:
        planner.start_node([3.4, 0.1, 0.0, 0.0])
    assert err.value.reason == "start_not_covered"
    occ = np.zeros(planner.library.grid.shape, bool)    # an obstacle on the goal itself
    fill_box(occ, 0.1, planner.library.grid.origin, 1.95, 1.95, 2.05, 2.05)
    planner.set_dynamic_obstacles(occ)
    assert not planner.valid[tree.goal] and planner.covering_nodes([1.0, 1.0, 0, 0]).size
    with pytest.raises(GoalError) as err:
        planner.start_node([1.0, 1.0, 0.0, 0.0])
    assert err.value.reason == "unreachable"
    for goal, reason in [((np.inf, 0.0), "not_finite"), ((1.25, 2.25), "in_obstacle")]:
        with pytest.raises(GoalError) as err:
            planner.set_goal(goal)
        assert err.value.reason == reason


def test_an_obstacle_seen_by_the_laser_is_planned_around_and_forgotten_when_gone(planner):
    planner.set_goal((2.0, 2.0))
    base = planner.tree
    pose = (0.5, 3.0, -0.3)
    truth = lab_like_map(0.01)
    clear = _scan(truth, pose)
    fill_box(truth.occupied, truth.resolution, truth.origin, 1.6, 2.6, 1.8, 2.8)
    blocked = _scan(truth, pose)

    first = planner.integrate_scan(*blocked, pose)
    assert first.newly_invalid.size == 0          # one hit is not enough (hysteresis)
    second = planner.integrate_scan(*blocked, pose)
    assert second.change.occupied.size > 0 and second.newly_invalid.size > 0
    box = [planner.library.grid.cell_of(p) for p in [(1.65, 2.65), (1.75, 2.75)]]
    W = planner.library.grid.shape[1]
    assert set(int(r * W + c) for r, c in box) <= set(second.change.occupied.tolist())
    scratch = build_tree(planner.graph, base.goal, planner.valid)
    np.testing.assert_allclose(planner.tree.cost_to_goal, scratch.cost_to_goal, rtol=1e-12)
    assert_consistent_tree(planner.graph, planner.tree)
    assert planner.tree is second.tree and second.update_seconds > 0
    # every node of the repaired plan keeps its cells clear of the new obstacle
    cells = set(second.change.occupied.tolist())
    for n in planner.tree.path(planner.best_start([0.5, 3.0, 0, 0]) or base.goal):
        rc = planner.library.cells_of(n)
        assert not (set((rc[:, 0] * W + rc[:, 1]).tolist()) & cells)

    invalid_while_blocked = set(np.flatnonzero(~planner.valid).tolist())
    freed = set()
    for _ in range(8):
        report = planner.integrate_scan(*clear, pose)
        freed |= set(report.newly_valid.tolist())
    assert freed == invalid_while_blocked and planner.valid.all()
    np.testing.assert_array_equal(planner.tree.cost_to_goal, base.cost_to_goal)


def test_surveillance_trees_are_repaired_together():
    from graph_fixtures import full_palette, empty_room
    grid = empty_room(5.0, 5.0)
    fill_box(grid.occupied, grid.resolution, grid.origin, 2.0, 2.0, 3.0, 3.0)
    planner = PolicyPlanner.from_config(full_palette(), grid)
    goals = [(2.0, 1.0, 0.5, 0.0), (4.0, 2.0, 0.0, 0.5), (3.0, 4.0, -0.5, 0.0), (1.0, 3.0, 0.0, -0.5)]
    plan = planner.set_surveillance(goals)
    assert len(planner.replanners) == 4
    occ = np.zeros(planner.library.grid.shape, bool)
    fill_box(occ, 0.1, planner.library.grid.origin, 4.2, 4.2, 4.5, 4.5)
    report = planner.set_dynamic_obstacles(occ)
    assert len(report.repairs) == 4 and report.newly_invalid.size > 0
    for k, node in enumerate(plan.goal_nodes):
        scratch = build_tree(planner.graph, node, planner.valid)
        np.testing.assert_allclose(planner.tree_for(k).cost_to_goal, scratch.cost_to_goal, rtol=1e-12)


def test_plot_draws_the_vector_field_of_the_tree(tmp_path):
    import matplotlib.image as mpimg
    from ballbot_planner.graph_plot import _rest_field, plot_map_policy_tree
    out = plot_map_policy_tree(small_palette(), lab_like_map(), tmp_path / "lab.png", goal=(2.0, 2.0))
    image = mpimg.imread(out)
    assert image.shape[0] > 400 and image.shape[1] > 400
    planner = PolicyPlanner.from_config(small_palette(), lab_like_map())
    tree = planner.set_goal((2.0, 2.0))
    first = _rest_field(planner.library, tree)
    assert first and all(np.isfinite(tree.cost_to_goal[n]) for n in first)
    for n in first:       # the arrow at a point is the best policy a robot at rest there can start
        xy = planner.library.start_state(n)[:2]
        assert n == planner.best_start([xy[0], xy[1], 0.0, 0.0])
