"""A single-threaded rclpy executor with a small per-message overhead.

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set, enters a context manager per
handle and wraps every callback in a ``Task`` on every ``spin_once``: on this project's
2-core target that is most of a 200-500 Hz control graph's CPU (``./ballbot bench
executor``: a message taken in 111 us against 24 us here). ``LeanExecutor`` keeps the same semantics for
what our nodes use and does one wait per batch of ready entities:

* subscriptions (one message each per wait, as the stock executor), timers (ROS, sim or steady clock),
  services, clients (their futures), guard conditions, and QoS event handlers;
* callbacks run in the spinning thread, one at a time (so every callback group behaves
  as mutually exclusive, which is what a single-threaded executor gives anyway);
* of what one wait found ready, guard conditions run first, then timers, subscriptions,
  clients, services (rclpy: timers first);
* whatever needs rclpy's task machinery -- coroutine callbacks, futures' done
  callbacks, tasks made with ``create_task``, and nodes holding other waitables such as
  action servers and clients -- is handed to the stock ``SingleThreadedExecutor``
  path, so the executor stays a drop-in replacement.

It relies on rclpy's private ``_rclpy.WaitSet`` (stable across Humble..Jazzy);
``BALLBOT_EXECUTOR=stock`` selects the stock executor instead (see ``make_executor``).

Both executors that ``make_executor`` returns have ``request_stop()``: callable from
any thread (or a signal handler), it wakes the executor's wait and makes ``spin()``
return once the callback running at the time is done, without shutting the context
down, so the node can still deliver what it published (``ballbot_common.node_main``).
A stop requested before ``spin()`` makes it return at once.
"""
from __future__ import annotations

import inspect
import math
import os
import time
from typing import Optional

from rclpy.client import Client
from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec

__all__ = ["LeanExecutor", "StockExecutor", "make_executor"]

EXECUTOR_ENV = "BALLBOT_EXECUTOR"
#: wall s between polls of the QoS event handlers (LeanExecutor)
EVENT_POLL_PERIOD = 0.1


class _Entities:
    """The entities of the executor's nodes, gathered again only after a change (rclpy
    wakes the executor whenever a node creates or destroys one: ``LeanExecutor.wake``)."""

    __slots__ = ("subs", "timers", "clients", "services", "guards", "events", "counts",
                 "other_waitables")

    def __init__(self, nodes, extra_guards):
        self.subs, self.timers, self.clients, self.services = [], [], [], []
        self.guards, self.events = [], []
        for node in nodes:
            self.subs.extend(node.subscriptions)
            self.timers.extend(node.timers)
            self.clients.extend(node.clients)
            self.services.extend(node.services)
            self.guards.extend(node.guards)
            self.events.extend(node.waitables)
        self.guards.extend(extra_guards)
        self.other_waitables = any(not isinstance(w, EventHandler) for w in self.events)
        self.counts = (len(self.subs), len(self.guards), len(self.timers), len(self.clients),
                       len(self.services), 0)

    def with_events(self) -> tuple:
        n_events = sum(w.get_num_entities().num_events for w in self.events)
        return self.counts[:5] + (n_events,)


class _Stoppable:
    """``request_stop()`` for a ``SingleThreadedExecutor`` (module doc)."""

    _stop_requested = False

    def request_stop(self) -> None:
        """Make ``spin()`` return after the current callback (thread- and signal-safe)."""
        self._stop_requested = True
        self.wake()              # triggers the executor's guard condition: the wait returns

    @property
    def stop_requested(self) -> bool:
        return self._stop_requested

    def _stop_condition(self) -> bool:
        return self._stop_requested

    def _stock_spin_once(self, timeout_sec) -> None:
        # the stock wait loops on a woken guard condition without a callback unless its
        # wait condition holds: give it the stop request as that condition
        SingleThreadedExecutor._spin_once_impl(self, timeout_sec, self._stop_condition)

    def spin(self) -> None:
        while self._context.ok() and not self._is_shutdown and not self._stop_requested:
            self.spin_once()


class StockExecutor(_Stoppable, SingleThreadedExecutor):
    """rclpy's ``SingleThreadedExecutor`` plus ``request_stop()`` (``BALLBOT_EXECUTOR=stock``)."""

    def spin_once(self, timeout_sec: Optional[float] = None) -> None:
        self._stock_spin_once(timeout_sec)


class LeanExecutor(_Stoppable, SingleThreadedExecutor):
    """Drop-in ``SingleThreadedExecutor`` with a lower per-callback cost (module doc)."""

    def __init__(self, *, context=None) -> None:
        super().__init__(context=context)
        self._wait_sets: dict[tuple, object] = {}
        self._last_event_poll = -math.inf
        self._entities: _Entities | None = None

    # -- entity bookkeeping: gathered again after every change ---------------------------
    def wake(self) -> None:
        self._entities = None        # a node created or destroyed an entity (or a stop)
        super().wake()

    def add_node(self, node) -> bool:
        self._entities = None
        return super().add_node(node)

    def remove_node(self, node) -> None:
        self._entities = None
        super().remove_node(node)

    def _current_entities(self) -> _Entities:
        ents = self._entities
        if ents is None:
            ents = self._entities = _Entities(self.get_nodes(), (self._guard, self._sigint_gc))
        return ents

    # -- the stock path for what needs rclpy's task machinery ---------------------------
    def spin_once(self, timeout_sec: Optional[float] = None) -> None:
        ents = self._current_entities()
        if self._tasks or ents.other_waitables:
            self._stock_spin_once(timeout_sec)
            return
        self._lean_once(ents, timeout_sec)

    # -- the lean path -------------------------------------------------------------------
    def _make_wait_set(self, counts):
        ws = self._wait_sets.get(counts)
        if ws is None:
            if len(self._wait_sets) >= 8:      # entities come and go: keep the cache small
                self._wait_sets.clear()
            ws = self._wait_sets[counts] = _rclpy.WaitSet(*counts, self._context.handle)
        return ws

    def _lean_once(self, ents: _Entities, timeout_sec) -> None:
        # QoS event handlers (incompatible QoS/type notices) cost a Python call each per
        # wait; their statuses persist until taken, so polling them at EVENT_POLL_PERIOD
        # loses nothing and keeps them off the per-message path
        now = time.monotonic()
        poll_events = bool(ents.events) and now - self._last_event_poll >= EVENT_POLL_PERIOD
        if poll_events:
            self._last_event_poll = now
        elif ents.events:
            until_poll = self._last_event_poll + EVENT_POLL_PERIOD - now
            timeout_sec = until_poll if timeout_sec is None or timeout_sec < 0 else min(timeout_sec, until_poll)
        events = ents.events if poll_events else ()
        ws = self._make_wait_set(ents.with_events() if poll_events else ents.counts)
        try:
            ws.clear_entities()
            for s in ents.subs:
                ws.add_subscription(s.handle)
            for c in ents.clients:
                ws.add_client(c.handle)
            for s in ents.services:
                ws.add_service(s.handle)
            for t in ents.timers:
                ws.add_timer(t.handle)
            for g in ents.guards:
                ws.add_guard_condition(g.handle)
            for e in events:
                e.add_to_wait_set(ws)
        except InvalidHandle:
            # an entity was destroyed while we gathered (another thread): gather again
            self._wait_sets.clear()
            self._entities = None
            return
        ws.wait(timeout_sec_to_nsec(timeout_sec))
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()

        timers_ready = ws.get_ready_entities("timer")
        subs_ready = ws.get_ready_entities("subscription")
        guards_ready = ws.get_ready_entities("guard_condition")
        clients_ready = ws.get_ready_entities("client")
        services_ready = ws.get_ready_entities("service")
        events_ready = [e for e in events if e.is_ready(ws)]

        try:
            for g in ents.guards:
                if g.handle.pointer in guards_ready and g.callback is not None:
                    self._finish(g.callback())
            for t in ents.timers:
                if t.handle.pointer in timers_ready and t.handle.is_timer_ready():
                    self._run_timer(t)
            for s in ents.subs:
                if s.handle.pointer in subs_ready:
                    self._run_subscription(s)
            for c in ents.clients:
                if c.handle.pointer in clients_ready:
                    self._run_client(c)
            for s in ents.services:
                if s.handle.pointer in services_ready:
                    self._run_service(s)
            for e in events_ready:
                self._finish(e.execute(e.take_data()))
        except InvalidHandle:
            # destroyed by a callback of this very batch: the rest is gone with it
            self._wait_sets.clear()
            self._entities = None

    def _finish(self, result) -> None:
        """A coroutine callback continues as an rclpy task (stock path)."""
        if inspect.iscoroutine(result):
            self.create_task(result)

    def _run_timer(self, timer) -> None:
        timer.handle.call_timer()
        self._finish(timer.callback())

    def _run_subscription(self, sub: Subscription) -> None:
        # one message per ready subscription per wait, as the stock executor: topics
        # stay interleaved in arrival order (a replayed bag's bursts included)
        taken = sub.handle.take_message(sub.msg_type, sub.raw)
        if taken is None:
            return
        if sub._callback_type is Subscription.CallbackType.MessageOnly:
            self._finish(sub.callback(taken[0]))
        else:
            self._finish(sub.callback(*taken))

    def _run_client(self, client: Client) -> None:
        header, response = client.handle.take_response(client.srv_type.Response)
        if header is None:
            return
        try:
            future = client.get_pending_request(header.request_id.sequence_number)
        except KeyError:
            return  # the request was cancelled
        future._set_executor(self)
        future.set_result(response)

    def _run_service(self, srv) -> None:
        request, header = srv.handle.service_take_request(srv.srv_type.Request)
        if header is None:
            return
        response = srv.callback(request, srv.srv_type.Response())
        if inspect.iscoroutine(response):
            async def reply(coro=response, hdr=header):
                srv.send_response(await coro, hdr)
            self.create_task(reply())
        else:
            srv.send_response(response, header)


def make_executor(context=None):
    """The executor a ballbot node spins: ``LeanExecutor`` unless ``BALLBOT_EXECUTOR=stock``."""
    choice = os.environ.get(EXECUTOR_ENV, "lean")
    if choice == "stock":
        return StockExecutor(context=context)
    if choice != "lean":
        raise ValueError(f"{EXECUTOR_ENV}={choice!r}: expected 'lean' or 'stock'")
    return LeanExecutor(context=context)
