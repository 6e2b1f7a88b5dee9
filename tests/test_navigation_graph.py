"""The navigator in the full graph (processes, lockstep, lab map): a goal on goal_pose is
reached within 0.1 m with the footprint clear of every occupied cell, the tracked
reference continuous, while bad goals given during the run each get their own message
and leave the run going (the fast subset of bench/navigation_scenarios.py)."""
import math

import numpy as np
import pytest

from ballbot_bringup.navigation_run import (NavigationRun, footprint_clearance, largest_steps,
                                            tracked_reference)

pytestmark = [pytest.mark.graph, pytest.mark.slow]

GOAL = (2.0, 2.0)
BAD = [("not_finite", (math.nan, 1.0), "map"), ("outside_map", (9.0, 1.0), "map"),
       ("in_obstacle", (1.25, 2.25), "map"), ("not_covered", (0.25, 0.25), "map"),
       ("wrong_frame", (1.0, 1.0), "nowhere")]


def test_a_goal_through_the_graph_with_bad_goals_on_the_way(tmp_path):
    with NavigationRun("lab", start=(0.5, 0.5, 0.0), log_dir=tmp_path / "logs") as run:
        t0, seen = run.start_goal(GOAL)
        messages = {}
        for reason, (x, y), frame in BAD:
            before = len(run.nav.statuses)
            run.goal(x, y, 0.0, frame)
            run.wait_until(lambda: any(f"({reason})" in s.last_error
                                       for _, s in run.statuses_since(before)), 10.0, reason)
            s = next(s for _, s in run.statuses_since(before) if f"({reason})" in s.last_error)
            assert s.state == "executing", s
            messages[reason] = s.last_error
        assert len(set(messages.values())) == len(BAD)
        assert run.wait_result(seen, GOAL, 90.0) == "succeeded"
        run.advance(run.now() + 0.5)
        truth = run.rec.arrays(t0)
        nav = run.navigator_diagnostics()
    # the simulated world (hw_sim's walls, boxes and laser) is the navigator's map
    assert "map 'lab'" in (tmp_path / "logs" / "container.log").read_text()
    assert math.dist((truth["x"][-1], truth["y"][-1]), GOAL) < 0.1
    clear = footprint_clearance("lab", truth["t"], np.stack([truth["x"], truth["y"]], 1))
    assert clear["static"] > 0.0
    assert int(nav["domain_exits"]) == 0 and int(nav["goals_rejected"]) == len(BAD)
    ticks = np.arange(t0 + 0.5, truth["t"][-1], 0.005)
    steps = largest_steps(ticks, tracked_reference(run.nav.references, ticks))
    assert steps["position"] < 1e-3 and steps["velocity"] < 0.01 and steps["acceleration"] < 0.05
