"""Joining a tick's messages by stamp (ROS-free): in order, out of order, late, dead."""
from ballbot_control.tick_join import TickJoin

P = 5


def _join(lag=0, timeout=0.02, alive=4 * P):
    fired = []
    join = TickJoin({"imu": lag}, fired.append, timeout, alive)
    return join, fired


def test_in_order_fires_at_once_with_the_due_message():
    join, fired = _join()
    join.companion("imu", 0, "imu0")
    join.trigger(0, "js0", now=0.0)
    assert fired[0].companions["imu"] == (0, "imu0") and not fired[0].stale


def test_a_companion_arriving_after_the_trigger_completes_the_tick():
    join, fired = _join()
    join.companion("imu", 0, "imu0")
    join.trigger(0, "js0", now=0.0)
    join.trigger(P, "js1", now=0.001)            # imu of tick 1 not there yet: waits
    assert len(fired) == 1
    join.companion("imu", P, "imu1")
    assert fired[1].companions["imu"] == (P, "imu1") and not fired[1].stale


def test_with_a_lag_the_message_of_the_tick_before_is_used_never_a_newer_one():
    join, fired = _join(lag=P)
    join.trigger(0, "s0", now=0.0)               # nothing due yet (tick -1): at once
    assert fired[0].companions["imu"] is None
    join.companion("imu", 0, "c0")
    join.companion("imu", P, "c1")               # newer than due for tick 1
    join.trigger(P, "s1", now=0.0)
    assert fired[1].companions["imu"] == (0, "c0")


def test_a_late_companion_is_given_up_after_the_timeout_and_reported():
    join, fired = _join()
    join.companion("imu", 0, "imu0")
    join.trigger(0, "js0", now=0.0)
    join.trigger(P, "js1", now=1.0)
    join.poll(1.01)
    assert len(fired) == 1
    join.poll(1.03)
    assert fired[1].stale == ["imu"] and fired[1].companions["imu"] == (0, "imu0")


def test_a_dead_companion_is_not_waited_for():
    join, fired = _join(alive=2 * P)
    join.companion("imu", 0, "imu0")
    for k in range(1, 6):
        join.trigger(k * P, f"js{k}", now=float(k))
        join.poll(k + 0.05)
    # waited (and timed out) while the IMU was alive, then fired at once
    assert [t.stamp_ns for t in fired] == [P, 2 * P, 3 * P, 4 * P, 5 * P]
    assert [t.stale for t in fired] == [["imu"], ["imu"], [], [], []]


def test_time_going_back_drops_the_old_timeline():
    join, fired = _join()
    join.companion("imu", 100 * P, "old")
    join.trigger(3 * P, "js", now=0.0)
    assert fired[0].companions["imu"] is None
