"""Motion primitives and Sigma(d) (thesis 5.2.1): trims, planned maneuvers, mirroring,
the grid conventions and the composability check."""
import copy

import numpy as np
import pytest

from ballbot_dynamics import load_model
from ballbot_planner.palette import load_design
from ballbot_planner.primitives import (DesignError, build_primitive_set, check_on_grid,
                                        composable, cruise_trim, maneuver, orphans, rest_trim,
                                        successors)
from ballbot_planner.shape_planner import ShapePlanner

SUBSET = {"rest", "cruise_slow", "start_slow", "stop_slow", "turn_left_slow_tight"}


@pytest.fixture(scope="module")
def planner():
    return ShapePlanner(load_model("ballbot_3d"))


@pytest.fixture(scope="module")
def design():
    return load_design()


@pytest.fixture(scope="module")
def subset(design, planner):
    return {p.name: p for p in build_primitive_set(design, planner, only=SUBSET)}


def test_trims():
    rest = rest_trim("rest", 2.0)
    cruise = cruise_trim("cruise", 0.5, 2, 0.5)
    assert rest.duration == 2.0 and np.all(rest.position == 0)
    assert cruise.duration == pytest.approx(2.0)
    assert np.allclose(cruise.position[-1], [1.0, 0.0]) and np.all(cruise.acceleration == 0)
    assert composable(cruise, cruise, 0) and not composable(cruise, cruise, 1)
    assert all(composable(rest, rest, r) for r in range(4))
    with pytest.raises(DesignError, match="whole number"):
        cruise_trim("bad", 0.5, 1.5, 0.5)


def test_maneuvers_end_exactly_on_trims_with_zero_shape(subset):
    for name in ("start_slow", "stop_slow", "turn_left_slow_tight", "turn_right_slow_tight"):
        p = subset[name]
        check_on_grid(p, 0.5)          # raises unless on the grid with zero ends
        assert p.duration >= 1.0
        # the faded second-order map: shape, rate and acceleration vanish at both trim ends
        for arr in (p.body_angles, p.body_rates, p.body_accels):
            assert np.max(np.abs(arr[[0, -1]])) < 1e-9
        assert 0.01 < p.peak_lean < np.radians(7.0)
    turn = subset["turn_left_slow_tight"]
    assert np.allclose(turn.displacement, [0.5, 0.5]) and np.allclose(turn.end_velocity, [0, 0.5])
    # a left turn leans the body toward +y (negative roll) through the bend
    assert turn.body_angles[len(turn.t) // 2, 0] < -0.02


def test_mirror_is_the_plan_of_the_mirrored_motion(subset, planner):
    right = subset["turn_right_slow_tight"]
    direct = maneuver("direct", planner, right.duration, [0.5, -0.5], 0.5, [0.0, -0.5])
    assert np.allclose(right.position, direct.position, atol=1e-12)
    # the 3D model is symmetric under y -> -y to the planner's accuracy
    assert np.max(np.abs(right.body_angles - direct.body_angles)) < 2e-3


def test_composability_is_checked_not_assumed(subset):
    prims = list(subset.values())
    names = [p.name for p in prims]
    pairs = {(names[a], names[b], r) for a, b, r in successors(prims)}
    assert ("start_slow", "cruise_slow", 0) in pairs
    assert ("cruise_slow", "turn_left_slow_tight", 0) in pairs
    assert ("turn_left_slow_tight", "cruise_slow", 1) in pairs        # now heading +y
    assert ("turn_right_slow_tight", "cruise_slow", 3) in pairs
    assert ("stop_slow", "rest", 2) in pairs
    assert ("cruise_slow", "stop_slow", 1) not in pairs
    assert orphans(prims) == []
    # without anything that starts at 0.5 m/s, a start has no successor
    assert orphans([subset["rest"], subset["start_slow"]]) == ["start_slow"]


def test_an_acceleration_step_breaks_composability(subset):
    cruise = copy.deepcopy(subset["cruise_slow"])
    cruise.acceleration[0] = [0.2, 0.0]
    assert not composable(subset["start_slow"], cruise, 0)


@pytest.mark.parametrize("entry, message", [
    ({"name": "x", "from": 0, "to": "slow", "steps": [1.5, 0], "duration": 2.0}, "whole numbers"),
    ({"name": "x", "from": 0, "to": "slow", "steps": [1, -1], "duration": 2.0}, "first quadrant"),
    ({"name": "x", "from": 0, "to": "warp", "steps": [1, 0], "duration": 2.0}, "unknown speed"),
    ({"name": "x", "from": 0, "to": "slow", "heading": "north", "steps": [1, 0],
      "duration": 2.0}, "heading"),
    ({"name": "x", "kind": "teleport"}, "kind"),
    ({"name": "x", "kind": "rest", "duration": 0.5}, "minimum"),
])
def test_bad_design_entries_are_refused(design, planner, entry, message):
    bad = dict(design, primitives=[entry])
    with pytest.raises(DesignError, match=message):
        build_primitive_set(bad, planner)


def test_the_second_order_shape_is_the_planners_away_from_the_ends(subset, planner):
    from ballbot_planner.trajectories import Nonic

    p = subset["start_slow"]
    plan = planner.plan(Nonic(p.duration, [0.0, 0.0], [0.5, 0.0], vT=[0.5, 0.0]),
                        shape_map="second_order")
    inside = (p.t >= 0.2 + 1e-9) & (p.t <= p.duration - 0.2 - 1e-9)
    assert np.allclose(p.body_angles[inside], plan.qs[inside], atol=1e-12)
    # the planner's own shape rate does not start at zero: that is what the fade removes
    assert np.abs(plan.qsd[0]).max() > 0.03 and np.abs(p.body_rates[0]).max() < 1e-9
    # and the fade is smooth: the shape rate changes by less than 0.05 rad/s per sample
    assert np.max(np.abs(np.diff(p.body_rates, axis=0))) < 0.05
