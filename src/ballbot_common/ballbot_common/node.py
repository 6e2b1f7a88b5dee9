"""``BallbotNode``: the base class of every ballbot node (rclpy).

What it adds to ``rclpy.node.Node``:

* ``declare_config(package, descriptions, validators, dynamic)``: every parameter of
  the node's ``config/<node>.yaml`` declared with its description, read-only unless
  named in ``dynamic``, numeric ranges declared (``node_params``).
* Publishers that count what they publish (``publication_counts``; the recording tests
  compare them with a bag) and, while a recording runs (``BALLBOT_WAIT_FOR_SUBSCRIBER``
  names the recorder node), whose first publish waits until the recorder subscribes:
  DDS drops what is published before a subscription has matched.
* In-process delivery between the nodes of one process (below).
* Input checks: every message a subscription takes from DDS and every service request
  passes ``ballbot_common.input_check`` (NaN, inf, absurd values, negative stamps and
  durations, stamps from the future, wrong frames, unknown modes, oversized arrays);
  a message that fails is dropped, a request answered ``success=False`` with the
  reason, and both logged naming the topic and the field (``input_rejections``
  counts them per topic, for the node's diagnostics). Messages handed over in-process
  by the nodes of one process come from the stack itself and are not checked again.

In-process delivery. rclpy (unlike rclcpp) sends every message through DDS even between
nodes of one process: serialized, handed to the middleware, taken and deserialized
again, one executor wake-up per hop. Nodes composed in one process (the real-time
layout: hw_sim and the controllers) instead hand each other the message object: a
``publish`` calls the callbacks of the process's subscriptions to that topic at once, in
the order they were created, before it returns. So when hw_sim publishes a tick's
sensors, the estimator, the controllers and their commands back to hw_sim all run inside
that publish, in data-flow order; the period's chain needs no scheduling, is the same on
any machine, and computes what ``ballbot_control.stack.ControlStack`` computes. The
message also goes through DDS when someone outside the process listens (a recorder,
``ros2 topic echo``, another process), and always on a transient-local topic (late
joiners need DDS's history); the process's own subscriptions then ignore that DDS copy.
A topic that also has a publisher outside the process (a user's ``ros2 topic pub``)
still hands the process's own messages over in-process, at the same latency: its
subscriptions then take from DDS what no recent in-process message equals (the
outsider's), so every subscription gets each message exactly once. Rules, as in rclcpp:
callbacks treat received messages as read-only, and a publisher does not modify a
message after publishing it. QoS: a best-effort publisher does not reach a reliable
subscription, a volatile one not a transient-local one (as in DDS). Subscriptions with
``raw`` or message-info callbacks take DDS messages only.
"""
from __future__ import annotations

import collections
import copy
import inspect
import math
import os
import re
import threading
import time
import weakref
from typing import Any, Callable

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from . import input_check
from .node_params import declare_from_config

__all__ = ["BallbotNode", "publication_counts", "LocalTopics", "WAIT_ENV"]

WAIT_ENV = "BALLBOT_WAIT_FOR_SUBSCRIBER"
WAIT_TIMEOUT = 20.0                  # s the first publish waits for the recorder
#: history a reliable publisher keeps while recording: the recorder is another
#: (Python) process, and a DDS writer drops what falls out of its history before
#: every reader has acknowledged it; 1000 is 5 s of a 200 Hz topic
RECORDING_DEPTH = 1000
FOREIGN_CHECK_PERIOD = 0.5           # s between graph queries for outside publishers
#: in-process messages per topic that a DDS copy is compared with while the topic has
#: a publisher outside the process: 1.3 s of a 200 Hz topic, beyond any DDS delay
RECENT_LOCAL = 256
REJECTION_LOG_PERIOD = 5.0           # s between log lines of one kind of rejected input
_NUMBER = re.compile(r"\d+(\.\d+)?(e[+-]?\d+)?")  # a reason without its numbers: its kind
_REGISTRIES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/") if part)


class _LocalSub:
    __slots__ = ("callback", "msg_type", "reliable", "transient_local")

    def __init__(self, callback, msg_type, qos):
        self.callback = callback
        self.msg_type = msg_type
        self.reliable = qos.reliability == ReliabilityPolicy.RELIABLE
        self.transient_local = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL


class LocalTopics:
    """The publishers and subscriptions of one rclpy context's nodes, by topic."""

    def __init__(self):
        self.lock = threading.Lock()
        self.subs: dict[str, list[_LocalSub]] = {}
        self.publishers: dict[str, int] = {}
        self._foreign: dict[str, tuple[float, bool]] = {}
        self._recent: dict[str, collections.deque] = {}
        self.delivered = 0                   # messages handed over in-process

    @classmethod
    def of(cls, context) -> "LocalTopics":
        topics = _REGISTRIES.get(context)
        if topics is None:
            topics = _REGISTRIES[context] = cls()
        return topics

    def add_subscription(self, topic: str, entry: _LocalSub) -> None:
        with self.lock:
            self.subs.setdefault(topic, []).append(entry)

    def remove_subscription(self, topic: str, callback) -> None:
        with self.lock:
            self.subs[topic] = [e for e in self.subs.get(topic, []) if e.callback is not callback]

    def add_publisher(self, topic: str, delta: int = 1) -> None:
        with self.lock:
            self.publishers[topic] = self.publishers.get(topic, 0) + delta

    def receivers(self, topic: str, msg_type, reliable: bool, latched: bool) -> list:
        return [e for e in self.subs.get(topic, ()) if e.msg_type is msg_type
                and (reliable or not e.reliable) and (latched or not e.transient_local)]

    def foreign_publishers(self, node, topic: str) -> bool:
        """Whether ``topic`` has a publisher outside this process (a cached graph query)."""
        now = time.monotonic()
        checked = self._foreign.get(topic)
        if checked is None or now - checked[0] > FOREIGN_CHECK_PERIOD:
            foreign = node.count_publishers(topic) > self.publishers.get(topic, 0)
            checked = self._foreign[topic] = (now, foreign)
        return checked[1]

    def handed_over(self, topic: str, msg) -> None:
        """Remember ``msg``, just delivered in-process, to recognize its DDS copy."""
        recent = self._recent.get(topic)
        if recent is None:
            recent = self._recent[topic] = collections.deque(maxlen=RECENT_LOCAL)
        recent.append(msg)

    def is_local_copy(self, node, topic: str, msg) -> bool:
        """Whether ``msg``, taken from DDS on ``topic``, is one this process's
        subscriptions already got in-process: every one is while the topic's publishers
        are all here; with one outside, those equal to a recent in-process message."""
        if self.publishers.get(topic, 0) == 0:
            return False
        if not self.foreign_publishers(node, topic):
            return True
        # one copy under the GIL: publishers in other threads may append meanwhile
        recent = tuple(self._recent.get(topic, ()))
        return any(msg == m for m in reversed(recent))


def _recording_profile(profile):
    """A reliable volatile ``profile`` with a history deep enough for a recorder
    (``RECORDING_DEPTH``; depth is not part of QoS matching). Best effort, KEEP_ALL
    and latched profiles are left as they are: a latched topic's depth is what a late
    subscriber gets."""
    if (not isinstance(profile, QoSProfile) or profile.reliability != ReliabilityPolicy.RELIABLE
            or profile.durability != DurabilityPolicy.VOLATILE
            or profile.history != HistoryPolicy.KEEP_LAST or profile.depth >= RECORDING_DEPTH):
        return profile
    deeper = copy.copy(profile)
    deeper.depth = RECORDING_DEPTH
    return deeper


class _Publisher:
    """An rclpy publisher that counts, waits for a recorder, and delivers in-process."""

    def __init__(self, node: "BallbotNode", pub):
        self._pub = pub
        self._node = node
        self.topic = pub.topic_name
        self.msg_type = pub.msg_type
        qos = pub.qos_profile
        self.reliable = qos.reliability == ReliabilityPolicy.RELIABLE
        self.latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        self.count = 0
        recorder = os.environ.get(WAIT_ENV, "")
        self._wait_for = recorder if recorder and not _hidden(self.topic) else ""

    def __getattr__(self, name):             # the rclpy Publisher's other methods
        return getattr(self._pub, name)

    @property
    def handle(self):
        return self._pub

    def has_audience(self) -> bool:
        """Whether a publish can reach anyone (a per-tick message nobody takes is
        skipped by the node): a subscriber anywhere, or a recording under way."""
        return (bool(self._wait_for) or self._pub.get_subscription_count() > 0
                or bool(self._node.local_topics.subs.get(self.topic)))

    def publish(self, msg) -> None:
        if self._wait_for:
            wait_for_subscriber(self._node, self.topic, self._wait_for)
            self._wait_for = ""
        topics = self._node.local_topics
        local = topics.receivers(self.topic, self.msg_type, self.reliable, self.latched)
        if not local or self.latched or self._pub.get_subscription_count() > len(local):
            self._pub.publish(msg)            # someone outside the process (or history)
        self.count += 1
        if local:
            topics.delivered += 1
            topics.handed_over(self.topic, msg)
            for entry in local:
                entry.callback(msg)


def wait_for_subscriber(node, topic: str, subscriber: str, timeout: float = WAIT_TIMEOUT) -> bool:
    """Until node ``subscriber`` subscribes ``topic`` (then our writer has matched it);
    False after ``timeout`` s (a warning), or at once once a stop was requested."""
    deadline = time.monotonic() + timeout
    while True:
        if any(info.node_name == subscriber for info in node.get_subscriptions_info_by_topic(topic)):
            return True
        if getattr(getattr(node, "executor", None), "stop_requested", False):
            return False
        if time.monotonic() > deadline:
            node.get_logger().warning(f"no subscription of {subscriber} on {topic} after "
                                      f"{timeout:g} s; publishing anyway")
            return False
        time.sleep(0.01)


class BallbotNode(Node):
    """rclpy Node with YAML parameters, counted publishers and in-process delivery."""

    def __init__(self, node_name: str, **kwargs):
        self._ballbot_ready = False          # rclpy's own entities (made in __init__) stay plain
        super().__init__(node_name, **kwargs)
        self.local_topics = LocalTopics.of(self.context)
        self.counted: list[_Publisher] = []
        #: topic or service -> [rejected messages, the latest reason]
        self.input_rejections: dict[str, list] = {}
        self._rejection_logged: dict[tuple, float] = {}
        self._ballbot_ready = True

    # -- input checks ----------------------------------------------------------------
    def input_problem(self, name: str, msg, table=None) -> str | None:
        """The input check of ``msg`` on topic or service ``name`` (None: accepted);
        a problem is counted and logged (the first of each kind at once, then at most
        every REJECTION_LOG_PERIOD s)."""
        table = input_check.TOPICS if table is None else table
        problem = input_check.check(msg, input_check.rules_for(name, table),
                                    self.get_clock().now().nanoseconds)
        if problem is None:
            return None
        entry = self.input_rejections.setdefault(name, [0, ""])
        entry[0] += 1
        entry[1] = problem
        field_path, _, reason = problem.partition(": ")
        key = (name, field_path, _NUMBER.sub("", reason))
        now = time.monotonic()
        if now - self._rejection_logged.get(key, -math.inf) >= REJECTION_LOG_PERIOD:
            self._rejection_logged[key] = now
            self.get_logger().warning(f"{name}: rejected ({entry[0]} so far): {problem}")
        return problem

    def rejection_summary(self) -> str:
        """One line of the rejected inputs per topic, for diagnostics ('' when none)."""
        return "; ".join(f"{name}: {n} rejected, last {last}"
                         for name, (n, last) in sorted(self.input_rejections.items()))

    # -- parameters ------------------------------------------------------------------
    def declare_config(self, package: str, descriptions: dict[str, str],
                       validators: dict | None = None,
                       dynamic: dict[str, Callable[[Any], None]] | None = None) -> dict:
        """Declare ``config/<node>.yaml``'s parameters (``node_params``); their values."""
        return declare_from_config(self, package, descriptions, validators, dynamic=dynamic)

    # -- publishers and subscriptions -----------------------------------------------
    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        if os.environ.get(WAIT_ENV):
            qos_profile = _recording_profile(qos_profile)
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        if not self._ballbot_ready:
            return pub
        wrapped = _Publisher(self, pub)
        self.counted.append(wrapped)
        self.local_topics.add_publisher(wrapped.topic)
        return wrapped

    def destroy_publisher(self, publisher) -> bool:
        if isinstance(publisher, _Publisher):
            self.local_topics.add_publisher(publisher.topic, -1)
            self.counted = [p for p in self.counted if p is not publisher]
            publisher = publisher.handle
        return super().destroy_publisher(publisher)

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, raw=False,
                            on_rejected=None, **kwargs):
        """rclpy's, with in-process delivery and the input check (module doc);
        ``on_rejected(msg, problem)`` is called for a message the check refused."""
        required = [p for p in inspect.signature(callback).parameters.values()
                    if p.default is inspect.Parameter.empty]
        plain = self._ballbot_ready and not raw and len(required) == 1
        if not plain:
            return super().create_subscription(msg_type, topic, callback, qos_profile, raw=raw, **kwargs)
        topics = self.local_topics
        name_holder = []
        rule_name = topic

        def from_dds(msg):
            if topics.is_local_copy(self, name_holder[0], msg):
                return                          # delivered in-process already
            problem = self.input_problem(rule_name, msg)
            if problem is not None:
                if on_rejected is not None:
                    on_rejected(msg, problem)
                return
            callback(msg)

        sub = super().create_subscription(msg_type, topic, from_dds, qos_profile, **kwargs)
        name_holder.append(sub.topic_name)
        topics.add_subscription(sub.topic_name, _LocalSub(callback, msg_type, sub.qos_profile))
        sub._ballbot_local_callback = callback
        return sub

    def create_service(self, srv_type, srv_name, callback, **kwargs):
        if not self._ballbot_ready:
            return super().create_service(srv_type, srv_name, callback, **kwargs)
        holder = []

        def checked(request, response):
            name = holder[0] if holder else srv_name
            problem = self.input_problem(name, request, input_check.SERVICES)
            if problem is None:
                return callback(request, response)
            if hasattr(response, "success"):
                response.success = False
            if hasattr(response, "message"):
                response.message = f"rejected: {problem}"
            return response

        service = super().create_service(srv_type, srv_name, checked, **kwargs)
        holder.append(self.resolve_service_name(srv_name).lstrip("/"))
        return service

    def destroy_subscription(self, subscription) -> bool:
        callback = getattr(subscription, "_ballbot_local_callback", None)
        if callback is not None:
            self.local_topics.remove_subscription(subscription.topic_name, callback)
        return super().destroy_subscription(subscription)

    def destroy_node(self):
        for sub in list(self.subscriptions):
            callback = getattr(sub, "_ballbot_local_callback", None)
            if callback is not None:
                self.local_topics.remove_subscription(sub.topic_name, callback)
        for pub in self.counted:
            self.local_topics.add_publisher(pub.topic, -1)
        self.counted = []
        return super().destroy_node()


def publication_counts(node) -> dict[str, int]:
    """{resolved topic: publish() calls} of a BallbotNode's publishers."""
    out: dict[str, int] = {}
    for pub in getattr(node, "counted", []):
        out[pub.topic] = out.get(pub.topic, 0) + pub.count
    return out
