"""The graceful stop of every node's main() (ballbot_common.graceful_stop, node_main).

The policy and the acknowledgement budget are checked without ROS; then a real node
process (stop_probe.py, run by ``node_main.run``) is stopped with SIGINT and SIGTERM:
it exits 0 within a few seconds and writes its publication counts, the messages it published
just before the signal all arrive, and a second signal ends it at once.
"""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ballbot_common.graceful_stop import GracefulStop, wait_all_acked
from ballbot_common.node import WAIT_ENV
from ballbot_common.node_main import COUNTS_ENV, read_counts

PROBE = Path(__file__).with_name("stop_probe.py")


# ----------------------------------------------------------------- ROS-free
def test_first_signal_requests_stop_second_exits():
    calls, exits = [], []
    stop = GracefulStop(lambda: calls.append("stop"), force_exit=exits.append,
                        stderr=open(os.devnull, "w"))
    stop.deliver(signal.SIGINT)
    assert calls == ["stop"] and exits == [] and stop.requested
    stop.deliver(signal.SIGTERM)
    assert calls == ["stop"] and exits == [128 + signal.SIGTERM]


def test_stop_before_the_executor_exists_is_kept():
    stop = GracefulStop(force_exit=pytest.fail)
    stop.deliver(signal.SIGTERM)
    calls = []
    stop.on_stop(lambda: calls.append(1))
    assert calls == [1]


def test_real_signal_reaches_the_callback_from_a_blocked_main_thread():
    """The main thread sits in a C-level wait (here: a lock) that no Python handler
    interrupts; the watcher thread still delivers the stop at once."""
    blocker = threading.Lock()
    blocker.acquire()
    got = []

    def request_stop():
        got.append(time.monotonic())
        blocker.release()

    before = signal.getsignal(signal.SIGINT)
    with GracefulStop(request_stop, force_exit=pytest.fail) as stop:
        t0 = time.monotonic()
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)).start()
        assert blocker.acquire(timeout=5.0)
        assert got and got[0] - t0 < 2.0 and stop.received == [signal.SIGINT]
    assert signal.getsignal(signal.SIGINT) is before


def test_recording_deepens_only_reliable_volatile_histories():
    """While recording, a reliable writer keeps 5 s of 200 Hz history, so a recorder
    process that falls behind for a moment loses nothing; latched and best-effort
    profiles keep their meaning."""
    from ballbot_common import qos
    from ballbot_common.node import RECORDING_DEPTH, _recording_profile
    assert _recording_profile(qos.CONTROL).depth == RECORDING_DEPTH
    assert _recording_profile(qos.CONTROL).reliability == qos.CONTROL.reliability
    assert qos.CONTROL.depth == 10                          # the shared profile is untouched
    assert _recording_profile(qos.SENSOR_LOCKSTEP).depth == RECORDING_DEPTH
    assert _recording_profile(qos.SENSOR) is qos.SENSOR      # best effort
    assert _recording_profile(qos.LATCHED) is qos.LATCHED    # a late joiner gets depth 1
    assert _recording_profile(7) == 7                        # rclpy's depth shorthand


def test_ack_budget_is_shared_and_bounded():
    now = [0.0]
    asked = []

    def waiter(acked, takes):
        def wait(seconds):
            asked.append(round(seconds, 6))
            now[0] += min(seconds, takes)
            return acked and takes <= seconds
        return wait

    ok = wait_all_acked([waiter(True, 0.3), waiter(False, 5.0), waiter(True, 0.1)],
                        timeout=1.0, clock=lambda: now[0])
    assert not ok
    assert asked == [1.0, 0.7, 0.0]       # the second used up the budget: the last is polled
    assert wait_all_acked([waiter(True, 0.0)] * 3, timeout=1.0, clock=lambda: now[0])


# ----------------------------------------------------------- a node process
def _start_probe(counts_dir, env_extra=None):
    env = dict(os.environ, PYTHONUNBUFFERED="1", **{COUNTS_ENV: str(counts_dir)},
               **(env_extra or {}))
    proc = subprocess.Popen([sys.executable, str(PROBE)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines = []

    def pump():
        for line in proc.stdout:
            lines.append(line)

    threading.Thread(target=pump, daemon=True).start()
    return proc, lines


def _wait_line(proc, lines, needle, timeout=30.0):
    deadline = time.monotonic() + timeout
    while not any(needle in line for line in lines):
        if proc.poll() is not None or time.monotonic() > deadline:
            raise AssertionError(f"no {needle!r} from stop_probe; output:\n{''.join(lines)}")
        time.sleep(0.02)


def _finish(proc, timeout):
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        return None
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.mark.parametrize("executor", ["lean", "stock"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_idle_node_stops_promptly_with_exit_0_and_counts(sig, executor, tmp_path):
    proc, lines = _start_probe(tmp_path, {"BALLBOT_EXECUTOR": executor})
    try:
        _wait_line(proc, lines, "stop_probe: ready")
        time.sleep(0.3)                  # idle: the executor waits without a timeout
        t0 = time.monotonic()
        proc.send_signal(sig)
        code = _finish(proc, timeout=5.0)
        took = time.monotonic() - t0
    finally:
        _finish(proc, 0)
    assert code == 0, (code, "".join(lines))
    assert took < 3.0, took
    time.sleep(0.1)
    assert read_counts(tmp_path) == {"/stop_probe": {"/stop_probe/out": 0}}, "".join(lines)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_messages_in_flight_at_the_signal_are_delivered(ros, sig, tmp_path):
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32, UInt8MultiArray

    node = ros.node("stop_probe_listener")
    got = []
    node.create_subscription(UInt8MultiArray, "stop_probe/out", got.append, QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.RELIABLE))
    burst = node.create_publisher(Int32, "stop_probe/burst", 10)
    # the probe's first publish waits until our subscription is discovered
    proc, lines = _start_probe(tmp_path, {WAIT_ENV: "stop_probe_listener"})
    n = 100
    try:
        _wait_line(proc, lines, "stop_probe: ready")
        ros.wait_for(lambda: burst.get_subscription_count() >= 1, 20.0, "stop_probe subscribed")
        burst.publish(Int32(data=n if sig == signal.SIGINT else -n))   # it then signals itself
        code = _finish(proc, timeout=10.0)
    finally:
        _finish(proc, 0)
    assert code == 0, (code, "".join(lines))
    time.sleep(0.1)
    assert read_counts(tmp_path) == {"/stop_probe": {"/stop_probe/out": n}}, "".join(lines)
    ros.wait_for(lambda: len(got) >= n, 2.0, f"{n} messages (have {len(got)})")
    assert len(got) == n


def test_second_signal_exits_at_once(tmp_path):
    from std_msgs.msg import Float64  # noqa: F401  (the probe needs the ROS env)

    proc, lines = _start_probe(tmp_path)
    try:
        _wait_line(proc, lines, "stop_probe: ready")
        hang = subprocess.run(
            [sys.executable, "-c",
             "import rclpy, time\n"
             "from std_msgs.msg import Float64\n"
             "rclpy.init(); n = rclpy.create_node('stop_probe_hang')\n"
             "p = n.create_publisher(Float64, 'stop_probe/hang', 10)\n"
             "t = time.monotonic()\n"
             "while p.get_subscription_count() < 1 and time.monotonic() - t < 20: time.sleep(0.02)\n"
             "p.publish(Float64(data=60.0)); time.sleep(0.5)\n"],
            env=os.environ, timeout=60)
        assert hang.returncode == 0
        _wait_line(proc, lines, "stop_probe: hanging")
        proc.send_signal(signal.SIGINT)   # waits for the 60 s callback ...
        time.sleep(0.5)
        assert proc.poll() is None
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)  # ... a second signal does not
        code = _finish(proc, timeout=5.0)
        took = time.monotonic() - t0
    finally:
        _finish(proc, 0)
    assert code == 128 + signal.SIGTERM, (code, "".join(lines))
    assert took < 2.0
    deadline = time.monotonic() + 2.0        # the reader thread may lag the exit a little
    while "exiting now" not in "".join(lines) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert "exiting now" in "".join(lines)
