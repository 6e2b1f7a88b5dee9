"""CommandBook (ballbot_hw_sim.command_book): lockstep readiness, lagged commands, the
loop's timing counts and round-trip latency. ROS-free."""
import math

import pytest

from ballbot_hw_sim.command_book import CommandBook

P = 5_000_000       # ns, a 200 Hz period
TOPICS = ("ball_motor_cmd", "yaw_cmd", "leg_cmd", "arm_cmd")


def book(lag=("yaw_cmd", "leg_cmd"), present=("ball_motor_cmd", "yaw_cmd", "leg_cmd"), clock=None):
    pubs = {t: (lambda t=t: t in present) for t in TOPICS}
    return CommandBook(TOPICS, ("ball_motor_cmd", "yaw_cmd", "leg_cmd", "arm_cmd"), lag, P, pubs,
                       **({"clock": clock} if clock else {}))


def test_ready_waits_for_every_published_topic_and_lag_topics_one_tick_back():
    b = book()
    k = 10 * P
    assert b.missing(k) == ["ball_motor_cmd", "yaw_cmd", "leg_cmd"]   # arm_cmd: no publisher
    b.received("ball_motor_cmd", k, "ball", lambda m: None)
    b.received("yaw_cmd", k - P, "yaw", lambda m: None)
    assert not b.ready(k)
    b.received("leg_cmd", k - P, "leg", lambda m: None)
    assert b.ready(k)
    assert not b.ready(k, lag=False), "at the start every topic must answer the tick itself"


def test_lag_topics_are_applied_one_period_late_whatever_arrives_first():
    b = book()
    applied = []
    for stamp in (3 * P, 4 * P, 5 * P):           # tick 5's command already in, too
        assert b.received("yaw_cmd", stamp, stamp, applied.append) is None
    assert applied == []
    for msg, apply in b.due(5 * P):              # integrating tick 5: the command of 4
        apply(msg)
    assert applied == [4 * P]
    assert list(b.lagged["yaw_cmd"]) == [5 * P], "older ones dropped, the newer one kept"
    assert b.due(5 * P) == []


def test_a_missing_lagged_stamp_falls_back_to_the_newest_older_one():
    b = book()
    b.received("leg_cmd", 2 * P, "two", lambda m: None)
    b.received("leg_cmd", 7 * P, "seven", lambda m: None)
    assert [m for m, _ in b.due(6 * P)] == ["two"]


def test_other_topics_are_applied_on_arrival_and_return_the_result():
    b = book()
    assert b.received("ball_motor_cmd", P, [1.0], lambda m: ("applied", m)) == ("applied", [1.0])


def test_late_counts_periods_integrated_without_this_ticks_ball_command():
    b = book()
    b.integrating(0)
    assert (b.periods, b.late) == (0, 0), "nothing counted before the first command"
    b.received("ball_motor_cmd", 0, None, lambda m: None)
    b.integrating(0)
    b.integrating(P)            # no answer for tick 1
    b.received("ball_motor_cmd", 2 * P, None, lambda m: None)
    b.integrating(2 * P)
    assert (b.periods, b.late) == (3, 1)


def test_latency_is_from_sensors_out_to_the_ball_command_of_that_stamp():
    now = [100.0]
    b = book(clock=lambda: now[0])
    for i, delay in enumerate([0.001, 0.002, 0.003, 0.010]):
        b.sensors_sent(i * P)
        now[0] += 0.0005
        b.sensors_sent(i * P)                  # a re-send keeps the first time
        now[0] += delay - 0.0005
        b.received("ball_motor_cmd", i * P, None, lambda m: None)
    b.received("ball_motor_cmd", 99 * P, None, lambda m: None)   # never sent: not counted
    lat = b.latency_ms()
    assert lat["p50"] == pytest.approx(3.0, abs=1e-9) or lat["p50"] == pytest.approx(2.0, abs=1e-9)
    assert lat["max"] == pytest.approx(10.0)
    assert math.isnan(b.latency_ms()["p99"]), "the window restarts after each read"


def test_unknown_topics_are_refused():
    with pytest.raises(ValueError, match="not command topics"):
        CommandBook(TOPICS, ["ball_cmd"], (), P, {})


def test_drop_lagged_forgets_kept_commands():
    b = book()
    b.received("yaw_cmd", 4 * P, "old", lambda m: None)
    b.drop_lagged()
    assert b.due(5 * P) == []
