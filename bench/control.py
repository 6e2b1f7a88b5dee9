"""Benchmark of the control graph (``./ballbot bench control``).

hw_sim + state_estimator + balance_controller + outer_loop + yaw_controller +
leg_controller balancing in place (seeded IMU noise on), in three deployments with the
same nodes, topics and parameters:

* ``graph``: every node its own process (the reference graph of the launch files);
* ``stack``: the five balancing nodes composed in one ``control_stack`` process (one
  executor, messages between them in-process; hw_sim stays a process);
* ``container``: hw_sim and the five controllers in one ``container`` process
  (``compose:=all``: the ros2_control layout, every message of a control period
  delivered in-process).

Measured for each:

* lockstep at 200 Hz and at 500 Hz: simulated seconds per wall second, the median of
  three runs (``*.lockstep_200hz.realtime_factor``, target 3x on 2 cores), and the CPU
  time all its processes spent per control period (``*.cpu_ms_per_tick``);
* real-time mode at 500 Hz (and 200 Hz), the median of three runs: the fraction of
  control periods that hw_sim integrated without the ball command answering that
  period's sensors
  (``*.realtime_500hz.missed_fraction``, target < 1 %; counted by hw_sim itself, the
  point of use, as diagnostics ``ball_cmd_late`` / ``ball_cmd_periods``), the p99 loop
  jitter of balance_controller (|wall interval between its steps - period|, from its
  own diagnostics), the p99 round trip sensors -> ball command (hw_sim's diagnostics),
  and whether the robot stayed up.

The observer follows time on ``clock`` only (``GraphRun(record_states=False)``), so it
adds as little as possible to the graph it measures. ``quick=True`` runs 1.5 simulated /
3 wall seconds per case.
"""
from __future__ import annotations

import os
import time

from ballbot_bringup.graph_run import GraphRun


#: deployment name -> the description's compose option
DEPLOYMENTS = {"graph": "false", "stack": "true", "container": "all"}


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (all its threads: DDS's included), s."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _lockstep(rate: float, sim_seconds: float, compose: str) -> dict:
    with GraphRun(rate=rate, lockstep=True, legs_down=False, compose=compose,
                  record_states=False) as g:
        g.wait_started()
        g.advance(1.0)
        pids = [c.popen.pid for c in g.group.children]
        cpu0 = sum(_cpu_seconds(p) for p in pids)
        t0, w0 = g.now(), time.monotonic()
        g.advance(t0 + sim_seconds)
        wall = time.monotonic() - w0
        sim = g.now() - t0
        cpu = sum(_cpu_seconds(p) for p in pids) - cpu0
        fallen = g.latest_status == "fallen"
    return {"factor": sim / wall, "fallen": fallen, "cpu_per_tick": cpu / (sim * rate)}


def _diag_int(g, name: str, key: str) -> int:
    return int(g.rec.diagnostics.get(name, {}).get(key, 0))


def _realtime(rate: float, wall_seconds: float, compose: str) -> dict:
    with GraphRun(rate=rate, lockstep=False, legs_down=False, compose=compose,
                  record_states=False) as g:
        g.wait_started()
        g.advance(g.now() + 1.0)
        time.sleep(1.2)     # a fresh hw_sim diagnostics message (every 1 s of sim time)
        late0 = _diag_int(g, "hw_sim: timing", "ball_cmd_late")
        periods0 = _diag_int(g, "hw_sim: timing", "ball_cmd_periods")
        time.sleep(wall_seconds)
        time.sleep(1.2)
        late = _diag_int(g, "hw_sim: timing", "ball_cmd_late") - late0
        periods = _diag_int(g, "hw_sim: timing", "ball_cmd_periods") - periods0
        balance = g.rec.diagnostics.get("balance_controller", {})
        timing = g.rec.diagnostics.get("hw_sim: timing", {})
        fallen = g.latest_status == "fallen"
    return {"missed": late / periods if periods else float("nan"), "periods": periods,
            "jitter_p99_ms": float(balance.get("jitter_p99_ms", "nan")),
            "latency_p99_ms": float(timing.get("ball_cmd_latency_p99_ms", "nan")),
            "rtf": float(timing.get("achieved_real_time_factor", "nan")), "fallen": fallen}


def run(quick: bool = False) -> list[dict]:
    os.environ.setdefault("BALLBOT_PARAM_SERVICES", "0")
    sim_s = 1.5 if quick else 10.0
    wall_s = 3.0 if quick else 15.0
    repeats = 1 if quick else 3     # the factor varies by +-20 % from run to run here
    out = []
    for deployment, compose in DEPLOYMENTS.items():
        for rate in (200.0, 500.0):
            runs = [_lockstep(rate, sim_s, compose) for _ in range(repeats)]
            factors = sorted(r["factor"] for r in runs)
            fell = any(r["fallen"] for r in runs)
            out.append({"metric": f"{deployment}.lockstep_{int(rate)}hz.realtime_factor",
                        "value": factors[len(factors) // 2], "unit": "x",
                        "target": 3.0 if rate == 200.0 else None, "better": "higher",
                        "note": f"median of {repeats} runs of {sim_s} simulated s balancing "
                                f"(range {factors[0]:.2f}-{factors[-1]:.2f})" + (", FELL" if fell else "")})
            cpu = sorted(r["cpu_per_tick"] for r in runs)
            out.append({"metric": f"{deployment}.lockstep_{int(rate)}hz.cpu_ms_per_tick",
                        "value": 1e3 * cpu[len(cpu) // 2], "unit": "ms", "target": None,
                        "better": "lower",
                        "note": "CPU time of all the graph's processes (DDS threads included) per "
                                f"control period, median of {repeats} runs; 2 cores give "
                                "2 CPU-ms per wall ms"})
        for rate in (500.0, 200.0):
            runs = sorted((_realtime(rate, wall_s, compose) for _ in range(repeats)),
                          key=lambda r: r["missed"])
            r = runs[len(runs) // 2]
            hz = int(rate)
            fell = sum(x["fallen"] for x in runs)
            note = (f"median of {repeats} runs of {r['periods']} periods over {wall_s} wall s "
                    f"(range {runs[0]['missed']:.4f}-{runs[-1]['missed']:.4f}), hw_sim at "
                    f"{r['rtf']:.2f}x real time" + (f", FELL in {fell} of {repeats}" if fell else ""))
            out.append({"metric": f"{deployment}.realtime_{hz}hz.missed_fraction", "value": r["missed"],
                        "unit": "1", "target": 0.01 if rate == 500.0 else None, "better": "lower",
                        "note": note})
            out.append({"metric": f"{deployment}.realtime_{hz}hz.jitter_p99_ms",
                        "value": r["jitter_p99_ms"], "unit": "ms", "target": None, "better": "lower",
                        "note": "p99 |interval between balance_controller steps - period| (its "
                                "diagnostics), of the median run"})
            out.append({"metric": f"{deployment}.realtime_{hz}hz.ball_cmd_latency_p99_ms",
                        "value": r["latency_p99_ms"], "unit": "ms", "target": None, "better": "lower",
                        "note": "p99 wall time from hw_sim sending a tick's sensors to receiving its "
                                "ball command (hw_sim diagnostics, last period), of the median run"})
    return out


if __name__ == "__main__":
    for rec in run(quick=True):
        print(rec)
