"""``./ballbot demo``: the product end to end, headless, on the lab map.

Launches the full ``sim`` graph (lockstep, recording every topic), then as a user
would: waits for the robot at rest on its legs, stands it up (``set_mode balance``),
switches to ``navigate`` and asks ``shape_planner/plan`` for a shape-planned motion of
1.414 m in 4 s (published to ``outer_loop``), pushes it on the way (about 50 N for
0.2 s), lets it recover, plans the way back, and sits it down (``set_mode rest``).
Then it stops the graph (the bag closes), writes the plots and a one-screen summary to
``out/demo/`` and exits non-zero naming the stage that failed.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class StageFailed(RuntimeError):
    def __init__(self, stage: str, why: str):
        self.stage = stage
        super().__init__(f"stage '{stage}' failed: {why}")


@dataclass
class Trace:
    """What the demo observed (sim time in s, map frame for ground truth)."""
    t: list[float] = field(default_factory=list)
    xy: list[tuple[float, float]] = field(default_factory=list)
    lean: list[float] = field(default_factory=list)
    mode_changes: list[tuple[float, str]] = field(default_factory=list)


class DemoClient:
    """An rclpy node (sim time) that talks to the graph like a user's script."""

    def __init__(self):
        import rclpy
        from ballbot_common.executor import make_executor
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from ballbot_msgs.msg import BallbotState
        from ballbot_msgs.srv import ApplyDisturbance, PlanShapeTrajectory, SetMode

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("ballbot_demo", context=self.context, parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        self.executor = make_executor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.state = None          # latest estimated BallbotState
        self.truth = None          # latest true BallbotState (hw_sim ground_truth/state)
        self.trace = Trace()
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(BallbotState, "ballbot_state", self._on_state, qos)
        self.node.create_subscription(BallbotState, "ground_truth/state", self._on_truth, qos)
        self.set_mode_client = self.node.create_client(SetMode, "set_mode")
        self.plan_client = self.node.create_client(PlanShapeTrajectory, "shape_planner/plan")
        self.push_client = self.node.create_client(ApplyDisturbance, "hw_sim/apply_disturbance")
        self.SetMode, self.Plan, self.Push = SetMode, PlanShapeTrajectory, ApplyDisturbance
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # shutdown races end the spin thread
            pass

    def _on_state(self, msg) -> None:
        with self.lock:
            if self.state is None or msg.mode != self.state.mode:
                self.trace.mode_changes.append((_sec(msg.header.stamp), msg.mode))
            self.state = msg

    def _on_truth(self, msg) -> None:
        with self.lock:
            self.truth = msg
            self.trace.t.append(_sec(msg.header.stamp))
            self.trace.xy.append((msg.x, msg.y))
            self.trace.lean.append(math.hypot(msg.roll, msg.pitch))

    def now(self) -> float:
        """Sim time, s (from the latest state stamp: exact under lockstep)."""
        with self.lock:
            return _sec(self.truth.header.stamp) if self.truth is not None else 0.0

    def wait(self, predicate, timeout_wall: float, stage: str, why: str) -> None:
        deadline = time.monotonic() + timeout_wall
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return
            time.sleep(0.02)
        raise StageFailed(stage, why)

    def sleep_sim(self, seconds: float, stage: str) -> None:
        t_end = self.now() + seconds
        self.wait(lambda: self.truth is not None and _sec(self.truth.header.stamp) >= t_end,
                  60.0 + 10 * seconds, stage, f"sim time did not advance {seconds:g} s")

    def call(self, client, request, stage: str, timeout: float = 30.0):
        if not client.wait_for_service(timeout_sec=timeout):
            raise StageFailed(stage, f"service {client.srv_name} not available")
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        if not future.done():
            raise StageFailed(stage, f"no answer from {client.srv_name}")
        return future.result()

    def set_mode(self, mode: str, stage: str) -> None:
        res = self.call(self.set_mode_client, self.SetMode.Request(mode=mode), stage)
        if not res.success:
            raise StageFailed(stage, f"set_mode {mode} refused: {res.message}")

    def plan_motion(self, dx: float, dy: float, duration: float, stage: str):
        """Shape-plan a rest-to-rest nonic from the estimated position; publish it."""
        with self.lock:
            x0, y0 = self.state.x, self.state.y
        req = self.Plan.Request(model="ballbot_3d", trajectory_type=self.Plan.Request.TYPE_NONIC,
                                waypoint_times=[0.0, duration],
                                waypoints=[x0, y0, x0 + dx, y0 + dy], sample_period=0.01,
                                optimize=True, publish=True, frame_id="odom")
        res = self.call(self.plan_client, req, stage)
        if not res.success:
            raise StageFailed(stage, f"planner: {res.message}")
        return res

    def push(self, fx: float, fy: float, duration: float, stage: str) -> None:
        res = self.call(self.push_client, self.Push.Request(force_x=fx, force_y=fy,
                                                            duration=duration), stage)
        if not res.success:
            raise StageFailed(stage, f"push refused: {res.message}")

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def _sec(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def run_demo(out_dir: Path, summary: dict, echo=None) -> dict:
    """Run every stage, filling ``summary`` as it goes (raises StageFailed)."""
    from .launcher import Launch
    from .plots import make_plots

    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    bag_dir = out_dir / "bag"
    launch = Launch("sim", {"map": "lab", "lockstep": "true", "legs_down": "true",
                            "record": str(bag_dir)}, log_dir=out_dir / "logs", echo=echo)
    summary.setdefault("stages", [])
    t_wall = time.monotonic()
    client = None

    def stage(name: str) -> str:
        summary["stages"].append({"stage": name, "wall_s": round(time.monotonic() - t_wall, 1)})
        print(f"[demo] {name}", flush=True)
        return name

    try:
        name = stage("launch")
        try:
            launch.start(timeout=90.0)
        except Exception as exc:
            raise StageFailed(name, str(exc)) from exc
        client = DemoClient()

        name = stage("at rest on the legs")
        client.wait(lambda: client.state is not None and client.truth is not None
                    and client.state.mode == "rest", 90.0, name,
                    "no ballbot_state in mode rest (or no ground_truth/state)")
        with client.lock:
            start_truth = (client.truth.x, client.truth.y)

        name = stage("stand up and balance")
        client.set_mode("balance", name)
        client.wait(lambda: client.state.mode == "balance", 120.0, name,
                    "the robot did not reach mode balance")
        client.sleep_sim(1.0, name)

        name = stage("shape-planned motion 1.414 m in 4 s, pushed on the way")
        client.set_mode("navigate", name)
        out_plan = client.plan_motion(1.0, 1.0, 4.0, name)
        t_start = client.now()
        client.sleep_sim(2.0, name)
        client.push(35.36, -35.36, 0.2, name)   # 50 N across the direction of travel
        t_push = client.now()
        client.sleep_sim(2.0 + 4.0, name)       # end of the motion + settling
        with client.lock:
            arrived = (client.truth.x, client.truth.y)
        goal = (start_truth[0] + 1.0, start_truth[1] + 1.0)
        final_error_out = math.dist(arrived, goal)

        name = stage("shape-planned motion back")
        client.plan_motion(-1.0, -1.0, 4.0, name)
        t_back = client.now()
        client.sleep_sim(4.0 + 3.0, name)
        with client.lock:
            back = (client.truth.x, client.truth.y)
        final_error_back = math.dist(back, start_truth)

        name = stage("sit down")
        client.set_mode("rest", name)
        client.wait(lambda: client.state.mode == "rest", 120.0, name,
                    "the robot did not reach mode rest")
        client.sleep_sim(0.5, name)
        with client.lock:
            trace = client.trace
            t = np.array(trace.t)
            lean = np.degrees(np.array(trace.lean))
            xy = np.array(trace.xy)
            modes = list(trace.mode_changes)
        falls = [m for _, m in modes if m == "fallen"]
        if falls:
            raise StageFailed(name, "the robot fell")
        moving = (t >= t_start) & (t <= t_back + 7.0)
        after_push = (t >= t_push) & (t <= t_start + 8.0)
        ref = _reference_in_map(out_plan.reference, start_truth, t_start, t[after_push])
        push_dev = (float(np.max(np.linalg.norm(xy[after_push] - ref, axis=1)))
                    if after_push.any() else math.nan)
        summary.update({
            "peak_lean_deg": float(lean[moving].max()) if moving.any() else math.nan,
            "planned_sse_m2": float(out_plan.sse),
            "planner_solve_ms": 1000.0 * float(out_plan.solve_time),
            "final_error_out_m": final_error_out,
            "final_error_back_m": final_error_back,
            "push": {"force_n": 50.0, "duration_s": 0.2, "at_sim_s": t_push,
                     "largest_deviation_from_plan_m": push_dev,
                     "recovered": bool(final_error_out < 0.05)},
            "transitions": [{"sim_s": round(ts, 3), "mode": m} for ts, m in modes],
        })
        if not summary["push"]["recovered"]:
            raise StageFailed("shape-planned motion 1.414 m in 4 s, pushed on the way",
                              f"ended {final_error_out:.3f} m from the goal")
    finally:
        if client is not None:
            client.close()
        launch.stop()
    name = stage("plots")
    try:
        figures = make_plots(bag_dir, out_dir)
    except Exception as exc:
        raise StageFailed(name, str(exc)) from exc
    summary["figures"] = [str(f.name) for f in figures]
    summary["bag"] = str(bag_dir)
    summary["wall_s"] = round(time.monotonic() - t_wall, 1)
    return summary


def _reference_in_map(reference, start_map, t0: float, times: np.ndarray) -> np.ndarray:
    """The planned positions (odom; odom origin = start position) at sim times, map frame."""
    pts = reference.points
    if not pts or times.size == 0:
        return np.zeros((times.size, 2))
    tr = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in pts])
    px = np.array([p.position[0] for p in pts]) - pts[0].position[0] + start_map[0]
    py = np.array([p.position[1] for p in pts]) - pts[0].position[1] + start_map[1]
    rel = times - t0
    return np.column_stack([np.interp(rel, tr, px), np.interp(rel, tr, py)])


def format_summary(summary: dict) -> str:
    lines = ["ballbot demo: lab map, sim graph in lockstep", ""]
    if "peak_lean_deg" in summary:
        push = summary["push"]
        lines += [
            f"  peak body lean while moving   {summary['peak_lean_deg']:7.2f} deg",
            f"  planner (1.414 m in 4 s)      SSE {summary['planned_sse_m2']:.2e} m^2, "
            f"{summary['planner_solve_ms']:.1f} ms",
            f"  final position error, out     {100 * summary['final_error_out_m']:7.2f} cm",
            f"  final position error, back    {100 * summary['final_error_back_m']:7.2f} cm",
            f"  push {push['force_n']:.0f} N for {push['duration_s']} s at t={push['at_sim_s']:.2f} s:"
            f" largest deviation from plan {100 * push['largest_deviation_from_plan_m']:.1f} cm,"
            f" {'recovered' if push['recovered'] else 'NOT recovered'}",
            "  transitions: " + ", ".join(f"{t['mode']}@{t['sim_s']:.1f}s"
                                          for t in summary["transitions"]),
        ]
    if "error" in summary:
        lines.append(f"  FAILED: {summary['error']}")
    lines.append("  stages (wall clock at start): " + " -> ".join(f"{s['stage']} @{s['wall_s']} s"
                                           for s in summary["stages"]))
    if summary.get("figures"):
        lines.append("  figures: " + ", ".join(summary["figures"]))
    if summary.get("wall_s") is not None:
        lines.append(f"  wall time {summary['wall_s']} s")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="ballbot demo", description=__doc__.split("\n\n")[1].replace("\n", " "))
    parser.add_argument("-o", "--out", type=Path, default=Path("out/demo"),
                        help="output folder (default out/demo; replaced)")
    parser.add_argument("--verbose", action="store_true", help="echo every node's log lines")
    args = parser.parse_args(argv)
    summary: dict = {"stages": []}
    try:
        run_demo(args.out, summary, echo=sys.stdout if args.verbose else None)
        code = 0
    except StageFailed as exc:
        summary["error"] = str(exc)
        code = 1
    text = format_summary(summary)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.txt").write_text(text + "\n")
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    print(text)
    return code
