"""Benchmark of the control loop (``./ballbot bench control``).

* ``closed_loop.realtime_factor``: the one-process closed loop (``closed_loop.simulate``,
  ballbot_3d at 200 Hz, noise on, no laser): simulated seconds per wall second, the
  best of three (target 20x; the simulator alone: ``./ballbot bench sim``).
* The node graph in real time, in the default layout (``all``: hw_sim and the
  controllers in one process) and one process per node (``false``):
  - ``LAYOUT.still_60s.*``: 60 s balancing in place at 200 Hz (peak lean after a 5 s
    transient, target 0.1 deg; largest ball distance, target 15 mm), then a 70 N push
    for 0.2 s at 37 deg: survived (target yes), the peak lean, and where it settles
    (back at the station, or moved along the push by intent detection);
  - ``LAYOUT.realtime_HZhz[.hog].missed_fraction``: the fraction of control periods
    missed at 200 and 500 Hz, alone and with a CPU hog process beside the graph
    (target < 1 %): a period is missed when hw_sim integrated it without the ball
    command answering its sensors (``ball_cmd_late``) or ran it more than a period
    after its wall-clock deadline (``deadline_misses``; both counted by hw_sim itself,
    diagnostics "hw_sim: timing"); with whether the robot stayed up, the p99 round trip
    sensors -> ball command, and hw_sim's achieved real-time factor.
* ``LAYOUT.lockstep_200hz.realtime_factor``: simulated seconds per wall second in
  lockstep (information).

Every figure comes from the simulator's ground truth or hw_sim's own counters.
``quick=True`` shortens every run (a smoke test of the bench itself).
"""
from __future__ import annotations

import contextlib
import math
import os
import subprocess
import sys
import time

import numpy as np

from ballbot_bringup.graph_run import GraphRun

LAYOUTS = ("all", "false")


def _closed_loop_factor(seconds: float) -> dict:
    from ballbot_bringup.closed_loop import simulate
    simulate(0.5)                                           # models loaded, caches warm
    best = 0.0
    for _ in range(3):
        t0 = time.perf_counter()
        log = simulate(seconds, seed=1)
        best = max(best, seconds / (time.perf_counter() - t0))
    return {"factor": best, "fallen": log.fallen}


class Hog:
    """A CPU-bound process beside the graph (one busy core of the two)."""

    def __enter__(self):
        self.proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        return self

    def __exit__(self, *exc):
        self.proc.kill()
        self.proc.wait()


def _diag(g, key: str) -> float:
    return float(g.rec.diagnostics.get("hw_sim: timing", {}).get(key, "nan"))


def _realtime(layout: str, rate: float, wall_seconds: float, hogs: int,
              record_states: bool = False) -> dict:
    """Missed periods (hw_sim's own counters) over ``wall_seconds`` with ``hogs`` CPU
    hog processes beside the graph; with ``record_states`` also the balance quality in
    that window from the ground truth (peak lean, deg; largest ball distance, mm)."""
    with GraphRun(rate=rate, lockstep=False, legs_down=False, compose=layout,
                  record_states=record_states) as g:
        g.wait_started()
        g.advance(g.now() + 1.0)
        time.sleep(1.2)                 # a fresh "hw_sim: timing" (once a simulated second)
        before = {k: _diag(g, k) for k in ("ball_cmd_late", "deadline_misses", "ball_cmd_periods")}
        t0 = g.now()
        with contextlib.ExitStack() as stack:
            for _ in range(int(hogs)):
                stack.enter_context(Hog())
            time.sleep(wall_seconds)
        t1 = g.now()
        time.sleep(1.2)
        after = {k: _diag(g, k) - before[k] for k in before}
        out = {"periods": after["ball_cmd_periods"], "late": after["ball_cmd_late"],
               "deadline": after["deadline_misses"],
               "latency_p99_ms": _diag(g, "ball_cmd_latency_p99_ms"),
               "rtf": _diag(g, "achieved_real_time_factor"),
               "fallen": g.latest_status == "fallen", "watchdog": g.latest_status == "watchdog",
               "sim_s": t1 - t0}
        if record_states:
            a = g.rec.arrays(t0, t1)
            x0, y0 = (float(a["x"][0]), float(a["y"][0])) if len(a["t"]) else (math.nan, math.nan)
            out["peak_lean_deg"] = float(_lean_deg(a).max()) if len(a["t"]) else math.nan
            out["ball_mm"] = (float(1e3 * np.hypot(a["x"] - x0, a["y"] - y0).max())
                              if len(a["t"]) else math.nan)
            out["samples"] = len(a["t"])
    out["missed"] = (out["late"] + out["deadline"]) / out["periods"] if out["periods"] else math.nan
    return out


def _lean_deg(a) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.cos(a["roll"]) * np.cos(a["pitch"]), -1, 1)))


def _still_and_push(layout: str, still: float, settle: float) -> dict:
    angle = math.radians(37.0)
    with GraphRun(rate=200.0, lockstep=False, legs_down=False, compose=layout) as g:
        g.wait_started()
        t0 = g.now()
        g.advance(t0 + still)
        a = g.rec.arrays(t0 + 5.0, t0 + still)
        start = g.rec.arrays(t0 + 4.5, t0 + 5.0)
        x0, y0 = float(np.mean(start["x"])), float(np.mean(start["y"]))
        ok, msg = g.push(70.0 * math.cos(angle), 70.0 * math.sin(angle), 0.2)
        if not ok:
            raise RuntimeError(f"push refused: {msg}")
        tp = g.now()
        g.advance(tp + settle)
        b = g.rec.arrays(tp, tp + settle)
        end = g.rec.arrays(tp + settle - 0.5, tp + settle)
        fallen = g.latest_status == "fallen"
    moved = np.array([np.mean(end["x"]) - x0, np.mean(end["y"]) - y0])
    along = float(moved @ [math.cos(angle), math.sin(angle)])
    speed = float(np.max(np.hypot(end["vx"], end["vy"]))) if len(end["t"]) else math.nan
    return {"samples": len(a["t"]), "peak_lean_deg": float(_lean_deg(a).max()),
            "ball_mm": float(1e3 * np.hypot(a["x"] - x0, a["y"] - y0).max()),
            "push_survived": not fallen, "push_peak_lean_deg": float(_lean_deg(b).max()),
            "settled_speed": speed, "moved_m": float(np.hypot(*moved)), "moved_along_m": along}


def run(quick: bool = False) -> list[dict]:
    still, settle = (10.0, 4.0) if quick else (60.0, 8.0)
    wall = 3.0 if quick else 20.0
    out = []
    cl = _closed_loop_factor(2.0 if quick else 10.0)
    out.append({"metric": "closed_loop.realtime_factor", "value": cl["factor"], "unit": "x",
                "target": 20.0, "better": "higher",
                "note": "closed_loop.simulate, ballbot_3d at 200 Hz, noise on, best of 3"})
    for layout in LAYOUTS:
        r = _still_and_push(layout, still, settle)
        name = f"{layout}.still_{int(still)}s"
        note = (f"real time, 200 Hz, {r['samples']} ground-truth samples after a 5 s transient")
        out += [
            {"metric": f"{name}.peak_lean_deg", "value": r["peak_lean_deg"], "unit": "deg",
             "target": 0.1, "better": "lower", "note": note},
            {"metric": f"{name}.ball_distance_mm", "value": r["ball_mm"], "unit": "mm",
             "target": 15.0, "better": "lower", "note": note},
            {"metric": f"{name}.push_70N_37deg.survived", "value": float(r["push_survived"]),
             "unit": "1", "target": 1.0, "better": "higher",
             "note": f"0.2 s push; peak lean {r['push_peak_lean_deg']:.2f} deg; after {settle:g} s "
                     f"the ball moved {r['moved_m']:.3f} m ({r['moved_along_m']:.3f} m along the "
                     f"push) and moves at most {r['settled_speed']:.3f} m/s"},
        ]
        for rate in (200.0, 500.0):
            for hog in (False, True):
                m = _realtime(layout, rate, wall, hog)
                tag = f"{layout}.realtime_{int(rate)}hz" + (".hog" if hog else "")
                out.append({"metric": f"{tag}.missed_fraction", "value": m["missed"], "unit": "1",
                            "target": 0.01 if layout == "all" else None, "better": "lower",
                            "note": f"{m['periods']:.0f} periods over {wall:g} wall s"
                                    f"{' with a CPU hog process' if hog else ''}: {m['late']:.0f} "
                                    f"without their ball command, {m['deadline']:.0f} past their "
                                    f"deadline; p99 round trip {m['latency_p99_ms']:.2f} ms; hw_sim "
                                    f"at {m['rtf']:.3f}x real time"
                                    + ("; FELL" if m["fallen"] else "; stayed up")})
        with GraphRun(rate=200.0, lockstep=True, legs_down=False, compose=layout,
                      record_states=False) as g:
            g.wait_started()
            g.advance(1.0)
            t0, w0 = g.now(), time.monotonic()
            g.advance(t0 + (2.0 if quick else 10.0))
            factor = (g.now() - t0) / (time.monotonic() - w0)
        out.append({"metric": f"{layout}.lockstep_200hz.realtime_factor", "value": factor,
                    "unit": "x", "target": None, "better": "higher",
                    "note": "simulated s per wall s in lockstep, the observer on clock only"})
    return out


if __name__ == "__main__":
    for rec in run(quick=True):
        print(rec)
