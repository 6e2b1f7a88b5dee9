"""Benchmark of the executors (``./ballbot bench executor``): the per-wait cost of
rclpy's stock ``SingleThreadedExecutor`` against ``ballbot_common.executor.LeanExecutor``.

A node like a controller (three subscriptions, two publishers, a steady timer, no
parameter services) is spun with ``spin_once(timeout_sec=0)`` and nothing to do: the
time per call is the executor's own bookkeeping (gathering entities, building and
filling the wait set, the rmw wait), which every message of a node pays once. Then one
message per call is published to the node's own subscription and taken, so the figure
includes a take and a callback. Both in one process, on this machine's cores.
"""
from __future__ import annotations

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
    return out


if __name__ == "__main__":
    for rec in run(quick=True):
        print(rec)
