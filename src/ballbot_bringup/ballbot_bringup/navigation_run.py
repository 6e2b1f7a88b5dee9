"""Navigation scenarios through the full graph: ``NavigationRun`` and the figures' metrics.

``NavigationRun`` is a :class:`ballbot_bringup.graph_run.GraphRun` with the navigation
nodes of the ``sim`` description as processes too (map_server, frame_publisher,
localizer, navigator), the robot and the localizer's initial pose at ``start``. Its
observer also follows ``navigator/status`` and ``reference_trajectory`` and talks to the
graph as a user does: goals on ``goal_pose`` and ``surveillance_goals``, obstacles via
``hw_sim/set_obstacles``, pushes via ``hw_sim/apply_disturbance``, teleports via
``hw_sim/reset`` with ``initialpose`` for the localizer.

The metrics (ROS-free) judge a run on the ground truth:

* :func:`footprint_clearance`: the smallest distance from the body's footprint (a disc
  of ``ballbot_dynamics.robot.load_robot().body_radius`` about the ball centre) to an
  occupied cell of the map (exact distances to the cells' squares; negative when they
  overlap), and to the dynamic obstacles (circles) at each time;
* :func:`tracked_reference` and :func:`largest_steps`: the reference the outer loop
  tracked at every control tick, rebuilt from the reference_trajectory messages, and
  its largest tick-to-tick jump in position, velocity and acceleration (so any jump
  where one reference replaces another, or at a junction inside one, shows);
* :func:`peak_speed`, :func:`peak_lean`.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from .graph_run import GraphRun

__all__ = ["NavigationRun", "NAVIGATION_NODES", "footprint_clearance", "tracked_reference",
           "largest_steps", "peak_speed", "peak_lean", "Circle", "circle_obstacle"]

NAVIGATION_NODES = ("map_server", "frame_publisher", "localizer", "navigator")
NS = 1_000_000_000


@dataclass(frozen=True)
class Circle:
    """A dynamic obstacle of the simulator (circle), map frame, from time t0 (s)."""
    id: str
    x: float
    y: float
    radius: float
    vx: float = 0.0
    vy: float = 0.0
    t0: float = 0.0

    def at(self, t: np.ndarray) -> np.ndarray:
        dt = np.asarray(t, float) - self.t0
        return np.stack([self.x + self.vx * dt, self.y + self.vy * dt], -1)


def circle_obstacle(c: Circle):
    """The ballbot_msgs/DynamicObstacle of a circle."""
    from ballbot_msgs.msg import DynamicObstacle
    return DynamicObstacle(id=c.id, shape=DynamicObstacle.CIRCLE, x=float(c.x), y=float(c.y),
                           radius=float(c.radius), vx=float(c.vx), vy=float(c.vy))


@dataclass
class NavRecords:
    statuses: list = field(default_factory=list)     # (t s, NavigatorStatus)
    references: list = field(default_factory=list)   # (t s received, ReferenceTrajectory)


class NavigationRun(GraphRun):
    """The full graph with the navigator (module doc). ``navigator``, ``localizer``:
    their parameter overrides; the rest as GraphRun."""

    def __init__(self, map_name: str = "lab", start=(0.5, 0.5, 0.0), lockstep: bool = True,
                 seed: int = 0, legs_down: bool = False, navigator: dict | None = None,
                 localizer: dict | None = None, hw_params: dict | None = None,
                 compose: str = "all", log_dir=None, echo=None):
        x, y, yaw = (float(v) for v in start)
        self.nav = NavRecords()
        node_params = {
            "localizer": {"initial_pose.set": True, "initial_pose.x": x, "initial_pose.y": y,
                          "initial_pose.yaw": yaw, **(localizer or {})},
            "navigator": dict(navigator or {})}
        # at most real time: the navigator is not part of the lockstep, and its commands
        # reach the controllers later in simulated time the faster the simulation runs
        hw = {"initial.x": x, "initial.y": y, "initial.yaw": yaw,
              "lockstep_max_rate": 1.0, **(hw_params or {})}
        super().__init__(lockstep=lockstep, legs_down=legs_down, seed=seed, hw_params=hw,
                         node_params=node_params, log_dir=log_dir, echo=echo, compose=compose,
                         extra_nodes=NAVIGATION_NODES, map_name=map_name)

    def _setup_observer(self):
        super()._setup_observer()
        from ballbot_msgs.msg import NavigatorStatus, ReferenceTrajectory
        from ballbot_msgs.srv import ResetSimulation, SetObstacles
        from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        n = self.node
        rel = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self._nav_lock = threading.Lock()
        n.create_subscription(NavigatorStatus, "navigator/status", self._on_status, rel)
        n.create_subscription(ReferenceTrajectory, "reference_trajectory", self._on_reference, rel)
        self.pub_goal = n.create_publisher(PoseStamped, "goal_pose", rel)
        self.pub_patrol = n.create_publisher(PoseArray, "surveillance_goals", rel)
        self.pub_initial = n.create_publisher(PoseWithCovarianceStamped, "initialpose", rel)
        self.cli_obstacles = n.create_client(SetObstacles, "hw_sim/set_obstacles")
        self.cli_reset = n.create_client(ResetSimulation, "hw_sim/reset")
        self._msgs = (PoseStamped, PoseArray, PoseWithCovarianceStamped, SetObstacles,
                      ResetSimulation)

    def _on_status(self, msg) -> None:
        with self._nav_lock:
            self.nav.statuses.append((self.latest_t, msg))

    def _on_reference(self, msg) -> None:
        with self._nav_lock:
            self.nav.references.append((self.latest_t, msg))

    # ---------------------------------------------------------------- user actions
    @staticmethod
    def _pose(msg, x: float, y: float, yaw: float) -> None:
        msg.position.x, msg.position.y = float(x), float(y)
        msg.orientation.z, msg.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)

    def wait_navigator(self, timeout: float = 120.0) -> None:
        """Until the navigator has built its library (status idle or later with its
        diagnostics reporting instances) and subscribes goal_pose."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.group.check_alive()
            d = self.rec.diagnostics.get("navigator", {})
            if "instances" in d and self.pub_goal.get_subscription_count() > 0:
                return
            time.sleep(0.1)
        raise TimeoutError(f"the navigator did not build its library within {timeout:g} s")

    def goal(self, x: float, y: float, yaw: float = 0.0, frame: str = "map") -> int:
        """Publish a goal on goal_pose; returns the number of statuses seen before it."""
        PoseStamped = self._msgs[0]
        msg = PoseStamped()
        msg.header.frame_id = frame
        self._pose(msg.pose, x, y, yaw)
        with self._nav_lock:
            seen = len(self.nav.statuses)
        self.pub_goal.publish(msg)
        return seen

    def patrol(self, poses) -> int:
        """Publish (x, y, yaw) poses on surveillance_goals."""
        PoseArray = self._msgs[1]
        from geometry_msgs.msg import Pose
        msg = PoseArray()
        msg.header.frame_id = "map"
        for x, y, yaw in poses:
            p = Pose()
            self._pose(p, x, y, yaw)
            msg.poses.append(p)
        with self._nav_lock:
            seen = len(self.nav.statuses)
        self.pub_patrol.publish(msg)
        return seen

    def set_obstacles(self, circles) -> tuple[bool, str]:
        SetObstacles = self._msgs[3]
        r = self._call(self.cli_obstacles, SetObstacles.Request(
            obstacles=[circle_obstacle(c) for c in circles]))
        return r.success, r.message

    def reset(self, x: float, y: float, yaw: float = 0.0, legs_down: bool = False) -> None:
        """Teleport the robot (hw_sim/reset) and tell the localizer (initialpose)."""
        ResetSimulation = self._msgs[4]
        r = self._call(self.cli_reset, ResetSimulation.Request(x=float(x), y=float(y), yaw=float(yaw),
                                                                legs_down=bool(legs_down)))
        if not r.success:
            raise RuntimeError(f"hw_sim/reset refused: {r.message}")
        msg = self._msgs[2]()
        msg.header.frame_id = "map"
        self._pose(msg.pose.pose, x, y, yaw)
        cov = np.zeros((6, 6))
        cov[0, 0] = cov[1, 1] = 0.02 ** 2
        cov[5, 5] = 0.02 ** 2
        msg.pose.covariance = cov.ravel().tolist()
        self.pub_initial.publish(msg)

    # ---------------------------------------------------------------- waiting
    def status(self):
        with self._nav_lock:
            return self.nav.statuses[-1][1] if self.nav.statuses else None

    def statuses_since(self, seen: int) -> list:
        with self._nav_lock:
            return list(self.nav.statuses[seen:])

    def wait_until(self, predicate, sim_timeout: float, what: str, wall_timeout: float | None = None):
        """Until ``predicate()``; TimeoutError after ``sim_timeout`` s of simulated time
        (or ``wall_timeout`` wall s) with ``what`` and the latest status."""
        t_end = self.latest_t + sim_timeout
        deadline = time.monotonic() + (wall_timeout or 120.0 + 20.0 * sim_timeout)
        while not predicate():
            self.group.check_alive()
            if self.latest_t > t_end or time.monotonic() > deadline:
                s = self.status()
                raise TimeoutError(f"{what}: not within {sim_timeout:g} s (simulated); navigator: "
                                   f"{s.state if s else '-'} {s.last_error if s else ''}")
            time.sleep(0.01)

    def start_goal(self, goal, yaw: float = 0.0) -> tuple[float, int]:
        """Once the graph and the navigator are up, send ``goal`` and wait until the
        navigator runs it: (simulated time it was sent, statuses seen before it)."""
        self.wait_started()
        self.wait_navigator()
        t0 = self.now()
        seen = self.goal(*goal, yaw)
        self.wait_until(lambda: (s := self.status()) is not None and s.state == "executing",
                        30.0, f"the navigator executing {goal}")
        return t0, seen

    def wait_result(self, seen: int, goal, sim_timeout: float) -> str:
        """The final state (succeeded / failed) of the goal at ``goal`` (x, y) published
        after ``seen`` statuses. Only a final state after the goal was taken up counts:
        the status of an earlier goal at the same place may still be repeated."""
        def final():
            active = False
            for _, s in self.statuses_since(seen):
                mine = math.dist((s.goal.pose.position.x, s.goal.pose.position.y), goal) < 1e-6
                if mine and s.state in ("planning", "executing", "recovering"):
                    active = True
                elif active and mine and s.state in ("succeeded", "failed"):
                    return s.state
            return None
        self.wait_until(lambda: final() is not None, sim_timeout, f"goal {goal}")
        return final()

    def navigator_diagnostics(self) -> dict:
        return dict(self.rec.diagnostics.get("navigator", {}))


# ------------------------------------------------------------------------------ metrics
def _map_cells(map_name: str):
    from ballbot_hw_sim.maps import load_map
    m = load_map(map_name)
    ox, oy, _ = m.origin
    return m.occupied(), m.resolution, (ox, oy)


def footprint_clearance(map_name: str, t: np.ndarray, xy: np.ndarray,
                        circles: list[Circle] = (), radius: float | None = None) -> dict:
    """Smallest clearance (m) between the body's footprint at the ground-truth ball
    positions ``xy`` (M, 2) and the map's occupied cells (``static``) and the dynamic
    circles at times ``t`` (``dynamic``); negative means they overlap."""
    from ballbot_dynamics.robot import load_robot
    from ballbot_planner.connecting import point_clearance
    r = load_robot().body_radius if radius is None else radius
    occ, res, origin = _map_cells(map_name)
    xy = np.asarray(xy, float).reshape(-1, 2)
    d = point_clearance(occ, res, origin, xy[::5], 1.0)
    out = {"static": float(d.min()) - r if d.size else math.inf, "dynamic": math.inf}
    for c in circles:
        live = np.asarray(t) >= c.t0
        if live.any():
            gap = np.linalg.norm(xy[live] - c.at(np.asarray(t)[live]), axis=1) - c.radius - r
            out["dynamic"] = min(out["dynamic"], float(gap.min()))
    return out


def _reference_arrays(msg):
    pts = msg.points
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in pts])
    stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
    return stamp, t, {f: np.array([list(getattr(p, f)) for p in pts])
                      for f in ("position", "velocity", "acceleration")}


def tracked_reference(references: list, times: np.ndarray) -> dict:
    """The reference the outer loop tracks at each of ``times`` (s): of ``references``
    ((t received s, ReferenceTrajectory) in the order they came), the latest in force,
    sampled as the outer loop samples it (held at rest at its end); NaN before the first.
    A reference is in force from its stamp (when it applies: the navigator stamps a
    continuation with the start of the motion under way, which it repeats exactly, and a
    new start with the time it sent it), not from when an observer happened to get it.
    Returns ``position``, ``velocity``, ``acceleration`` (M, 2) in the references' frame."""
    times = np.asarray(times, float)
    out = {f: np.full((times.size, 2), np.nan) for f in ("position", "velocity", "acceleration")}
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in references])
    since = np.maximum.accumulate(stamps) if stamps.size else stamps
    which = np.searchsorted(since, times, side="right") - 1
    for i in np.unique(which[which >= 0]):
        stamp, t, arr = _reference_arrays(references[i][1])
        sel = which == i
        tau = times[sel] - stamp / NS
        after = tau >= t[-1]
        tau = np.clip(tau, 0.0, t[-1])
        for f in out:
            v = np.stack([np.interp(tau, t, arr[f][:, k]) for k in (0, 1)], 1)
            if f == "position":
                v[after] = arr[f][-1]
            else:
                v[after] = 0.0
            out[f][sel] = v
    return out


def largest_steps(times: np.ndarray, ref: dict) -> dict:
    """The largest change of the tracked reference from one tick of ``times`` (give every
    control period: a gap would count as a jump) to the next:
    position beyond what its velocity explains (m), velocity beyond what its
    acceleration explains (m/s), acceleration (m/s^2). A jump where one reference
    replaces another shows here; a continuous reference moves by O(dt^2), O(dt^2) and
    O(jerk dt)."""
    t = np.asarray(times, float)
    dt = np.diff(t)[:, None]
    p, v, a = ref["position"], ref["velocity"], ref["acceleration"]
    ok = np.all(np.isfinite(p[1:]) & np.isfinite(p[:-1]), axis=1)
    if not ok.any():
        return {"position": math.nan, "velocity": math.nan, "acceleration": math.nan}
    dp = np.linalg.norm(np.diff(p, axis=0) - 0.5 * (v[1:] + v[:-1]) * dt, axis=1)[ok]
    dv = np.linalg.norm(np.diff(v, axis=0) - 0.5 * (a[1:] + a[:-1]) * dt, axis=1)[ok]
    da = np.linalg.norm(np.diff(a, axis=0), axis=1)[ok]
    return {"position": float(dp.max()), "velocity": float(dv.max()), "acceleration": float(da.max())}


def peak_speed(truth: dict) -> float:
    return float(np.max(np.hypot(truth["vx"], truth["vy"]))) if len(truth["t"]) else math.nan


def peak_lean(truth: dict) -> float:
    """Largest body lean from vertical (rad)."""
    if not len(truth["t"]):
        return math.nan
    return float(np.max(np.arccos(np.clip(np.cos(truth["roll"]) * np.cos(truth["pitch"]), -1, 1))))
