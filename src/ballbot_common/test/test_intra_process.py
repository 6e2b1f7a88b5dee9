"""Intra-process delivery (ballbot_common.intra_process) between nodes of one context.

A second rclpy Context in this process has its own DDS participant, so it stands for
"another process": a subscription there must switch a topic to DDS. Whether a message
went locally is seen from object identity (a local delivery hands over the published
object itself; DDS hands over a deserialized copy) and from the bus's counters.
"""
import time

import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32, String

from ballbot_common import intra_process
from ballbot_common.executor import LeanExecutor, StockExecutor
from ballbot_common.publication_counter import count_publications, publication_counts


@pytest.fixture
def world():
    contexts = []

    def context(bus: bool):
        c = rclpy.Context()
        rclpy.init(context=c)
        if bus:
            intra_process.enable(c)
        contexts.append((c, []))
        return c

    def node(c, name):
        n = rclpy.create_node(name, context=c, start_parameter_services=False)
        for ctx, nodes in contexts:
            if ctx is c:
                nodes.append(n)
        return n
    yield context, node
    for c, nodes in contexts:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=c)


def spin_until(ex, cond, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not reached"
        ex.spin_once(timeout_sec=0.05)


def spin_for(ex, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)


def composed(world, *names):
    """A context with a bus and its nodes ``names``, attached: (context, nodes)."""
    context, node = world
    c = context(bus=True)
    nodes = [node(c, n) for n in names]
    for n in nodes:
        intra_process.attach(n)
    return c, nodes


def executor(c, nodes, cls=LeanExecutor):
    ex = cls(context=c)
    for n in nodes:
        ex.add_node(n)
    return ex


@pytest.mark.parametrize("executor_cls", [LeanExecutor, StockExecutor])
def test_messages_between_composed_nodes_skip_dds(world, executor_cls):
    context, node = world
    c = context(bus=True)
    a, b = node(c, "a"), node(c, "b")
    count_publications(a)            # the per-node hook every ballbot node calls
    count_publications(b)
    got = []
    b.create_subscription(Int32, "t", got.append, 10)
    pub = a.create_publisher(Int32, "t", 10)
    ex = executor(c, (a, b), executor_cls)
    sent = [Int32(data=i) for i in range(5)]
    for m in sent:
        pub.publish(m)
    spin_until(ex, lambda: len(got) == 5)
    assert all(g is s for g, s in zip(got, sent)), "not the published objects: went by DDS"
    bus = intra_process.bus_of(c)
    assert (bus.delivered, bus.sent_by_dds) == (5, 0)
    assert publication_counts(a)["/t"] == 5     # counted whichever way it went
    spin_for(ex, 0.2)
    assert len(got) == 5, "delivered twice"


def test_a_subscriber_outside_the_process_switches_the_topic_to_dds(world):
    context, node = world
    c, (a, b) = composed(world, "a", "b")
    other = context(bus=False)
    outside = node(other, "recorder")
    got, seen_outside = [], []
    b.create_subscription(Int32, "t", got.append, 10)
    outside.create_subscription(Int32, "t", seen_outside.append, 10)
    pub = a.create_publisher(Int32, "t", 10)
    ex, ex_out = executor(c, (a, b)), executor(other, (outside,))
    deadline = time.monotonic() + 10
    while pub.get_subscription_count() < 2:
        assert time.monotonic() < deadline, "the outside subscription was not discovered"
        time.sleep(0.02)
    sent = [Int32(data=i) for i in range(3)]
    for m in sent:
        pub.publish(m)
    for _ in range(200):
        ex.spin_once(timeout_sec=0.02)
        ex_out.spin_once(timeout_sec=0.0)
        if len(got) == 3 and len(seen_outside) == 3:
            break
    assert [m.data for m in got] == [0, 1, 2]
    assert [m.data for m in seen_outside] == [0, 1, 2]
    assert not any(g is s for g, s in zip(got, sent)), "a local copy as well as the DDS one"
    assert intra_process.bus_of(c).sent_by_dds == 3


def test_keep_last_depth_bounds_a_local_queue(world):
    c, (a, b) = composed(world, "a", "b")
    got = []
    b.create_subscription(Int32, "t", lambda m: got.append(m.data), 3)
    pub = a.create_publisher(Int32, "t", 10)
    for i in range(10):
        pub.publish(Int32(data=i))
    ex = executor(c, (a, b))
    spin_for(ex, 0.3)
    assert got == [7, 8, 9]


def test_latched_and_incompatible_topics_stay_on_dds(world):
    c, (a, b) = composed(world, "a", "b")
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub_mode = a.create_publisher(String, "mode", latched)
    pub_mode.publish(String(data="rest"))             # before the subscription exists
    modes, reliable_got = [], []
    b.create_subscription(String, "mode", lambda m: modes.append(m.data), latched)
    b.create_subscription(Int32, "be", reliable_got.append, 10)     # reliable
    pub_be = a.create_publisher(Int32, "be", best_effort)
    ex = executor(c, (a, b))
    pub_be.publish(Int32(data=1))
    spin_until(ex, lambda: modes == ["rest"])        # the late joiner got the latched one
    spin_for(ex, 0.2)
    assert reliable_got == [], "a best-effort publisher reached a reliable subscription"
    assert intra_process.bus_of(c).delivered == 0


def test_a_callback_error_does_not_lose_the_queued_messages(world):
    c, (a, b) = composed(world, "a", "b")
    got = []

    def callback(m):
        got.append(m.data)
        if m.data == 1:
            raise RuntimeError("boom")
    b.create_subscription(Int32, "t", callback, 10)
    pub = a.create_publisher(Int32, "t", 10)
    for i in range(4):
        pub.publish(Int32(data=i))
    ex = executor(c, (a, b))
    with pytest.raises(RuntimeError, match="boom"):
        spin_for(ex, 0.5)
    spin_until(ex, lambda: got == [0, 1, 2, 3])


def test_destroyed_subscriptions_and_nodes_get_nothing_more(world):
    c, (a, b, d) = composed(world, "a", "b", "d")
    got_b, got_d = [], []
    sub_b = b.create_subscription(Int32, "t", got_b.append, 10)
    d.create_subscription(Int32, "t", got_d.append, 10)
    pub = a.create_publisher(Int32, "t", 10)
    ex = executor(c, (a, b, d))
    pub.publish(Int32(data=0))
    b.destroy_subscription(sub_b)           # queued for b: dropped with it
    spin_until(ex, lambda: len(got_d) == 1)
    assert got_b == []
    ex.remove_node(a)
    a.destroy_node()                        # held the wake-up guard: it moves on
    pub2 = b.create_publisher(Int32, "t", 10)
    pub2.publish(Int32(data=1))
    spin_until(ex, lambda: len(got_d) == 2)
    assert [m.data for m in got_d] == [0, 1]


def test_without_a_bus_nothing_changes(world):
    context, node = world
    c = context(bus=False)
    a = node(c, "a")
    assert intra_process.attach(a) is False
    pub = a.create_publisher(Int32, "t", 10)
    assert "publish" not in vars(pub)        # rclpy's own method, not wrapped


def test_a_chain_of_hops_runs_depth_first_and_each_topic_in_order(world):
    """state -> (fast, slow); fast publishes cmd -> driver. The driver gets cmd before
    slow runs (the critical path first), and every subscription sees its own messages in
    publication order."""
    c, (est, fast, slow, driver) = composed(world, "est", "fast", "slow", "driver")
    log = []
    pub_state = est.create_publisher(Int32, "state", 10)
    pub_cmd = fast.create_publisher(Int32, "cmd", 10)

    def on_fast(m):
        log.append(("fast", m.data))
        pub_cmd.publish(Int32(data=m.data))
    fast.create_subscription(Int32, "state", on_fast, 10)
    slow.create_subscription(Int32, "state", lambda m: log.append(("slow", m.data)), 10)
    driver.create_subscription(Int32, "cmd", lambda m: log.append(("driver", m.data)), 10)
    ex = executor(c, (est, fast, slow, driver))
    pub_state.publish(Int32(data=1))
    spin_until(ex, lambda: len(log) == 3)
    assert log == [("fast", 1), ("driver", 1), ("slow", 1)]
    log.clear()
    pub_state.publish(Int32(data=2))
    pub_state.publish(Int32(data=3))
    spin_until(ex, lambda: len(log) == 6)
    for who in ("fast", "slow", "driver"):
        assert [d for w, d in log if w == who] == [2, 3], f"{who} out of order: {log}"


def test_deferred_work_runs_after_the_chain_it_was_scheduled_in(world):
    c, (a, b) = composed(world, "a", "b")
    log = []
    bus = intra_process.bus_of(c)
    pub_b = b.create_publisher(Int32, "out", 10)

    def on_in(m):
        log.append(("in", m.data))
        bus.after_deliveries(lambda: log.append(("deferred", m.data)))
        pub_b.publish(Int32(data=m.data))
    b.create_subscription(Int32, "in", on_in, 10)
    a.create_subscription(Int32, "out", lambda m: log.append(("out", m.data)), 10)
    pub = a.create_publisher(Int32, "in", 10)
    ex = executor(c, (a, b))
    pub.publish(Int32(data=1))
    spin_until(ex, lambda: len(log) == 3)
    assert log == [("in", 1), ("out", 1), ("deferred", 1)]
