"""Intra-process delivery for nodes composed in one process (rclcpp's intra-process
communication, for rclpy, which has none).

rclpy sends every message through DDS even when publisher and subscriber live in the
same process: it is serialized, handed to the middleware, waited for, taken and
deserialized again, for each subscriber, one executor wait per hop. Composing nodes in
one process first of all removes the process boundaries (on this project's 2-core
target a message to another process costs ~110 us to publish and ~180 us of the
receiver's CPU; ``./ballbot bench executor``, ``dds.cross_process.*``); this module
removes the rest: the message object is handed over, and ``LeanExecutor`` delivers a
control period's chain of hops without waiting in between.

With a :class:`LocalBus` enabled for a context (``enable(context)``; ``node_main.run``
does it for a process hosting several nodes), each node of that context that calls
``publication_counter.count_publications`` (every ballbot node does, first thing in its
``__init__``) is attached (``attach``): its publishers and subscriptions are registered
by topic, and a ``publish(msg)`` goes one of two ways:

* **local**: the topic has subscriptions in this process and none outside it (the
  publisher's matched subscription count is not above the local ones): the message
  object itself is queued for each local subscription (its ``KEEP_LAST`` depth bounds
  its queue; the oldest is dropped, as DDS would), and a guard condition wakes the
  executor, which calls the callbacks (order below). Nothing goes to DDS.
* **DDS**: anyone outside the process subscribes (a recorder, a plot, another process):
  the message goes through DDS as usual and reaches the local subscriptions that way
  too, so every subscription gets each message exactly once whichever way it went.

Rules, as in rclcpp:

* A message delivered locally is the very object the publisher sent: callbacks must
  treat received messages as read-only (ballbot nodes do), and a publisher must not
  modify a message after publishing it.
* Only volatile publishers deliver locally (a transient-local topic's late joiners
  need DDS's history), and only to QoS-compatible subscriptions (a best-effort
  publisher does not reach a reliable subscription, as in DDS) that take plain
  messages (no ``raw``, no message-info callback); the others count as outside the
  process, so the topic goes through DDS.
* Entities created before ``attach`` are adopted at ``attach``; those created with the
  node's methods afterwards are registered as they are created.
* Simulated time is followed once per process: rclpy gives every ``use_sim_time`` node
  its own ``/clock`` subscription, so a ``/clock`` message that must go through DDS
  anyway (someone outside the process follows it too) would be taken once per node.
  The first such node's time source keeps its subscription and drives the clocks of the
  nodes attached after it (``share_time``); their own subscriptions are removed. (A
  node that later sets ``use_sim_time`` itself keeps the shared clock.)

Delivery order: each subscription gets its messages in publication order; across
subscriptions the newest publication is served first (depth first), and one
publication's subscriptions in the order they were created. A control period's chain
thus runs along its critical path: the estimator's state reaches the balance
controller, whose motor command reaches the driver, before the slower controllers
that also take the state run (their outputs are needed a period later). No callback
runs inside another: each returns before the next starts.

Once a subscriber outside the process appears, a topic switches to DDS from its next
message; a message queued locally just before is still delivered, possibly after the
first DDS one (lockstep pairing is by stamp, ``ballbot_control.sync``, so order does
not change results).
"""
from __future__ import annotations

import inspect
import threading
import weakref
from collections import deque

from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.subscription import Subscription

__all__ = ["LocalBus", "enable", "bus_of", "attach"]

_BUSES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_ATTACHED = "_ballbot_intra_process"


class _LocalSub:
    __slots__ = ("sub", "node", "queue", "topic", "msg_type", "reliable", "transient_local")

    def __init__(self, node, sub: Subscription):
        self.node = node
        self.sub = sub
        self.topic = sub.topic_name
        self.msg_type = sub.msg_type
        qos = sub.qos_profile
        depth = qos.depth if qos.history == HistoryPolicy.KEEP_LAST and qos.depth > 0 else None
        self.queue: deque = deque(maxlen=depth)
        self.reliable = qos.reliability == ReliabilityPolicy.RELIABLE
        self.transient_local = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL


class _Deferred:
    __slots__ = ("fn",)

    def __init__(self, fn):
        self.fn = fn


def _takes_plain_messages(sub: Subscription) -> bool:
    return not sub.raw and sub._callback_type is Subscription.CallbackType.MessageOnly


class LocalBus:
    """The local publishers' and subscriptions' registry of one rclpy context."""

    def __init__(self):
        self._lock = threading.Lock()
        self._subs: dict[str, list[_LocalSub]] = {}
        # one _LocalSub slot per queued message; served from the right (newest first)
        self._order: deque = deque()
        self._nodes: list = []                 # attached nodes, in attach order
        self._guard = None
        self._guard_node = None
        self._time_keeper = None
        self.delivered = 0                     # messages handed over locally
        self.sent_by_dds = 0                   # publishes of attached publishers via DDS

    # -- registration --------------------------------------------------------------
    def add_subscription(self, node, sub: Subscription) -> None:
        if not _takes_plain_messages(sub):
            return
        entry = _LocalSub(node, sub)
        with self._lock:
            self._subs.setdefault(entry.topic, []).append(entry)

    def remove_subscription(self, sub: Subscription) -> None:
        with self._lock:
            for topic, entries in list(self._subs.items()):
                kept = [e for e in entries if e.sub is not sub]
                if len(kept) != len(entries):
                    for e in entries:
                        if e.sub is sub:
                            e.queue.clear()
                    self._subs[topic] = kept

    def add_node(self, node) -> None:
        self._nodes.append(node)
        if self._guard is None:
            self._make_guard(node)

    def remove_node(self, node) -> None:
        """Before ``node`` is destroyed: forget its subscriptions (and what is queued for
        them); the wake-up guard moves to another attached node."""
        with self._lock:
            for topic, entries in list(self._subs.items()):
                for e in entries:
                    if e.node is node:
                        e.queue.clear()
                self._subs[topic] = [e for e in entries if e.node is not node]
            self._nodes = [n for n in self._nodes if n is not node]
        if self._guard_node is node:
            node.destroy_guard_condition(self._guard)
            self._guard, self._guard_node = None, None
            if self._nodes:
                self._make_guard(self._nodes[0])

    def share_time(self, node) -> bool:
        """Drive ``node``'s ROS clock from the first attached sim-time node's time
        source and drop ``node``'s own ``/clock`` subscription (module doc)."""
        source = getattr(node, "_time_source", None)    # rclpy private, Humble..Jazzy
        if source is None or not source.ros_time_is_active:
            return False
        if self._time_keeper is None:
            self._time_keeper = source
            return False
        source.detach_node()                 # destroys its /clock subscription
        self._time_keeper.attach_clock(node.get_clock())
        return True

    def _make_guard(self, node) -> None:
        self._guard = node.create_guard_condition(self.drain)
        self._guard_node = node

    def local_subscriptions(self, topic: str, msg_type, reliable_publisher: bool) -> list:
        """The local subscriptions a publisher of ``msg_type`` on ``topic`` reaches."""
        return [e for e in self._subs.get(topic, ())
                if e.msg_type is msg_type and (reliable_publisher or not e.reliable)
                and not e.transient_local]

    # -- delivery ------------------------------------------------------------------
    def wrap_publisher(self, node, pub) -> None:
        """Make ``pub.publish`` deliver locally when nobody outside the process listens."""
        qos = pub.qos_profile
        if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
            return                      # late joiners need DDS's history
        send_dds = pub.publish
        topic, msg_type = pub.topic_name, pub.msg_type
        reliable = qos.reliability == ReliabilityPolicy.RELIABLE

        def publish(msg):
            local = self.local_subscriptions(topic, msg_type, reliable)
            if local and pub.get_subscription_count() <= len(local):
                if not isinstance(msg, msg_type):
                    raise TypeError(f"publish on {topic}: expected {msg_type.__name__}, "
                                    f"got {type(msg).__name__}")
                self._queue(local, msg)
            else:
                self.sent_by_dds += 1
                send_dds(msg)

        pub.publish = publish

    def _queue(self, local: list, msg) -> None:
        with self._lock:
            for e in local:
                if e.queue.maxlen is not None and len(e.queue) == e.queue.maxlen:
                    # KEEP_LAST: the oldest goes; one of the subscription's slots in
                    # _order will find its queue empty and be skipped
                    e.queue.popleft()
                e.queue.append(msg)
            # reversed: served from the right, the first-created subscription goes first
            self._order.extend(reversed(local))
            self.delivered += 1
        guard = self._guard
        if guard is not None:
            guard.trigger()

    def after_deliveries(self, fn) -> None:
        """Call ``fn()`` once the messages queued now (and those their callbacks publish)
        have been delivered: work that must not delay a control period's chain of hops
        (a node's diagnostics) runs in the slack after it."""
        with self._lock:
            self._order.appendleft(_Deferred(fn))     # served from the right: last
        guard = self._guard
        if guard is not None:
            guard.trigger()

    def pending(self) -> bool:
        """Whether messages wait for delivery."""
        return bool(self._order)

    def drain(self) -> None:
        """Deliver as many messages as were queued when it started (module doc: newest
        publication first, each subscription in order), those the callbacks publish
        meanwhile included, so a lockstep loop of composed nodes still returns to the
        executor. The guard condition's callback;
        ``LeanExecutor`` also calls it right after a batch of callbacks, a few rounds
        before it waits again (``executor.INLINE_DRAIN_ROUNDS``)."""
        with self._lock:
            batch = len(self._order)
        try:
            for _ in range(batch):
                with self._lock:
                    if not self._order:
                        break
                    e = self._order.pop()
                    if type(e) is _Deferred:
                        msg = None
                    elif not e.queue:
                        continue        # dropped by KEEP_LAST, or the subscription is gone
                    else:
                        msg = e.queue.popleft()     # the subscription's oldest: its order holds
                if msg is None:
                    e.fn()
                    continue
                result = e.sub.callback(msg)
                if inspect.iscoroutine(result):
                    e.node.executor.create_task(result)
        finally:
            with self._lock:
                more = bool(self._order)
            if more and self._guard is not None:
                self._guard.trigger()


def enable(context) -> LocalBus:
    """The context's bus (made on first use): nodes attached afterwards deliver locally."""
    bus = _BUSES.get(context)
    if bus is None:
        bus = _BUSES[context] = LocalBus()
    return bus


def bus_of(context) -> LocalBus | None:
    return _BUSES.get(context)


def attach(node) -> bool:
    """Register ``node``'s publishers and subscriptions, present and future, with its
    context's bus; False (nothing done) when no bus is enabled for that context."""
    bus = bus_of(node.context)
    if bus is None or getattr(node, _ATTACHED, False):
        return False
    setattr(node, _ATTACHED, True)
    bus.add_node(node)
    bus.share_time(node)
    for sub in list(node.subscriptions):
        bus.add_subscription(node, sub)
    for pub in list(node.publishers):
        if pub.topic_name not in ("/rosout", "/parameter_events"):
            bus.wrap_publisher(node, pub)
    create_pub, create_sub = node.create_publisher, node.create_subscription
    destroy_sub, destroy_node = node.destroy_subscription, node.destroy_node

    def create_publisher(*args, **kwargs):
        pub = create_pub(*args, **kwargs)
        bus.wrap_publisher(node, pub)
        return pub

    def create_subscription(*args, **kwargs):
        sub = create_sub(*args, **kwargs)
        bus.add_subscription(node, sub)
        return sub

    def destroy_subscription(sub):
        bus.remove_subscription(sub)
        return destroy_sub(sub)

    def destroy():
        bus.remove_node(node)
        return destroy_node()

    node.create_publisher = create_publisher
    node.create_subscription = create_subscription
    node.destroy_subscription = destroy_subscription
    node.destroy_node = destroy
    return True
