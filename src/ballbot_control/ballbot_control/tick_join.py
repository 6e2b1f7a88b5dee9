"""The messages of one control tick from several streams, joined by stamp (ROS-free).

A node computes tick k from its trigger message (stamp k) and, from each companion
stream, the message due for k: the one stamped ``k - lag`` (the diagram's lag: the
balance controller tracks the outer loop's command of the tick before), or the newest
older one if that one never came, never a newer one.

In one process the messages of a period arrive in data-flow order (``ballbot_common.node``),
so a companion is there when the trigger is (or arrives before the trigger's node
returns: the tick fires then). Between processes DDS delivers streams in any order:
tick k then waits for a due companion until it arrives, a newer trigger arrives, or
``timeout`` wall seconds pass (``poll``), and is computed with what is there (the late
companions listed as stale). A companion is waited for only while it is alive: it has
sent a message at most ``alive_ns`` older than the one due. At the start or after its
publisher stopped, the tick goes on at once, without it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from ballbot_common.stamps import newest_at_or_before

__all__ = ["Tick", "TickJoin"]

HISTORY = 8          # companion messages kept per stream (a lag and some jitter)


@dataclass
class Tick:
    stamp_ns: int
    trigger: Any
    companions: dict                # name -> (stamp_ns, message) or None
    stale: list = field(default_factory=list)


class TickJoin:
    def __init__(self, lags_ns: dict[str, int], on_tick: Callable[[Tick], None],
                 timeout: float, alive_ns: int):
        self.lags = {name: int(lag) for name, lag in lags_ns.items()}
        self.on_tick = on_tick
        self.timeout = float(timeout)
        self.alive_ns = int(alive_ns)
        self.history: dict[str, dict[int, Any]] = {name: {} for name in self.lags}
        self.pending: tuple[int, Any, float] | None = None      # (stamp, trigger, deadline)

    def _due(self, name: str, k: int) -> int:
        return k - self.lags[name]

    def _waiting_for(self, k: int) -> list[str]:
        """Alive companions whose message due for tick k has not arrived."""
        out = []
        for name, h in self.history.items():
            newest = max(h) if h else None
            due = self._due(name, k)
            if newest is not None and due - self.alive_ns <= newest < due:
                out.append(name)
        return out

    def _fire(self, k: int, trigger: Any) -> None:
        self.pending = None
        stale = self._waiting_for(k)
        chosen = {}
        for name, h in self.history.items():
            s = newest_at_or_before(h, self._due(name, k))
            chosen[name] = None if s is None else (s, h[s])
        self.on_tick(Tick(k, trigger, chosen, stale))

    def trigger(self, stamp_ns: int, msg: Any, now: float) -> None:
        k = int(stamp_ns)
        if self.pending is not None:
            self._fire(*self.pending[:2])          # a newer tick: the waiting one goes on
        for h in self.history.values():            # time went back: a restarted simulator
            for s in [s for s in h if s > k]:
                del h[s]
        if self._waiting_for(k):
            self.pending = (k, msg, now + self.timeout)
        else:
            self._fire(k, msg)

    def companion(self, name: str, stamp_ns: int, msg: Any) -> None:
        h = self.history[name]
        h[int(stamp_ns)] = msg
        while len(h) > HISTORY:
            del h[min(h)]
        if self.pending is not None and not self._waiting_for(self.pending[0]):
            self._fire(*self.pending[:2])

    def poll(self, now: float) -> None:
        if self.pending is not None and now >= self.pending[2]:
            self._fire(*self.pending[:2])
