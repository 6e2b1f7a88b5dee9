"""Run hw_sim + the control nodes as real processes and observe them (graph tests, benches).

``GraphRun`` starts nodes of the ``sim`` (or, with ``arms=True``, ``sim_arms``) launch
description (:mod:`ballbot_bringup.graph`, the one source of launch descriptions) with
the command lines of :mod:`ballbot_bringup.launcher` (each node's package
``config/<node>.yaml`` plus the description's overrides and this run's, typed as the
node declares them) in a ``ballbot_bringup.processes.ProcessGroup``: hw_sim and the
controllers in the layout ``compose`` names (the description's option: ``all``, one
container process; ``true``, the controllers in one and hw_sim in its own; ``false``,
one process per node), the arm controller with ``arms=True``, shape_planner with
``planner=True``; no map_server; every node on the run's ``map_name``, by default
the ``empty`` map with the robot at its origin (a 10 m room: nothing to bump into),
unless ``hw_params`` name another start. An in-process rclpy observer node records the
simulator's ground truth (``ground_truth/state``), the estimate (``ballbot_state``),
``hw_sim/status``, ``mode`` and ``diagnostics``, and calls ``set_mode``,
``hw_sim/apply_disturbance``, publishes ``cmd_vel``, ``heading_cmd``,
``arm_trajectory``. Nothing here feeds the controllers: it only watches and commands
through the public interfaces. :func:`graph_run_processes` (no rclpy) gives the command
lines a run would start. Most scenarios run faster and exactly in the one-process
closed loop (``ballbot_bringup.closed_loop``); this is for what must cross processes.
"""
from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import graph
from .launcher import process_argvs

CONTROLLERS = graph.CONTROLLERS


def _physics_rate(rate: float) -> int:
    control = int(round(rate))
    return 1000 if 1000 % control == 0 else control * 5


def graph_run_processes(rate: float = 200.0, lockstep: bool = True,
                        model: str = "ballbot_3d", legs_down: bool = False,
                        arms: bool = False, seed: int = 0, hw_params: dict | None = None,
                        node_params: dict | None = None, compose: str = "all",
                        planner: bool = False, record_states: bool = False,
                        extra_nodes: tuple[str, ...] = (), map_name: str = "empty"
                        ) -> list[tuple[str, list[str]]]:
    """(process name, argv) of the processes a :class:`GraphRun` starts, in start order
    (hw_sim last when it has its own process: it starts time once the others are up).
    ``hw_params``: hw_sim overrides; ``node_params``: {executable: overrides}, typed
    like the launcher's (undeclared ones are refused). ``record_states``: tick 0 waits
    for the observer's ground-truth subscription. ``extra_nodes``: more nodes of the
    description (e.g. the navigation nodes); ``map_name``: the map option, the world
    hw_sim simulates and every other node's map alike."""
    description = "sim_arms" if arms else "sim"
    specs, options = graph.describe(description, {
        "rate": repr(float(rate)), "lockstep": "true" if lockstep else "false",
        "legs_down": "true" if legs_down else "false", "compose": str(compose),
        "map": map_name})
    node_params = node_params or {}
    wanted = {"hw_sim", *CONTROLLERS, *(["arm_controller"] if arms else []),
              *(["shape_planner"] if planner else []), *extra_nodes}
    chosen = []
    for spec in specs:
        if spec.name not in wanted:
            continue
        extra = dict(node_params.get(spec.name, {}))
        if "model" in spec.params:
            extra.setdefault("model", model)
        if spec.name == "hw_sim":
            extra = {"physics_rate": _physics_rate(rate), "seed": seed,
                     "initial.x": 0.0, "initial.y": 0.0,
                     "use_sim_time": False,      # hw_sim makes the time
                     **({"start_subscribers": ["joint_states", "ground_truth/state"],
                         "start_timeout": 60.0} if record_states else {}),
                     **extra, **(hw_params or {})}
        chosen.append(graph.with_params(spec, extra))
    unknown = sorted(set(node_params) - {s.name for s in chosen})
    if unknown:
        raise ValueError(f"not nodes of this run: {unknown}")
    own = [s for s in chosen if s.name == "hw_sim" and not s.host]
    return process_argvs([s for s in chosen if s not in own] + own)


@dataclass
class Sample:
    t: float
    x: float
    y: float
    vx: float
    vy: float
    roll: float
    pitch: float
    yaw: float
    legs: tuple
    hoofs: tuple
    arms: tuple


@dataclass
class Records:
    truth: list = field(default_factory=list)
    est: list = field(default_factory=list)
    status: list = field(default_factory=list)     # (t, status)
    modes: list = field(default_factory=list)      # (t, mode)
    diagnostics: dict = field(default_factory=dict)
    diagnostic_log: list = field(default_factory=list)   # (t, name, level, message), every one

    def arrays(self, t0=-math.inf, t1=math.inf, source="truth"):
        rows = [s for s in getattr(self, source) if t0 <= s.t <= t1]
        if not rows:
            return {k: np.zeros(0) for k in ("t", "x", "y", "vx", "vy", "roll", "pitch", "yaw")}
        out = {k: np.array([getattr(s, k) for s in rows]) for k in
               ("t", "x", "y", "vx", "vy", "roll", "pitch", "yaw")}
        out["arms"] = np.array([s.arms for s in rows])
        return out


class GraphRun:
    """hw_sim + controllers as processes; ``advance(t)`` waits for simulated time t."""

    def __init__(self, rate: float = 200.0, lockstep: bool = True, model: str = "ballbot_3d",
                 legs_down: bool = False, arms: bool = False, seed: int = 0,
                 hw_params: dict | None = None, node_params: dict | None = None,
                 log_dir: Path | None = None, echo=None, compose: str = "all",
                 planner: bool = False, record_states: bool = True,
                 extra_nodes: tuple[str, ...] = (), map_name: str = "empty",
                 start_order: list[str] | None = None, start_gap: float = 0.0,
                 extra_env: dict[str, str] | None = None):
        """``start_order``: the process names in the order to start them (default: the
        launcher's), ``start_gap`` wall s apart; ``extra_env``: variables added to this
        process's environment for the processes started."""
        import rclpy
        from ballbot_common.executor import make_executor

        from .processes import ProcessGroup
        from .ros_domain import isolate

        # the command lines first: a bad override fails before anything starts
        processes = graph_run_processes(rate, lockstep, model, legs_down, arms, seed,
                                        hw_params, node_params, compose, planner,
                                        record_states, extra_nodes, map_name)
        self.rate = float(rate)
        isolate()          # never another run's graph (a benchmark beside a test run)
        self.group = ProcessGroup(env={**os.environ, **(extra_env or {})}, log_dir=log_dir,
                                  echo=echo)
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("control_scenario_observer", context=self.context)
        self.rec = Records()
        # record_states=False: the observer follows time on clock instead of recording
        # ground truth and estimate every tick (a benchmark's observer must cost the
        # graph as little as possible: each subscriber is one more delivery per tick)
        self.record_states = record_states
        self._setup_observer()
        self.executor = make_executor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self.argvs = dict(processes)
        if start_order is not None:
            if sorted(start_order) != sorted(self.argvs):
                raise ValueError(f"start_order must name {sorted(self.argvs)}, got {start_order}")
            processes = [(name, self.argvs[name]) for name in start_order]
        for i, (name, argv) in enumerate(processes):
            if i and start_gap > 0:
                time.sleep(start_gap)
            self.group.start(name, argv)

    # ---------------------------------------------------------------- observer
    def _spin(self):
        try:
            self.executor.spin()        # until close() requests the stop
        except Exception:
            pass

    def _setup_observer(self):
        from ballbot_msgs.msg import BallbotState
        from ballbot_msgs.srv import ApplyDisturbance, SetMode
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Twist
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64, String
        from trajectory_msgs.msg import JointTrajectory

        n = self.node
        rel = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._lock = threading.Lock()
        self.latest_t = -1.0
        self.latest_status = ""
        self.latest_mode = ""

        def sample(m):
            return Sample(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.x, m.y, m.vx,
                          m.vy, m.roll, m.pitch, m.yaw, tuple(m.leg_position),
                          tuple(m.hoof_contact), tuple(m.arm_position))

        def on_truth(m):
            s = sample(m)
            with self._lock:
                self.rec.truth.append(s)
                self.latest_t = s.t

        def on_est(m):
            with self._lock:
                self.rec.est.append(sample(m))

        def on_status(m):
            self.latest_status = m.data
            self.rec.status.append((self.latest_t, m.data))

        def on_mode(m):
            self.latest_mode = m.data
            self.rec.modes.append((self.latest_t, m.data))

        def on_diag(m):
            for s in m.status:
                level = int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level)
                self.rec.diagnostics[s.name] = {kv.key: kv.value for kv in s.values} | {
                    "_level": level, "_message": s.message}
                self.rec.diagnostic_log.append((self.latest_t, s.name, level, s.message))

        if self.record_states:
            n.create_subscription(BallbotState, "ground_truth/state", on_truth, rel)
            n.create_subscription(BallbotState, "ballbot_state", on_est, rel)
        else:
            from rosgraph_msgs.msg import Clock

            def on_clock(m):
                self.latest_t = m.clock.sec + m.clock.nanosec * 1e-9
            n.create_subscription(Clock, "clock", on_clock, rel)
        n.create_subscription(String, "hw_sim/status", on_status, latched)
        n.create_subscription(String, "mode", on_mode, latched)
        n.create_subscription(DiagnosticArray, "diagnostics", on_diag, 50)
        self.cli_mode = n.create_client(SetMode, "set_mode")
        self.cli_push = n.create_client(ApplyDisturbance, "hw_sim/apply_disturbance")
        self.pub_vel = n.create_publisher(Twist, "cmd_vel", 10)
        self.pub_heading = n.create_publisher(Float64, "heading_cmd", 10)
        self.pub_arm = n.create_publisher(JointTrajectory, "arm_trajectory", 10)
        self._SetMode, self._Push, self._Twist, self._Float64 = SetMode, ApplyDisturbance, Twist, Float64

    # ---------------------------------------------------------------- control
    def wait_started(self, timeout: float = 90.0) -> None:
        """Until the simulation runs (simulated time advancing) with every node up and,
        when states are recorded, the estimate reaching the observer too (hw_sim waits
        for its ground-truth subscription; the estimator's writer can match it later)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.group.check_alive()
            if self.latest_t > 0.05 and (not self.record_states or self.rec.est):
                return
            time.sleep(0.05)
        raise TimeoutError(f"simulation did not start within {timeout} s")

    def advance(self, t: float, timeout: float | None = None) -> None:
        """Wait until the simulated time reaches ``t`` (s)."""
        timeout = timeout if timeout is not None else 60.0 + 20.0 * max(0.0, t - self.latest_t)
        deadline = time.monotonic() + timeout
        while self.latest_t < t:
            if time.monotonic() > deadline:
                raise TimeoutError(f"simulated time stuck at {self.latest_t:.3f} s (< {t:.3f} s)")
            self.group.check_alive()
            time.sleep(0.002)

    def now(self) -> float:
        return self.latest_t

    def _call(self, client, request, timeout=10.0):
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {client.srv_name} not available")
        fut = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not fut.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no answer from {client.srv_name}")
            time.sleep(0.001)
        return fut.result()

    def set_mode(self, mode: str):
        r = self._call(self.cli_mode, self._SetMode.Request(mode=mode))
        return r.success, r.message

    def push(self, fx: float, fy: float, duration: float = 0.2, height: float = 0.0):
        r = self._call(self.cli_push, self._Push.Request(force_x=float(fx), force_y=float(fy),
                                                         duration=float(duration), height=float(height)))
        return r.success, r.message

    def cmd_vel(self, vx: float, vy: float, wz: float = 0.0) -> None:
        m = self._Twist()
        m.linear.x, m.linear.y = float(vx), float(vy)
        m.angular.z = float(wz)
        self.pub_vel.publish(m)

    def heading(self, yaw: float) -> None:
        self.pub_heading.publish(self._Float64(data=float(yaw)))

    def arm_trajectory(self, trajectory) -> None:
        """A ``ballbot_control.parts.ArmTrajectory`` on ``arm_trajectory``."""
        from builtin_interfaces.msg import Duration, Time
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        msg = JointTrajectory()
        ns = int(trajectory.start_ns)
        msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        msg.joint_names = list(trajectory.names)
        for i, t in enumerate(trajectory.times):
            pt = JointTrajectoryPoint()
            pt.positions = [float(v) for v in trajectory.positions[i]]
            if trajectory.velocities is not None:
                pt.velocities = [float(v) for v in trajectory.velocities[i]]
            d = int(round(t * 1e9))
            pt.time_from_start = Duration(sec=d // 1_000_000_000, nanosec=d % 1_000_000_000)
            msg.points.append(pt)
        self.pub_arm.publish(msg)

    def kill(self, name: str, sig: int = 9) -> None:
        """Send ``sig`` (default SIGKILL) to process ``name`` and forget it (the group's
        liveness check no longer counts it); ``restart(name)`` starts it again."""
        import os
        child = next(c for c in self.group.children if c.name == name)
        self.group.children.remove(child)
        os.kill(child.popen.pid, sig)
        child.popen.wait(timeout=10.0)

    def restart(self, name: str) -> None:
        """Start process ``name`` again with its command line (rejoining the graph)."""
        self.group.start(name, self.argvs[name])

    def pid(self, name: str) -> int:
        return next(c for c in self.group.children if c.name == name).popen.pid

    def station(self) -> tuple[float, float]:
        """The outer loop's station point (odom, m) from its latest diagnostics (after a
        fresh one: they come once a wall second)."""
        time.sleep(1.2)
        d = self.rec.diagnostics.get("outer_loop", {})
        return float(d.get("station_x", "nan")), float(d.get("station_y", "nan"))

    def close(self) -> dict:
        """Stop the processes ({name: exit code}), then the observer."""
        codes = self.group.stop()
        # the spin thread must be out of its wait before the node goes: the lean
        # executor's wait set holds the entities without pinning them
        self.executor.request_stop()
        self._thread.join(timeout=5.0)
        try:
            if not self._thread.is_alive():
                self.executor.shutdown(timeout_sec=1.0)
                self.node.destroy_node()
        finally:
            self.context.try_shutdown()
        return codes

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
