"""The navigator's supervisor beside the one-process closed loop (ROS-free).

``NavigationLoop`` runs ``ballbot_planner.supervisor.Supervisor`` on a
``PolicyPlanner`` next to a ``closed_loop.ClosedLoop`` (simulator and control stack),
wired as the ``navigator`` node wires them in the graph:

* every ``1 / check_rate`` s of simulated time the supervisor gets the robot's position
  state in the map frame: the estimator's state (odom) moved by map -> odom (here the
  exact transform: odom starts at the simulator's initial pose), or the ground truth
  with ``state_source="truth"``;
* its commands go to the stack: ``Follow`` -> ``ControlStack.follow`` (the reference
  moved into odom), ``RequestMode`` -> ``request_mode``, ``SetHeading`` -> ``set_heading``;
* every laser scan is integrated into the planner's occupancy grid from the laser's true
  pose, and a repaired tree goes to ``Supervisor.on_tree_changed``.

It records, at every control tick, the ground truth and the reference the outer loop
tracks (map frame), for the navigation scenarios' figures and checks. Deterministic for
a seed, like the closed loop.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ballbot_control.outer_loop import Reference
from ballbot_planner.connecting import ConnectConfig, ConnectionPlanner
from ballbot_planner.instantiation import planner_config
from ballbot_planner.policy_planner import PolicyPlanner
from ballbot_planner.segments import rotate_shape_by
from ballbot_planner.supervisor import Follow, RequestMode, SetHeading, Supervisor, SupervisorConfig

from .closed_loop import ClosedLoop, make_simulator, make_stack

__all__ = ["NavigationLoop", "NavRecord", "make_supervisor"]

NS = 1_000_000_000


def make_supervisor(palette, grid, params: dict | None = None, model: str = "ballbot_3d"):
    """(PolicyPlanner, Supervisor) for ``palette`` on ``grid`` with navigator.yaml's
    parameters (``params`` overrides, flattened names); the library at the spacing the
    coverage rule picks, as the navigator node builds it."""
    from ballbot_dynamics import load_model
    from ballbot_planner.shape_planner import ShapePlanner
    p = {**planner_config(), **(params or {})}
    planner = PolicyPlanner.to_coverage(palette, grid)
    connect = ConnectConfig.from_params(p)
    shape = ShapePlanner(load_model(model), sample_period=connect.sample_period)
    return planner, Supervisor(planner, ConnectionPlanner(shape, connect), SupervisorConfig.from_params(p))


@dataclass
class NavRecord:
    """Per control tick (map frame): truth, the tracked reference and the state."""
    t: list = field(default_factory=list)
    truth: list = field(default_factory=list)        # (x, y, vx, vy)
    reference: list = field(default_factory=list)    # (x, y, vx, vy, ax, ay) tracked, nan if none
    lean: list = field(default_factory=list)         # rad from vertical
    state: list = field(default_factory=list)        # (t, supervisor state) changes
    scans: list = field(default_factory=list)        # (t, scan s, update s, nodes invalidated, freed)

    def arrays(self) -> dict:
        return {"t": np.asarray(self.t), "truth": np.asarray(self.truth).reshape(-1, 4),
                "reference": np.asarray(self.reference).reshape(-1, 6),
                "lean": np.asarray(self.lean)}


class NavigationLoop:
    """Supervisor + closed loop (module doc). ``start`` = (x, y, yaw) in the map."""

    def __init__(self, palette, map_name: str = "lab", start=(0.5, 0.5, 0.0), seed: int = 0,
                 legs_down: bool = False, check_rate: float = 50.0, state_source: str = "estimate",
                 params: dict | None = None, rate: float = 200.0):
        if state_source not in ("estimate", "truth"):
            raise ValueError(f"state_source must be 'estimate' or 'truth', got {state_source!r}")
        x, y, yaw = (float(v) for v in start)
        sim = make_simulator("ballbot_3d", rate, seed, True, True, legs_down, x, y, yaw,
                             overrides={"map": map_name}, laser=True)
        self.sim = sim
        self.loop = ClosedLoop(sim, make_stack(sim))
        self.planner, self.supervisor = make_supervisor(palette, sim.grid, params)
        self.odom = (x, y, yaw)                  # map -> odom: odom starts at the start pose
        self.state_source = state_source
        self.check_every = max(1, int(round(sim.control_rate / check_rate)))
        self.rec = NavRecord()
        self.follows: list[Follow] = []
        self.commands: list[tuple[float, object]] = []
        self.replan_seconds: list[float] = []
        self._tick = 0

    # ---------------------------------------------------------------- frames
    def _to_odom(self, xy: np.ndarray, vectors: bool = False) -> np.ndarray:
        x0, y0, yaw = self.odom
        c, s = math.cos(yaw), math.sin(yaw)
        d = xy if vectors else xy - np.array([x0, y0])
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1)

    def _from_odom(self, xy, vectors: bool = False) -> np.ndarray:
        x0, y0, yaw = self.odom
        c, s = math.cos(yaw), math.sin(yaw)
        xy = np.asarray(xy, float)
        out = np.array([c * xy[0] - s * xy[1], s * xy[0] + c * xy[1]])
        return out if vectors else out + np.array([x0, y0])

    def robot_state(self) -> tuple[np.ndarray, float, str]:
        """(z map frame, heading map frame, mode) as the navigator sees them."""
        est = self.loop.rec.est
        # the mode the controllers act in: the estimate's (as ballbot_state carries it),
        # a tick behind a request
        mode = self.loop.rec.mode[-1] if self.loop.rec.mode else self.loop.stack.mode
        if self.state_source == "truth" or not est["x"]:
            tr = self.loop.measurement.truth
            z = np.array([tr["x"], tr["y"], tr["vx"], tr["vy"]])
            return z, float(tr["heading"]), mode
        p = self._from_odom((est["x"][-1], est["y"][-1]))
        v = self._from_odom((est["vx"][-1], est["vy"][-1]), vectors=True)
        return np.array([*p, *v]), float(est["yaw"][-1] + self.odom[2]), mode

    # ---------------------------------------------------------------- inputs
    @property
    def now_ns(self) -> int:
        return int(self.sim.stamp_ns)

    def goal(self, x: float, y: float, yaw: float | None = None) -> None:
        self.supervisor.set_goal(self.now_ns, x, y, yaw)

    def surveillance(self, poses) -> None:
        self.supervisor.set_surveillance(self.now_ns, poses)

    def push(self, fx: float, fy: float, duration: float, height: float = 0.0):
        return self.sim.apply_disturbance(fx, fy, duration, height)

    def set_obstacles(self, obstacles) -> None:
        """``ballbot_hw_sim.obstacles.Obstacle`` list (hw_sim/set_obstacles)."""
        result = self.sim.set_obstacles(obstacles)
        if not result.accepted:
            raise ValueError(result.message)

    def request_mode(self, mode: str):
        return self.loop.stack.request_mode(mode)

    # ---------------------------------------------------------------- the loop
    def _execute(self, commands: list) -> None:
        t = self.now_ns / NS
        for c in commands:
            self.commands.append((t, c))
            if isinstance(c, RequestMode):
                ok, msg = self.loop.stack.request_mode(c.mode)
                if not ok:
                    self._execute(self.supervisor.on_mode_refused(c.mode, msg))
            elif isinstance(c, Follow):
                self.follows.append(c)
                self.loop.stack.follow(self._reference(c), c.start_ns)
            elif isinstance(c, SetHeading):
                self.loop.stack.set_heading(c.yaw - self.odom[2])

    def _reference(self, f: Follow) -> Reference:
        a = f.arrays
        rot = lambda k: self._to_odom(a[k], vectors=True)
        return Reference(np.asarray(f.t), self._to_odom(a["position"]), rot("velocity"),
                         rot("acceleration"), rotate_shape_by(a["body_angles"], -self.odom[2]),
                         rotate_shape_by(a["body_rates"], -self.odom[2]),
                         rotate_shape_by(a["body_accels"], -self.odom[2]))

    def _scan(self, m) -> None:
        if m.scan is None:
            return
        tr = m.truth
        kin = self.sim.kinematics()
        c, s = math.cos(self.sim.yaw0), math.sin(self.sim.yaw0)
        d = kin["laser"][:2] - kin["center"][:2]
        pose = (tr["x"] + c * d[0] - s * d[1], tr["y"] + s * d[0] + c * d[1], tr["heading"])
        L = self.sim.config.laser
        t0 = time.perf_counter()
        report = self.planner.integrate_scan(m.scan, L.angle_min, L.angle_increment, L.range_min,
                                             L.range_max, pose)
        self.rec.scans.append((m.stamp_ns / NS, report.scan_seconds, report.update_seconds,
                               int(report.newly_invalid.size), int(report.newly_valid.size)))
        if report.repairs:
            self.replan_seconds.append(time.perf_counter() - t0)
            self._execute(self.supervisor.on_tree_changed())

    def step(self) -> bool:
        m = self.loop.measurement
        self._scan(m)
        if self._tick % self.check_every == 0:
            z, yaw, mode = self.robot_state()
            self._execute(self.supervisor.update(m.stamp_ns, z, yaw, mode))
            if not self.rec.state or self.rec.state[-1][1] != self.supervisor.state:
                self.rec.state.append((m.stamp_ns / NS, self.supervisor.state))
        self._record(m)
        self._tick += 1
        return self.loop.step()

    def _record(self, m) -> None:
        tr = m.truth
        self.rec.t.append(m.stamp_ns / NS)
        self.rec.truth.append((tr["x"], tr["y"], tr["vx"], tr["vy"]))
        self.rec.lean.append(math.acos(min(1.0, math.cos(tr["roll"]) * math.cos(tr["pitch"]))))
        loop = self.loop.stack.outer.loop
        if loop.mode == "trajectory" and loop.reference is not None:
            p, v, a, *_ = loop.reference.sample(m.stamp_ns * 1e-9 - loop.ref_t0)
            self.rec.reference.append((*self._from_odom(p), *self._from_odom(v, True),
                                       *self._from_odom(a, True)))
        else:
            self.rec.reference.append((math.nan,) * 6)

    def run_until(self, t: float, stop=None) -> None:
        """Run until simulated time ``t`` (s), or until ``stop(self)`` is true."""
        while self.now_ns / NS <= t + 1e-9:
            if stop is not None and stop(self):
                return
            if not self.step():
                return

    def run_to_end(self, timeout: float) -> str:
        """Until the supervisor succeeds or fails, at most ``timeout`` s more: its state."""
        end = self.now_ns / NS + timeout
        self.run_until(end, lambda nav: nav.supervisor.state in ("succeeded", "failed"))
        return self.supervisor.state
