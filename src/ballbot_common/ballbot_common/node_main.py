"""The ``main()`` of every ballbot executable: init, spin, graceful stop, final counts.

``run(factories)`` creates the node(s) and spins them on ``executor.make_executor()``
(the lean executor unless ``BALLBOT_EXECUTOR=stock``). rclpy is initialized without
its signal handlers (they would shut the context down at once and lose what was just
published); instead (``graceful_stop.GracefulStop``) the first SIGINT/SIGTERM asks the
executor to stop (``request_stop``: its wait wakes, ``spin()`` returns after the
running callback), and then, in order:

1. every publisher of every node waits until its messages are acknowledged by the
   subscribers (``wait_for_all_acked``; ``ACK_TIMEOUT`` s for all of them together),
2. each node reports how many messages it published per topic: as a debug log line,
   and, when ``BALLBOT_COUNTS_DIR`` names a directory, in ``<node>.counts.json`` there
   (the recording tests compare them with the bag),
3. the nodes are destroyed and rclpy is shut down; the process exits 0.

Several nodes in one process (the ``container`` host) share one executor and deliver
their messages to each other in-process (``ballbot_common.node``).

A second SIGINT/SIGTERM while this runs ends the process at once (exit code
128 + signal). An error the node raises for bad configuration (``user_errors``, e.g. a
malformed map or parameter) ends the process with exit code 1 and a one-line message
instead of a traceback.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Callable, Iterable

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from .executor import make_executor
from .graceful_stop import GracefulStop, wait_all_acked
from .node import publication_counts
from .node_params import ParameterError

__all__ = ["run", "ACK_TIMEOUT", "COUNTS_ENV", "read_counts"]

COUNTS_ENV = "BALLBOT_COUNTS_DIR"

#: s, the overall bound on waiting for acknowledgements after the executor stopped
ACK_TIMEOUT = 1.0


def _ack_waiters(nodes):
    for node in nodes:
        for pub in list(node.publishers):
            def wait(seconds, pub=pub):
                return pub.wait_for_all_acked(Duration(nanoseconds=int(seconds * 1e9)))
            yield wait


def report_counts(node) -> None:
    """The node's publication counts: a debug log line, and a file under COUNTS_ENV."""
    counts = publication_counts(node)
    node.get_logger().debug(f"published: {json.dumps(counts, sort_keys=True)}")
    folder = os.environ.get(COUNTS_ENV)
    if folder:
        path = Path(folder) / f"{node.get_fully_qualified_name().strip('/').replace('/', '.')}.counts.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"node": node.get_fully_qualified_name(), "counts": counts},
                                   sort_keys=True))


def read_counts(folder) -> dict[str, dict[str, int]]:
    """{node: {topic: messages published}} of the counts files in ``folder``."""
    out = {}
    for path in sorted(Path(folder).glob("*.counts.json")):
        data = json.loads(path.read_text())
        out[data["node"]] = {t: int(n) for t, n in data["counts"].items()}
    return out


def run(factories: Callable | Iterable[Callable], args=None,
        user_errors: tuple[type[BaseException], ...] = (ParameterError,),
        ack_timeout: float = ACK_TIMEOUT) -> None:
    """Run one node factory (or several, in one executor) until SIGINT/SIGTERM (or an
    external shutdown); exits the process with 1 on a ``user_errors`` exception."""
    if callable(factories):
        factories = [factories]
    factories = list(factories)
    stopper = GracefulStop(name=getattr(factories[0], "__name__", "node") if factories else "")
    stopper.install()               # before rclpy.init: a signal during start-up counts
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:         # rcl refused the arguments (a params file not YAML ...)
        if type(exc).__name__ != "RCLError":
            raise
        print(f"{stopper.name or 'node'}: cannot start: {str(exc).strip()}", file=sys.stderr,
              flush=True)
        stopper.uninstall()
        sys.exit(1)
    nodes = []
    code = 0
    try:
        for factory in factories:
            nodes.append(factory())
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        stopper.on_stop(executor.request_stop)   # at once if a signal came already
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except user_errors as exc:
        name = nodes[-1].get_name() if nodes else getattr(factories[len(nodes)], "__name__", "node")
        print(f"{name}: {exc}", file=sys.stderr, flush=True)
        code = 1
    except RuntimeError:
        # the context was shut down under the executor (not by us): rclpy can then
        # fail to take a message that was in flight. That is a stop, not an error.
        if rclpy.ok():
            raise
    finally:
        try:
            if rclpy.ok():
                # what was published last reaches the subscribers before DDS goes away
                wait_all_acked(_ack_waiters(nodes), ack_timeout)
        finally:
            for node in nodes:
                report_counts(node)              # the executor has stopped: final counts
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()
            stopper.uninstall()
    if code:
        sys.exit(code)
