"""Loop-rate, overrun and fault bookkeeping for the diagnostics of every node (ROS-free).

``tick(stamp_ns, compute_s)`` once per control step with the stamp of the input it
answers and the wall time the computation took. Counted:

* missed periods: stamp gaps larger than one control period (an input tick that the
  node never answered: in real-time mode a late loop, in lockstep none);
* overruns: computations longer than one control period of wall time;
* jitter: the wall-clock interval between successive steps minus the nominal period
  (meaningful in real-time mode), with percentiles over a sliding window.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np

__all__ = ["LoopStats"]


class LoopStats:
    def __init__(self, period_s: float, window: int = 2000):
        self.period = float(period_s)
        self.period_ns = int(round(period_s * 1e9))
        self.steps = 0
        self.missed = 0
        self.overruns = 0
        self.last_stamp: int | None = None
        self.last_wall: float | None = None
        self.intervals: deque = deque(maxlen=window)
        self.compute: deque = deque(maxlen=window)
        self.faults: dict[str, str] = {}
        self._rate_t0 = time.monotonic()
        self._rate_n = 0
        self._rate_stamp0: int | None = None

    def tick(self, stamp_ns: int, compute_s: float, wall: float | None = None) -> None:
        wall = time.monotonic() if wall is None else wall
        self.steps += 1
        if self.last_stamp is not None and stamp_ns > self.last_stamp:
            gap = (stamp_ns - self.last_stamp) / self.period_ns
            if gap > 1.5:
                self.missed += int(round(gap)) - 1
        if self.last_stamp is not None and stamp_ns < self.last_stamp:
            self.missed = 0                      # time went back: a reset
        if self.last_wall is not None:
            self.intervals.append(wall - self.last_wall)
        self.last_stamp = stamp_ns
        self.last_wall = wall
        self.compute.append(compute_s)
        if compute_s > self.period:
            self.overruns += 1
        if self._rate_stamp0 is None:
            self._rate_stamp0 = stamp_ns

    def set_fault(self, key: str, text: str | None) -> None:
        """Raise (text) or clear (None) a named fault."""
        if text:
            self.faults[key] = text
        else:
            self.faults.pop(key, None)

    def summary(self) -> dict:
        """Rates since the last summary, counters and percentiles (for diagnostics)."""
        now = time.monotonic()
        n = self.steps - self._rate_n
        wall = max(now - self._rate_t0, 1e-9)
        sim_rate = None
        if self._rate_stamp0 is not None and self.last_stamp is not None and n > 0:
            sim_span = (self.last_stamp - self._rate_stamp0) * 1e-9
            sim_rate = n / sim_span if sim_span > 0 else None
        self._rate_t0, self._rate_n = now, self.steps
        self._rate_stamp0 = self.last_stamp
        out = {"steps": self.steps, "wall_rate_hz": n / wall,
               "sim_rate_hz": sim_rate if sim_rate is not None else float("nan"),
               "missed_periods": self.missed, "overruns": self.overruns}
        if self.intervals:
            jit = np.abs(np.asarray(self.intervals) - self.period)
            out["jitter_p99_ms"] = float(np.percentile(jit, 99) * 1e3)
        if self.compute:
            c = np.asarray(self.compute)
            out["compute_mean_ms"] = float(np.mean(c) * 1e3)
            out["compute_max_ms"] = float(np.max(c) * 1e3)
        return out
