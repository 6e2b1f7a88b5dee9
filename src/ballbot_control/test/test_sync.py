import itertools

import pytest

from ballbot_control.sync import OutputCache, TickSync


def collect():
    fired = []
    return fired, TickSync(["imu"], 0.05, fired.append)


def test_fires_when_trigger_and_companion_of_the_same_tick_are_in():
    fired, s = collect()
    s.companion("imu", 10, "i10")
    s.trigger(10, "j10", now=0.0)
    assert [(t.stamp_ns, t.companions["imu"], t.stale) for t in fired] == [(10, "i10", [])]
    s.trigger(20, "j20", now=0.0)                 # companion late: wait
    assert len(fired) == 1
    s.companion("imu", 20, "i20")
    assert fired[-1].stamp_ns == 20 and fired[-1].companions["imu"] == "i20"


def test_late_companion_times_out_and_is_reported_stale():
    fired, s = collect()
    s.trigger(10, "j10", now=1.0)
    s.poll(1.01)
    assert not fired
    s.poll(1.06)
    assert fired[0].stale == ["imu"] and fired[0].companions["imu"] is None


def test_inactive_companion_is_not_waited_for_and_new_trigger_flushes():
    fired, s = collect()
    s.companion("imu", 0, "i0")
    s.trigger(0, "j0", now=0.0)                   # the first tick (see below)
    s.set_active("imu", False)
    s.trigger(10, "j10", now=0.0)
    assert [t.stamp_ns for t in fired] == [0, 10] and fired[1].stale == []
    s.set_active("imu", True)
    s.trigger(20, "j20", now=0.0)
    s.trigger(30, "j30", now=0.0)                 # tick 20 goes out stale
    assert [t.stamp_ns for t in fired] == [0, 10, 20]


# ---------------------------------------------------------------- exact pairing, repeats
P = 5_000_000          # one control period, ns


def lagged():
    """balance_controller's pairing: ballbot_state k with body_angle_cmd k-1."""
    fired, repeats = [], []
    s = TickSync(["cmd"], 0.05, fired.append, lag_ns={"cmd": P}, on_repeat=repeats.append)
    return fired, repeats, s


def pairing(fired):
    return [(t.stamp_ns, t.companions["cmd"], tuple(t.stale)) for t in fired]


@pytest.mark.parametrize("cmd_first", [True, False])
def test_tick_zero_with_a_lag_pairs_with_nothing_whatever_arrived_first(cmd_first):
    fired, _, s = lagged()
    if cmd_first:                               # the outer loop's tick-0 answer is in already
        s.companion("cmd", 0, "c0")
    s.trigger(0, "s0", now=0.0)
    if not cmd_first:
        s.companion("cmd", 0, "c0")
    assert pairing(fired) == [(0, None, ())]    # used to be c0 (the newest), in both orders


def test_lagged_tick_uses_exactly_k_minus_lag_not_the_newest():
    fired, _, s = lagged()
    s.companion("cmd", 0, "c0")
    s.trigger(0, "s0", now=0.0)
    s.companion("cmd", P, "c1")
    s.companion("cmd", 2 * P, "c2")             # the outer loop is ahead of us
    s.trigger(2 * P, "s2", now=0.0)
    assert pairing(fired)[-1] == (2 * P, "c1", ())   # used to be c2


def test_lagged_tick_waits_for_k_minus_lag_then_fires_with_it():
    fired, _, s = lagged()
    s.companion("cmd", 0, "c0")
    s.trigger(0, "s0", now=0.0)
    s.trigger(2 * P, "s2", now=0.0)              # c1 not in yet: wait
    assert len(fired) == 1
    s.companion("cmd", P, "c1")
    assert pairing(fired)[-1] == (2 * P, "c1", ())


def test_missing_stamp_uses_the_newest_older_one_never_a_newer_one():
    fired, _, s = lagged()
    s.companion("cmd", 0, "c0")
    s.companion("cmd", 3 * P, "c3")              # the outer loop skipped 1 and 2
    s.trigger(3 * P, "s3", now=0.0)              # ready (>= k - lag), due stamp 2P missing
    assert pairing(fired) == [(3 * P, "c0", ())]


def test_late_companion_times_out_with_the_newest_and_is_stale():
    fired, _, s = lagged()
    s.companion("cmd", 0, "c0")
    s.trigger(0, "s0", now=0.0)
    s.trigger(5 * P, "s5", now=1.0)
    s.poll(1.01)
    assert len(fired) == 1
    s.poll(1.06)
    assert pairing(fired)[-1] == (5 * P, "c0", ("cmd",))


def test_repeated_trigger_does_not_compute_again_and_asks_for_the_cached_answer():
    fired, repeats, s = lagged()
    s.companion("cmd", 0, "c0")
    s.trigger(0, "s0", now=0.0)
    s.trigger(0, "s0 again", now=0.1)
    s.trigger(0, "s0 again", now=0.2)
    assert [t.stamp_ns for t in fired] == [0] and repeats == [0, 0]
    s.trigger(P, "s1", now=0.3)
    assert [t.stamp_ns for t in fired] == [0, P] and fired[-1].companions["cmd"] == "c0"
    s.trigger(P, "s1 again", now=0.3)
    assert len(fired) == 2 and repeats == [0, 0, P]


def test_repeated_trigger_of_the_waiting_tick_is_ignored_not_flushed_stale():
    fired, repeats, s = lagged()
    s.companion("cmd", 0, "c0")
    s.trigger(0, "s0", now=0.0)
    s.trigger(2 * P, "s2", now=0.0)              # waits for c1
    s.trigger(2 * P, "s2 again", now=0.001)      # used to flush tick 2P stale with c0
    assert len(fired) == 1 and not repeats
    s.companion("cmd", P, "c1")
    assert pairing(fired)[-1] == (2 * P, "c1", ()) and fired[-1].trigger == "s2"
    assert len(fired) == 2


def _merges(a, b):
    """Every interleaving of the sequences a and b (each kept in its own order)."""
    n = len(a) + len(b)
    for pos in itertools.combinations(range(n), len(a)):
        ia, ib, out = iter(a), iter(b), []
        for i in range(n):
            out.append(next(ia) if i in pos else next(ib))
        yield out


def test_every_lockstep_arrival_order_gives_the_same_pairing():
    """The estimator's ballbot_state stream (tick 0 re-sent twice, as hw_sim does until
    every controller has answered) and the outer loop's body_angle_cmd stream (its tick-0
    answer re-sent too), interleaved in every order that lockstep allows: the command of
    tick k-1 (for tick 0: its first command) is in before ballbot_state k+1, which
    needs this node's answer to tick k. Which copies of tick 0 come back as repeats
    (to re-publish the cached answer) varies; what is computed does not."""
    states = [("s", 0), ("s", 0), ("s", 0), ("s", P), ("s", 2 * P), ("s", 3 * P)]
    cmds = [("c", 0), ("c", 0), ("c", P), ("c", 2 * P), ("c", 3 * P)]
    results = set()
    orders = 0
    for order in _merges(states, cmds):
        pos = {m: i for i, m in reversed(list(enumerate(order)))}   # first arrival
        if any(pos[("c", max(0, k - P))] > pos[("s", k + P)] for k in (0, P, 2 * P)):
            continue
        orders += 1
        fired, repeats, s = lagged()
        for kind, k in order:
            if kind == "s":
                s.trigger(k, f"s{k // P}", now=0.0)
            else:
                s.companion("cmd", k, f"c{k // P}")
        results.add(tuple(pairing(fired)))
        assert len(repeats) <= 2
    assert orders > 50
    assert results == {((0, None, ()), (P, "c0", ()), (2 * P, "c1", ()), (3 * P, "c2", ()))}


def test_time_going_back_drops_the_old_timeline_but_keeps_the_new_one():
    fired, _, s = lagged()
    for k in range(0, 5):
        s.companion("cmd", k * P, f"old{k}")
        s.trigger(k * P, f"s{k}", now=0.0)
    s.companion("cmd", 0, "new0")               # restarted: the new outer loop is first
    s.trigger(0, "new s0", now=0.0)              # time went back: a new tick 0
    assert fired[-1].stamp_ns == 0 and fired[-1].companions["cmd"] is None
    s.trigger(P, "new s1", now=0.0)
    assert fired[-1].companions["cmd"] == "new0"
    assert s.newest("cmd") == 0                  # old1..old4 are gone


def test_history_is_bounded():
    s = TickSync(["cmd"], 0.05, lambda t: None, history=4)
    for k in range(100):
        s.companion("cmd", k * P, k)
    assert sorted(s.history["cmd"]) == [96 * P, 97 * P, 98 * P, 99 * P]


def test_output_cache_repeats_only_the_last_stamp():
    c = OutputCache()
    assert c.repeat(0) is None
    c.store(0, "a", "b")
    assert c.repeat(0) == ("a", "b") and c.repeat(P) is None
    c.store(P, "c")
    assert c.repeat(0) is None and c.repeat(P) == ("c",)


def test_the_first_tick_waits_for_undiscovered_companions_up_to_the_start_timeout():
    """At start-up a publisher may not be discovered yet: the first tick waits for every
    companion (re-sent triggers do not flush it), so it pairs the same either way."""
    for discovered in (True, False):
        fired, repeats = [], []
        s = TickSync(["cmd"], 0.02, fired.append, lag_ns={"cmd": P}, on_repeat=repeats.append,
                     start_timeout=2.0)
        s.set_active("cmd", discovered)
        s.trigger(0, "s0", now=0.0)
        s.trigger(0, "s0", now=0.1)              # hw_sim's tick-0 re-sends
        s.poll(1.0)
        assert not fired                         # 0.02 s would have let it go
        s.companion("cmd", 0, "c0")
        assert pairing(fired) == [(0, None, ())]
    fired = []                                   # no such publisher at all: start anyway
    s = TickSync(["imu"], 0.02, fired.append, start_timeout=2.0)
    s.set_active("imu", False)
    s.trigger(0, "j0", now=0.0)
    s.poll(1.0)
    assert not fired
    s.poll(2.0)
    assert [(t.stamp_ns, t.stale) for t in fired] == [(0, ["imu"])]


def test_a_companion_whose_messages_arrive_is_waited_for_before_discovery_says_so():
    fired = []
    s = TickSync(["cmd"], 0.02, fired.append, lag_ns={"cmd": P}, recent_ns=4 * P)
    s.set_active("cmd", False)                   # discovery: no publisher (yet)
    s.companion("cmd", 0, "c0")
    s.trigger(0, "s0", now=0.0)
    s.trigger(P, "s1", now=0.0)                  # c0 is in: fires with it
    s.trigger(2 * P, "s2", now=0.0)              # c1 not in yet, but c0 is recent: wait
    assert pairing(fired) == [(0, None, ()), (P, "c0", ())]
    s.companion("cmd", P, "c1")
    assert pairing(fired)[-1] == (2 * P, "c1", ())
    # the publisher stopped: once its newest message is older than recent_ns, no wait
    s.trigger(5 * P, "s5", now=0.0)              # due 4P: c1 is 3P older, recent: wait
    assert len(fired) == 3
    s.trigger(7 * P, "s7", now=0.0)              # flushes 5P (stale); due 6P: c1 too old
    assert pairing(fired)[-2:] == [(5 * P, "c1", ("cmd",)), (7 * P, "c1", ())]


def test_output_cache_replays_the_last_tick_with_its_publishers():
    c = OutputCache()
    state, odom = [], []
    assert c.replay(0, state.append) is False
    c.store(P, "s1", None)                      # no odometry that tick (no audience)
    assert c.replay(0, state.append, odom.append) is False, "not the stored tick"
    assert c.replay(P, state.append, odom.append) is True
    assert (state, odom) == (["s1"], [])
    c.store(2 * P, "a", "b")
    assert c.replay(2 * P, state.append) and state == ["s1", "a", "b"]   # one for all
    with pytest.raises(ValueError, match="2 cached outputs, 3 publish"):
        c.replay(2 * P, state.append, state.append, state.append)


def test_restarts_when_time_goes_back_or_odom_is_re_anchored():
    from ballbot_control.sync import Restarts
    r = Restarts()
    assert not r.check(0, 0), "the first state is a start, not a restart"
    assert not r.check(P, 0)
    assert r.check(2 * P, 2 * P), "odom re-anchored (hw_sim/reset)"
    assert not r.check(3 * P, 2 * P)
    assert r.check(P, 2 * P), "time went back (a restarted simulator)"
    assert not r.check(2 * P, 2 * P)
