from ballbot_control.sync import TickSync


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
    s.set_active("imu", False)
    s.trigger(10, "j10", now=0.0)
    assert fired and fired[0].stale == []
    s.set_active("imu", True)
    s.trigger(20, "j20", now=0.0)
    s.trigger(30, "j30", now=0.0)                 # tick 20 goes out stale
    assert [t.stamp_ns for t in fired] == [10, 20]
