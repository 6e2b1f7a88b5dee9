"""Pairing of the messages of one control tick (lockstep, docs/architecture.md), ROS-free.

A node computes tick k once its trigger message (stamp k) and every *active* companion
message it needs have arrived (a companion is active while it has a publisher), so the
result is the same whatever order DDS delivers them in:

* Exact pairing. A companion may be required from an earlier tick (``lag_ns``: e.g. the
  outer loop's command of tick k-1, which keeps the outer loop off the tick's critical
  path). Tick k uses the companion message stamped exactly ``k - lag``; the tick is
  ready once a message stamped ``>= k - lag`` has arrived (messages of one publisher
  arrive in order, so by then the one of ``k - lag`` is in, if it was ever sent). If
  that stamp is missing the newest older message is used, and if there is none (tick 0
  with a lag) the tick gets ``None``: never a message newer than ``k - lag``, whatever
  arrived first. A small bounded history (``history`` messages) per companion is kept.
* Late companions. If a companion is late the tick is computed anyway, with the
  companion's newest message (reported in ``Tick.stale``), when a newer trigger arrives
  or when ``timeout`` wall seconds have passed (``poll``).
* Active companions. A companion is waited for while the node says it is active
  (``set_active``: it has a publisher, as far as discovery knows) or while its newest
  message is at most ``recent_ns`` older than the tick needs (discovery can lag behind
  the messages; a publisher that stopped is no longer waited for after that).
* The first tick waits for every companion, active or not, up to ``start_timeout``
  wall seconds: at start-up discovery is still under way, and hw_sim re-sends tick 0
  until every controller has answered it, so whether a companion is paired must not
  depend on which publisher was discovered first.
* Repeated triggers. A trigger stamped like the last computed tick (hw_sim re-sends the
  tick-0 sensors until every controller has answered) computes nothing: ``on_repeat``
  is called with the stamp, so the node re-publishes its cached output
  (``OutputCache``). A repeated trigger of the tick still waiting for companions is
  ignored.
* Time going back (a restarted simulator): companions of the old timeline (stamped
  after the new trigger) are dropped and the tick is computed as a new one.

``OutputCache`` gives nodes without companions the same repeated-trigger rule.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from ballbot_common.stamps import newest_at_or_before

__all__ = ["Tick", "TickSync", "OutputCache", "Restarts"]

#: companion messages kept per companion (a lag of a few ticks and some jitter)
DEFAULT_HISTORY = 16


@dataclass
class Tick:
    stamp_ns: int
    trigger: Any
    companions: dict
    stale: list = field(default_factory=list)


class OutputCache:
    """The output messages of the last computed tick, for a trigger repeating its stamp.

    ``repeat(k)`` is the cached outputs when ``k`` is the stamp of the last ``store``
    (the node publishes them again instead of stepping its controller), else ``None``;
    ``replay(k, publish)`` does that publishing.
    """

    def __init__(self):
        self.stamp_ns: int | None = None
        self.outputs: tuple = ()

    def repeat(self, stamp_ns: int) -> tuple | None:
        if self.stamp_ns is not None and int(stamp_ns) == self.stamp_ns:
            return self.outputs
        return None

    def store(self, stamp_ns: int, *outputs) -> None:
        self.stamp_ns = int(stamp_ns)
        self.outputs = tuple(outputs)

    def replay(self, stamp_ns: int, *publish: Callable[[Any], None]) -> bool:
        """If ``stamp_ns`` repeats the last stored tick: publish its outputs again (the
        i-th with ``publish[i]``, or all with a single ``publish``; ``None`` outputs are
        skipped) and return True; else do nothing and return False."""
        outputs = self.repeat(stamp_ns)
        if outputs is None:
            return False
        if len(publish) != 1 and len(publish) != len(outputs):
            raise ValueError(f"{len(outputs)} cached outputs, {len(publish)} publish functions")
        for i, msg in enumerate(outputs):
            if msg is not None:
                publish[0 if len(publish) == 1 else i](msg)
        return True


class Restarts:
    """Whether a controller must forget what it holds in odom (a station point, a
    heading, integrators): time went back (a restarted simulator), or odom was
    re-anchored (``BallbotState.odom_reset_stamp`` changed: hw_sim/reset)."""

    def __init__(self):
        self.last_stamp: int | None = None
        self.last_reset: int | None = None

    def check(self, stamp_ns: int, odom_reset_ns: int) -> bool:
        restart = ((self.last_stamp is not None and stamp_ns < self.last_stamp)
                   or (self.last_reset is not None and odom_reset_ns != self.last_reset))
        self.last_stamp, self.last_reset = int(stamp_ns), int(odom_reset_ns)
        return restart


class TickSync:
    def __init__(self, companions: list[str], timeout: float, on_tick: Callable[[Tick], None],
                 lag_ns: dict | None = None, on_repeat: Callable[[int], None] | None = None,
                 history: int = DEFAULT_HISTORY, recent_ns: int = 0,
                 start_timeout: float | None = None):
        self.names = list(companions)
        self.lag = {n: int((lag_ns or {}).get(n, 0)) for n in self.names}
        self.timeout = float(timeout)
        self.start_timeout = self.timeout if start_timeout is None else float(start_timeout)
        self.recent_ns = int(recent_ns)
        self.on_tick = on_tick
        self.on_repeat = on_repeat
        self.history_len = max(1, int(history))
        self.active = {n: True for n in self.names}
        # per companion: stamp -> message, in arrival order (oldest arrival evicted first)
        self.history: dict[str, dict[int, Any]] = {n: {} for n in self.names}
        self.pending: tuple[int, Any, float] | None = None
        self.last_fired: int | None = None

    def set_active(self, name: str, active: bool) -> None:
        self.active[name] = bool(active)

    def newest(self, name: str) -> int | None:
        """The newest stamp received of companion ``name`` (None: none yet)."""
        h = self.history[name]
        return max(h) if h else None

    def _late(self, name: str, stamp: int) -> bool:
        newest = self.newest(name)
        return newest is None or newest < stamp - self.lag[name]

    def is_active(self, name: str, stamp: int) -> bool:
        """Whether tick ``stamp`` waits for companion ``name`` (module doc)."""
        if self.last_fired is None or self.active.get(name, True):
            return True
        newest = self.newest(name)
        return (self.recent_ns > 0 and newest is not None
                and newest >= stamp - self.lag[name] - self.recent_ns)

    def _ready(self, stamp: int) -> bool:
        return not any(self.is_active(n, stamp) and self._late(n, stamp) for n in self.names)

    def _select(self, name: str, stamp: int) -> Any:
        """The message stamped ``stamp - lag``, else the newest older one, else None."""
        due = stamp - self.lag[name]
        h = self.history[name]
        if due in h:
            return h[due]
        older = newest_at_or_before(h, due)
        return None if older is None else h[older]

    def _fire(self, stamp: int, msg: Any) -> None:
        self.pending = None
        stale = [n for n in self.names if self.is_active(n, stamp) and self._late(n, stamp)]
        comps = {n: self._select(n, stamp) for n in self.names}
        self.last_fired = stamp
        self.on_tick(Tick(stamp, msg, comps, stale))

    def trigger(self, stamp_ns: int, msg: Any, now: float) -> None:
        stamp_ns = int(stamp_ns)
        if self.pending is not None:
            if stamp_ns == self.pending[0]:
                return                                     # re-sent: still waiting for it
            self._fire(self.pending[0], self.pending[1])   # a newer tick: go on
        if self.last_fired is not None:
            if stamp_ns == self.last_fired:                # re-sent: computed already
                if self.on_repeat is not None:
                    self.on_repeat(stamp_ns)
                return
            if stamp_ns < self.last_fired:
                # time went back (simulator restarted): drop companions of the old timeline
                for h in self.history.values():
                    for s in [s for s in h if s > stamp_ns]:
                        del h[s]
        if self._ready(stamp_ns):
            self._fire(stamp_ns, msg)
        else:
            wait = self.start_timeout if self.last_fired is None else self.timeout
            self.pending = (stamp_ns, msg, now + wait)

    def companion(self, name: str, stamp_ns: int, msg: Any) -> None:
        stamp_ns = int(stamp_ns)
        h = self.history[name]
        h.pop(stamp_ns, None)            # a re-sent stamp replaces the earlier copy
        h[stamp_ns] = msg
        while len(h) > self.history_len:
            del h[next(iter(h))]
        if self.pending is not None and self._ready(self.pending[0]):
            self._fire(self.pending[0], self.pending[1])

    def poll(self, now: float) -> None:
        if self.pending is not None and now >= self.pending[2]:
            self._fire(self.pending[0], self.pending[1])
