"""Benchmark of ballbot_dynamics forward dynamics (``./ballbot bench dynamics``).

Per model: microseconds per single ``Model.forward_dynamics`` call from Python (median
of several timed loops), and forward-dynamics evaluations per second through
``Model.forward_dynamics_batch`` on random states. Also reported without targets: the
same single call through CasADi's virtual machine (no native compilation), and one
model build (symbolic derivation) time.
Run directly (``python bench/dynamics.py [--quick]``) it prints a table.
"""
from __future__ import annotations

import os
import statistics
import sys
import time

import numpy as np

if __package__ in (None, ""):
    _src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src", "ballbot_dynamics")
    if os.path.isdir(_src) and _src not in sys.path:
        sys.path.insert(0, os.path.abspath(_src))

MODELS = ("cart_pole", "planar_ballbot", "ballbot_3d", "ballbot_3d_arms")
SINGLE_TARGET_US = {"ballbot_3d": 20.0, "ballbot_3d_arms": 40.0}
BATCH_TARGET = {"ballbot_3d": 1e6}


def _single_us(call, reps: int, loops: int) -> float:
    times = []
    for _ in range(loops):
        t0 = time.perf_counter()
        for _ in range(reps):
            call()
        times.append((time.perf_counter() - t0) / reps * 1e6)
    return statistics.median(times)


def run(quick: bool = False) -> list[dict]:
    from ballbot_dynamics import load_model
    from ballbot_dynamics.fastcall import FastFunction

    reps, loops, batch_n = (500, 3, 20_000) if quick else (20_000, 5, 400_000)
    rng = np.random.default_rng(0)
    records = []
    for name in MODELS:
        t0 = time.perf_counter()
        model = load_model(name)
        build_s = time.perf_counter() - t0
        q, qd = rng.uniform(-0.3, 0.3, model.n), rng.uniform(-1, 1, model.n)
        u = rng.uniform(-5, 5, model.m)
        model.forward_dynamics(q, qd, u)  # native compile/load outside the timing
        single = _single_us(lambda: model.forward_dynamics(q, qd, u), reps, loops)
        vm = FastFunction(model.f_forward_dynamics)
        single_vm = _single_us(lambda: vm(q, qd, u), reps, loops)
        Q = rng.uniform(-0.3, 0.3, (batch_n, model.n))
        QD = rng.uniform(-1, 1, (batch_n, model.n))
        U = rng.uniform(-5, 5, (batch_n, model.m))
        model.forward_dynamics_batch(Q[:10], QD[:10], U[:10])
        best = np.inf
        for _ in range(1 if quick else 3):
            t0 = time.perf_counter()
            model.forward_dynamics_batch(Q, QD, U)
            best = min(best, time.perf_counter() - t0)
        records += [
            {"metric": f"{name}.forward_dynamics.single_us", "value": round(single, 3), "unit": "us",
             "target": SINGLE_TARGET_US.get(name), "better": "lower"},
            {"metric": f"{name}.forward_dynamics.batch_per_s", "value": round(batch_n / best),
             "unit": "1/s", "target": BATCH_TARGET.get(name), "better": "higher"},
            {"metric": f"{name}.forward_dynamics.single_vm_us", "value": round(single_vm, 3),
             "unit": "us", "target": None, "better": "lower"},
            {"metric": f"{name}.build_s", "value": round(build_s, 4), "unit": "s", "target": None,
             "better": "lower"},
        ]
    return records


def _print_table(records) -> None:
    print(f"{'metric':48s} {'value':>14s} {'unit':>5s} {'target':>10s}  meets")
    for r in records:
        target = r["target"]
        meets = "" if target is None else (
            "yes" if (r["value"] <= target if r["better"] == "lower" else r["value"] >= target) else "NO")
        tstr = "" if target is None else f"{target:g}"
        print(f"{r['metric']:48s} {r['value']:14.6g} {r['unit']:>5s} {tstr:>10s}  {meets}")


if __name__ == "__main__":
    _print_table(run(quick="--quick" in sys.argv))
