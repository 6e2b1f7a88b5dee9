"""Issue 6: the graceful-motion figure of 1.4 and the experiments of 4.3, in simulation.

    ./ballbot exec -- python bench/planner_experiments.py [--only NAME [NAME ...]] [--plan-only]

NAME: graceful, pure_body, arm_forward, arm_lateral, fifty_fifty, waving, carrying
(default: all). Writes out/planner_experiments/<name>.png and merges every measured
figure into bench/results/planner_experiments.json (one entry per experiment).

graceful (1.4), ROS-free: a 2 m straight motion in T = 5 s, (a) trapezoidal velocity
(piecewise-constant acceleration, the same distance, duration and peak acceleration as
(b)), (b) the rest-to-rest nonic (C^4). Both go through the same pipeline: ShapePlanner
(ballbot_3d) -> OuterLoop trajectory law (planned shape + PD compensation) ->
BalanceController, with the StateEstimator on the simulated sensors, on the nonlinear
hw_sim Simulator core (``ballbot_bringup.experiments.closed_loop``). For the trapezoid
the planner sees a' = a'' = 0 between the switches, so its planned lean steps with the
acceleration: that is what "tracking a discontinuous acceleration profile through the
controller" means for this architecture. Peak jerk: third derivative of the true ball
position from the accelerations at the physics rate (1 kHz); peak torque rate: ball
motor torque tau_x (N m) differenced at the control rate (200 Hz). Variants: the
thesis map (4.33) and the default second-order map, each on the frictionless model
(no friction compensation) and with the model's friction (D_c, D_v) plus the balance
controller's compensation; and the thesis map, frictionless, with the ball encoders'
quantization removed (1e-9 rad instead of 16384 counts/rev: the continuous case's
torque rate is otherwise set by the quantization noise through the estimator). The primary figure (thesis comparison) is thesis map,
frictionless.

4.3 experiments: in the one-process closed loop by default (--graph LAYOUT: the node graph in
lockstep): hw_sim + state_estimator + balance_controller +
outer_loop + yaw_controller + leg_controller (+ arm_controller) via
``ballbot_bringup.graph_run.GraphRun``, with shape_planner (``planner=True``) in the same
ProcessGroup. The robot starts balancing (legs up), set_mode navigate, then
shape_planner/plan with publish=true (frame odom, positions relative to the estimated
position from ballbot_state); outer_loop tracks the published reference and forwards
the planned arm angles on arm_trajectory. hw_sim lockstep_timeout is raised to 60 s
(see Experiment). All figures from hw_sim's ground truth; the
reference start is the first control tick after the observer received the reference.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "out" / "planner_experiments"
RESULTS = ROOT / "bench" / "results" / "planner_experiments.json"
RATE = 200.0
DT = 1.0 / RATE


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


# ============================================================================ 1.4
def graceful(distance=2.0, duration=5.0, t_start=0.5, settle=1.5):
    from ballbot_dynamics import load_model
    from ballbot_bringup import experiments as ex
    from ballbot_planner.shape_planner import ShapePlanner
    from ballbot_planner.trajectories import Nonic

    p0, p1 = np.zeros(2), np.array([distance, 0.0])
    nonic = Nonic(duration, p0, p1)
    trap = ex.trapezoid_like(nonic, p0, p1)
    tt = np.linspace(0, duration, 50001)
    out = {"distance_m": distance, "duration_s": duration,
           "nonic": {"peak_velocity": ex.peak(nonic.evaluate(tt, 1)),
                     "peak_acceleration": ex.peak(nonic.evaluate(tt, 2)),
                     "peak_desired_jerk": ex.peak(nonic.evaluate(tt, 3))},
           "trapezoid": {"peak_velocity": ex.peak(trap.evaluate(tt, 1)),
                         "peak_acceleration": ex.peak(trap.evaluate(tt, 2)),
                         "acceleration_phase_s": trap.t_acc,
                         "peak_desired_jerk": "inf (acceleration steps)"},
           "thesis": {"jerk_ratio": 179.0, "torque_rate_ratio": 15.25,
                      "torque_rate_discontinuous_Nm_s": 117.0, "torque_rate_continuous_Nm_s": 7.68},
           "variants": {}}
    planner = ShapePlanner(load_model("ballbot_3d"), sample_period=0.01)
    runs = {}
    fine = {"encoders.ball_resolution": 1e-9, "encoders.yaw_resolution": 1e-9}
    variants = [(form, friction, None) for form in ("thesis", "second_order")
                for friction in (False, True)] + [("thesis", False, fine)]
    for form, friction, hw in variants:
            key = (f"{form}_map.{'friction' if friction else 'frictionless'}"
                   + (".fine_encoders" if hw else ""))
            v = {}
            for label, desired in (("discontinuous", trap), ("continuous", nonic)):
                plan = planner.plan(desired, shape_map=form)
                res = ex.closed_loop(plan, duration, settle=settle, t_start=t_start,
                                     friction=friction, hw_overrides=hw)
                dtp = float(res.t_phys[1] - res.t_phys[0])
                jerk = np.diff(res.acc[:, 0]) / dtp
                trate = np.diff(res.torque[:, 0]) / DT
                tj, ttr = res.t_phys[1:], res.t_ctrl[1:]
                tau_d = np.clip(res.t_phys - t_start, 0, duration)
                des = desired.evaluate(tau_d, 0)
                err = np.linalg.norm(res.pos - des, axis=1)
                mov = (res.t_phys >= t_start) & (res.t_phys <= t_start + duration)
                ij, it = int(np.argmax(np.abs(jerk))), int(np.argmax(np.abs(trate)))
                # jerk of the control-period mean accelerations (200 Hz): insensitive to
                # the steps of the zero-order-held torque inside a period
                sub = int(round(DT / dtp))
                vel_c = res.vel[sub - 1::sub, 0]
                jerk_c = np.diff(np.diff(vel_c) / DT) / DT
                ic = int(np.argmax(np.abs(jerk_c)))
                # the same peaks restricted to the motion itself [t_start, t_start + T)
                # (excludes the outer loop's trajectory -> station-keeping handover)
                tcj = res.t_phys[sub - 1::sub][1:-1]
                wj = (tcj >= t_start) & (tcj < t_start + duration)
                wt = (ttr >= t_start) & (ttr < t_start + duration)
                v[label + "_during_motion"] = {
                    "peak_jerk_m_s3": float(np.abs(jerk_c[wj]).max()),
                    "peak_torque_rate_Nm_s": float(np.abs(trate[wt]).max())}
                v[label] = {"peak_jerk_m_s3": float(abs(jerk_c[ic])),
                            "peak_jerk_time_s": float(res.t_phys[sub - 1::sub][ic + 1]),
                            "peak_jerk_1kHz_m_s3": float(abs(jerk[ij])), "peak_jerk_1kHz_time_s": float(tj[ij]),
                            "peak_torque_rate_Nm_s": float(abs(trate[it])),
                            "peak_torque_rate_time_s": float(ttr[it]),
                            "peak_torque_Nm": float(np.abs(res.torque[:, 0]).max()),
                            "rms_error_vs_desired_m": float(np.sqrt(np.mean(err[mov] ** 2))),
                            "final_error_m": float(err[-1]),
                            "planner_sse_m2": float(plan.sse), "fallen": res.fallen}
                runs[(key, label)] = (res, desired, jerk, trate)
            v["jerk_ratio"] = v["discontinuous"]["peak_jerk_m_s3"] / v["continuous"]["peak_jerk_m_s3"]
            v["jerk_ratio_1kHz"] = (v["discontinuous"]["peak_jerk_1kHz_m_s3"]
                                    / v["continuous"]["peak_jerk_1kHz_m_s3"])
            v["torque_rate_ratio"] = (v["discontinuous"]["peak_torque_rate_Nm_s"]
                                      / v["continuous"]["peak_torque_rate_Nm_s"])
            dm, cm = v["discontinuous_during_motion"], v["continuous_during_motion"]
            v["during_motion"] = {"jerk_ratio": dm["peak_jerk_m_s3"] / cm["peak_jerk_m_s3"],
                                  "torque_rate_ratio": dm["peak_torque_rate_Nm_s"] / cm["peak_torque_rate_Nm_s"]}
            out["variants"][key] = v
            print(f"  graceful {key}: jerk (1 kHz) {v['jerk_ratio_1kHz']:.1f}x; "
                  f"jerk (200 Hz) {v['discontinuous']['peak_jerk_m_s3']:.1f} / "
                  f"{v['continuous']['peak_jerk_m_s3']:.2f} m/s^3 = {v['jerk_ratio']:.1f}x, "
                  f"torque rate {v['discontinuous']['peak_torque_rate_Nm_s']:.1f} / "
                  f"{v['continuous']['peak_torque_rate_Nm_s']:.2f} N m/s = {v['torque_rate_ratio']:.2f}x; "
                  f"during the motion: jerk {dm['peak_jerk_m_s3']:.1f} / {cm['peak_jerk_m_s3']:.2f} = "
                  f"{v['during_motion']['jerk_ratio']:.1f}x, torque rate {dm['peak_torque_rate_Nm_s']:.1f} / "
                  f"{cm['peak_torque_rate_Nm_s']:.2f} = {v['during_motion']['torque_rate_ratio']:.2f}x",
                  flush=True)
    out["primary"] = "thesis_map.frictionless"
    _plot_graceful(runs, out, t_start, duration)
    return out


def _plot_graceful(runs, out, t_start, duration):
    plt = _plt()
    for key in out["variants"]:
        fig, ax = plt.subplots(6, 1, figsize=(9, 15), sharex=True)
        for label, color in (("discontinuous", "tab:red"), ("continuous", "tab:blue")):
            res, desired, jerk, trate = runs[(key, label)]
            tau = np.clip(res.t_phys - t_start, 0, duration)
            ax[0].plot(res.t_phys, res.pos[:, 0], color=color, label=f"{label} (simulated)")
            ax[0].plot(res.t_phys, desired.evaluate(tau, 0)[:, 0], "--", color=color, lw=0.8,
                       label=f"{label} (desired)")
            ax[1].plot(res.t_phys, res.vel[:, 0], color=color)
            ax[2].plot(res.t_phys, res.acc[:, 0], color=color, lw=0.7)
            ax[2].plot(res.t_phys, desired.evaluate(tau, 2)[:, 0], "--", color=color, lw=0.8)
            ax[3].plot(res.t_phys[1:], jerk, color=color, lw=0.6)
            ax[4].plot(res.t_ctrl, res.torque[:, 0], color=color, lw=0.7)
            ax[5].plot(res.t_ctrl[1:], trate, color=color, lw=0.6)
        v = out["variants"][key]
        for a, yl in zip(ax, ("x (m)", "x' (m/s)", "x'' (m/s^2)", "x''' (m/s^3)",
                              "tau_x (N m)", "d tau_x/dt (N m/s)")):
            a.set_ylabel(yl)
            a.grid(alpha=0.3)
        ax[3].set_yscale("symlog", linthresh=1.0)
        ax[5].set_yscale("symlog", linthresh=1.0)
        ax[0].legend(fontsize=7)
        ax[-1].set_xlabel("t (s)")
        ax[0].set_title(f"1.4 graceful motion, {key}: peak jerk ratio {v['jerk_ratio']:.1f}x "
                        f"(thesis 179x), peak torque-rate ratio {v['torque_rate_ratio']:.2f}x "
                        f"(thesis 15.25x)", fontsize=9)
        fig.tight_layout()
        name = "graceful" if key == out["primary"] else f"graceful.{key}"
        fig.savefig(OUT / f"{name}.png", dpi=90)
        plt.close(fig)


# ============================================================================ 4.3
ARMS = ("arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2")


def plan_request(model, times, waypoints, kind="nonic", weights=(), switch_times=(),
                 phase_weights=(), constraint=None, publish=True):
    """The experiment's shape_planner/plan request (frame odom, 10 ms grid, optimised)."""
    from ballbot_msgs.srv import PlanShapeTrajectory
    req = PlanShapeTrajectory.Request()
    req.model = model
    req.trajectory_type = kind
    req.waypoint_times = [float(v) for v in times]
    req.waypoints = [float(v) for v in np.asarray(waypoints, float).ravel()]
    req.sample_period = 0.01
    req.weights = [float(v) for v in weights]
    req.weight_switch_times = [float(v) for v in switch_times]
    req.phase_weights = [float(v) for v in np.asarray(phase_weights, float).ravel()]
    if constraint is not None:
        names, t, q, qd, qdd = constraint
        c = req.arm_constraint
        c.model = model
        c.shape_names = list(names)
        c.time = [float(v) for v in t]
        c.values = [float(v) for v in q.ravel()]
        c.rates = [float(v) for v in qd.ravel()]
        c.accels = [float(v) for v in qdd.ravel()]
    req.optimize = True
    req.publish = publish
    req.frame_id = "odom"
    return req


#: the 4.3 runs: in the one-process closed loop (default), or --graph LAYOUT through processes
BACKEND = {"graph": None}


def Experiment(name, model="ballbot_3d_arms", settle=3.0):
    """The experiment's run: closed loop unless ``--graph`` asked for the node graph."""
    if BACKEND["graph"] is None:
        return ClosedLoopExperiment(name, model, settle)
    return GraphExperiment(name, model, settle)


class GraphExperiment:
    """One graph run: GraphRun + shape_planner, plan on request, record, measure."""

    def __init__(self, name, model="ballbot_3d_arms", settle=3.0):
        from ballbot_bringup.graph_run import GraphRun

        self.name, self.model, self.settle = name, model, settle
        arms = model == "ballbot_3d_arms"
        # lockstep_timeout: hw_sim must never go on without the tick's commands, or a
        # slow reply (a loaded machine, the reference message of a long plan) starves the
        # controllers, the watchdog fires and the robot falls (seen with the default 0.5 s)
        self.g = GraphRun(rate=RATE, lockstep=True, model=model, legs_down=False, arms=arms,
                          log_dir=OUT / "logs" / name, hw_params={"lockstep_timeout": 60.0},
                          planner=True, compose=BACKEND["graph"],
                          node_params={"shape_planner": {"preload_models": [model]}})
        from ballbot_msgs.msg import BodyAngleCommand, ReferenceTrajectory
        from ballbot_msgs.srv import PlanShapeTrajectory
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        n = self.g.node
        self.ref_msgs = []          # (sim t on receipt, msg)
        self.cmds = []              # (t, roll, pitch)
        n.create_subscription(ReferenceTrajectory, "reference_trajectory",
                              lambda m: self.ref_msgs.append((self.g.latest_t, m)), 10)
        n.create_subscription(BodyAngleCommand, "body_angle_cmd", lambda m: self.cmds.append(
            (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.roll, m.pitch)),
            QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
        self.cli = n.create_client(PlanShapeTrajectory, "shape_planner/plan")

    def close(self):
        self.g.close()

    def start(self, t_balance=2.0):
        g = self.g
        g.wait_started()
        g.advance(t_balance)
        ok, msg = g.set_mode("navigate")
        if not ok:
            raise RuntimeError(f"set_mode navigate refused: {msg}")
        g.advance(g.now() + 0.5)
        if not self.cli.wait_for_service(timeout_sec=180.0):
            raise TimeoutError("shape_planner/plan not available")
        e = g.rec.est[-1]
        return np.array([e.x, e.y])

    def plan(self, times, waypoints, kind="nonic", weights=(), switch_times=(), phase_weights=(),
             constraint=None):
        req = plan_request(self.model, times, waypoints, kind, weights, switch_times,
                           phase_weights, constraint)
        n_before = len(self.ref_msgs)
        w0 = time.monotonic()
        resp = self.g._call(self.cli, req, timeout=300.0)
        wall = time.monotonic() - w0
        if not resp.success:
            raise RuntimeError(f"plan refused: {resp.message}")
        deadline = time.monotonic() + 10.0
        while len(self.ref_msgs) == n_before and time.monotonic() < deadline:
            time.sleep(0.01)
        t_recv = self.ref_msgs[-1][0] if len(self.ref_msgs) > n_before else self.g.now()
        # outer_loop starts the reference on the first ballbot_state after its receipt
        self.t0 = round(t_recv / DT) * DT + DT
        self.resp = resp
        pts = resp.reference.points
        f = lambda name: np.array([list(getattr(p, name)) for p in pts], float)
        self.ref = {"t": np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in pts]),
                    "position": f("position"), "velocity": f("velocity"),
                    "acceleration": f("acceleration"), "body": f("body_angles"), "arms": f("arm_angles")}
        return {"planner_message": resp.message, "planner_sse_m2": float(resp.sse),
                "planner_solve_time_s": float(resp.solve_time), "plan_call_wall_s": wall,
                "reference_start_s": self.t0,
                "reference_peak_velocity_mps": float(np.linalg.norm(self.ref["velocity"], axis=1).max()),
                "reference_peak_acceleration_mps2": float(np.linalg.norm(self.ref["acceleration"], axis=1).max())}

    def run_to_end(self):
        self.g.advance(self.t0 + self.ref["t"][-1] + self.settle)

    def measure(self, p_start):
        from ballbot_bringup import experiments as ex
        g = self.g
        a = g.rec.arrays(self.t0 - 0.5)
        t = a["t"]
        pos = np.stack([a["x"], a["y"]], 1)
        vel = np.stack([a["vx"], a["vy"]], 1)
        acc = ex.moving_average(ex.derivative(vel, DT), 5)        # 25 ms smoothing
        # odom (reference frame) vs map (truth): the estimator's origin, measured at the start
        est = g.rec.arrays(self.t0 - 0.5, self.t0, source="est")
        tru = g.rec.arrays(self.t0 - 0.5, self.t0)
        n = min(len(est["t"]), len(tru["t"]))
        off = np.array([np.mean(tru["x"][-n:] - est["x"][-n:]), np.mean(tru["y"][-n:] - est["y"][-n:])])
        ref = self.ref
        err, rms, final, ref_pos = ex.tracking(t, pos, ref["t"], ref["position"] + off, self.t0)
        inside = (t >= self.t0) & (t <= self.t0 + ref["t"][-1])
        tau = np.clip(t - self.t0, 0, ref["t"][-1])
        ref_arms = np.stack([np.interp(tau, ref["t"], ref["arms"][:, i]) for i in range(4)], 1)
        ref_body = np.stack([np.interp(tau, ref["t"], ref["body"][:, i]) for i in range(2)], 1)
        arm_err = a["arms"] - ref_arms if a["arms"].size and a["arms"].shape[1] == 4 else np.zeros((len(t), 4))
        start = pos[np.searchsorted(t, self.t0)]
        m = {"fallen": g.latest_status == "fallen",
             "peak_velocity_mps": float(np.linalg.norm(vel[inside], axis=1).max()),
             "peak_acceleration_mps2": float(np.linalg.norm(acc[inside], axis=1).max()),
             "peak_acceleration_time_after_start_s": float(
                 t[inside][np.argmax(np.linalg.norm(acc[inside], axis=1))] - self.t0),
             "peak_acceleration_100ms_smoothing_mps2": float(np.linalg.norm(
                 ex.moving_average(ex.derivative(vel, DT), 20)[inside], axis=1).max()),
             "peak_acceleration_after_first_0.2s_mps2": float(np.linalg.norm(
                 acc[inside & (t >= self.t0 + 0.2)], axis=1).max()),
             "rms_position_error_m": rms,
             "final_position_error_m": final,
             "max_position_error_m": float(err[inside].max()),
             "distance_travelled_m": float(np.linalg.norm(pos[-1] - start)),
             "max_ball_excursion_from_start_m": float(np.linalg.norm(pos[inside] - start, axis=1).max()),
             "max_body_lean_deg": float(np.degrees(np.max(np.hypot(a["roll"], a["pitch"])[inside]))),
             "max_body_angle_tracking_error_deg": float(np.degrees(np.max(np.abs(
                 np.stack([a["roll"], a["pitch"]], 1)[inside] - ref_body[inside])))),
             "arm_tracking_error_max_deg": {n_: float(np.degrees(np.abs(arm_err[inside, i]).max()))
                                            for i, n_ in enumerate(ARMS)},
             "arm_tracking_error_rms_deg": {n_: float(np.degrees(np.sqrt(np.mean(arm_err[inside, i] ** 2))))
                                            for i, n_ in enumerate(ARMS)},
             "odom_to_map_offset_m": off.tolist(), "sim_end_s": float(t[-1])}
        # compensation angles: commanded (planned + feedback) minus planned lean
        c = np.array([r for r in self.cmds if self.t0 <= r[0] <= self.t0 + ref["t"][-1]])
        if len(c):
            tc = np.clip(c[:, 0] - self.t0, 0, ref["t"][-1])
            planned = np.stack([np.interp(tc, ref["t"], ref["body"][:, i]) for i in range(2)], 1)
            comp = c[:, 1:3] - planned
            m["max_compensation_deg"] = float(np.degrees(np.abs(comp).max()))
        else:
            comp, tc = np.zeros((0, 2)), np.zeros(0)
        self.series = dict(t=t, pos=pos, ref_pos=ref_pos, err=err, roll=a["roll"], pitch=a["pitch"],
                           ref_body=ref_body, arms=a["arms"], ref_arms=ref_arms, inside=inside,
                           comp_t=tc + self.t0, comp=comp, start=start)
        return m

    def plot(self, title):
        plt = _plt()
        s = self.series
        fig, ax = plt.subplots(2, 2, figsize=(13, 8))
        a = ax[0, 0]
        a.plot(s["t"], s["pos"][:, 0], "tab:blue", label="x (truth)")
        a.plot(s["t"], s["ref_pos"][:, 0], "--", color="tab:blue", lw=0.9, label="x (planned)")
        a.plot(s["t"], s["pos"][:, 1], "tab:orange", label="y (truth)")
        a.plot(s["t"], s["ref_pos"][:, 1], "--", color="tab:orange", lw=0.9, label="y (planned)")
        a.set_ylabel("ball position (m)")
        a.legend(fontsize=7)
        a = ax[0, 1]
        a.plot(s["pos"][:, 0], s["pos"][:, 1], label="truth")
        a.plot(s["ref_pos"][:, 0], s["ref_pos"][:, 1], "--", label="planned")
        a.set_xlabel("x (m)")
        a.set_ylabel("y (m)")
        a.axis("equal")
        a.legend(fontsize=7)
        a = ax[1, 0]
        a.plot(s["t"], np.degrees(s["roll"]), "tab:green", label="roll (truth)")
        a.plot(s["t"], np.degrees(s["ref_body"][:, 0]), "--", color="tab:green", lw=0.9, label="roll (planned)")
        a.plot(s["t"], np.degrees(s["pitch"]), "tab:red", label="pitch (truth)")
        a.plot(s["t"], np.degrees(s["ref_body"][:, 1]), "--", color="tab:red", lw=0.9, label="pitch (planned)")
        if len(s["comp"]):
            a.plot(s["comp_t"], np.degrees(s["comp"][:, 0]), ":", color="tab:green", label="roll compensation")
            a.plot(s["comp_t"], np.degrees(s["comp"][:, 1]), ":", color="tab:red", label="pitch compensation")
        a.set_ylabel("body angle (deg)")
        a.set_xlabel("t (s)")
        a.legend(fontsize=7)
        a = ax[1, 1]
        if s["arms"].size and s["arms"].shape[1] == 4:
            for i, (n_, c) in enumerate(zip(ARMS, ("tab:blue", "tab:cyan", "tab:red", "tab:pink"))):
                a.plot(s["t"], np.degrees(s["arms"][:, i]), color=c, label=f"{n_} (truth)")
                a.plot(s["t"], np.degrees(s["ref_arms"][:, i]), "--", color=c, lw=0.9)
            a.set_ylabel("arm angle (deg), dashed: planned/constraint")
        else:
            a.plot(s["t"], 100 * s["err"], label="position error (cm)")
            a.set_ylabel("position error (cm)")
        a.set_xlabel("t (s)")
        a.legend(fontsize=7)
        for a in ax.ravel():
            a.grid(alpha=0.3)
        fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        fig.savefig(OUT / f"{self.name}.png", dpi=90)
        plt.close(fig)



class ClosedLoopExperiment(GraphExperiment):
    """The same run in the one-process closed loop (``closed_loop.ClosedLoopRun``, noise
    and friction on): the plan request served in-process by the shape planner's request
    handling (``PlanningService``, what the node calls), its reference tracked through
    the control stack (navigate mode, planned arms to the arm controller)."""

    def __init__(self, name, model="ballbot_3d_arms", settle=3.0):
        from ballbot_bringup.closed_loop import ClosedLoopRun
        from ballbot_planner.planning_service import PlanningService

        self.name, self.model, self.settle = name, model, settle
        self.g = ClosedLoopRun(rate=RATE, model=model, legs_down=False)
        self.service = PlanningService()
        self.ref_msgs = []

    def close(self):
        pass

    def start(self, t_balance=2.0):
        g = self.g
        g.wait_started()
        g.advance(t_balance)
        ok, msg = g.set_mode("navigate")
        if not ok:
            raise RuntimeError(f"set_mode navigate refused: {msg}")
        g.advance(g.now() + 0.5)
        s = g.loop.stack.estimator.core.state
        return np.array([s.x, s.y])

    def plan(self, times, waypoints, kind="nonic", weights=(), switch_times=(), phase_weights=(),
             constraint=None):
        from ballbot_control.nodes.outer_loop import reference_from_msg
        from ballbot_planner.nodes.shape_planner import reference_message
        req = plan_request(self.model, times, waypoints, kind, weights, switch_times,
                           phase_weights, constraint)
        w0 = time.monotonic()
        plan, error = self.service.handle(req)
        if plan is None:
            raise RuntimeError(f"plan refused: {error}")
        msg = reference_message(plan, "odom")
        wall = time.monotonic() - w0
        ref, arms = reference_from_msg(msg)
        self.g.loop.stack.follow(ref, 0, arms)
        self.t0 = self.g.now() + DT          # the next tick starts the reference
        pts = msg.points
        f = lambda name: np.array([list(getattr(p, name)) for p in pts], float)
        self.ref = {"t": ref.t, "position": ref.position, "velocity": ref.velocity,
                    "acceleration": ref.acceleration, "body": ref.body_angles, "arms": f("arm_angles")}
        return {"planner_message": plan.message, "planner_sse_m2": float(plan.sse),
                "planner_solve_time_s": float(plan.solve_time), "plan_call_wall_s": wall,
                "reference_start_s": self.t0,
                "reference_peak_velocity_mps": float(np.linalg.norm(ref.velocity, axis=1).max()),
                "reference_peak_acceleration_mps2": float(np.linalg.norm(ref.acceleration, axis=1).max())}

    @property
    def cmds(self):
        rec = self.g.loop.rec
        return [(t, r, p) for t, (r, p) in zip(rec.t, rec.lean)]

def _experiment(name, model, body, title_fn, settle=3.0):
    ex = Experiment(name, model, settle)
    try:
        p0 = ex.start()
        out = body(ex, p0)
        ex.run_to_end()
        out.update(ex.measure(p0))
        ex.plot(title_fn(out))
        return out
    finally:
        ex.close()


def _title(name, extra=""):
    return lambda m: (f"{name}: peak v {m['peak_velocity_mps']:.2f} m/s, peak a "
                      f"{m['peak_acceleration_mps2']:.2f} m/s^2, RMS error {100 * m['rms_position_error_m']:.1f} cm, "
                      f"final {100 * m['final_position_error_m']:.1f} cm" + (extra and ", " + extra(m)))


# Each 4.3 experiment's plan request, as the arguments of ``plan_request`` for the start
# position p0 (m): shared by the graph runs and the planning-only measurement.
def pure_body_request(p0):
    """4.3.1: 1.414 m (1 m x, 1 m y) in 4 s, ballbot without arms, weights body only."""
    return "ballbot_3d", dict(times=[0.0, 4.0], waypoints=[p0, p0 + [1.0, 1.0]])


def arm_forward_request(p0, T=13.0):
    """4.3.2: 2 m forward with the arms only (W: body 0, each arm 0.5)."""
    return "ballbot_3d_arms", dict(times=[0.0, T], waypoints=[p0, p0 + [2.0, 0.0]],
                                   weights=[0.5, 0.5, 0.5, 0.5, 0.0, 0.0])


def arm_lateral_request(p0, T=12.0):
    """4.3.2: 1 m lateral (-y) with two weight matrices: right arm accelerates (phase 1),
    left arm decelerates (phase 2), switch at T/2 (blended over the planner's
    weight_blend_time). -y because arm joint 2 can swing outwards only (the right arm
    outwards is -, the left arm outwards is +, hw_sim arms limits)."""
    phases = [[0, 0, 1, 1, 0, 0], [1, 1, 0, 0, 0, 0]]
    return "ballbot_3d_arms", dict(times=[0.0, T], waypoints=[p0, p0 + [0.0, -1.0]],
                                   switch_times=[T / 2], phase_weights=phases)


def fifty_fifty_request(p0, T=8.0):
    """4.3.3: 2 m forward, body and arms share 50-50 (body 0.5, each arm 0.25)."""
    return "ballbot_3d_arms", dict(times=[0.0, T], waypoints=[p0, p0 + [2.0, 0.0]],
                                   weights=[0.25, 0.25, 0.25, 0.25, 0.5, 0.5])


WAVING_GOALS = np.radians([[0, 0, 0, 0], [60, 30, -20, 0], [-30, 0, 70, -40], [45, 60, 20, 10],
                           [0, 0, 0, 0]])


def waving_request(p0):
    """4.3.4: asymmetric arm constraint trajectories (four goal configurations), body
    plans to keep the ball at its start (desired motion: rest)."""
    from ballbot_bringup import experiments as ex_

    times = [(0.5, 2.5), (3.5, 5.5), (6.5, 8.5), (9.5, 11.5)]
    t, q, qd, qdd = ex_.piecewise_nonic(times, WAVING_GOALS)
    return "ballbot_3d_arms", dict(times=[0.0, float(t[-1])], waypoints=[p0, p0],
                                   constraint=(ARMS, t, q, qd, qdd))


def carrying_schedule(T_move=6.0, t_arm=2.0):
    """(total duration, start of the move) of the carrying experiment (s)."""
    t_hold0 = t_arm + 0.5
    return t_hold0 + T_move + t_arm + 0.5, t_hold0


def carrying_request(p0, T_move=6.0, t_arm=2.0):
    """4.3.4: both arms 0 -> 90 deg forward, hold while moving 2 m, back to 0."""
    from ballbot_bringup import experiments as ex_

    T, t_hold0 = carrying_schedule(T_move, t_arm)
    goals = np.radians([[0, 0, 0, 0], [90, 0, 90, 0], [90, 0, 90, 0], [0, 0, 0, 0]])
    times = [(0.0, t_arm), (t_arm + 0.25, t_arm + 0.5), (T - t_arm, T)]
    t, q, qd, qdd = ex_.piecewise_nonic(times, goals)
    wt, wp = ex_.hold_move_hold(p0, p0 + [2.0, 0.0], t_hold0, T_move, T - t_hold0 - T_move)
    return "ballbot_3d_arms", dict(times=wt, waypoints=wp, kind="spline",
                                   constraint=(ARMS, t, q, qd, qdd))


def pure_body():
    def body(ex, p0):
        out = ex.plan(**pure_body_request(p0)[1])
        out["desired"] = "nonic (1, 1) m in 4 s, ballbot_3d, W = body"
        return out
    return _experiment("pure_body", "ballbot_3d", body, _title("pure body 1.414 m in 4 s"))


def arm_forward(T=13.0):
    def body(ex, p0):
        out = ex.plan(**arm_forward_request(p0, T)[1])
        out["desired"] = f"nonic 2 m in +x in {T} s, W = diag(arm_left 0.5, arm_right 0.5, body 0)"
        return out
    return _experiment("arm_forward", "ballbot_3d_arms", body, _title("pure arm motion, 2 m forward"))


def arm_lateral(T=12.0):
    def body(ex, p0):
        out = ex.plan(**arm_lateral_request(p0, T)[1])
        out["desired"] = (f"nonic 1 m in -y in {T} s; W phase 1 = right arm, phase 2 (from "
                          f"{T / 2} s) = left arm")
        return out
    return _experiment("arm_lateral", "ballbot_3d_arms", body,
                       _title("pure arm motion, 1 m lateral, two weight matrices"))


def fifty_fifty(T=8.0):
    def body(ex, p0):
        out = ex.plan(**fifty_fifty_request(p0, T)[1])
        out["desired"] = f"nonic 2 m in +x in {T} s, W = diag(arms 0.25 each, body 0.5)"
        return out
    return _experiment("fifty_fifty", "ballbot_3d_arms", body, _title("50-50 arm and body, 2 m"))


def waving():
    def body(ex, p0):
        out = ex.plan(**waving_request(p0)[1])
        out["desired"] = ("rest (nonic p0 -> p0) with both arms constrained through 4 asymmetric goal "
                          "configurations (deg, [L1, L2, R1, R2]): "
                          + str(np.round(np.degrees(WAVING_GOALS[1:]), 0).tolist()) + "; W = body")
        return out

    r = _experiment("waving", "ballbot_3d_arms", body, _title(
        "waving (asymmetric arm constraints)", lambda m: f"max ball excursion "
        f"{100 * m['max_ball_excursion_from_start_m']:.1f} cm (thesis: within 4 cm)"))
    r["ball_within_0.04m"] = r["max_ball_excursion_from_start_m"] <= 0.04
    return r


def carrying(T_move=6.0, t_arm=2.0):
    T, t_hold0 = carrying_schedule(T_move, t_arm)
    holding = (t_hold0, t_hold0 + T_move)

    def body(ex, p0):
        out = ex.plan(**carrying_request(p0, T_move, t_arm)[1])
        out["desired"] = (f"hold {t_hold0} s, nonic 2 m in +x in {T_move} s, hold; arms_1 0 -> 90 deg "
                          f"in {t_arm} s, held, back to 0 in the last {t_arm} s; W = body")
        return out

    ex = Experiment("carrying", "ballbot_3d_arms", 3.0)
    try:
        p0 = ex.start()
        out = body(ex, p0)
        ex.run_to_end()
        out.update(ex.measure(p0))
        s = ex.series
        hold = (s["t"] >= ex.t0 + holding[0]) & (s["t"] <= ex.t0 + holding[1])
        out["mean_pitch_while_holding_deg"] = float(np.degrees(np.mean(s["pitch"][hold])))
        out["mean_planned_pitch_while_holding_deg"] = float(np.degrees(np.mean(s["ref_body"][hold, 1])))
        out["body_leans_back"] = out["mean_pitch_while_holding_deg"] < 0.0
        ex.plot(_title("carrying, both arms at 90 deg, 2 m", lambda m: "mean pitch holding "
                       f"{out['mean_pitch_while_holding_deg']:.2f} deg")(out))
        return out
    finally:
        ex.close()


PLAN_REQUESTS = {"pure_body": pure_body_request, "arm_forward": arm_forward_request,
                 "arm_lateral": arm_lateral_request, "fifty_fifty": fifty_fifty_request,
                 "waving": waving_request, "carrying": carrying_request}
PLANNING_TARGET_S = 1.0


def planning_only(names) -> dict:
    """Each named 4.3 experiment's plan request through a shape_planner node of its own
    (both models preloaded, as the graph runs preload theirs), no graph: the planner's
    solve time and the call's wall time, client to reply. Start position (0, 0)."""
    from planner import planner_service

    p0 = np.zeros(2)
    out = {}
    with planner_service(["ballbot_3d", "ballbot_3d_arms"]) as call:
        for name in names:
            model, args = PLAN_REQUESTS[name](p0)
            resp, wall = call(plan_request(model, publish=False, **args))
            if not resp.success:
                raise RuntimeError(f"{name}: plan refused: {resp.message}")
            out[name] = {"planner_solve_time_s": float(resp.solve_time), "plan_call_wall_s": wall,
                         "planner_sse_m2": float(resp.sse), "planner_message": resp.message,
                         "target_s": PLANNING_TARGET_S,
                         "meets": bool(resp.solve_time < PLANNING_TARGET_S
                                       and wall < PLANNING_TARGET_S)}
            print(f"  {name}: solve {resp.solve_time * 1e3:.1f} ms, call {wall * 1e3:.1f} ms; "
                  f"{resp.message}", flush=True)
    return out


EXPERIMENTS = {"graceful": graceful, "pure_body": pure_body, "arm_forward": arm_forward,
               "arm_lateral": arm_lateral, "fifty_fifty": fifty_fifty, "waving": waving,
               "carrying": carrying}


def _merge(name: str, record: dict) -> None:
    """Merge one entry into the results file as it is now (other runs may have written)."""
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    results[name] = record
    RESULTS.write_text(json.dumps(results, indent=2, default=float) + "\n")


def main(argv=None) -> int:
    import signal
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", metavar="NAME", help=f"any of {', '.join(EXPERIMENTS)}")
    ap.add_argument("--plan-only", action="store_true",
                    help="only the 4.3 experiments' plan requests, through a shape_planner node "
                         "(no graph): solve and call times, into the entry 'planning_only'")
    ap.add_argument("--graph", metavar="LAYOUT", choices=("all", "true", "false"),
                    help="run 4.3 through the node graph (processes, lockstep) in this layout")
    args = ap.parse_args(argv)
    BACKEND["graph"] = args.graph
    names = args.only or list(EXPERIMENTS)
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad:
        ap.error(f"unknown experiment(s) {bad}; known: {list(EXPERIMENTS)}")
    if args.plan_only:
        r = planning_only([n for n in names if n in PLAN_REQUESTS])
        r["command"] = "./ballbot exec -- python bench/planner_experiments.py --plan-only"
        r["date"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        _merge("planning_only", r)
        print(f"wrote {RESULTS.relative_to(ROOT)}")
        return 0
    OUT.mkdir(parents=True, exist_ok=True)
    for name in names:
        w0 = time.monotonic()
        try:
            r = EXPERIMENTS[name]()
        except Exception as exc:     # report and go on
            import traceback
            traceback.print_exc()
            r = {"error": f"{type(exc).__name__}: {exc}"}
        r["wall_s"] = round(time.monotonic() - w0, 1)
        r["command"] = f"./ballbot exec -- python bench/planner_experiments.py --only {name}"
        r["date"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        print(f"== {name}: {json.dumps(r, default=float)}", flush=True)
        _merge(name, r)
    print(f"wrote {RESULTS.relative_to(ROOT)} and {OUT.relative_to(ROOT)}/*.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
