"""Desired trajectories (nonic, C4 spline, bounds) and weight matrices / schedules."""
import numpy as np
import pytest

from ballbot_dynamics import load_model
from ballbot_planner import weights as wl
from ballbot_planner.trajectories import (Nonic, Spline, TrajectoryError, acceleration_peak,
                                          derivatives, sample, straight_line)


def test_nonic_general_boundary_conditions():
    n = Nonic(4.0, [0.0, 1.0], [2.0, -1.0], v0=[0.3, 0.0], vT=[0.5, 0.1], a0=0.2, aT=[-0.1, 0.0])
    for t, want in ((0.0, [[0, 1], [0.3, 0], [0.2, 0.2], [0, 0], [0, 0]]),
                    (4.0, [[2, -1], [0.5, 0.1], [-0.1, 0], [0, 0], [0, 0]])):
        for k in range(5):
            assert np.allclose(n.evaluate(t, k)[0], want[k], atol=1e-9), (t, k)
    # derivatives are consistent with finite differences
    h, t = 1e-5, 1.7
    fd = (n.evaluate(t + h, 2) - n.evaluate(t - h, 2)) / (2 * h)
    assert np.allclose(fd, n.evaluate(t, 3), atol=1e-5)


def test_derivatives_up_to_six_for_the_second_order_map():
    n = Nonic(4.0, [0.0, 1.0], [2.0, -1.0], v0=[0.3, 0.0], aT=[-0.1, 0.0])
    s = Spline([0.0, 2.0, 5.0, 8.0], [[0, 0], [0.5, 0.2], [1.0, 1.0], [1.5, 1.0]])
    t = np.linspace(0.1, 3.9, 7)
    for traj in (n, s):
        cache = {}
        D = derivatives(traj, t, 6, cache)
        assert D.shape == (7, t.size, 2)
        assert np.allclose(derivatives(traj, t, 6, cache), D)      # cached basis reused
        for k in range(7):
            assert np.allclose(D[k], traj.evaluate(t, k), atol=1e-9), k
        h = 1e-4   # the 6th derivative is the derivative of the 5th
        fd = (traj.evaluate(t + h, 5) - traj.evaluate(t - h, 5)) / (2 * h)
        assert np.allclose(fd, D[6], rtol=1e-5, atol=1e-6 * np.max(np.abs(D[6])))
    assert len(sample(n, 0.5).derivatives) == 7


def test_spline_through_waypoints_is_c4_and_rests_at_ends():
    times = [0.0, 2.0, 5.0, 8.0]
    pts = [[0, 0], [0.5, 0.2], [1.0, 1.0], [1.5, 1.0]]
    s = Spline(times, pts)
    assert np.allclose(s.evaluate(times), pts, atol=1e-9)
    for k in range(1, 5):
        assert np.allclose(s.evaluate([0.0, 8.0], k), 0, atol=1e-8)
        for tk in times[1:-1]:  # continuity of derivatives 0..4 across the knots
            e = 1e-7
            assert np.allclose(s.evaluate(tk - e, k), s.evaluate(tk + e, k), atol=1e-4), (k, tk)
    two = Spline([0, 10], [[0, 0], [2, 0]])
    assert np.allclose(sample(two, 0.1).position, sample(straight_line(2, 10), 0.1).position)


@pytest.mark.parametrize("times,pts", [([0, 1, 1], [[0, 0]] * 3), ([1, 2], [[0, 0]] * 2),
                                       ([0, 1], [[0, 0]]), ([0, 1], [[0, np.nan], [1, 1]])])
def test_spline_rejects_bad_data(times, pts):
    with pytest.raises(TrajectoryError):
        Spline(times, pts)


def test_straight_line_peak_acceleration():
    s = sample(straight_line(2.0, 10.0), 0.01)
    peak, t = acceleration_peak(s.acceleration, s.t)
    assert 0.18 < peak < 0.19 and (2.5 < t < 3.5 or 6.5 < t < 7.5)
    assert np.allclose(s.position[-1], [2, 0]) and np.allclose(s.velocity[[0, -1]], 0)


def test_weight_validation():
    m = load_model("ballbot_3d_arms")  # shape_idx order: left arm, right arm, body
    assert np.allclose(wl.body_only(m), np.diag([0, 0, 0, 0, 1, 1]))
    W = wl.from_sets(m, {"body": 0.5, "arm_left": 0.25, "arm_right": 0.25})
    assert np.allclose(np.diag(W), [0.25, 0.25, 0.25, 0.25, 0.5, 0.5])
    assert wl.shape_set_names(m) == ["body", "arm_left", "arm_right"]
    with pytest.raises(wl.WeightError, match="non-negative"):
        wl.from_diagonal(m, [-0.5, -0.5, 0, 0, 1.5, 1.5])
    with pytest.raises(wl.WeightError, match="sum to the identity"):
        wl.from_diagonal(m, [0.5, 0.5, 0, 0, 1, 1])
    bad = np.diag([0, 0, 0, 0, 1.0, 1.0])
    bad[0, 4] = 0.1
    with pytest.raises(wl.WeightError, match="block diagonal"):
        wl.validate(m, bad)
    with pytest.raises(wl.WeightError, match="6x6"):
        wl.validate(m, np.eye(2))


def test_phase_schedule_blend_is_smooth_and_valid():
    m = load_model("ballbot_3d_arms")
    right = wl.from_sets(m, {"arm_right": 1.0})
    left = wl.from_sets(m, {"arm_left": 1.0})
    sched = wl.PhaseSchedule([right, left], [5.0], blend_time=1.0).validate(m, 10.0)
    t = np.linspace(0, 10, 2001)
    W, Wd, Wdd = sched.evaluate(t)
    assert np.allclose(W[t < 4.5], right) and np.allclose(W[t > 5.5], left)
    for w in W[::50]:
        wl.validate(m, w)
    assert np.allclose(np.gradient(W, t, axis=0), Wd, atol=2e-2)
    assert np.max(np.abs(np.diff(W, axis=0))) < 0.02  # no jump (peak slope 2.46 / s)
    hard = wl.PhaseSchedule([right, left], [5.0]).evaluate(t)[0]
    assert np.allclose(hard[t >= 5.0], left) and np.allclose(hard[t < 5.0], right)
    with pytest.raises(wl.WeightError):
        wl.PhaseSchedule([right, left], [])
    with pytest.raises(wl.WeightError, match="inside"):
        wl.PhaseSchedule([right, left], [12.0]).validate(m, 10.0)
