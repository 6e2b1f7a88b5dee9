"""Connecting motions: limits, exact rest ends with zero shape, the tube, clearances."""
import math

import numpy as np
import pytest

from ballbot_dynamics import load_model
from ballbot_planner.connecting import ConnectConfig, ConnectionPlanner, point_clearance
from ballbot_planner.instantiation import planner_config
from ballbot_planner.occupancy import GridMap
from ballbot_planner.shape_planner import ShapePlanner


@pytest.fixture(scope="module")
def planner():
    return ConnectionPlanner(ShapePlanner(load_model("ballbot_3d"), sample_period=0.01),
                             ConnectConfig.from_params(planner_config()))


@pytest.mark.parametrize("end", [(0.05, 0.0), (0.3, -0.2), (0.9, 0.6)])
def test_rest_to_rest_within_the_limits_with_exact_ends(planner, end):
    c = planner.config
    m = planner.plan("connect_start", (1.0, 2.0), np.add((1.0, 2.0), end))
    speed = np.linalg.norm(m.velocity, axis=1)
    accel = np.linalg.norm(m.acceleration, axis=1)
    assert speed.max() <= c.max_speed + 1e-9 and accel.max() <= c.max_accel + 1e-9
    assert m.duration >= c.min_duration
    # the duration is the shortest a limit allows (or the minimum)
    tight = max(speed.max() / c.max_speed, accel.max() / c.max_accel)
    assert m.duration == pytest.approx(c.min_duration, abs=0.011) or tight > 0.97
    assert np.array_equal(m.position[0], [1.0, 2.0]) and np.allclose(m.position[-1], np.add((1.0, 2.0), end), atol=1e-15)
    for a in (m.velocity, m.acceleration, m.body_angles, m.body_rates, m.body_accels):
        assert np.abs(a[[0, -1]]).max() < 1e-9      # joins rest trims gracefully
    # the planned lean accelerates the ball the way the reference goes (pitch -> +x)
    k = int(np.argmax(np.abs(m.acceleration[:, 0])))
    if abs(end[0]) > 0.1:
        assert np.sign(m.body_angles[k, 1]) == np.sign(m.acceleration[k, 0])
    assert m.tube[0] == pytest.approx(c.tube_end) and m.tube[-1] == pytest.approx(c.tube_end)
    assert m.tube.max() <= c.tube_position
    assert planner.plan("connect_start", (1.0, 2.0), (1.5, 2.0), 0.02).tube[0] == pytest.approx(0.02)


def test_point_clearance_is_the_exact_distance_to_the_cell_squares():
    occ = np.zeros((30, 30), bool)
    occ[10, 12] = True                       # [1.2, 1.3] x [1.0, 1.1]
    g = GridMap(occ, 0.1, (0.0, 0.0))
    pts = np.array([[1.25, 1.5], [0.9, 0.7], [1.25, 1.05], [2.0, 2.0], [0.05, 1.5]])
    d = point_clearance(g.occupied, g.resolution, g.origin, pts, 0.6)
    assert d[0] == pytest.approx(0.4) and d[1] == pytest.approx(math.hypot(0.3, 0.3))
    assert d[2] == 0.0 and d[3] == math.inf
    assert d[4] == pytest.approx(0.05)       # off the grid counts as occupied
    for p, v in zip(pts, d):
        want = g.obstacle_distance(p, 0.6)
        assert v == pytest.approx(want)


def test_bad_settings_are_refused():
    p = planner_config()
    with pytest.raises(ValueError, match="tube_end"):
        ConnectConfig.from_params({**p, "connect.tube_end": 0.5})
    with pytest.raises(ValueError, match="max_speed"):
        ConnectConfig.from_params({**p, "connect.max_speed": math.nan})
