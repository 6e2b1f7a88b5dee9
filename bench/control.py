"""Benchmark of the control graph (``./ballbot bench control``).

hw_sim + state_estimator + balance_controller + outer_loop + yaw_controller +
leg_controller as separate processes, balancing in place (seeded IMU noise on):

* lockstep at 200 Hz and at 500 Hz: simulated seconds per wall second
  (``graph.lockstep_200hz.realtime_factor``, target 3x);
* real-time mode at 500 Hz: the fraction of control periods whose ball command did not
  arrive before the next period's sensors (``graph.realtime_500hz.missed_fraction``,
  target < 1 %), as seen by an observer subscribed to both, and the p99 jitter of the
  command stream (|inter-arrival - period|, ms).
``quick=True`` runs 1.5 simulated / 3 wall seconds per case.
"""
from __future__ import annotations

import os
import time

import numpy as np

from ballbot_control.graph_run import GraphRun


def _lockstep(rate: float, sim_seconds: float) -> dict:
    with GraphRun(rate=rate, lockstep=True, legs_down=False) as g:
        g.wait_started()
        g.advance(1.0)
        t0, w0 = g.now(), time.monotonic()
        g.advance(t0 + sim_seconds)
        wall = time.monotonic() - w0
        sim = g.now() - t0
        fallen = g.latest_status == "fallen"
    return {"factor": sim / wall, "fallen": fallen}


def _realtime(rate: float, wall_seconds: float) -> dict:
    with GraphRun(rate=rate, lockstep=False, legs_down=False, timing=True) as g:
        g.wait_started()
        g.advance(g.now() + 1.0)
        g.rec.truth_arrivals.clear()
        g.rec.cmd_arrivals.clear()
        time.sleep(wall_seconds)
        truth = list(g.rec.truth_arrivals)
        cmds = list(g.rec.cmd_arrivals)
        fallen = g.latest_status == "fallen"
    period_ns = int(round(1e9 / rate))
    ticks = {k: w for k, w in truth}
    arrival = {}
    for k, w in cmds:
        arrival.setdefault(k, w)
    stamps = sorted(ticks)[:-1]
    missed = 0
    for k in stamps:
        nxt = ticks.get(k + period_ns)
        a = arrival.get(k)
        if a is None or (nxt is not None and a > nxt):
            missed += 1
    w = np.array(sorted(arrival.values()))
    jitter = np.abs(np.diff(w) - 1.0 / rate) if len(w) > 2 else np.array([np.nan])
    return {"missed": missed / max(1, len(stamps)), "ticks": len(stamps),
            "jitter_p99_ms": float(np.percentile(jitter, 99) * 1e3), "fallen": fallen}


def run(quick: bool = False) -> list[dict]:
    os.environ.setdefault("BALLBOT_PARAM_SERVICES", "0")
    sim_s = 1.5 if quick else 10.0
    wall_s = 3.0 if quick else 15.0
    out = []
    for rate in (200.0, 500.0):
        r = _lockstep(rate, sim_s)
        out.append({"metric": f"graph.lockstep_{int(rate)}hz.realtime_factor", "value": r["factor"],
                    "unit": "x", "target": 3.0 if rate == 200.0 else None, "better": "higher",
                    "note": f"{sim_s} simulated s balancing" + (", FELL" if r["fallen"] else "")})
    r = _realtime(500.0, wall_s)
    out.append({"metric": "graph.realtime_500hz.missed_fraction", "value": r["missed"], "unit": "1",
                "target": 0.01, "better": "lower",
                "note": f"{r['ticks']} periods over {wall_s} wall s" + (", FELL" if r["fallen"] else "")})
    out.append({"metric": "graph.realtime_500hz.jitter_p99_ms", "value": r["jitter_p99_ms"],
                "unit": "ms", "target": None, "better": "lower",
                "note": "p99 |ball_motor_cmd inter-arrival - 2 ms| at an observer"})
    return out


if __name__ == "__main__":
    for rec in run(quick=True):
        print(rec)
