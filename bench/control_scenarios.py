"""The control scenarios (balance, push, velocity, yaw, transitions, arms, intent).

By default in the one-process closed loop (``ballbot_bringup.closed_loop``: the
simulator with seeded IMU noise and friction, and the control stack, bitwise
deterministic); with ``--graph LAYOUT`` the same scenario code runs through the node
graph as processes in lockstep (``ballbot_bringup.graph_run.GraphRun``; LAYOUT is the
launch option compose: all, true or false). Every number is computed from the
simulator's ground truth, never from the controllers' estimate.

    ./ballbot exec -- python bench/control_scenarios.py [SCENARIO ...] [--rate HZ] [--quick] [--graph LAYOUT]

Scenarios: balance, push, velocity, yaw, transitions, arms, intent (default: all).
Prints one line per figure and writes bench/results/control_scenarios.json (key
``NAME@RATEHz`` for the closed loop, ``NAME@RATEHz.graph_LAYOUT`` for the graph).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ballbot_bringup.closed_loop import ClosedLoopRun

ROOT = Path(__file__).resolve().parent.parent
LOGS = ROOT / "out" / "control_scenarios"


def lean_deg(a):
    return np.degrees(np.arccos(np.clip(np.cos(a["roll"]) * np.cos(a["pitch"]), -1, 1)))


def _window(g, t0=-math.inf, t1=math.inf, source="truth"):
    """The observer's samples with t0 <= t <= t1; an empty window is an error (a figure
    from no samples would be NaN, not a measurement)."""
    a = g.rec.arrays(t0, t1, source=source)
    if len(a["t"]) == 0:
        raise RuntimeError(f"no {source} samples between {t0} and {t1} s (the observer's first "
                           f"sample: {g.rec.truth[0].t if g.rec.truth else 'none'})")
    return a


#: the driver of a run: the closed loop, or (--graph LAYOUT) GraphRun in that layout
DRIVER = {"graph": None}


def _run(name, **kw):
    layout = DRIVER["graph"]
    if layout is None:
        return ClosedLoopRun(**kw)
    from ballbot_bringup.graph_run import GraphRun
    return GraphRun(log_dir=LOGS / name, compose=layout, **kw)


def balance(rate=200.0, duration=60.0, transient=5.0):
    with _run("balance", rate=rate, legs_down=False) as g:
        g.wait_started()
        g.advance(duration)
        a = _window(g, transient)
        first = g.rec.truth[0]                   # the start (reset) position
        x0, y0 = first.x, first.y
        return {
            "duration_s": duration, "after_transient_s": transient,
            "max_abs_pitch_deg": float(np.degrees(np.abs(a["pitch"]).max())),
            "max_abs_roll_deg": float(np.degrees(np.abs(a["roll"]).max())),
            "rms_pitch_deg": float(np.degrees(np.sqrt(np.mean(a["pitch"] ** 2)))),
            "max_ball_distance_mm": float(1e3 * np.hypot(a["x"] - x0, a["y"] - y0).max()),
            "fallen": "fallen" in [s for _, s in g.rec.status],
        }


def _push_response(g, t_push, force, settle=5.0):
    g.advance(t_push)
    a0 = _window(g, t_push - 0.5, t_push)
    x0, y0 = np.mean(a0["x"]), np.mean(a0["y"])
    ok, msg = g.push(force, 0.0, 0.2)
    if not ok:
        raise RuntimeError(f"push refused: {msg}")
    t_applied = g.now()
    g.advance(t_applied + settle + 0.5)
    a = _window(g, t_applied, t_applied + settle + 0.5)
    d = np.hypot(a["x"] - x0, a["y"] - y0)
    fallen = g.latest_status == "fallen"
    outside = np.nonzero(d >= 0.05)[0]
    t_back = float(a["t"][outside[-1] + 1] - t_applied) if len(outside) and outside[-1] + 1 < len(d) \
        else (0.0 if not len(outside) else math.inf)
    return {"force_N": force, "fallen": fallen, "peak_lean_deg": float(lean_deg(a).max()),
            "max_displacement_m": float(d.max()), "time_back_within_5cm_s": t_back,
            "within_5cm_after_5s": bool(d[a["t"] >= t_applied + settle].max() < 0.05) if not fallen else False}


def push(rate=200.0, step=10.0, max_force=400.0, gap=8.0):
    out = {}
    with _run("push", rate=rate, legs_down=False) as g:
        g.wait_started()
        t = 3.0
        out["push_50N"] = _push_response(g, t, 50.0)
        survived = 50.0 if not out["push_50N"]["fallen"] else None
        force = 50.0 + step
        sweep = []
        while force <= max_force and survived is not None:
            t = g.now() + gap - 5.5
            r = _push_response(g, t, force)
            sweep.append(r)
            if r["fallen"]:
                break
            survived = force
            force += step
        out["sweep"] = sweep
        out["largest_survived_push_N"] = survived
        out["first_fall_N"] = force if sweep and sweep[-1]["fallen"] else None
    return out


def velocity(rate=200.0, speed=0.5, hold=4.0):
    out = {}
    with _run("velocity", rate=rate, legs_down=False) as g:
        g.wait_started()
        g.advance(2.0)
        ok, msg = g.set_mode("velocity")
        if not ok:
            raise RuntimeError(msg)
        yaw0 = _window(g, 1.5, 2.0)["yaw"].mean()
        for name, (vx, vy) in (("x", (speed, 0.0)), ("y", (0.0, speed)), ("stop", (0.0, 0.0))):
            t_step = g.now()
            while g.now() < t_step + hold:
                g.cmd_vel(vx, vy)
                g.advance(g.now() + 0.05)
            a = _window(g, t_step + 2.0, t_step + hold)
            err = np.hypot(a["vx"] - vx, a["vy"] - vy)
            out[name] = {"commanded_mps": [vx, vy], "max_error_after_2s_mps": float(err.max()),
                         "max_error_after_2s_percent": float(100 * err.max() / speed),
                         "mean_speed_after_2s_mps": float(np.mean(np.hypot(a["vx"], a["vy"])))}
        a = _window(g, 2.0)
        out["max_yaw_drift_deg"] = float(np.degrees(np.abs(a["yaw"] - yaw0).max()))
        out["peak_lean_deg"] = float(lean_deg(a).max())
        out["fallen"] = g.latest_status == "fallen"
    return out


def yaw(rate=200.0):
    with _run("yaw", rate=rate, legs_down=False) as g:
        g.wait_started()
        g.advance(2.0)
        a0 = _window(g, 1.5, 2.0)
        x0, y0, yaw0 = a0["x"].mean(), a0["y"].mean(), a0["yaw"].mean()
        # truth yaw is the wrapped map heading; unwrap to follow the turn
        g.heading(yaw0 + 2 * math.pi)
        t0 = g.now()
        g.advance(t0 + 12.0)
        a = _window(g, t0)
        turned = np.unwrap(a["yaw"]) - yaw0
        done = np.nonzero(np.abs(turned - 2 * math.pi) < math.radians(2))[0]
        return {"turned_deg": float(np.degrees(turned[-1])),
                "time_to_within_2deg_s": float(a["t"][done[0]] - t0) if len(done) else math.inf,
                "max_ball_distance_m": float(np.hypot(a["x"] - x0, a["y"] - y0).max()),
                "peak_lean_deg": float(lean_deg(a).max()),
                "fallen": g.latest_status == "fallen"}


def _wait_mode(g, mode, timeout_sim=30.0):
    t_end = g.now() + timeout_sim
    while g.latest_mode != mode:
        if g.now() > t_end or g.latest_status == "fallen":
            return False
        g.advance(g.now() + 0.05)
    return True


def transitions(rate=200.0, cycles=20, cycles_without_adjust=5, tilt=(-0.03, 0.04)):
    """Rest -> balance -> rest cycles from a tilted rest pose, legs-adjust on, then off."""
    out = {}
    for adjust, n in ((True, cycles), (False, cycles_without_adjust)):
        key = "adjust_on" if adjust else "adjust_off"
        with _run(f"transitions_{key}", rate=rate, legs_down=True,
                  hw_params={"initial.roll": tilt[0], "initial.pitch": tilt[1]},
                  node_params={"leg_controller": {"adjust_enabled": adjust}}) as g:
            g.wait_started()
            g.advance(1.0)
            rows, falls, refusals = [], 0, []
            for c in range(n):
                # the hoofs settle on the floor after sitting (the leg controller keeps
                # extending a leg whose hoof lifts as the body settles): ask when every
                # hoof has been down for 0.3 s, and again (at most 5 times) when refused
                # because one lifted meanwhile; every refusal is reported
                ok, msg = False, ""
                for _attempt in range(6):
                    t_wait, down_since = g.now() + 5.0, None
                    while g.now() < t_wait:
                        if all(g.rec.truth[-1].hoofs):
                            down_since = g.now() if down_since is None else down_since
                            if g.now() - down_since >= 0.3:
                                break
                        else:
                            down_since = None
                        g.advance(g.now() + 0.05)
                    t_req = g.now()
                    ok, msg = g.set_mode("balance")
                    if ok or "not all hoofs" not in msg:
                        break
                    refusals.append(msg)
                if not ok:
                    refusals.append(msg)
                    break
                up = _wait_mode(g, "balance")
                t_bal = g.now()
                g.advance(t_bal + 1.5)
                ok, msg = g.set_mode("rest")
                if not ok:
                    refusals.append(msg)
                    break
                down = _wait_mode(g, "rest")
                g.advance(g.now() + 1.0)
                # transient: the largest lean while the balance controller is on, from
                # balance on (standing_up) until it is off again (rest)
                on = [t for t, m in g.rec.modes if t >= t_req and m == "standing_up"]
                off = [t for t, m in g.rec.modes if t >= t_bal and m == "rest"]
                t_on = on[0] if on else t_req
                t_off = off[0] if off else g.now()
                a = _window(g, t_on, t_off)
                rest_tilt = float(lean_deg(_window(g, t_req - 0.3, t_req)).max())
                rows.append({"cycle": c, "stood_up": up, "sat_down": down,
                             "peak_lean_deg": float(lean_deg(a).max()),
                             "tilt_at_rest_deg": rest_tilt,
                             "stand_up_s": float(t_bal - t_req)})
                if g.latest_status == "fallen" or not (up and down):
                    falls += 1
                    break
            out[key] = {"cycles": len(rows), "falls_or_stuck": falls, "refusals": refusals,
                        "largest_transient_deg": max((r["peak_lean_deg"] for r in rows), default=math.nan),
                        "initial_tilt_deg": [math.degrees(v) for v in tilt], "per_cycle": rows}
    return out


def _min_jerk(t, T):
    s = np.clip(t / T, 0, 1)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def arms(rate=200.0):
    from ballbot_control.parts import ArmTrajectory

    joints = ["arm_left_1", "arm_right_1"]
    T = 1.0                              # 0 -> 90 deg in 1 s, back in 1 s

    def desired(tau):
        up = _min_jerk(tau, T) * (math.pi / 2)
        down = (1 - _min_jerk(tau - T, T)) * (math.pi / 2)
        return np.where(tau <= T, up, down)

    with _run("arms", rate=rate, legs_down=False, model="ballbot_3d_arms", arms=True) as g:
        g.wait_started()
        g.advance(2.0)
        a0 = _window(g, 1.5, 2.0)
        x0, y0 = a0["x"].mean(), a0["y"].mean()
        times = np.arange(0.0, 2 * T + 1e-9, 0.02)
        q = np.array([float(desired(tau)) for tau in times])
        dq = np.array([float((desired(tau + 1e-4) - desired(tau - 1e-4)) / 2e-4)
                       if 0 < tau < 2 * T else 0.0 for tau in times])
        g.arm_trajectory(ArmTrajectory(joints, times, np.stack([q, q], 1), np.stack([dq, dq], 1),
                                       start_ns=3_000_000_000))
        g.advance(9.0)
        a = _window(g, 3.0, 9.0)
        q_des = desired(a["t"] - 3.0)
        err = np.abs(a["arms"][:, [0, 2]] - q_des[:, None])
        return {"max_tracking_error_deg": float(np.degrees(err.max())),
                "max_ball_distance_m": float(np.hypot(a["x"] - x0, a["y"] - y0).max()),
                "peak_lean_deg": float(lean_deg(a).max()),
                "fallen": g.latest_status == "fallen"}


def intent(rate=200.0, soft=20.0, hard=80.0):
    out = {}
    with _run("intent", rate=rate, legs_down=False) as g:
        g.wait_started()
        # the first push at 5 s: the observer's ground-truth subscription is discovered
        # while the graph already runs (seconds on a loaded machine)
        for label, force, t in (("soft", soft, 5.0), ("hard", hard, None)):
            t = t if t is not None else g.now() + 0.5
            g.advance(t)
            s0 = g.station()
            a0 = _window(g, t - 0.5, t)
            if not len(a0["x"]):
                raise RuntimeError(f"no ground truth observed in [{t - 0.5}, {t}] s")
            p0 = (a0["x"].mean(), a0["y"].mean())
            g.push(0.0, force, 0.2)
            tp = g.now()
            g.advance(tp + 7.0)
            s1 = g.station()
            a = _window(g, tp + 6.5, tp + 7.0)
            p1 = (a["x"].mean(), a["y"].mean())
            out[label] = {"force_N": force, "station_before": s0, "station_after": s1,
                          "station_moved_m": float(math.hypot(s1[0] - s0[0], s1[1] - s0[1])),
                          "ball_moved_m": float(math.hypot(p1[0] - p0[0], p1[1] - p0[1]))}
        out["fallen"] = g.latest_status == "fallen"
    return out


#: the figures compared between the closed loop and a graph run (path in the scenario's result)
COMPARED = {
    "balance": ["max_abs_pitch_deg", "max_abs_roll_deg", "max_ball_distance_mm"],
    "push": ["push_50N.peak_lean_deg", "push_50N.time_back_within_5cm_s", "largest_survived_push_N"],
    "velocity": ["x.max_error_after_2s_percent", "y.max_error_after_2s_percent",
                 "stop.max_error_after_2s_percent"],
    "yaw": ["time_to_within_2deg_s", "max_ball_distance_m"],
    "transitions": ["adjust_on.largest_transient_deg", "adjust_off.largest_transient_deg"],
    "arms": ["max_tracking_error_deg", "max_ball_distance_m"],
    "intent": ["soft.ball_moved_m", "hard.station_moved_m"],
}


def _figure(result: dict, path: str):
    for key in path.split("."):
        result = result.get(key, {}) if isinstance(result, dict) else {}
    return result if isinstance(result, (int, float)) else None


def compare(results: dict, rate: int, suffix: str) -> dict:
    """closed-loop figure / graph figure for each COMPARED figure present in both."""
    out = {}
    for name, paths in COMPARED.items():
        cl, gr = results.get(f"{name}@{rate}Hz"), results.get(f"{name}@{rate}Hz{suffix}")
        if not cl or not gr:
            continue
        for path in paths:
            a, b = _figure(cl, path), _figure(gr, path)
            if a is not None and b is not None:
                out[f"{name}.{path}"] = {"closed_loop": a, "graph": b,
                                         "ratio": a / b if b else (1.0 if a == 0 else None)}
    return out


SCENARIOS = {"balance": balance, "push": push, "velocity": velocity, "yaw": yaw,
             "transitions": transitions, "arms": arms, "intent": intent}


def main(argv=None) -> int:
    import signal
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))   # stop the graph on SIGTERM
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenarios", nargs="*", help=f"any of {', '.join(SCENARIOS)}")
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--quick", action="store_true", help="shorter runs (balance 10 s, 2 cycles)")
    ap.add_argument("--graph", metavar="LAYOUT", choices=("all", "true", "false"),
                    help="run through the node graph (processes, lockstep) in this layout")
    ap.add_argument("--compare", metavar="SUFFIX",
                    help="only compare the stored closed-loop figures with those of key suffix "
                         "SUFFIX (e.g. .graph_false) and store the ratios")
    args = ap.parse_args(argv)
    DRIVER["graph"] = args.graph
    out = ROOT / "bench" / "results" / "control_scenarios.json"
    if args.compare:
        stored = json.loads(out.read_text())
        ratios = compare(stored, int(args.rate), args.compare)
        stored[f"comparison{args.compare}"] = ratios
        out.write_text(json.dumps(stored, indent=2, default=float) + "\n")
        for k, v in ratios.items():
            print(f"{k}: closed loop {v['closed_loop']:.4g}, graph {v['graph']:.4g}, "
                  f"ratio {v['ratio']:.3f}" if v["ratio"] is not None else f"{k}: {v}")
        return 0
    names = args.scenarios or list(SCENARIOS)
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenario(s) {unknown}; known: {list(SCENARIOS)}")
    results = {}
    for name in names:
        kw = {"rate": args.rate}
        if args.quick and name == "balance":
            kw["duration"] = 10.0
        if args.quick and name == "transitions":
            kw.update(cycles=2, cycles_without_adjust=1)
        t0 = time.monotonic()
        try:
            results[name] = SCENARIOS[name](**kw)
        except Exception as exc:  # report and go on with the next scenario
            results[name] = {"error": f"{type(exc).__name__}: {exc}"}
        results[name]["wall_s"] = round(time.monotonic() - t0, 1)
        print(f"== {name}: {json.dumps(results[name], default=float)}", flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    previous = json.loads(out.read_text()) if out.exists() else {}
    suffix = f".graph_{args.graph}" if args.graph else ""
    previous.update({f"{k}@{int(args.rate)}Hz{suffix}": v for k, v in results.items()})
    out.write_text(json.dumps(previous, indent=2, default=float) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
