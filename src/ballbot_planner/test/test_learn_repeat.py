"""Learn and repeat, ROS-free: recording, the path file, corners, timing and the plan."""
import math

import numpy as np
import pytest

from ballbot_dynamics import load_model
from ballbot_dynamics.config import node_defaults
from ballbot_planner.learn_repeat import (LearnedPath, LearnRepeat, PathFileError, PathRecorder,
                                          RepeatConfig, RepeatPlanner, path_deviation, simplify,
                                          speed_profile)
from ballbot_planner.shape_planner import ShapePlanner


def l_path(leg_x=1.0, leg_y=0.6, step=0.02, wobble=0.004):
    """An L like a pushed robot leaves: a stop at the corner, a little wobble."""
    x = np.arange(0.0, leg_x + 1e-9, step)
    y = np.arange(step, leg_y + 1e-9, step)
    pts = np.vstack([np.stack([x, wobble * np.sin(7 * x)], 1),
                     np.stack([leg_x + wobble * np.sin(5 * y), y], 1)])
    return LearnedPath(np.arange(len(pts)) * 0.1, pts)


@pytest.fixture(scope="module")
def planner():
    values = node_defaults("ballbot_planner", "shape_planner")
    shape = ShapePlanner(load_model("ballbot_3d"), sample_period=0.01)
    return LearnRepeat.from_values(values, shape).planner


def test_recorder_takes_points_apart_while_learning_and_starts_anew():
    rec = PathRecorder(spacing=0.05)
    assert not rec.update(0.0, 0.0, 0.0, "balance") and rec.path is None
    assert rec.update(1.0, 0.0, 0.0, "learn")
    for k in range(1, 101):
        rec.update(1.0 + 0.01 * k, 0.001 * k, 0.0, "learn")      # 0.1 m in 1 mm steps
    assert len(rec.path) == 3 and rec.path.t[0] == 0.0           # 0, 0.05, 0.1 m
    assert np.allclose(np.diff(rec.path.xy[:, 0]), 0.05)
    rec.update(3.0, 5.0, 5.0, "station_keep")                    # not learning: ignored
    assert len(rec.path) == 3 and not rec.learning
    rec.update(4.0, 2.0, 2.0, "learn")                           # a new episode
    assert len(rec.path) == 1 and tuple(rec.path.xy[0]) == (2.0, 2.0)
    with pytest.raises(ValueError):
        PathRecorder(spacing=0.0)


def test_path_file_round_trip_and_clear_errors(tmp_path):
    path = l_path()
    file = tmp_path / "l.yaml"
    path.save(file)
    back = LearnedPath.load(file)
    assert back.frame == "odom" and len(back) == len(path)
    np.testing.assert_allclose(back.xy, path.xy, atol=1e-5)
    with pytest.raises(PathFileError, match="no such file|cannot read"):
        LearnedPath.load(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("format: ballbot learned path 1\nframe: odom\npoints: [[0, 1]]\n")
    with pytest.raises(PathFileError, match="points"):
        LearnedPath.load(tmp_path / "bad.yaml")
    (tmp_path / "nan.yaml").write_text("format: ballbot learned path 1\nframe: odom\n"
                                       "points: [[0, 0, 0], [1, .nan, 0]]\n")
    with pytest.raises(PathFileError, match="finite"):
        LearnedPath.load(tmp_path / "nan.yaml")
    (tmp_path / "other.yaml").write_text("image: lab.pgm\n")
    with pytest.raises(PathFileError, match="not a learned path"):
        LearnedPath.load(tmp_path / "other.yaml")


def test_path_deviation_is_the_distance_to_the_polyline():
    poly = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    pts = np.array([[0.5, 0.1], [1.2, 0.5], [2.0, -1.0], [-0.3, 0.0]])
    np.testing.assert_allclose(path_deviation(pts, poly), [0.1, 0.2, math.hypot(1, 1), 0.3])


def test_the_l_is_cut_at_its_corner_only(planner):
    legs = planner.legs(l_path().xy)
    assert len(legs) == 2
    assert legs[0][-1] == pytest.approx([1.0, 0.0], abs=0.01)
    assert len(simplify(l_path().xy, 0.03)) == 3                 # the wobble is simplified away


@pytest.mark.parametrize("length", [1.5, 0.1])
def test_the_speed_profile_is_smooth_and_within_speed_and_acceleration(length):
    speed, accel = 0.3, 0.3
    T, s_of_t = speed_profile(length, speed, accel)
    t = np.linspace(0.0, T, 20001)
    s = s_of_t(t)
    v, a = np.gradient(s, t), np.gradient(np.gradient(s, t), t)
    assert s[0] == 0.0 and s[-1] == pytest.approx(length)
    assert np.all(np.diff(s) >= 0) and v[0] == pytest.approx(0.0, abs=1e-6)
    assert v.max() <= speed * 1.001 and np.abs(a).max() <= accel * 1.01
    if length == 1.5:                                 # long enough to cruise
        assert v.max() == pytest.approx(speed, rel=1e-3)
        assert T == pytest.approx(length / speed + 630 / 256 * speed / accel)
    else:
        assert v.max() < speed and np.abs(a).max() == pytest.approx(accel, rel=0.01)


def test_the_timing_inverts_the_profile(planner):
    T, time_at = planner._timing(1.2)
    _, s_of_t = speed_profile(1.2, planner.cfg.speed, planner.cfg.accel)
    t = np.array([0.3, 1.0, 2.5, T - 0.5])
    np.testing.assert_allclose(time_at(s_of_t(t)), t, atol=2e-3)


def test_the_repeat_goes_back_along_the_path_then_follows_it(planner):
    path = l_path()
    plan = planner.plan(path, path.xy[-1] + [0.02, 0.0])         # at the end of the L
    ref = plan.reference
    assert len(plan.legs) == 4 and 0 < plan.forward_start < ref.duration
    fwd = ref.t >= plan.forward_start
    assert np.max(path_deviation(ref.position[fwd], path.xy)) < 0.02
    assert np.max(path_deviation(ref.position[~fwd], path.xy)) < 0.03
    assert np.hypot(*(ref.position[-1] - path.xy[-1])) < 0.01
    speed = np.hypot(*ref.velocity.T)
    assert speed.max() <= planner.cfg.speed * 1.1
    # at rest at the corners (each leg is rest to rest)
    corner = np.argmin(np.hypot(*(ref.position - [1.0, 0.0]).T) + 10 * (~fwd))
    assert speed[corner] < 0.02
    # the planned lean accelerates the ball the way the reference does
    lean = np.degrees(np.abs(ref.body_angles)).max()
    assert 0.3 < lean < 6.0
    # from the start: no way back
    from_start = planner.plan(path, path.xy[0])
    assert from_start.forward_start == 0.0 and len(from_start.legs) == 2


def test_no_path_no_repeat(planner):
    with pytest.raises(ValueError, match="no learned path"):
        planner.plan(None, (0.0, 0.0))
    lr = LearnRepeat(PathRecorder(), planner)
    assert lr.observe(0.0, 0.0, 0.0, "repeat") is None and "no learned path" in lr.error
    with pytest.raises(ValueError):
        RepeatPlanner(None, RepeatConfig(0.0, 0.3, 0.2, 0.8, 0.03, 0.1, 0.1))
