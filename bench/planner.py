"""Table 4.1: shape planner vs direct collocation, 2 m straight line in 10 s.

For each model (cart-pole, planar ballbot, 3D ballbot, 3D ballbot with arms) the same
desired motion (rest-to-rest nonic, 2 m along x in 10 s) is planned by
``ShapePlanner`` (LM on the shape-map gains, SSE evaluated at the 101 instants of a
10 Hz grid) with both shape maps, and by ``CollocationPlanner`` (Opti + IPOPT, 100
trapezoidal intervals, full equations of motion, exact derivatives, the same SSE
objective), all with the SSE tolerance 1e-3 m^2 as the stopping criterion (collocation:
first feasible iterate with SSE <= tolerance, or IPOPT optimal; shape planner: SSE <=
tolerance or LM convergence). The arms model uses the 50-50 body/arm weights (body 0.5,
each arm 0.25), so all six shape variables are planned.

Shape maps: ``shape_planner`` is the product default, the second-order map
q_s = W (K a + K2 a'') (beyond the thesis); ``shape_planner_thesis`` the thesis's
q_s = W K a (4.33), the reproduction of Table 4.1 (the single-shape-set models stop at
LM convergence above the tolerance: the non-minimum-phase residual).

Timing (same process, same machine, interleaved: every shape-planner solve directly
follows a collocation solve, so both start from equally cold caches; the collocation
median is over all its 3 x ``runs`` solves): one-time model building excluded for
both. Each method's per-problem-structure setup (shape planner: building and
compiling, or loading from the disk cache, the residual Function of this layout;
collocation: building the Opti NLP with expand=True and one IPOPT instantiation) is
reported separately as ``setup_s``; ``median_s`` is the median over ``runs`` cold
solves (the shape planner from its initial guess (K_qx, K2_0), including evaluating the
desired trajectory at the nodes and the bound checks; its result: gains, SSE and the
predicted ball position at the 101 evaluation instants, like the collocation's 101
nodes; collocation from the same initial guess every run: the desired motion with zero
shape and input). ``median_incl_grid_output_s`` adds the shape planner's output on the
1001-sample grid (shape, predicted motion: one more Gamma evaluation per sample).
``speedup`` is the ratio of the medians; targets: speed factor at least the thesis's
(46, 58, 25, 70), shape-planner time under a tenth of the thesis's.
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
FORMS = (("shape_planner", "second_order"), ("shape_planner_thesis", "thesis"))


def _weights(model):
    if model.name == "ballbot_3d_arms":
        return wl.from_sets(model, {"body": 0.5, "arm_left": 0.25, "arm_right": 0.25})
    return None


def bench_model(name: str, runs: int) -> list[dict]:
    model = load_model(name)
    nx = len(model.position_idx)
    desired = straight_line(DISTANCE, DURATION, direction=(1.0,) if nx == 1 else (1.0, 0.0))
    W = _weights(model)

    sp = ShapePlanner(model, sample_period=0.01, sse_period=DURATION / 100, tolerance=TOLERANCE)
    setup = {}
    for label, form in FORMS:
        t0 = time.perf_counter()
        sp.prepare([DURATION], weights=W, shape_map=form)
        sp.plan(desired, weights=W, shape_map=form).position   # first call: allocations
        setup[label] = time.perf_counter() - t0
    col = CollocationPlanner(model, DURATION, intervals=100, tolerance=TOLERANCE)
    col_setup = col.setup_time

    times = {label: [] for label, _ in FORMS}
    times["grid"] = []
    col_times = []
    plans = {}
    res = None

    def solve_collocation():
        nonlocal res
        t = time.perf_counter()
        res = col.solve(desired)
        col_times.append(time.perf_counter() - t)

    for _ in range(runs):
        # every shape-planner solve directly follows a collocation solve (equally cold caches)
        for label, form in FORMS:
            solve_collocation()
            t = time.perf_counter()
            plans[label] = sp.plan(desired, weights=W, shape_map=form)
            times[label].append(time.perf_counter() - t)
        solve_collocation()
        t = time.perf_counter()
        sp.plan(desired, weights=W).position          # plus the 1001-sample output
        times["grid"].append(time.perf_counter() - t)
    col_med = statistics.median(col_times)
    thesis_time, thesis_factor = next((t, f) for n, t, f in TABLE_4_1 if n == name)
    note_col = (f"IPOPT {res.iterations} iterations, status {res.status}, constraint violation "
                f"{res.constraint_violation:.1e}, {col.formulation} EOM")
    records = [
        {"metric": f"{name}.collocation.median_s", "value": col_med, "unit": "s",
         "target": None, "better": "lower", "note": note_col},
        {"metric": f"{name}.collocation.sse_m2", "value": res.sse, "unit": "m^2",
         "target": TOLERANCE, "better": "lower"},
        {"metric": f"{name}.collocation.setup_s", "value": col_setup, "unit": "s",
         "target": None, "better": "lower"},
    ]
    for label, form in FORMS:
        plan = plans[label]
        med = statistics.median(times[label])
        speed = "speedup" if form == "second_order" else "speedup_thesis"
        note = (f"{form} map; {plan.iterations} LM iterations, {plan.evaluations} native "
                f"residual evaluations, {plan.node_index.size} integration nodes; {plan.message}")
        records += [
            {"metric": f"{name}.{label}.median_s", "value": med, "unit": "s",
             "target": thesis_time / 10, "better": "lower", "note": note},
            {"metric": f"{name}.{speed}", "value": col_med / med, "unit": "x",
             "target": thesis_factor, "better": "higher",
             "note": f"collocation median / {form} shape planner median, same run"},
            {"metric": f"{name}.{label}.sse_m2", "value": plan.sse, "unit": "m^2",
             "target": TOLERANCE, "better": "lower"},
            {"metric": f"{name}.{label}.setup_s", "value": setup[label], "unit": "s",
             "target": None, "better": "lower",
             "note": "build + compile (or load from the disk cache) the residual Function"},
        ]
    grid_med = statistics.median(times["grid"])
    records += [
        {"metric": f"{name}.shape_planner.median_incl_grid_output_s", "value": grid_med,
         "unit": "s", "target": None, "better": "lower",
         "note": "second-order plan plus its arrays on the 1001-sample grid"},
        {"metric": f"{name}.speedup_incl_grid_output", "value": col_med / grid_med, "unit": "x",
         "target": None, "better": "higher"},
        {"metric": f"{name}.speedup_incl_setup", "value": (col_med + col_setup)
         / (statistics.median(times["shape_planner"]) + setup["shape_planner"]),
         "unit": "x", "target": None, "better": "higher",
         "note": "one plan including each method's setup (second-order map)"},
    ]
    return records


def run(quick: bool = False) -> list[dict]:
    runs = 1 if quick else 10
    names = ["cart_pole", "planar_ballbot"] if quick else [n for n, _, _ in TABLE_4_1]
    records = []
    for name in names:
        records += bench_model(name, runs)
    return records
