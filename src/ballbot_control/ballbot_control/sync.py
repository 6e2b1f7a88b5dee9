"""Pairing of the messages of one control tick (lockstep, docs/architecture.md), ROS-free.

A node computes tick k once its trigger message (stamp k) and every *active* companion
message of stamp k have arrived (a companion is active while it has a publisher), so
the result is the same whatever order DDS delivers them in. A companion may be required
from an earlier tick (``lag_ns``: e.g. the outer loop's command of tick k-1, which keeps
the outer loop off the tick's critical path). If a companion is late the
tick is computed anyway, with the companion's latest message (reported as ``stale``),
when a newer trigger arrives or when ``timeout`` wall seconds have passed (``poll``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

__all__ = ["Tick", "TickSync"]


@dataclass
class Tick:
    stamp_ns: int
    trigger: Any
    companions: dict
    stale: list = field(default_factory=list)


class TickSync:
    def __init__(self, companions: list[str], timeout: float, on_tick: Callable[[Tick], None],
                 lag_ns: dict | None = None):
        self.names = list(companions)
        self.lag = {n: int((lag_ns or {}).get(n, 0)) for n in self.names}
        self.timeout = float(timeout)
        self.on_tick = on_tick
        self.active = {n: True for n in self.names}
        self.latest: dict[str, tuple[int, Any]] = {}
        self.pending: tuple[int, Any, float] | None = None
        self.last_fired: int | None = None

    def set_active(self, name: str, active: bool) -> None:
        self.active[name] = bool(active)

    def _ready(self, stamp: int) -> bool:
        for n in self.names:
            if not self.active.get(n, True):
                continue
            got = self.latest.get(n)
            if got is None or got[0] < stamp - self.lag[n]:
                return False
        return True

    def _fire(self, stamp: int, msg: Any) -> None:
        self.pending = None
        stale = [n for n in self.names if self.active.get(n, True)
                 and (n not in self.latest or self.latest[n][0] < stamp - self.lag[n])]
        comps = {n: (self.latest[n][1] if n in self.latest else None) for n in self.names}
        self.last_fired = stamp
        self.on_tick(Tick(stamp, msg, comps, stale))

    def trigger(self, stamp_ns: int, msg: Any, now: float) -> None:
        if self.pending is not None:
            self._fire(self.pending[0], self.pending[1])       # a newer tick: go on
        if self.last_fired is not None and stamp_ns < self.last_fired:
            # time went back (simulator reset): drop companions from the old timeline
            self.latest = {n: v for n, v in self.latest.items() if v[0] <= stamp_ns}
        if self._ready(stamp_ns):
            self._fire(stamp_ns, msg)
        else:
            self.pending = (stamp_ns, msg, now + self.timeout)

    def companion(self, name: str, stamp_ns: int, msg: Any) -> None:
        self.latest[name] = (stamp_ns, msg)
        if self.pending is not None and self._ready(self.pending[0]):
            self._fire(self.pending[0], self.pending[1])

    def poll(self, now: float) -> None:
        if self.pending is not None and now >= self.pending[2]:
            self._fire(self.pending[0], self.pending[1])
