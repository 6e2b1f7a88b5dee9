"""``./ballbot demo``: the product end to end, headless, on the lab map.

Launches the full ``sim`` graph (lockstep, recording every topic), then as a user
would: waits for the robot at rest on its legs, stands it up (``set_mode balance``),
waits for the navigator's policy library, and sends a goal on ``goal_pose`` across the
lab around its two obstacles. On the way the robot is pushed (50 N for 0.2 s across its
path) and an obstacle is dropped on its planned route (``hw_sim/set_obstacles``): the
laser sees it, the navigator repairs its tree and goes round. When the navigator reports
the goal reached it sits the robot down (``set_mode rest``). Then it stops the graph
(the bag closes), writes the plots and a one-screen summary to ``out/demo/`` (the plan,
the policy switches, the replans) and exits non-zero naming the stage that failed.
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
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from ballbot_msgs.msg import BallbotState, NavigatorStatus
        from ballbot_msgs.srv import ApplyDisturbance, SetMode, SetObstacles
        self.PoseStamped = PoseStamped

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
        self.push_client = self.node.create_client(ApplyDisturbance, "hw_sim/apply_disturbance")
        self.obstacle_client = self.node.create_client(SetObstacles, "hw_sim/set_obstacles")
        self.SetMode, self.Push, self.SetObstacles = SetMode, ApplyDisturbance, SetObstacles
        self.statuses: list = []                 # (sim s, NavigatorStatus)
        self.plans: list = []                    # (sim s, (M, 2) plan)
        self.navigator: dict = {}                # latest navigator diagnostics
        self.node.create_subscription(NavigatorStatus, "navigator/status", self._on_status, qos)
        self.node.create_subscription(Path, "plan", self._on_plan, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.node.create_subscription(DiagnosticArray, "diagnostics", self._on_diagnostics, qos)
        self.goal_pub = self.node.create_publisher(PoseStamped, "goal_pose", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self.context.ok() and not self._stopping.is_set():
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

    def _on_status(self, msg) -> None:
        with self.lock:
            self.statuses.append((_sec(msg.header.stamp), msg))

    def _on_plan(self, msg) -> None:
        pts = np.array([(p.pose.position.x, p.pose.position.y) for p in msg.poses]).reshape(-1, 2)
        with self.lock:
            self.plans.append((_sec(msg.header.stamp), pts))

    def _on_diagnostics(self, msg) -> None:
        for st in msg.status:
            if st.name == "navigator":
                with self.lock:
                    self.navigator = {kv.key: kv.value for kv in st.values}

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

    def send_goal(self, x: float, y: float, stage: str) -> int:
        """Publish a goal on goal_pose once the navigator listens: the statuses seen before."""
        self.wait(lambda: self.goal_pub.get_subscription_count() > 0, 30.0, stage,
                  "nobody subscribes to goal_pose (is the navigator running?)")
        msg = self.PoseStamped()
        msg.header.frame_id = "map"
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.w = 1.0
        with self.lock:
            seen = len(self.statuses)
        self.goal_pub.publish(msg)
        return seen

    def drop_obstacle(self, x: float, y: float, radius: float, stage: str) -> None:
        from ballbot_msgs.msg import DynamicObstacle
        req = self.SetObstacles.Request(obstacles=[DynamicObstacle(
            id="dropped", shape=DynamicObstacle.CIRCLE, x=float(x), y=float(y), radius=float(radius))])
        res = self.call(self.obstacle_client, req, stage)
        if not res.success:
            raise StageFailed(stage, f"set_obstacles refused: {res.message}")

    def push(self, fx: float, fy: float, duration: float, stage: str) -> None:
        res = self.call(self.push_client, self.Push.Request(force_x=fx, force_y=fy,
                                                            duration=duration), stage)
        if not res.success:
            raise StageFailed(stage, f"push refused: {res.message}")

    def close(self) -> None:
        # the spin thread must be out of its wait before the node goes (the executor's
        # wait set holds the node's entities)
        self._stopping.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def _sec(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


#: the goal: across the lab from the start (0.5, 0.5), round its two obstacles
GOAL = (3.0, 2.5)
PUSH = (0.0, 50.0, 0.2)              # N, N, s: a shove across the first leg
OBSTACLE_RADIUS = 0.12               # m, the obstacle dropped on the route
OBSTACLE_AHEAD = 2.4                 # m along the plan ahead of the robot: beyond the running policy, so the tree is repaired and the plan changes gracefully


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

        name = stage("stand up and balance")
        client.set_mode("balance", name)
        client.wait(lambda: client.state.mode == "balance", 120.0, name,
                    "the robot did not reach mode balance")

        name = stage("navigator ready")
        client.wait(lambda: "instances" in client.navigator, 120.0, name,
                    "the navigator built no policy library (see its diagnostics)")

        name = stage(f"goal {GOAL} on goal_pose: pushed, an obstacle dropped on the route")
        seen = client.send_goal(*GOAL, name)
        mine = lambda m: math.dist((m.goal.pose.position.x, m.goal.pose.position.y), GOAL) < 1e-6
        client.wait(lambda: any(mine(m) and m.state == "executing" for _, m in client.statuses[seen:]),
                    60.0, name, "the navigator did not start executing the goal")
        t_start = client.now()
        client.sleep_sim(2.5, name)
        client.push(*PUSH, name)
        t_push = client.now()
        client.sleep_sim(1.5, name)
        with client.lock:
            plan = client.plans[-1][1] if client.plans else np.zeros((0, 2))
            here = (client.truth.x, client.truth.y)
        drop = _point_ahead(plan, here, OBSTACLE_AHEAD)
        if drop is None:
            raise StageFailed(name, "no plan to drop an obstacle on")
        client.drop_obstacle(*drop, OBSTACLE_RADIUS, name)
        t_drop = client.now()
        client.wait(lambda: any(mine(m) and m.state in ("succeeded", "failed")
                                for _, m in client.statuses[seen:]), 240.0, name,
                    "the navigator did not reach the goal")
        with client.lock:
            final = [m for _, m in client.statuses[seen:] if mine(m) and m.state in ("succeeded", "failed")][0]
            arrived = (client.truth.x, client.truth.y)
        if final.state != "succeeded":
            raise StageFailed(name, f"the navigator failed: {final.last_error}")
        t_arrived = client.now()
        client.sleep_sim(0.5, name)

        name = stage("sit down")
        client.set_mode("rest", name)
        client.wait(lambda: client.state.mode == "rest", 120.0, name,
                    "the robot did not reach mode rest")
        client.sleep_sim(0.5, name)
        with client.lock:
            trace = client.trace
            t = np.array(trace.t)
            lean = np.degrees(np.array(trace.lean))
            modes = list(trace.mode_changes)
            statuses = [m for _, m in client.statuses[seen:] if mine(m)]
            plans = [p for tp, p in client.plans if tp >= t_start - 0.5]
            nav = dict(client.navigator)
        if [m for _, m in modes if m == "fallen"]:
            raise StageFailed(name, "the robot fell")
        moving = (t >= t_start) & (t <= t_arrived)
        summary.update({
            "goal": list(GOAL),
            "final_error_m": math.dist(arrived, GOAL),
            "peak_lean_deg": float(lean[moving].max()) if moving.any() else math.nan,
            "navigation_s": t_arrived - t_start,
            "push": {"force_n": math.hypot(*PUSH[:2]), "duration_s": PUSH[2], "at_sim_s": t_push},
            "obstacle": {"x": float(drop[0]), "y": float(drop[1]), "radius_m": OBSTACLE_RADIUS,
                         "at_sim_s": t_drop},
            "plan": {"points": int(len(plans[0])) if plans else 0,
                     "length_m": _length(plans[0]) if plans else math.nan,
                     "plans_published": len(plans)},
            "policies": _policy_sequence(statuses),
            "navigator": {k: nav[k] for k in ("graceful_switches", "domain_exits", "backups",
                                              "replans", "replan_ms_mean", "replan_ms_max",
                                              "max_jump_position", "max_jump_velocity",
                                              "max_jump_acceleration", "instances", "build_s")
                          if k in nav},
            "transitions": [{"sim_s": round(ts, 3), "mode": m} for ts, m in modes],
        })
        if summary["final_error_m"] > 0.1:
            raise StageFailed(f"goal {GOAL}", f"ended {summary['final_error_m']:.3f} m from the goal")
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


def _point_ahead(plan: np.ndarray, here, distance: float):
    """The plan's point ``distance`` m along it past the point nearest ``here``."""
    if len(plan) < 2:
        return None
    k = int(np.argmin(np.linalg.norm(plan - np.asarray(here), axis=1)))
    rest = plan[k:]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(rest, axis=0), axis=1))])
    if s[-1] < 0.5 * distance:
        return None
    j = int(np.searchsorted(s, min(distance, 0.6 * s[-1])))
    return tuple(float(v) for v in rest[min(j, len(rest) - 1)])


def _length(path: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))) if len(path) > 1 else 0.0


def _policy_sequence(statuses) -> list[str]:
    """The motions the navigator ran, in order (consecutive repeats once)."""
    out = []
    for m in statuses:
        name = m.active_policy_id.primitive
        if name and (not out or out[-1] != name):
            out.append(name)
    return out


def format_summary(summary: dict) -> str:
    lines = ["ballbot demo: lab map, sim graph in lockstep, navigating with motion policies", ""]
    if "final_error_m" in summary:
        nav = summary.get("navigator", {})
        push, obst, plan = summary["push"], summary["obstacle"], summary["plan"]
        lines += [
            f"  goal {tuple(summary['goal'])} reached in {summary['navigation_s']:.1f} s, "
            f"{100 * summary['final_error_m']:.1f} cm from it",
            f"  peak body lean while moving   {summary['peak_lean_deg']:7.2f} deg",
            f"  plan {plan['length_m']:.2f} m ({plan['plans_published']} plans published); "
            f"policies: {' -> '.join(summary['policies'])}",
            f"  push {push['force_n']:.0f} N for {push['duration_s']} s at t={push['at_sim_s']:.2f} s; "
            f"domain exits {nav.get('domain_exits', '?')}, backups {nav.get('backups', '?')}",
            f"  obstacle dropped at ({obst['x']:.2f}, {obst['y']:.2f}) m at t={obst['at_sim_s']:.2f} s; "
            f"replans {nav.get('replans', '?')} (mean {nav.get('replan_ms_mean', '?')} ms, "
            f"max {nav.get('replan_ms_max', '?')} ms)",
            f"  graceful switches {nav.get('graceful_switches', '?')}, largest reference jump "
            f"{nav.get('max_jump_position', '?')} m, {nav.get('max_jump_velocity', '?')} m/s, "
            f"{nav.get('max_jump_acceleration', '?')} m/s^2",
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
