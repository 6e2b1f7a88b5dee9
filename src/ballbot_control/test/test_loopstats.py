"""LoopStats (ballbot_control.loopstats): missed periods, overruns, jitter and compute
times over a sliding window. ROS-free."""
import numpy as np
import pytest

from ballbot_control.loopstats import LoopStats

P = 0.002
P_NS = 2_000_000


def test_missed_periods_are_stamp_gaps_and_overruns_long_computations():
    s = LoopStats(P)
    for k, compute in ((0, 0.0005), (1, 0.0005), (4, 0.003), (5, 0.0005)):
        s.tick(k * P_NS, compute, wall=k * P)
    out = s.summary()
    assert out["missed_periods"] == 2          # ticks 2 and 3 never answered
    assert out["overruns"] == 1
    assert out["compute_max_ms"] == pytest.approx(3.0)
    s.tick(0, 0.0005, wall=6 * P)              # time went back: a reset
    assert s.summary()["missed_periods"] == 0


def test_jitter_p99_is_over_the_last_window_of_intervals():
    s = LoopStats(P, window=100)
    wall = 0.0
    for k in range(50):                        # early, very late intervals...
        wall += 0.010
        s.tick(k * P_NS, 0.0, wall=wall)
    for k in range(50, 300):                   # ...pushed out of the window by regular ones
        wall += P + (0.0001 if k % 2 else 0.0)
        s.tick(k * P_NS, 0.0, wall=wall)
    out = s.summary()
    assert len(s.intervals) == 100
    assert out["jitter_p99_ms"] == pytest.approx(0.1, abs=1e-6)
    assert np.all(s.intervals > P - 1e-12)


def test_summary_without_steps_reports_no_percentiles():
    out = LoopStats(P).summary()
    assert out["steps"] == 0 and "jitter_p99_ms" not in out and "compute_mean_ms" not in out
