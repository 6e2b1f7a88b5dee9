"""Loop-rate, overrun and fault bookkeeping for the diagnostics of every node (ROS-free).

``tick(stamp_ns, compute_s)`` once per control step with the stamp of the input it
answers and the wall time the computation took. Counted:

* missed periods: stamp gaps larger than one control period (an input tick that the
  node never answered: in real-time mode a late loop, in lockstep none);
* overruns: computations longer than one control period of wall time;
* jitter: the wall-clock interval between successive steps minus the nominal period
  (meaningful in real-time mode), with percentiles over a sliding window.

The windows are numpy ring buffers: ``summary`` (once per diagnostics period, inside a
500 Hz loop) costs tens of microseconds, not the hundreds a conversion of Python
sequences took.
"""
from __future__ import annotations

import time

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
        self.window = int(window)
        self._intervals = np.zeros(self.window)     # ring buffers of the last ``window``
        self._compute = np.zeros(self.window)
        self._n_intervals = 0                       # values written so far
        self._n_compute = 0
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
            self._intervals[self._n_intervals % self.window] = wall - self.last_wall
            self._n_intervals += 1
        self.last_stamp = stamp_ns
        self.last_wall = wall
        self._compute[self._n_compute % self.window] = compute_s
        self._n_compute += 1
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
        if self._n_intervals:
            jit = np.abs(self.intervals - self.period)
            out["jitter_p99_ms"] = float(np.percentile(jit, 99) * 1e3)
        if self._n_compute:
            c = self.compute
            out["compute_mean_ms"] = float(np.mean(c) * 1e3)
            out["compute_max_ms"] = float(np.max(c) * 1e3)
        return out

    @property
    def intervals(self) -> np.ndarray:
        """The last ``window`` wall intervals between steps (s), in no particular order."""
        return self._intervals[:min(self._n_intervals, self.window)]

    @property
    def compute(self) -> np.ndarray:
        """The last ``window`` computation times (s), in no particular order."""
        return self._compute[:min(self._n_compute, self.window)]
