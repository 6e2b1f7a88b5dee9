"""bag play: original inter-message timing (measured at a subscriber), --rate, --topics,
--clock, --loop, and clear errors.

Timing is judged on the gaps between the middleware source timestamps the subscriber
receives (when the player published each message) against the bag's gaps; the player
runs with --realtime (SCHED_RR) because the test machine is shared and often overloaded.
Receive-time gaps are printed only: they include the receiving test process's own
scheduling delays, which on an overloaded machine reach tens of ms.
"""

import os
import random
import signal
import subprocess
import sys
import threading
import time

import numpy as np
from rclpy.serialization import serialize_message

from ballbot_bringup.bagio import BagWriter, make_qos

T0 = 1_700_000_000_000_000_000


def _bag(path, n=120, seed=3):
    """/timed: String '0'..'n-1' at irregular gaps 2..45 ms; /other: a few Float64s."""
    from std_msgs.msg import Float64, String
    rng = random.Random(seed)
    stamps, t = [], T0
    with BagWriter(path) as w:
        w.add_topic("/timed", "std_msgs/msg/String", [make_qos(depth=100)])
        w.add_topic("/other", "std_msgs/msg/Float64", [make_qos(depth=10)])
        for i in range(n):
            w.write("/timed", t, serialize_message(String(data=str(i))))
            stamps.append(t)
            if i % 20 == 0:
                w.write("/other", t + 1_000_000, serialize_message(Float64(data=float(i))))
            t += rng.randint(2, 45) * 1_000_000
    return np.array(stamps)


def _play(args, **kw):
    return subprocess.Popen([sys.executable, "-m", "ballbot_bringup.bag", "play", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, **kw)


class Collector:
    """Subscriber keeping (publish time, message, receive time) of every message: the
    middleware's source timestamp (when the player published it) and reception time."""

    def __init__(self, ros, msg_type, topic, depth=1000):
        self.items = []
        self.lock = threading.Lock()
        node = ros.node(f"collector_{topic.strip('/').replace('/', '_')}")
        self.sub = node.create_subscription(msg_type, topic, self._cb, depth)

    def _cb(self, msg, info):
        with self.lock:
            self.items.append((info["source_timestamp"], msg, info["received_timestamp"]))

    def __len__(self):
        return len(self.items)


def _gap_errors_ms(received_ns, original_ns, rate=1.0):
    got = np.diff(np.asarray(received_ns, dtype=np.int64)) / 1e6
    want = np.diff(np.asarray(original_ns, dtype=np.int64)) / 1e6 / rate
    return np.abs(got - want)


def test_play_keeps_original_timing(ros, tmp_path):
    from std_msgs.msg import Float64, String
    stamps = _bag(tmp_path / "bag")
    timed = Collector(ros, String, "/timed")
    other = Collector(ros, Float64, "/other")
    proc = _play([str(tmp_path / "bag"), "--topics", "timed", "--wait-for-subscribers", "10",
                  "--realtime"])
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    ros.wait_for(lambda: len(timed) >= len(stamps), 5, "all played messages")
    assert [m.data for _, m, _ in timed.items] == [str(i) for i in range(len(stamps))]
    assert len(other) == 0  # --topics filter
    err_ms = _gap_errors_ms([t for t, _, _ in timed.items], stamps)
    recv_ms = _gap_errors_ms([r for _, _, r in timed.items], stamps)
    print(f"\nplay timing: {len(err_ms)} gaps; published: max error {err_ms.max():.3f} ms, "
          f"p99 {np.percentile(err_ms, 99):.3f}, mean {err_ms.mean():.3f}; received: max "
          f"{recv_ms.max():.3f} ms, p99 {np.percentile(recv_ms, 99):.3f}")
    # Republished with the original gaps: 95% within 5 ms, and no gap off by more than
    # 50 ms (a drifting or sleep-based schedule fails both). A single preemption of the
    # player on a loaded CI machine can exceed 5 ms once; the max on a quiet machine is
    # a benchmark figure, not a test assertion.
    assert np.percentile(err_ms, 95) < 5.0, err_ms
    assert err_ms.max() < 50.0, err_ms
    assert f"published {len(stamps)} messages" in out


def test_play_rate_and_clock(ros, tmp_path):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    stamps = _bag(tmp_path / "bag", n=40, seed=5)
    timed = Collector(ros, String, "/timed")
    clock = Collector(ros, Clock, "/clock")
    proc = _play([str(tmp_path / "bag"), "--rate", "2", "--clock", "50", "--realtime",
                  "--topics", "/timed", "--wait-for-subscribers", "10"])
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    ros.wait_for(lambda: len(timed) >= len(stamps), 5, "all played messages")
    err_ms = _gap_errors_ms([t for t, _, _ in timed.items], stamps, rate=2.0)
    print(f"\nplay --rate 2 timing: max error {err_ms.max():.3f} ms")
    # as test_play: 95 % within 5 ms, none off by 50 ms (one preemption on a loaded
    # CI machine can delay a single message past 5 ms)
    assert np.percentile(err_ms, 95) < 5.0, err_ms
    assert err_ms.max() < 50.0, err_ms
    values = np.array([m.clock.sec * 10**9 + m.clock.nanosec for _, m, _ in clock.items])
    recv = np.array([t for t, _, _ in clock.items])
    assert len(values) >= 10 and np.all(np.diff(values) > 0)
    assert values[0] >= T0 - 10**8 and values[-1] <= stamps[-1] + 10**8
    # bag time runs twice as fast as the wall clock
    slope = np.polyfit((recv - recv[0]) / 1e9, (values - values[0]) / 1e9, 1)[0]
    assert abs(slope - 2.0) < 0.1, slope


def test_play_loop_until_sigint(ros, tmp_path):
    from std_msgs.msg import String
    stamps = _bag(tmp_path / "bag", n=6, seed=1)
    timed = Collector(ros, String, "/timed")
    proc = _play([str(tmp_path / "bag"), "--loop", "--topics", "/timed",
                  "--wait-for-subscribers", "10"])
    try:
        ros.wait_for(lambda: len(timed) >= 3 * len(stamps), 20, "three loops")
    finally:
        os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert [m.data for _, m, _ in timed.items[: 3 * len(stamps)]] == [
        str(i) for i in range(len(stamps))] * 3


def test_play_errors_are_clear(tmp_path):
    _bag(tmp_path / "bag", n=3)
    proc = _play([str(tmp_path / "bag"), "--topics", "/nope"])
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "/nope" in err and "/timed" in err
    # a bag whose type is not installed here (definition embedded, so info still works)
    with BagWriter(tmp_path / "alien") as w:
        w.add_topic("/alien", "alien_msgs/msg/Thing", msgdef="float64 x\n")
        w.write("/alien", T0, b"\x00\x01\x00\x00" + bytes(8))
    proc = _play([str(tmp_path / "alien")])
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "alien_msgs/msg/Thing is not installed" in err
    proc = _play([str(tmp_path / "missing")])
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "no bag at" in err

