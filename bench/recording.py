"""Benchmark of recording the full graph (``./ballbot bench recording``).

``./ballbot launch sim lockstep:=true legs_down:=false record:=DIR`` (the Launch class),
balancing in place for 60 simulated seconds (``quick``: 5), then stopped as Ctrl-C
stops it. Every node prints its per-topic publish() counts on shutdown
(ballbot_common.publication_counter); they are compared with the bag's per-topic
counts:

* ``graph.recording_60s.lost_messages``: messages published by our nodes but missing
  from the bag (target 0; the nodes stop gracefully, ballbot_common.node_main, so
  nothing they published, even in the tick the SIGINT came, may be missing);
* ``graph.recording_60s.extra_messages``: in the bag beyond the counts (target 0);
* ``graph.recording_60s.published`` / ``.recorded``: totals, and the wall time.

``/rosout`` and ``/parameter_events`` are not compared: rclpy publishes them itself and
the recorder leaves them out. ``measure()`` is also what tests/test_graph_recording.py
runs (for fewer seconds).
"""
from __future__ import annotations

import tempfile
import threading
import time
from pathlib import Path


def _sim_clock(context):
    """An in-process /clock listener: returns (node, latest simulated s)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    node = rclpy.create_node("recording_bench_clock", context=context,
                             start_parameter_services=False)
    now = [0.0]
    node.create_subscription(Clock, "/clock", lambda m: now.__setitem__(
        0, m.clock.sec + m.clock.nanosec * 1e-9), 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def spin():
        try:
            while context.ok():
                executor.spin_once(timeout_sec=0.05)
        except Exception:
            pass

    threading.Thread(target=spin, daemon=True).start()
    return node, now


def counts_and_bag(launch, counts_dir: Path, bag: Path) -> tuple[dict, dict, dict]:
    """After ``launch`` stopped: ({topic: published by all nodes}, {topic: in the bag},
    {node: {topic: published}}); every node of the launch must have written its counts."""
    from ballbot_bringup import bagio
    from ballbot_common.node_main import read_counts

    published: dict[str, int] = {}
    by_node = read_counts(counts_dir)
    missing = sorted({s.name for s in launch.nodes} - {n.strip("/") for n in by_node})
    if missing:
        raise AssertionError(f"no publication counts from {missing} (in {counts_dir})")
    for topics in by_node.values():
        for topic, n in topics.items():
            published[topic] = published.get(topic, 0) + n
    recorded = {t.name: t.count for t in bagio.bag_info(bag).topics}
    return published, recorded, by_node


def measure(sim_seconds: float, workdir: Path, timeout: float = 600.0) -> dict:
    """Record the lockstep graph for ``sim_seconds``; publisher vs bag counts per topic."""
    import rclpy
    from ballbot_bringup.launcher import Launch

    workdir = Path(workdir)
    bag, logs = workdir / "bag", workdir / "logs"
    context = rclpy.Context()
    rclpy.init(context=context)
    counts_dir = workdir / "counts"
    launch = Launch("sim", {"lockstep": "true", "legs_down": "false", "record": str(bag)},
                    log_dir=logs, echo=None, counts_dir=counts_dir)
    try:
        node, now = _sim_clock(context)
        w0 = time.monotonic()
        launch.start()
        w1 = time.monotonic()
        while now[0] < sim_seconds:
            launch.check_alive()
            if time.monotonic() - w1 > timeout:
                raise TimeoutError(f"simulated time {now[0]:.2f} s after {timeout:.0f} wall s")
            time.sleep(0.05)
        wall = time.monotonic() - w1
        sim = now[0]
    finally:
        codes = launch.stop()
        context.try_shutdown()
    published, recorded, by_node = counts_and_bag(launch, counts_dir, bag)
    lost = {t: n - recorded.get(t, 0) for t, n in published.items() if recorded.get(t, 0) < n}
    extra = {t: recorded.get(t, 0) - n for t, n in published.items()
             if recorded.get(t, 0) > n}
    return {"published": published, "recorded": recorded,
            "lost": lost, "extra": extra, "by_node": by_node, "codes": codes,
            "sim_s": sim, "wall_s": wall, "startup_s": w1 - w0, "bag": str(bag)}


def run(quick: bool = False) -> list[dict]:
    from ballbot_bringup.ros_domain import isolate
    isolate()
    seconds = 5.0 if quick else 60.0
    with tempfile.TemporaryDirectory(prefix="ballbot-recording-") as tmp:
        r = measure(seconds, Path(tmp))
    name = f"graph.recording_{int(seconds)}s"
    total_pub, total_rec = sum(r["published"].values()), sum(r["recorded"].values())
    note = (f"{r['sim_s']:.2f} simulated s in {r['wall_s']:.1f} wall s; "
            f"{len(r['published'])} topics")
    if r["lost"]:
        note += f"; lost per topic {r['lost']}"
    return [
        {"metric": f"{name}.lost_messages", "value": sum(r["lost"].values()), "unit": "msgs",
         "target": 0, "better": "lower", "note": note},
        {"metric": f"{name}.extra_messages", "value": sum(r["extra"].values()), "unit": "msgs",
         "target": 0, "better": "lower",
         "note": "in the bag beyond the publishers' counts"},
        {"metric": f"{name}.published", "value": total_pub, "unit": "msgs", "target": None,
         "better": "higher", "note": "publish() calls of all nodes, all topics"},
        {"metric": f"{name}.recorded", "value": total_rec, "unit": "msgs", "target": None,
         "better": "higher", "note": "messages in the bag"},
        {"metric": f"{name}.wall_s", "value": r["wall_s"], "unit": "s", "target": None,
         "better": "lower", "note": "wall time of the recorded run (after start-up)"},
    ]
