"""Benchmark of the executors (``./ballbot bench executor``): the per-wait cost of
rclpy's stock ``SingleThreadedExecutor`` against ``ballbot_common.executor.LeanExecutor``.

A node like a controller (three subscriptions, two publishers, a steady timer, no
parameter services) is spun with ``spin_once(timeout_sec=0)`` and nothing to do: the
time per call is the executor's own bookkeeping (gathering entities, building and
filling the wait set, the rmw wait), which every message of a node pays once. Then one
message per call is published to the node's own subscription and taken, so the figure
includes a take and a callback. Both in one process, on this machine's cores.

The same message delivered in-process between two ``BallbotNode``s of one process
(``ballbot_common.node``, what the composed layouts use) is timed per ``publish()``
(the subscriber's callback runs inside it); and, for comparison, the
cost of a message between two processes (a subscriber process started from this file
with ``--subscriber``, a LeanExecutor; 500 messages/s, one at a time): the publisher's
wall time per ``publish()`` and the subscriber's CPU time per message received.
"""
from __future__ import annotations

import subprocess
import sys
import time


def _per_call_us(ex, n, before=None) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        if before is not None:
            before()
        ex.spin_once(timeout_sec=0)
    return (time.perf_counter() - t0) / n * 1e6


def run(quick: bool = False) -> list[dict]:
    import rclpy
    from rclpy.clock import Clock, ClockType
    from std_msgs.msg import Int32

    from ballbot_common.executor import LeanExecutor, StockExecutor

    n = 300 if quick else 3000
    out = []
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        for label, cls in (("stock", StockExecutor), ("lean", LeanExecutor)):
            node = rclpy.create_node(f"bench_{label}", context=context,
                                     start_parameter_services=False)
            got = []
            for i in range(3):
                node.create_subscription(Int32, f"bench_in_{label}_{i}", got.append, 10)
            pub = node.create_publisher(Int32, f"bench_in_{label}_0", 10)
            node.create_publisher(Int32, f"bench_out_{label}", 10)
            node.create_timer(1.0, lambda: None, clock=Clock(clock_type=ClockType.STEADY_TIME))
            ex = cls(context=context)
            ex.add_node(node)
            for _ in range(50):                       # discovery of its own endpoints
                ex.spin_once(timeout_sec=0.01)
            idle = _per_call_us(ex, n)
            busy = _per_call_us(ex, n, lambda: pub.publish(Int32(data=1)))
            out.append({"metric": f"executor.{label}.idle_spin_us", "value": idle, "unit": "us",
                        "target": None, "better": "lower",
                        "note": "spin_once(0), nothing ready: the bookkeeping per wait"})
            out.append({"metric": f"executor.{label}.message_us", "value": busy, "unit": "us",
                        "target": None, "better": "lower",
                        "note": f"publish + spin_once(0) taking it ({len(got)} delivered)"})
            ex.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    out.append(_intra_process(n))
    out += _cross_process(200 if quick else 2000)
    return out


def _intra_process(n: int) -> dict:
    import rclpy
    from std_msgs.msg import Int32

    from ballbot_common.node import BallbotNode

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        a = BallbotNode("bench_intra_pub", context=context, start_parameter_services=False)
        b = BallbotNode("bench_intra_sub", context=context, start_parameter_services=False)
        got = []
        b.create_subscription(Int32, "bench_intra", got.append, 10)
        pub = a.create_publisher(Int32, "bench_intra", 10)
        msg = Int32(data=1)
        t0 = time.perf_counter()
        for _ in range(n):
            pub.publish(msg)
        busy = (time.perf_counter() - t0) / n * 1e6
        a.destroy_node()
        b.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return {"metric": "node.in_process_message_us", "value": busy, "unit": "us",
            "target": None, "better": "lower",
            "note": f"publish() to a node of the same process, delivered inside it ({len(got)} delivered)"}


TOPIC = "bench_cross_process"


def _cross_process(n: int) -> list[dict]:
    import rclpy
    from std_msgs.msg import Int32

    sub = subprocess.Popen([sys.executable, __file__, "--subscriber", str(n)],
                           stdout=subprocess.PIPE, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("bench_cross_pub", context=context, start_parameter_services=False)
        pub = node.create_publisher(Int32, TOPIC, 10)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise RuntimeError("the subscriber process was not discovered within 30 s")
            time.sleep(0.01)
        time.sleep(0.5)
        spent = 0.0
        for i in range(n):
            t0 = time.perf_counter()
            pub.publish(Int32(data=i))
            spent += time.perf_counter() - t0
            time.sleep(0.002)
        out, _ = sub.communicate(timeout=60)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        if sub.poll() is None:
            sub.kill()
    received, cpu_us = out.split()
    return [{"metric": "dds.cross_process.publish_us", "value": spent / n * 1e6, "unit": "us",
             "target": None, "better": "lower",
             "note": "wall time of publish() of an Int32 to one subscriber in another process"},
            {"metric": "dds.cross_process.receive_cpu_us", "value": float(cpu_us), "unit": "us",
             "target": None, "better": "lower",
             "note": f"the subscriber process's CPU time per message ({received} of {n} received; "
                     "its DDS threads included)"}]


def _subscriber(n: int) -> None:
    import rclpy
    from std_msgs.msg import Int32

    from ballbot_common.executor import LeanExecutor

    rclpy.init()
    node = rclpy.create_node("bench_cross_sub", start_parameter_services=False)
    got = [0, 0.0]

    def on_msg(_):
        if got[0] == 0:
            got[1] = time.process_time()      # from the first message on
        got[0] += 1
    node.create_subscription(Int32, TOPIC, on_msg, 10)
    ex = LeanExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + 60
    while got[0] < n and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.1)
    cpu = (time.process_time() - got[1]) / max(got[0] - 1, 1) * 1e6
    print(got[0], cpu, flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    if sys.argv[1:2] == ["--subscriber"]:
        _subscriber(int(sys.argv[2]))
    else:
        for rec in run(quick=True):
            print(rec)
