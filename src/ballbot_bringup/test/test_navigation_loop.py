"""The navigator's supervisor with the shipped palette in the one-process closed loop
(simulator and control stack, IMU noise and friction on), on the lab map: it reaches
goals without collisions, its references stay continuous across graceful switches, it
recovers from a sustained push, and its connecting motions start from and end where no
policy would."""
import math

import numpy as np
import pytest

from ballbot_bringup.navigation_loop import NavigationLoop
from ballbot_bringup.navigation_run import largest_steps
from ballbot_dynamics.robot import load_robot
from ballbot_hw_sim.maps import load_map
from ballbot_planner.connecting import point_clearance

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def palette():
    from ballbot_planner.palette import load_default_palette
    return load_default_palette()


def clearance(nav) -> float:
    """Smallest distance (m) between the body's footprint (ground truth) and a map cell."""
    m = load_map("lab")
    xy = nav.rec.arrays()["truth"][::10, :2]
    d = point_clearance(m.occupied(), m.resolution, m.origin[:2], xy, 1.0)
    return float(d.min()) - load_robot().body_radius


def reference_steps(nav) -> dict:
    a = nav.rec.arrays()
    ref = {"position": a["reference"][:, :2], "velocity": a["reference"][:, 2:4],
           "acceleration": a["reference"][:, 4:]}
    return largest_steps(a["t"], ref)


def go(palette, start, goal, timeout=60.0, **kw):
    nav = NavigationLoop(palette, "lab", start=(*start, 0.0), **kw)
    nav.run_until(0.5)
    nav.goal(*goal)
    return nav, nav.run_to_end(timeout)


def test_point_to_point_is_graceful_collision_free_and_arrives(palette):
    nav, state = go(palette, (0.5, 0.5), (2.0, 2.0))
    assert state == "succeeded", nav.supervisor.events[-5:]
    truth = nav.rec.arrays()["truth"]
    assert math.dist(truth[-1, :2], (2.0, 2.0)) < 0.1
    assert clearance(nav) > 0.0
    sup = nav.supervisor
    assert not any(s.kind in ("domain_exit", "backup") for s in sup.switches)
    jump = sup.max_graceful_jump()
    assert jump["switches"] >= 3 and jump["position"] < 1e-9 and jump["acceleration"] < 1e-9
    # what the outer loop really tracked, tick by tick: no jump anywhere
    steps = reference_steps(nav)
    assert steps["position"] < 1e-3 and steps["velocity"] < 0.01 and steps["acceleration"] < 0.05
    assert np.hypot(truth[:, 2], truth[:, 3]).max() > 0.3


def test_a_sustained_push_is_recovered_from(palette):
    nav = NavigationLoop(palette, "lab", start=(0.5, 0.5, 0.0))
    nav.run_until(0.5)
    nav.goal(2.0, 2.0)
    nav.run_until(4.0)
    assert nav.supervisor.state == "executing"
    assert nav.push(-25.0, 0.0, 2.0).accepted              # held against its motion ...
    nav.run_until(6.0)
    assert nav.push(0.0, 20.0, 2.0).accepted               # ... and carried aside
    assert nav.run_to_end(120.0) == "succeeded", nav.supervisor.events[-8:]
    kinds = [s.kind for s in nav.supervisor.switches]
    assert "domain_exit" in kinds or "backup" in kinds
    truth = nav.rec.arrays()["truth"]
    assert math.dist(truth[-1, :2], (2.0, 2.0)) < 0.1, truth[-1]
    assert clearance(nav) > 0.0, clearance(nav)
    assert not nav.loop.log().fallen


def test_connecting_motions_from_an_uncovered_start_onto_an_off_lattice_goal(palette):
    start, goal = (0.78, 0.66), (2.14, 1.88)
    nav = NavigationLoop(palette, "lab", start=(*start, 0.0))
    nav.run_until(0.5)
    z, _, _ = nav.robot_state()
    assert nav.planner.covering_nodes(z).size == 0 or nav.planner.best_start(z) is None
    nav.goal(*goal)
    assert nav.run_to_end(90.0) == "succeeded", nav.supervisor.events[-8:]
    labels = [f.label.primitive for f in nav.follows]
    assert labels[0] == "connect_start"
    graceful = [s for s in nav.supervisor.switches if s.kind == "graceful"]
    assert graceful[0].from_label == "connect_start" and graceful[-1].to_label == "connect_goal"
    assert max(s.jump_acceleration for s in graceful) < 1e-9
    assert math.dist(nav.rec.arrays()["truth"][-1, :2], goal) < 0.05
    assert clearance(nav) > 0.0
