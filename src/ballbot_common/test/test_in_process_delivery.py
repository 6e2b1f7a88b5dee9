"""In-process delivery between the nodes of one process (ballbot_common.node).

Two BallbotNodes share one rclpy context (one process's composed nodes); an outsider
in another context listens and, in the second test, publishes on the same topic. Every
subscription must get every message exactly once: the local ones in-process (at once,
inside ``publish``), the outsider's through DDS; a DDS copy of a local message is not
delivered again.

Each test has a topic of its own and destroys its nodes at teardown, also when it
fails (pytest keeps a failed test's frames, and with them its nodes): a previous
test's endpoints, still in the DDS graph for a moment after it ends, must not count
as subscribers here, nor appear on the topics a later test records.
"""
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64

from ballbot_common import node as bnode
from ballbot_common.node import BallbotNode



@pytest.fixture
def contexts():
    """``make()`` gives a fresh rclpy context; ``make.nodes`` are destroyed at teardown."""
    made, nodes = [], []

    def make():
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        made.append(ctx)
        return ctx

    make.nodes = nodes
    yield make
    for node in nodes:
        node.destroy_node()
    for ctx in made:
        ctx.try_shutdown()


def _spin(executors, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for ex in executors:
            ex.spin_once(timeout_sec=0.01)


def _graph(contexts, topic: str):
    inside, outside = contexts(), contexts()
    talker = BallbotNode("probe_talker", context=inside)
    listener = BallbotNode("probe_listener", context=inside)
    stranger = rclpy.create_node("probe_stranger", context=outside)
    contexts.nodes.extend([talker, listener, stranger])
    got, heard = [], []
    listener.create_subscription(Float64, topic, lambda m: got.append(m.data), 100)
    stranger.create_subscription(Float64, topic, lambda m: heard.append(m.data), 100)
    pub = talker.create_publisher(Float64, topic, 100)
    ex_in, ex_out = SingleThreadedExecutor(context=inside), SingleThreadedExecutor(context=outside)
    ex_in.add_node(talker)
    ex_in.add_node(listener)
    ex_out.add_node(stranger)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        _spin((ex_in, ex_out), 0.05)
    assert pub.get_subscription_count() == 2
    return pub, stranger, (ex_in, ex_out), got, heard


def test_local_messages_arrive_once_in_process_and_reach_an_outside_listener(contexts):
    pub, _, executors, got, heard = _graph(contexts, "in_process_probe_local")
    for i in range(20):
        pub.publish(Float64(data=float(i)))
        assert got[-1] == float(i)              # delivered inside publish
    _spin(executors, 1.0)
    assert got == [float(i) for i in range(20)]          # the DDS copies were dropped
    assert sorted(heard) == [float(i) for i in range(20)]


def test_an_outside_publisher_reaches_local_subscriptions_without_duplicates(contexts):
    topic = "in_process_probe_foreign"
    pub, stranger, executors, got, heard = _graph(contexts, topic)
    foreign = stranger.create_publisher(Float64, topic, 100)
    _spin(executors, 2 * bnode.FOREIGN_CHECK_PERIOD + 1.0)   # matched, and noticed
    for i in range(20):
        pub.publish(Float64(data=float(i)))
        assert got[-1] == float(i)              # still in-process, at once
        foreign.publish(Float64(data=1000.0 + i))
        _spin(executors, 0.02)
    _spin(executors, 1.0)
    local = [x for x in got if x < 1000.0]
    outsider = [x for x in got if x >= 1000.0]
    assert local == [float(i) for i in range(20)]
    assert sorted(outsider) == [1000.0 + i for i in range(20)]
