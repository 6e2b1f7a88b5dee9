"""Table 4.1: shape planner vs direct collocation, 2 m straight line in about 10 s, warm,
cold and through the ROS service.

    ./ballbot bench planner            (bench/results/planner.json)
    ./ballbot bench planner --quick    (cart-pole and planar ballbot, fewer repetitions)

For each model (cart-pole, planar ballbot, 3D ballbot, 3D ballbot with arms) the same
desired motion (rest-to-rest nonic, 2 m along x) is planned by ``ShapePlanner`` with its
configured defaults (config/shape_planner.yaml: 10 ms grid, SSE at the 0.1 s instants,
tolerance 1e-3 m^2), with both shape maps, and by ``CollocationPlanner`` (Opti + IPOPT,
100 trapezoidal intervals, full equations of motion, exact derivatives, the same SSE
objective and tolerance: first feasible iterate with SSE <= tolerance, or IPOPT
optimal). ``shape_planner`` is the product default, the second-order map
q_s = W (K a + K2 a'') (beyond the thesis); ``shape_planner_thesis`` the thesis's
q_s = W K a (4.33), the reproduction of Table 4.1 (the single-shape-set models stop at
LM convergence above the tolerance: the non-minimum-phase residual). The arms model uses
the 50-50 body/arm weights (body 0.5, each arm 0.25), so all six shape variables are
planned.

Three figures per model and method:

* warm, ``median_s``: the same 10 s problem solved again and again in one process
  (``runs`` times, interleaved: every shape-planner solve directly follows a
  collocation solve, so both start from equally cold CPU caches; the collocation median
  is over all its solves). Collocation: ``solve`` of a CollocationPlanner built before
  (its build, ``setup_s``, excluded); shape planner: ``plan`` (its per-problem set-up,
  the numpy layout, is cached after the first call). The shape planner's result: gains,
  SSE and the predicted ball position at the evaluation instants, like the collocation's
  nodes; ``median_incl_grid_output_s`` adds its arrays on the 1001-sample grid.
* cold, ``cold_s``: a duration nobody prepared (10 s + k 13.7 ms, one per run) planned
  in a fresh process (``bench/planner.py --cold``), each method including its
  per-problem set-up: collocation builds its Opti NLP and IPOPT instance
  (``CollocationPlanner(model, duration)``) and solves; the shape planner's ``plan``
  builds its node layout, integration rows and shape map in numpy and solves. Model
  building (``load_model``) is excluded for both; the shape planner's per-model set-up
  (``ShapePlanner(model)``: loading Gamma and its Jacobian, compiled by ``./ballbot
  setup``, from the disk cache) is reported as ``process_setup_s``. Median over fresh
  processes.
* service, ``service_s``: a ``shape_planner/plan`` call through ROS (the node in its own
  process, started with every model preloaded) for a new duration each, from the
  client's call to its reply (plan, response with the 1001-point reference, transport).

``speedup`` / ``speedup_cold`` (and ``_thesis``) are collocation / shape planner, warm
and cold, same run; target: warm at least the thesis's factor (46, 58, 25, 70), cold at
least 100. ``new_duration_s``: a new duration in a running process (what the navigator
and the palette builder see), against collocation's build and solve in a running
process in ``speedup_new_duration``. ``ballbot_3d_arms.shape_planner.arms_only_two_phase``:
the densest layout, arms only with two weight phases (right arm, then left, blended at
T/2), 2 m along -y in 16 s + k 13.7 ms (every sample an integration node).
"""
from __future__ import annotations

import contextlib
import json
import os
import statistics
import subprocess
import sys
import time

from ballbot_dynamics import load_model
from ballbot_planner import weights as wl
from ballbot_planner.collocation import CollocationPlanner
from ballbot_planner.shape_planner import ShapePlanner, planner_config
from ballbot_planner.trajectories import Nonic, straight_line

#: (model, thesis shape-planner time s, thesis speed factor)
TABLE_4_1 = [("cart_pole", 0.230, 46.0), ("planar_ballbot", 0.142, 58.0),
             ("ballbot_3d", 0.466, 25.0), ("ballbot_3d_arms", 8.398, 70.0)]
DISTANCE, DURATION = 2.0, 10.0
NEW_DURATION_STEP = 0.0137          # s: duration k of a series is DURATION + k step
FORMS = (("shape_planner", "second_order"), ("shape_planner_thesis", "thesis"))
#: issue targets: cold plan of the 2 m line (s); cold speed-up
COLD_TARGETS = {"ballbot_3d": 0.005, "ballbot_3d_arms": 0.020}
COLD_SPEEDUP_TARGET = 100.0
TWO_PHASE_DURATION, TWO_PHASE_TARGET = 16.0, 0.100


def _weights(model):
    if model.name == "ballbot_3d_arms":
        return wl.from_sets(model, {"body": 0.5, "arm_left": 0.25, "arm_right": 0.25})
    return None


def _line(model, duration):
    nx = len(model.position_idx)
    return straight_line(DISTANCE, duration, direction=(1.0,) if nx == 1 else (1.0, 0.0))


def _two_phase(model, duration):
    """Arms only, right arm then left (blended at T/2): 2 m along -y."""
    right = wl.from_sets(model, {"arm_right": 1.0})
    left = wl.from_sets(model, {"arm_left": 1.0})
    schedule = wl.PhaseSchedule([right, left], [duration / 2],
                                planner_config()["weight_blend_time"])
    return Nonic(duration, [0.0, 0.0], [0.0, -DISTANCE]), schedule


def _new_durations(base, count, first=1):
    return [base + NEW_DURATION_STEP * k for k in range(first, first + count)]


# ---------------------------------------------------------------------------- warm
def bench_warm(name: str, runs: int) -> list[dict]:
    model = load_model(name)
    desired = _line(model, DURATION)
    W = _weights(model)
    sp = ShapePlanner(model)
    for _, form in FORMS:                      # the layout of this duration, built once
        sp.plan(desired, weights=W, shape_map=form).position
    col = CollocationPlanner(model, DURATION, intervals=100, tolerance=sp.tolerance)
    times = {label: [] for label, _ in FORMS}
    times["grid"], col_times, plans, res = [], [], {}, None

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
    new = []                                          # a new duration in this process
    for T in _new_durations(DURATION, runs, first=100):
        d = _line(model, T)
        t = time.perf_counter()
        sp.plan(d, weights=W)
        new.append(time.perf_counter() - t)
    col_med = statistics.median(col_times)
    thesis_time, thesis_factor = next((t, f) for n, t, f in TABLE_4_1 if n == name)
    records = [
        {"metric": f"{name}.collocation.median_s", "value": col_med, "unit": "s",
         "target": None, "better": "lower",
         "note": (f"warm: solve of a built NLP; IPOPT {res.iterations} iterations, status "
                  f"{res.status}, constraint violation {res.constraint_violation:.1e}, "
                  f"{col.formulation} EOM")},
        {"metric": f"{name}.collocation.sse_m2", "value": res.sse, "unit": "m^2",
         "target": sp.tolerance, "better": "lower"},
        {"metric": f"{name}.collocation.setup_s", "value": col.setup_time, "unit": "s",
         "target": None, "better": "lower",
         "note": "Opti NLP build and IPOPT instantiation for one duration, in a warm process"},
    ]
    for label, form in FORMS:
        plan = plans[label]
        med = statistics.median(times[label])
        speed = "speedup" if form == "second_order" else "speedup_thesis"
        note = (f"warm; {form} map; {plan.iterations} LM iterations, {plan.evaluations} "
                f"residual evaluations, {plan.node_index.size} integration nodes; {plan.message}")
        records += [
            {"metric": f"{name}.{label}.median_s", "value": med, "unit": "s",
             "target": thesis_time / 10, "better": "lower", "note": note},
            {"metric": f"{name}.{speed}", "value": col_med / med, "unit": "x",
             "target": thesis_factor, "better": "higher",
             "note": f"warm: collocation median / {form} shape planner median, same run"},
            {"metric": f"{name}.{label}.sse_m2", "value": plan.sse, "unit": "m^2",
             "target": sp.tolerance, "better": "lower"},
        ]
    grid_med = statistics.median(times["grid"])
    records += [
        {"metric": f"{name}.shape_planner.median_incl_grid_output_s", "value": grid_med,
         "unit": "s", "target": None, "better": "lower",
         "note": "warm second-order plan plus its arrays on the 1001-sample grid"},
        {"metric": f"{name}.speedup_incl_grid_output", "value": col_med / grid_med, "unit": "x",
         "target": None, "better": "higher"},
        {"metric": f"{name}.shape_planner.new_duration_s", "value": statistics.median(new),
         "unit": "s", "target": None, "better": "lower",
         "note": f"a new duration ({len(new)} of them) in a running process, median"},
        {"metric": f"{name}.speedup_new_duration", "value": (col.setup_time + col_med)
         / statistics.median(new), "unit": "x", "target": None, "better": "higher",
         "note": "a new duration in a running process: collocation setup_s + median_s over "
                 "the shape planner's new_duration_s"},
    ]
    return records


# ---------------------------------------------------------------------------- cold
def cold_worker(name: str, method: str, duration: float, case: str = "line") -> dict:
    """In a fresh process: one plan of a duration nobody prepared (``--cold``)."""
    model = load_model(name)                                  # excluded: model building
    if case == "two_phase":
        desired, W = _two_phase(model, duration)
    else:
        desired, W = _line(model, duration), _weights(model)
    if method == "collocation":
        t = time.perf_counter()
        col = CollocationPlanner(model, duration, intervals=100,
                                 tolerance=planner_config()["sse_tolerance"])
        res = col.solve(desired)
        return {"cold_s": time.perf_counter() - t, "setup_s": col.setup_time,
                "solve_s": res.solve_time, "sse": res.sse, "status": res.status}
    t = time.perf_counter()
    sp = ShapePlanner(model)
    t_setup = time.perf_counter() - t
    t = time.perf_counter()
    plan = sp.plan(desired, weights=W, shape_map=method)
    cold = time.perf_counter() - t
    return {"cold_s": cold, "process_setup_s": t_setup, "sse": plan.sse,
            "nodes": int(plan.node_index.size), "message": plan.message,
            "native": sp.gamma.native}


def _fresh(name: str, method: str, duration: float, case: str = "line") -> dict:
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--cold", name, method,
                          repr(duration), case], capture_output=True, text=True, timeout=900)
    if out.returncode != 0:
        raise RuntimeError(f"cold worker {name} {method} {duration} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_cold(name: str, runs: int) -> list[dict]:
    durations = _new_durations(DURATION, runs)
    results = {method: [_fresh(name, method, T) for T in durations]
               for method in ("collocation", "second_order", "thesis")}
    col = statistics.median(r["cold_s"] for r in results["collocation"])
    records = [{"metric": f"{name}.collocation.cold_s", "value": col, "unit": "s",
                "target": None, "better": "lower",
                "note": (f"fresh process, new duration: Opti build + IPOPT instantiation + solve, "
                         f"median of {runs}; build {statistics.median(r['setup_s'] for r in results['collocation']):.3g} s")}]
    for label, form in FORMS:
        rs = results[form]
        cold = statistics.median(r["cold_s"] for r in rs)
        speed = "speedup_cold" if form == "second_order" else "speedup_thesis_cold"
        native = all(r["native"] for r in rs)
        records += [
            {"metric": f"{name}.{label}.cold_s", "value": cold, "unit": "s",
             "target": COLD_TARGETS.get(name) if form == "second_order" else None,
             "better": "lower",
             "note": (f"fresh process, new duration, first plan (layout build included), median "
                      f"of {runs}; {rs[0]['nodes']} nodes; "
                      + ("compiled Gamma loaded from the disk cache" if native else
                         "NO compiled Gamma (VM fallback)") + f"; {rs[0]['message']}")},
            {"metric": f"{name}.{speed}", "value": col / cold, "unit": "x",
             "target": COLD_SPEEDUP_TARGET if form == "second_order" else None,
             "better": "higher",
             "note": f"cold: collocation cold_s / {form} shape planner cold_s, same run"},
        ]
    setup = statistics.median(r["process_setup_s"] for r in results["second_order"])
    records.append({"metric": f"{name}.shape_planner.process_setup_s", "value": setup,
                    "unit": "s", "target": None, "better": "lower",
                    "note": "ShapePlanner(model) in a fresh process: per model, not per problem"})
    return records


def bench_two_phase(runs: int) -> list[dict]:
    name = "ballbot_3d_arms"
    durations = _new_durations(TWO_PHASE_DURATION, runs)
    rs = [_fresh(name, "second_order", T, "two_phase") for T in durations]
    model = load_model(name)
    sp = ShapePlanner(model)
    desired, W = _two_phase(model, TWO_PHASE_DURATION)
    sp.plan(desired, weights=W)
    warm = []
    for _ in range(runs):
        t = time.perf_counter()
        sp.plan(desired, weights=W)
        warm.append(time.perf_counter() - t)
    label = f"{name}.shape_planner.arms_only_two_phase"
    return [
        {"metric": f"{label}.cold_s", "value": statistics.median(r["cold_s"] for r in rs),
         "unit": "s", "target": TWO_PHASE_TARGET, "better": "lower",
         "note": (f"fresh process, new duration around {TWO_PHASE_DURATION:g} s, median of {runs}; "
                  f"{rs[0]['nodes']} nodes (every sample); {rs[0]['message']}")},
        {"metric": f"{label}.median_s", "value": statistics.median(warm), "unit": "s",
         "target": None, "better": "lower", "note": "warm: the same problem repeated"},
    ]


# ------------------------------------------------------------------------- service
def _reserve_domain() -> None:
    from ballbot_bringup.ros_domain import isolate
    isolate()


def _request(model, duration):
    from ballbot_msgs.srv import PlanShapeTrajectory
    req = PlanShapeTrajectory.Request()
    req.model = model.name
    req.trajectory_type = "nonic"
    req.waypoint_times = [0.0, float(duration)]
    req.waypoints = [0.0, 0.0, DISTANCE, 0.0]
    if model.name == "ballbot_3d_arms":    # shape order: the four arm joints, then the body
        req.weights = [0.25, 0.25, 0.25, 0.25, 0.5, 0.5]
    req.optimize = True
    return req


@contextlib.contextmanager
def planner_service(models: list[str]):
    """A shape_planner node in its own process (``models`` preloaded) and a client:
    yields ``call(request) -> (response, seconds from the call to the reply)``."""
    _reserve_domain()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from ballbot_bringup.graph import NodeSpec
    from ballbot_bringup.launcher import node_argv
    from ballbot_bringup.processes import ProcessGroup
    from ballbot_msgs.srv import PlanShapeTrajectory

    context = rclpy.Context()
    rclpy.init(context=context)
    group = ProcessGroup(echo=None)
    try:
        group.start("shape_planner", node_argv(NodeSpec("ballbot_planner", "shape_planner",
                                                        {"preload_models": list(models)})))
        node = rclpy.create_node("planner_bench_client", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        client = node.create_client(PlanShapeTrajectory, "shape_planner/plan")
        deadline = time.monotonic() + 300.0
        while not client.wait_for_service(timeout_sec=0.5):
            group.check_alive()
            if time.monotonic() > deadline:
                raise TimeoutError("shape_planner/plan did not come up in 300 s")

        def call(request, timeout: float = 120.0):
            t = time.perf_counter()
            future = client.call_async(request)
            while not future.done():
                executor.spin_once(timeout_sec=0.01)
                if time.perf_counter() - t > timeout:
                    group.check_alive()
                    raise TimeoutError("no reply from shape_planner/plan")
            return future.result(), time.perf_counter() - t

        yield call
    finally:
        group.stop()
        context.try_shutdown()


def bench_service(names: list[str], runs: int) -> list[dict]:
    """shape_planner/plan calls for new durations, client to reply (see ``planner_service``)."""
    records = []
    with planner_service(names) as call:
        for name in names:
            model = load_model(name)
            call(_request(model, DURATION))        # the client's first call (its own set-up)
            latency, solve = [], []
            for T in _new_durations(DURATION, runs, first=200):
                res, seconds = call(_request(model, T))
                if not res.success:
                    raise RuntimeError(f"{name}: plan refused: {res.message}")
                latency.append(seconds)
                solve.append(res.solve_time)
            records.append(
                {"metric": f"{name}.shape_planner.service_s", "value": statistics.median(latency),
                 "unit": "s", "target": None, "better": "lower",
                 "note": (f"shape_planner/plan through ROS, new duration each, client call to "
                          f"reply, median of {runs}; planner solve_time median "
                          f"{statistics.median(solve) * 1e3:.3g} ms; the reply carries "
                          f"{len(res.reference.points)} reference points")})
    return records


def run(quick: bool = False) -> list[dict]:
    runs, cold_runs, service_runs = (2, 1, 3) if quick else (10, 5, 10)
    names = ["cart_pole", "planar_ballbot"] if quick else [n for n, _, _ in TABLE_4_1]
    records = []
    for name in names:
        records += bench_warm(name, runs) + bench_cold(name, cold_runs)
    if "ballbot_3d_arms" in names:
        records += bench_two_phase(cold_runs)
    records += bench_service(names, service_runs)
    return records


if __name__ == "__main__" and len(sys.argv) >= 5 and sys.argv[1] == "--cold":
    print(json.dumps(cold_worker(sys.argv[2], sys.argv[3], float(sys.argv[4]),
                                 sys.argv[5] if len(sys.argv) > 5 else "line")))
