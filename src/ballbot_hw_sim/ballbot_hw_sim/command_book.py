"""hw_sim's book of the controllers' commands per control period (ROS-free).

hw_sim publishes the sensors of tick k (stamp k) and integrates the period k -> k+1
with whatever commands it has. This module keeps, for the command topics:

* the newest stamp received per topic, and whether every lockstep topic has answered
  tick k (``ready``; a topic with no publisher is not waited for);
* the commands of the ``lag`` topics (lockstep only): a command stamped k-1 is applied
  before integrating tick k (``due``), whatever else arrived since, so the yaw and leg
  controllers are off the balance loop's critical path and the run is deterministic;
* the loop's timing: control periods integrated (``periods``) and those integrated
  without the ball command answering that period's sensors (``late``; in real time a
  missed deadline, in lockstep a timeout), and the wall time from publishing tick k's
  sensors to the arrival of the ball command stamped k (``latency_ms``: the controllers'
  round trip, what a deadline must cover).
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable, Iterable

from ballbot_common.stamps import newest_at_or_before

__all__ = ["CommandBook", "BALL_TOPIC"]

#: the command that closes the balance loop
BALL_TOPIC = "ball_motor_cmd"


class CommandBook:
    def __init__(self, topics: Iterable[str], lockstep_topics: Iterable[str],
                 lag_topics: Iterable[str], period_ns: int,
                 has_publishers: dict[str, Callable[[], bool]],
                 clock: Callable[[], float] = time.monotonic):
        self.topics = list(topics)
        self.lockstep_topics = list(lockstep_topics)
        unknown = [t for t in [*self.lockstep_topics, *lag_topics] if t not in self.topics]
        if unknown:
            raise ValueError(f"not command topics: {unknown}; known: {self.topics}")
        self.period_ns = int(period_ns)
        self.has_publishers = has_publishers
        self.clock = clock
        self.last_stamp = {t: -1 for t in self.topics}
        # stamp -> (message, apply), per lag topic
        self.lagged: dict[str, dict[int, tuple[Any, Callable]]] = {t: {} for t in lag_topics}
        self.periods = 0
        self.late = 0
        self._sent: dict[int, float] = {}          # sensors' stamp -> wall time sent
        self._latencies: list[float] = []

    # -- arrivals -------------------------------------------------------------------
    def received(self, topic: str, stamp_ns: int, msg, apply: Callable[[Any], Any]):
        """A command arrived: apply it now (its result is returned), or keep it for the
        period after the one it answers (a lag topic: returns None)."""
        stamp_ns = int(stamp_ns)
        self.last_stamp[topic] = max(self.last_stamp[topic], stamp_ns)
        if topic == BALL_TOPIC:
            sent = self._sent.pop(stamp_ns, None)
            if sent is not None:
                self._latencies.append(self.clock() - sent)
        if topic in self.lagged:
            self.lagged[topic][stamp_ns] = (msg, apply)
            return None
        return apply(msg)

    def due(self, stamp_ns: int) -> list:
        """Before integrating tick ``stamp_ns``: each lag topic's command stamped one
        period earlier (or its newest older one), as (message, apply); older ones go."""
        due = int(stamp_ns) - self.period_ns
        out = []
        for buffer in self.lagged.values():
            chosen = newest_at_or_before(buffer, due)
            if chosen is None:
                continue
            out.append(buffer[chosen])
            for t in [t for t in buffer if t <= due]:
                del buffer[t]
        return out

    def drop_lagged(self) -> None:
        """Forget the kept lag-topic commands (a reset: they answer the old state)."""
        for buffer in self.lagged.values():
            buffer.clear()

    # -- lockstep -------------------------------------------------------------------
    def needed(self, topic: str, stamp_ns: int, lag: bool = True) -> int:
        return stamp_ns - self.period_ns if lag and topic in self.lagged else stamp_ns

    def missing(self, stamp_ns: int, lag: bool = True) -> list[str]:
        """Lockstep topics with a publisher that have not answered tick ``stamp_ns`` (a
        lag topic: the tick before, unless ``lag`` is False, as at the start)."""
        return [t for t in self.lockstep_topics
                if self.last_stamp[t] < self.needed(t, stamp_ns, lag) and self.has_publishers[t]()]

    def ready(self, stamp_ns: int, lag: bool = True) -> bool:
        return not self.missing(stamp_ns, lag)

    # -- timing ---------------------------------------------------------------------
    def sensors_sent(self, stamp_ns: int) -> None:
        """Tick ``stamp_ns``'s sensors went out now (a re-send keeps the first time)."""
        self._sent.setdefault(int(stamp_ns), self.clock())
        while len(self._sent) > 64:               # answers that never came: oldest first
            del self._sent[next(iter(self._sent))]

    def integrating(self, stamp_ns: int) -> None:
        """The period from tick ``stamp_ns`` is being integrated now."""
        answered = self.last_stamp[BALL_TOPIC]
        if answered >= 0:
            self.periods += 1
            if answered < stamp_ns:
                self.late += 1

    def latency_ms(self) -> dict[str, float]:
        """p50, p99 and max of the ball command's round trip (ms) since the last call."""
        lat, self._latencies = sorted(self._latencies), []
        if not lat:
            return {"p50": math.nan, "p99": math.nan, "max": math.nan}

        def q(p):
            return 1e3 * lat[min(len(lat) - 1, int(p * (len(lat) - 1) + 0.5))]
        return {"p50": q(0.5), "p99": q(0.99), "max": 1e3 * lat[-1]}
