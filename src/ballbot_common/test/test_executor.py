"""LeanExecutor (ballbot_common.executor) against what the stock executor does.

Every kind of entity our nodes use is driven through a LeanExecutor in this process:
subscriptions (interleaved per wait, with message info), ROS and steady timers,
services and clients, guard conditions, coroutine callbacks (handed to rclpy's task
machinery), QoS event handlers (polled), an action server (the stock path), and a
stop request from another thread. The domain id is the test run's own (the harness).
"""
import threading
import time

import pytest
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32
from std_srvs.srv import Trigger

from ballbot_common.executor import EVENT_POLL_PERIOD, LeanExecutor, StockExecutor, make_executor


@pytest.fixture
def ctx():
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []

    def node(name):
        n = rclpy.create_node(name, context=context, start_parameter_services=False)
        nodes.append(n)
        return n
    yield context, node
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=context)


def spin_until(ex, cond, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not reached"
        ex.spin_once(timeout_sec=0.05)


def test_make_executor_selects_by_environment(monkeypatch, ctx):
    context, _ = ctx
    monkeypatch.delenv("BALLBOT_EXECUTOR", raising=False)
    assert type(make_executor(context)) is LeanExecutor
    monkeypatch.setenv("BALLBOT_EXECUTOR", "stock")
    assert type(make_executor(context)) is StockExecutor
    monkeypatch.setenv("BALLBOT_EXECUTOR", "fast")
    with pytest.raises(ValueError, match="BALLBOT_EXECUTOR"):
        make_executor(context)


def test_subscriptions_are_interleaved_in_arrival_order(ctx):
    """Two topics with queued messages: one message per topic per wait (as the stock
    executor), so a burst on one topic does not overtake the other."""
    context, node = ctx
    pub_node, sub_node = node("pub"), node("sub")
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    pa = pub_node.create_publisher(Int32, "a", qos)
    pb = pub_node.create_publisher(Int32, "b", qos)
    got = []
    sub_node.create_subscription(Int32, "a", lambda m: got.append(("a", m.data)), qos)
    infos = []
    sub_node.create_subscription(Int32, "b", lambda m, info: (got.append(("b", m.data)),
                                                              infos.append(info)), qos)
    ex = LeanExecutor(context=context)
    ex.add_node(sub_node)
    spin_until(ex, lambda: pa.get_subscription_count() and pb.get_subscription_count())
    for i in range(5):
        pa.publish(Int32(data=i))
        pb.publish(Int32(data=i))
    time.sleep(0.3)             # everything queued before the first wait
    spin_until(ex, lambda: len(got) == 10)
    assert [d for t, d in got if t == "a"] == list(range(5))
    assert [d for t, d in got if t == "b"] == list(range(5))
    # interleaved: never two of one topic while the other has some queued
    assert got[:4] in ([("a", 0), ("b", 0), ("a", 1), ("b", 1)],
                       [("b", 0), ("a", 0), ("b", 1), ("a", 1)])
    assert len(infos) == 5 and all("source_timestamp" in i for i in infos)


def test_timers_services_clients_and_guards(ctx):
    context, node = ctx
    n = node("server")
    ticks, guard_calls = [], []
    n.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    n.create_timer(0.01, lambda: ticks.append("steady"), clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_trigger(req, resp):
        resp.success, resp.message = True, "served"
        return resp
    n.create_service(Trigger, "trigger", on_trigger)
    gc = n.create_guard_condition(lambda: guard_calls.append(1))
    cli = n.create_client(Trigger, "trigger")
    ex = LeanExecutor(context=context)
    ex.add_node(n)
    spin_until(ex, lambda: len(ticks) >= 10)
    assert "steady" in ticks
    assert cli.wait_for_service(timeout_sec=5.0)
    future = cli.call_async(Trigger.Request())
    ex.spin_until_future_complete(future, timeout_sec=5.0)
    assert future.done() and future.result().message == "served"
    gc.trigger()
    spin_until(ex, lambda: guard_calls == [1])


@pytest.mark.parametrize("cls", [LeanExecutor, StockExecutor])
def test_coroutine_callbacks_continue_as_tasks(ctx, cls):
    """An async service callback that awaits another service's future (needs rclpy's
    task machinery) still answers."""
    context, node = ctx
    n = node("chain")

    def inner(req, resp):
        resp.success, resp.message = True, "inner"
        return resp
    group = ReentrantCallbackGroup()
    n.create_service(Trigger, "inner", inner, callback_group=group)
    # the awaiting callback holds the default (mutually exclusive) group: the inner
    # service and the client's response must come through another group
    inner_cli = n.create_client(Trigger, "inner", callback_group=group)

    async def outer(req, resp):
        result = await inner_cli.call_async(Trigger.Request())
        resp.success, resp.message = True, "outer+" + result.message
        return resp
    n.create_service(Trigger, "outer", outer)
    caller = node("caller")
    cli = caller.create_client(Trigger, "outer")
    ex = cls(context=context)
    ex.add_node(n)
    ex.add_node(caller)
    spin_until(ex, lambda: cli.service_is_ready() and inner_cli.service_is_ready())
    future = cli.call_async(Trigger.Request())
    ex.spin_until_future_complete(future, timeout_sec=5.0)
    assert future.done() and future.result().message == "outer+inner"


def test_qos_events_are_delivered(ctx):
    """An incompatible QoS offer (best-effort publisher, reliable subscription) reaches
    the subscription's event callback within a few event-poll periods."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    context, node = ctx
    seen = []
    sub_node = node("qos_sub")
    sub_node.create_subscription(
        Int32, "qos_topic", lambda m: None, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
        event_callbacks=SubscriptionEventCallbacks(incompatible_qos=seen.append))
    pub_node = node("qos_pub")
    pub_node.create_publisher(Int32, "qos_topic",
                              QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    ex = LeanExecutor(context=context)
    ex.add_node(sub_node)
    spin_until(ex, lambda: seen, timeout=5.0 + 10 * EVENT_POLL_PERIOD)
    assert seen[0].total_count >= 1


def test_action_server_uses_the_stock_path(ctx):
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient, ActionServer
    from ballbot_msgs.action import NavigateToPose

    context, node = ctx
    n = node("actions")

    def execute(goal_handle):
        goal_handle.succeed()
        return NavigateToPose.Result()
    ActionServer(n, NavigateToPose, "nav", execute)
    client = ActionClient(n, NavigateToPose, "nav")
    ex = LeanExecutor(context=context)
    ex.add_node(n)
    spin_until(ex, client.server_is_ready)
    send = client.send_goal_async(NavigateToPose.Goal())
    ex.spin_until_future_complete(send, timeout_sec=5.0)
    handle = send.result()
    assert handle.accepted
    result = handle.get_result_async()
    ex.spin_until_future_complete(result, timeout_sec=5.0)
    assert result.result().status == GoalStatus.STATUS_SUCCEEDED


@pytest.mark.parametrize("cls", [LeanExecutor, StockExecutor])
def test_request_stop_from_another_thread_ends_spin(ctx, cls):
    context, node = ctx
    n = node("stopper")
    n.create_subscription(Int32, "nothing", lambda m: None, 1)
    ex = cls(context=context)
    ex.add_node(n)
    threading.Timer(0.2, ex.request_stop).start()
    t0 = time.monotonic()
    ex.spin()                   # would block forever without the stop
    assert time.monotonic() - t0 < 3.0 and rclpy.ok(context=context)


def test_entities_created_and_destroyed_while_spinning_are_seen(ctx):
    """The lean executor gathers its entities again after a change (rclpy wakes it on
    every create/destroy): a subscription made by a callback receives, a destroyed one
    is gone, a timer destroyed by its own callback fires no more."""
    context, node = ctx
    n = node("changing")
    pub = n.create_publisher(Int32, "late", 10)
    got, fired = [], []
    subs = []

    def make_sub():
        fired.append(1)
        if not subs:
            subs.append(n.create_subscription(Int32, "late", lambda m: got.append(m.data), 10))
        n.destroy_timer(timer)
    timer = n.create_timer(0.05, make_sub)
    ex = LeanExecutor(context=context)
    ex.add_node(n)
    spin_until(ex, lambda: subs and pub.get_subscription_count() == 1)
    pub.publish(Int32(data=7))
    spin_until(ex, lambda: got == [7])
    for _ in range(10):
        ex.spin_once(timeout_sec=0.02)
    assert fired == [1]
    n.destroy_subscription(subs[0])
    pub.publish(Int32(data=8))
    for _ in range(10):
        ex.spin_once(timeout_sec=0.02)
    assert got == [7]
