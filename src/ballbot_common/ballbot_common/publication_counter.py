"""Messages counted at the publishers, per topic (no rclpy import: works on any node).

A node calls :func:`count_publications` at the start of its ``__init__`` (after
``super().__init__``, before it creates its publishers): every publisher it creates
afterwards counts its ``publish()`` calls under the publisher's resolved topic name.
On shutdown the node prints one line, :func:`print_publication_counts`::

    ballbot-publication-counts {"counts": {"/clock": 4021, ...}, "node": "/hw_sim"}

which :func:`parse_publication_counts` reads back from a log (the recording test
compares them with a bag's per-topic counts). ``node_main.run`` prints it after the
graceful stop (``graceful_stop``): the executor has returned and every publisher's
messages are acknowledged by the subscribers (bounded wait), so each counted message
has been delivered to whoever was subscribed. A ``publish()`` that did not return (an
exception, e.g. a KeyboardInterrupt in a process that keeps Python's default SIGINT
handler, which ``run`` does not) may or may not have sent its message: the line lists
such calls as ``"interrupted": {topic: n}`` (absent under ``run``). The publishers rclpy
makes itself (``/rosout``, ``/parameter_events``) are not counted.

Recording without loss: DDS delivers nothing a publisher sends before it has
discovered a subscription, and discovery of a new process takes ~0.5 s (seconds on a
loaded machine) -- longer than hw_sim takes to send its first sensors and the
controllers their first answers. With ``BALLBOT_WAIT_FOR_SUBSCRIBER=<node name>`` in
the environment (``./ballbot launch ... record:=DIR`` sets it to the recorder), each
counted publisher's first ``publish()`` waits until that node's subscription to the
topic is discovered (at most ``WAIT_TIMEOUT`` s, then it warns and goes on). Hidden
topics (a part starting with ``_``), which the recorder leaves out, never wait.
"""
from __future__ import annotations

import json
import os
import sys
import threading
import time

PREFIX = "ballbot-publication-counts"
WAIT_ENV = "BALLBOT_WAIT_FOR_SUBSCRIBER"
WAIT_TIMEOUT = 20.0
_ATTR = "_ballbot_publication_counts"


class _Counts:
    def __init__(self):
        self.lock = threading.Lock()
        self.by_topic: dict[str, int] = {}
        self.in_flight: dict[str, int] = {}


def _hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/") if part)


def wait_for_subscriber(node, topic: str, subscriber: str, timeout: float = WAIT_TIMEOUT) -> bool:
    """Until node ``subscriber`` has a subscription on ``topic`` in ``node``'s graph
    (then this process's writers have matched it); False after ``timeout`` s, or at
    once when the node's executor was asked to stop (``executor.request_stop``)."""
    deadline = time.monotonic() + timeout
    while True:
        if any(info.node_name == subscriber
               for info in node.get_subscriptions_info_by_topic(topic)):
            return True
        if getattr(getattr(node, "executor", None), "stop_requested", False):
            return False
        if time.monotonic() > deadline:
            print(f"{node.get_name()}: no subscription of {subscriber} on {topic} after "
                  f"{timeout:g} s; publishing anyway", file=sys.stderr, flush=True)
            return False
        time.sleep(0.01)


def count_publications(node) -> None:
    """Wrap ``node.create_publisher``: publishers created from now on count publish().
    In a process with intra-process delivery enabled (``intra_process.enable``, done by
    ``node_main.run`` for several nodes in one process) the node is attached to it
    first, so a publish counts whether it was delivered locally or through DDS."""
    if getattr(node, _ATTR, None) is not None:
        return
    from .intra_process import attach      # rclpy-level; imported only with a node at hand
    attach(node)
    counts = _Counts()
    create = node.create_publisher
    subscriber = os.environ.get(WAIT_ENV, "")

    def create_publisher(*args, **kwargs):
        pub = create(*args, **kwargs)
        topic = pub.topic_name
        with counts.lock:
            counts.by_topic.setdefault(topic, 0)
            counts.in_flight.setdefault(topic, 0)
        publish = pub.publish
        first = [bool(subscriber) and not _hidden(topic)]

        def counted_publish(msg):
            if first[0]:
                first[0] = False
                wait_for_subscriber(node, topic, subscriber)
            with counts.lock:
                counts.in_flight[topic] += 1
            publish(msg)
            with counts.lock:
                counts.by_topic[topic] += 1
                counts.in_flight[topic] -= 1

        pub.publish = counted_publish
        return pub

    node.create_publisher = create_publisher
    setattr(node, _ATTR, counts)


def publication_counts(node) -> dict[str, int]:
    """{resolved topic: publish() calls} of the publishers created since count_publications."""
    counts = getattr(node, _ATTR, None)
    if counts is None:
        return {}
    with counts.lock:
        return dict(counts.by_topic)


def interrupted_publications(node) -> dict[str, int]:
    """{topic: publish() calls left unfinished} (by an exception such as the
    KeyboardInterrupt of Python's default SIGINT handler): such a message may or may
    not have been sent. Empty for a node stopped by ``node_main.run``."""
    counts = getattr(node, _ATTR, None)
    if counts is None:
        return {}
    with counts.lock:
        return {t: n for t, n in counts.in_flight.items() if n}


def counts_line(node) -> str:
    payload = {"node": node.get_fully_qualified_name(), "counts": publication_counts(node)}
    interrupted = interrupted_publications(node)
    if interrupted:
        payload["interrupted"] = interrupted
    return f"{PREFIX} {json.dumps(payload, sort_keys=True)}"


def print_publication_counts(node, file=None) -> None:
    """The node's one shutdown line on stdout (nothing if it never counted)."""
    if getattr(node, _ATTR, None) is None:
        return
    print(counts_line(node), file=file or sys.stdout, flush=True)


def parse_publication_counts(text: str, interrupted: dict | None = None
                             ) -> dict[str, dict[str, int]]:
    """{node: {topic: count}} of every counts line in ``text`` (a node's log); pass a
    dict as ``interrupted`` to also get {node: {topic: unfinished publish() calls}}."""
    out = {}
    for line in text.splitlines():
        at = line.find(PREFIX + " ")
        if at < 0:
            continue
        payload = json.loads(line[at + len(PREFIX) + 1:])
        out[payload["node"]] = {t: int(n) for t, n in payload["counts"].items()}
        if interrupted is not None:
            interrupted[payload["node"]] = {t: int(n) for t, n in
                                            payload.get("interrupted", {}).items()}
    return out


def has_audience(publisher) -> bool:
    """Whether a publish on ``publisher`` can reach anyone: it has a subscriber, or a
    recording is under way (``WAIT_ENV`` set: the first publish must happen, and wait
    for the recorder, even before discovery). A node may skip building and sending a
    per-tick message nobody takes (a ground truth or odometry with no listener)."""
    return bool(os.environ.get(WAIT_ENV)) or publisher.get_subscription_count() > 0
