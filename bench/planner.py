"""Table 4.1: shape planner vs direct collocation, 2 m straight line in 10 s.

For each model (cart-pole, planar ballbot, 3D ballbot, 3D ballbot with arms) the same
desired motion (rest-to-rest nonic, 2 m along x in 10 s) is planned by
``ShapePlanner`` (LM on K_qx, SSE evaluated at the 101 instants of a 10 Hz grid) and by
``CollocationPlanner`` (Opti + IPOPT, 100 trapezoidal intervals, full equations of
motion, the same SSE objective), both with the SSE tolerance 1e-3 m^2 as the stopping
criterion (collocation: feasible iterate with SSE <= tolerance, or IPOPT optimal; shape
planner: SSE <= tolerance or LM convergence). The arms model uses the 50-50 body/arm
weights (body 0.5, each arm 0.25), so all six shape variables are planned (12 K entries).

Timing (same process, same machine, interleaved): one-time model building excluded for
both. Each method's per-problem-structure setup (shape planner: compiling and mapping
the Gamma Functions; collocation: building the Opti NLP with expand=True and one IPOPT
instantiation) is reported separately as ``setup_s``; ``median_s`` is the median over
``runs`` cold solves (the shape planner from K_qx at the origin incl. sampling the
desired trajectory and the bound checks; collocation from the same initial guess every
run: the desired motion with zero shape and input). ``speedup`` is the ratio of the
two medians; targets: shape-planner time under a tenth of the thesis's, speed factor at
least the thesis's (46, 58, 25, 70).
"""
from __future__ import annotations

import statistics
import time

from ballbot_dynamics import load_model
from ballbot_planner import weights as wl
from ballbot_planner.collocation import CollocationPlanner
from ballbot_planner.shape_planner import ShapePlanner
from ballbot_planner.trajectories import straight_line

#: (model, thesis shape-planner time s, thesis speed factor)
TABLE_4_1 = [("cart_pole", 0.230, 46.0), ("planar_ballbot", 0.142, 58.0),
             ("ballbot_3d", 0.466, 25.0), ("ballbot_3d_arms", 8.398, 70.0)]
TOLERANCE = 1e-3   # m^2
DISTANCE, DURATION = 2.0, 10.0


def _weights(model):
    if model.name == "ballbot_3d_arms":
        return wl.from_sets(model, {"body": 0.5, "arm_left": 0.25, "arm_right": 0.25})
    return None


def bench_model(name: str, runs: int) -> list[dict]:
    model = load_model(name)
    nx = len(model.position_idx)
    desired = straight_line(DISTANCE, DURATION, direction=(1.0,) if nx == 1 else (1.0, 0.0))
    W = _weights(model)

    t0 = time.perf_counter()
    sp = ShapePlanner(model, sample_period=0.01, sse_period=DURATION / 100, tolerance=TOLERANCE)
    sp.prepare([DURATION])
    sp.plan(desired, weights=W)           # first call: allocations
    sp_setup = time.perf_counter() - t0
    col = CollocationPlanner(model, DURATION, intervals=100, tolerance=TOLERANCE)
    col_setup = col.setup_time

    sp_times, col_times = [], []
    plan = res = None
    for _ in range(runs):
        t = time.perf_counter()
        plan = sp.plan(desired, weights=W)
        sp_times.append(time.perf_counter() - t)
        t = time.perf_counter()
        res = col.solve(desired)
        col_times.append(time.perf_counter() - t)
    sp_med, col_med = statistics.median(sp_times), statistics.median(col_times)
    thesis_time, thesis_factor = next((t, f) for n, t, f in TABLE_4_1 if n == name)
    note_sp = f"{plan.iterations} LM iterations, {plan.evaluations} evaluations; {plan.message}"
    note_col = (f"IPOPT {res.iterations} iterations, status {res.status}, constraint violation "
                f"{res.constraint_violation:.1e}, {col.formulation} EOM")
    return [
        {"metric": f"{name}.shape_planner.median_s", "value": sp_med, "unit": "s",
         "target": thesis_time / 10, "better": "lower", "note": note_sp},
        {"metric": f"{name}.collocation.median_s", "value": col_med, "unit": "s",
         "target": None, "better": "lower", "note": note_col},
        {"metric": f"{name}.speedup", "value": col_med / sp_med, "unit": "x",
         "target": thesis_factor, "better": "higher"},
        {"metric": f"{name}.shape_planner.sse_m2", "value": plan.sse, "unit": "m^2",
         "target": TOLERANCE, "better": "lower"},
        {"metric": f"{name}.collocation.sse_m2", "value": res.sse, "unit": "m^2",
         "target": TOLERANCE, "better": "lower"},
        {"metric": f"{name}.shape_planner.setup_s", "value": sp_setup, "unit": "s",
         "target": None, "better": "lower"},
        {"metric": f"{name}.collocation.setup_s", "value": col_setup, "unit": "s",
         "target": None, "better": "lower"},
        {"metric": f"{name}.speedup_incl_setup", "value": (col_med + col_setup) / (sp_med + sp_setup),
         "unit": "x", "target": None, "better": "higher",
         "note": "one plan including each method's setup"},
    ]


def run(quick: bool = False) -> list[dict]:
    runs = 1 if quick else 10
    names = ["cart_pole", "planar_ballbot"] if quick else [n for n, _, _ in TABLE_4_1]
    records = []
    for name in names:
        records += bench_model(name, runs)
    return records
