"""navigator: motion-policy navigation to goals given on topics or as actions.

Thin: the hybrid supervisor and the connecting motions are ``ballbot_planner.supervisor``
(ROS-free), the library, graph, trees and laser grid ``ballbot_planner.policy_planner``.
This node converts messages, holds the parameters and timers, and calls them.

Inputs:

* ``goal_pose`` (geometry_msgs/PoseStamped): go there at rest and turn to its heading.
  Frame ``map``, or any frame /tf relates to ``map`` (the pose is moved into it);
  another frame is refused. A new valid goal preempts the current one; a bad one is
  refused with its reason in ``navigator/status.last_error`` and the run goes on.
* ``surveillance_goals`` (geometry_msgs/PoseArray): cyclic goals passed at
  ``surveillance.speed`` along the grid axis nearest to each pose's heading that a
  cruise policy passes it along, repeated until a new goal or a cancel; an empty array
  cancels.
* action ``navigate_to_pose`` (ballbot_msgs/action/NavigateToPose): the same as a goal
  on ``goal_pose`` with feedback (state, active policy, cost to goal, distance), cancel
  and preemption; a bad goal is aborted at once with the reason as the result message.
* ``map`` (nav_msgs/OccupancyGrid, transient local): the library and graph are built for
  it (in the background; goals given meanwhile wait), with the spacing of the coverage
  rule (``coverage.*``).
* ``scan`` (sensor_msgs/LaserScan): integrated into the laser occupancy grid from the
  laser's pose on /tf; the trees are repaired (dynamic replanning) and the supervisor
  re-plans from the running policy.
* ``ballbot_state`` (odom, and the mode) with map -> odom from /tf (the localizer), or
  ``ground_truth/state`` (map) with ``state_source: ground_truth``; ``/tf``, ``/tf_static``.

Outputs: ``reference_trajectory`` (ballbot_msgs/ReferenceTrajectory in odom, stamped
with its start: ``outer_loop`` tracks it in mode navigate), ``set_mode`` calls,
``heading_cmd`` (std_msgs/Float64, odom), ``navigator/status`` (ballbot_msgs/NavigatorStatus,
``status_rate`` Hz and on every change), ``plan`` (nav_msgs/Path, map: the reference to
the goal), ``policy_markers`` (visualization_msgs/MarkerArray: the running policy's D',
the plan, the tree's start sets and motions near the robot), ``diagnostics``.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle
from rclpy.task import Future
from sensor_msgs.msg import LaserScan
from std_msgs.msg import ColorRGBA, Float64
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from ballbot_common import qos
from ballbot_common.node import BallbotNode
from ballbot_common.node_main import run
from ballbot_common.node_params import ParameterError
from ballbot_common.stamps import stamp_ns, to_stamp
from ballbot_dynamics.config import in_range, non_negative, positive
from ballbot_dynamics.transforms import Transform
from ballbot_msgs.action import NavigateToPose
from ballbot_msgs.msg import BallbotState, MotionPolicyId, NavigatorStatus, ReferenceTrajectory
from ballbot_msgs.srv import SetMode

from ..connecting import ConnectConfig, ConnectionPlanner
from ..policy_graph import GoalError
from ..policy_planner import PolicyPlanner
from ..segments import rotate_shape_by
from ..supervisor import Follow, RequestMode, SetHeading, Supervisor, SupervisorConfig
from .messages import pose_stamped, reference_trajectory

PACKAGE = "ballbot_planner"
STATE_SOURCES = ("localization", "ground_truth")

DESCRIPTIONS = {
    "palette": "motion-policy palette: 'default' (the verified palette shipped with "
               "ballbot_planner) or the path of a palette .npz",
    "global_frame": "frame of goals, plan, markers and the policy library",
    "odom_frame": "frame of ballbot_state and of the references sent to outer_loop",
    "state_source": "localization: ballbot_state moved by map -> odom from /tf; "
                    "ground_truth: ground_truth/state (tests)",
    "transform_timeout": "s (simulated): a newest map -> odom older than this is stale",
    "status_rate": "Hz (wall clock) of navigator/status and the action feedback",
    "markers_rate": "Hz (wall clock) of policy_markers",
    "markers_radius": "m: the tree's start sets within this of the robot are drawn",
    "diagnostics_period": "s (wall clock) between diagnostics messages",
    "library.spacing": "m, d: lattice step of the instantiation points",
    "library.cell_size": "m, collision and laser occupancy cells (a divisor of spacing)",
    "library.raster_cell": "m, largest sub-cell used to rasterize domains",
    "library.unknown_is_occupied": "map cells of unknown occupancy (-1) count as obstacles",
    "library.validity_conditions": "validity conditions of an instance: domains, behind, ahead",
    "library.merge_symmetric": "one instance for the rotations of a policy that look the same",
    "coverage.target": "fraction of bounded position states inside some start set; the "
                       "spacing is halved until it is reached",
    "coverage.max_halvings": "times the spacing may be halved to reach the coverage target",
    "coverage.samples": "uniform samples of the bounded position state space",
    "coverage.speed_bound": "m/s, velocities of the coverage samples lie in this disc",
    "coverage.seed": "coverage sampling seed",
    "tree.cost": "time: sum of policy durations (s); length: sum of path lengths (m)",
    "tree.repair": "thesis: Alg. 5.3/5.4; tight: only the nodes whose cost rises (same result)",
    "laser_grid.hit_weight": "score added to the cell where a beam ends",
    "laser_grid.miss_weight": "score removed from each cell a beam crosses",
    "laser_grid.occupied_level": "score at which a cell becomes a dynamic obstacle",
    "laser_grid.free_level": "score at or below which an obstacle cell is free again",
    "laser_grid.max_level": "score ceiling (how long an obstacle is remembered)",
    "laser_grid.static_margin": "m: returns this close to the static map are the map itself",
    "supervisor.rate": "Hz (simulated) of domain checks and switches",
    "supervisor.check_start_sets": "start a policy only when the state lies in its start set",
    "supervisor.rest_speed": "m/s: slower counts as at rest (a connecting motion may start)",
    "supervisor.mode_timeout": "s (simulated) to reach a requested mode",
    "supervisor.retry_period": "s (simulated) between connecting-motion attempts in backup",
    "supervisor.recovery_timeout": "s (simulated) in backup with no way to resume: the goal fails",
    "reference.horizon": "s of reference sent ahead of now",
    "reference.resend_margin": "s: the reference is extended when less than this remains",
    "connect.max_speed": "m/s, peak speed of a connecting motion",
    "connect.max_accel": "m/s^2, peak acceleration of a connecting motion",
    "connect.min_duration": "s, shortest connecting motion",
    "connect.tube_position": "m, a connecting motion's domain: position error about its reference",
    "connect.tube_end": "m, the position tube's radius at a connecting motion's two ends",
    "connect.tube_velocity": "m/s, a connecting motion's domain: velocity error about its reference",
    "connect.max_distance": "m, farthest start set a connecting motion goes to",
    "connect.candidates": "start sets tried per connecting motion",
    "connect.sample_period": "s, sampling of connecting motions",
    "goal.tolerance": "m: arrived when the ball centre is this close to the goal",
    "goal.speed_tolerance": "m/s: and slower than this",
    "goal.settle_timeout": "s (simulated) after the plan ends to get within tolerance",
    "goal.align_heading": "turn the body to the goal's yaw once there",
    "goal.yaw_tolerance": "rad, heading tolerance at the goal",
    "goal.align_timeout": "s (simulated) to turn to the goal's heading",
    "goal.connect_radius": "m: a goal is reached from the nearest valid rest policy within this",
    "goal.exact_tolerance": "m: a goal this close to a rest policy needs no connecting motion",
    "surveillance.speed": "m/s through the surveillance goals",
}
VALIDATORS = {
    "palette": lambda v: bool(str(v).strip()) or "must be 'default' or a palette file path",
    "state_source": lambda v: v in STATE_SOURCES or f"must be one of {list(STATE_SOURCES)}",
    "tree.cost": lambda v: v in ("time", "length") or "must be time or length",
    "tree.repair": lambda v: v in ("thesis", "tight") or "must be thesis or tight",
    "coverage.target": in_range(0.0, 1.0), "coverage.max_halvings": in_range(0, 6),
    "goal.connect_radius": non_negative, "goal.exact_tolerance": non_negative,
    "laser_grid.static_margin": non_negative,
    **{k: positive for k in (
        "transform_timeout", "status_rate", "markers_rate", "markers_radius",
        "diagnostics_period", "library.spacing", "library.cell_size", "library.raster_cell",
        "coverage.samples", "coverage.speed_bound", "supervisor.rate", "supervisor.rest_speed",
        "supervisor.mode_timeout", "supervisor.retry_period", "supervisor.recovery_timeout",
        "reference.horizon", "reference.resend_margin", "connect.max_speed",
        "connect.max_accel", "connect.min_duration", "connect.tube_position", "connect.tube_end",
        "connect.tube_velocity", "connect.max_distance", "connect.candidates",
        "connect.sample_period", "goal.tolerance", "goal.speed_tolerance",
        "goal.settle_timeout", "goal.yaw_tolerance", "goal.align_timeout",
        "surveillance.speed")},
}


def load_palette_parameter(value: str):
    """The palette a ``palette`` parameter names (ParameterError says why not)."""
    try:
        from ..palette import PaletteError, load_default_palette, load_palette
    except ImportError as exc:
        raise ParameterError(f"palette: the palette module is not available ({exc})") from None
    try:
        return load_default_palette() if value.strip() == "default" else load_palette(value)
    except PaletteError as exc:
        raise ParameterError(f"palette: {exc}") from None


def _yaw_of(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class _ActionRun:
    """A navigate_to_pose goal being served: its handle, its start and its ending."""

    def __init__(self, handle, started_wall: float):
        self.handle = handle
        self.started = started_wall
        self.done = Future()


class NavigatorNode(BallbotNode):
    def __init__(self, palette=None, **kwargs):
        super().__init__("navigator", **kwargs)
        p = self.p = self.declare_config(PACKAGE, DESCRIPTIONS, VALIDATORS)
        self.palette = palette if palette is not None else load_palette_parameter(p["palette"])
        from ballbot_dynamics import load_model

        from ..shape_planner import ShapePlanner
        self.connect_config = ConnectConfig.from_params(p)
        self.supervisor_config = SupervisorConfig.from_params(p)
        self.shape_planner = ShapePlanner(load_model("ballbot_3d"),
                                          sample_period=self.connect_config.sample_period)
        from ballbot_localization.tf_buffer import TransformBuffer
        self.tf = TransformBuffer(cache_s=10.0)
        self.frames = (p["global_frame"], p["odom_frame"])
        self.planner: PolicyPlanner | None = None
        self.core: Supervisor | None = None
        self._built = None                      # (planner, supervisor) from the build thread
        self._build_thread: threading.Thread | None = None
        self.build_error = ""
        self.build_seconds = math.nan
        self.pending = None                     # a goal given before the library or a pose existed
        self.pose_known = False                 # the supervisor has checked the robot's pose once
        self.last_error = ""
        self.mode = ""
        self.state_ns = 0
        self.last_check_ns = -(1 << 62)
        self.check_ns = int(round(1e9 / p["supervisor.rate"]))
        self.truth = None                       # latest ground_truth/state (its source)
        self.estimate = None                    # latest ballbot_state
        self.odom_from_map: Transform | None = None   # held across graceful references
        self.action: _ActionRun | None = None
        self.stats = {"scans": 0, "scans_without_pose": 0, "replans": 0, "references": 0,
                      "goals": 0, "goals_rejected": 0}
        self.replan_ms: list[float] = []
        self.replan_ms_max = 0.0
        self._events_logged = 0
        self._last_published = None

        self.pub_ref = self.create_publisher(ReferenceTrajectory, "reference_trajectory", qos.CONTROL)
        self.pub_heading = self.create_publisher(Float64, "heading_cmd", 10)
        self.pub_status = self.create_publisher(NavigatorStatus, "navigator/status", 10)
        self.pub_plan = self.create_publisher(Path, "plan", qos.LATCHED)
        self.pub_markers = self.create_publisher(MarkerArray, "policy_markers", qos.LATCHED)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal_pose, 10,
                                 on_rejected=self._on_bad_goal)
        self.create_subscription(PoseArray, "surveillance_goals", self._on_surveillance, 10,
                                 on_rejected=self._on_bad_goal)
        self.create_subscription(OccupancyGrid, "map", self._on_map, qos.LATCHED)
        self.create_subscription(LaserScan, "scan", self._on_scan, qos.SENSOR)
        self.create_subscription(BallbotState, "ballbot_state", self._on_state, qos.CONTROL)
        if p["state_source"] == "ground_truth":
            self.create_subscription(BallbotState, "ground_truth/state", self._on_truth, qos.CONTROL)
        self.create_subscription(TFMessage, "/tf", self._on_tf, qos.TF)
        self.create_subscription(TFMessage, "/tf_static", self._on_tf_static, qos.LATCHED)
        self.cli_mode = self.create_client(SetMode, "set_mode")
        self.action_server = ActionServer(
            self, NavigateToPose, "navigate_to_pose", execute_callback=self._execute_action,
            goal_callback=lambda _goal: GoalResponse.ACCEPT,
            cancel_callback=lambda _handle: CancelResponse.ACCEPT)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / p["status_rate"], self._on_status_timer, clock=steady)
        self.create_timer(1.0 / p["markers_rate"], self._publish_markers, clock=steady)
        self.create_timer(p["diagnostics_period"], self._publish_diagnostics, clock=steady)
        self.create_timer(0.05, self._poll_build, clock=steady)
        self.get_logger().info(f"navigator ready ({len(self.palette.policies)} policies); "
                               "waiting for the map")

    # ================================================================ the library
    def _on_map(self, msg: OccupancyGrid) -> None:
        if self._build_thread is not None and self._build_thread.is_alive():
            self.get_logger().warn("a new map while the library is being built: it is built next")
            self._next_map = msg
            return
        self._start_build(msg)

    def _start_build(self, msg: OccupancyGrid) -> None:
        self._next_map = None
        self.build_error = ""
        self._build_thread = threading.Thread(target=self._build, args=(msg,), daemon=True)
        self._build_thread.start()

    def _build(self, msg: OccupancyGrid) -> None:
        from ..instantiation import CoverageConfig
        p = self.p
        coverage = CoverageConfig(target=p["coverage.target"], max_halvings=p["coverage.max_halvings"],
                                  samples=p["coverage.samples"], speed_bound=p["coverage.speed_bound"],
                                  seed=p["coverage.seed"])
        t0 = time.perf_counter()
        try:
            planner = PolicyPlanner.to_coverage(self.palette, msg, coverage, **self._library_overrides())
            core = Supervisor(planner, ConnectionPlanner(self.shape_planner, self.connect_config),
                              self.supervisor_config)
        except Exception as exc:              # a map or palette the library cannot use
            self._built = ("error", f"{type(exc).__name__}: {exc}")
            return
        self._built = (planner, core, time.perf_counter() - t0)

    def _library_overrides(self) -> dict:
        p = self.p
        return dict(spacing=p["library.spacing"], cell_size=p["library.cell_size"],
                    raster_cell=p["library.raster_cell"],
                    unknown_is_occupied=p["library.unknown_is_occupied"],
                    conditions=tuple(p["library.validity_conditions"]),
                    merge_symmetric=p["library.merge_symmetric"])

    def _poll_build(self) -> None:
        built, self._built = self._built, None
        if built is None:
            return
        if built[0] == "error":
            self.build_error = built[1]
            self.get_logger().error(f"no policy library for this map: {built[1]}")
            self._finish_action(False, f"no policy library for the map: {built[1]}")
        else:
            if self.core is not None and self.core.state in ("planning", "executing", "recovering"):
                self._run(self.core.cancel(self.state_ns, "the map changed"))
                self._finish_action(False, "the map changed; the library was rebuilt")
            self.planner, self.core, self.build_seconds = built
            self._events_logged = 0
            lib = self.planner.library
            self.get_logger().info(
                f"policy library: {lib.size} instances at spacing {lib.spacing:g} m, "
                f"{self.planner.graph.edges} edges, built in {self.build_seconds:.2f} s")
            self.pose_known = False             # a new supervisor: its first check is to come
        if getattr(self, "_next_map", None) is not None:
            self._start_build(self._next_map)

    # ================================================================ frames
    def _on_tf(self, msg: TFMessage, static: bool = False) -> None:
        for error in self.tf.set_message(msg, static):
            self.get_logger().warn(f"transform refused: {error}", throttle_duration_sec=5.0)

    def _on_tf_static(self, msg: TFMessage) -> None:
        self._on_tf(msg, static=True)

    def map_from_odom(self) -> Transform | None:
        """map -> odom: the newest on /tf if it is fresh (within transform_timeout of the
        state); with the ground-truth source, the truth composed with the estimate."""
        if self.p["state_source"] == "ground_truth":
            if self.truth is None or self.estimate is None:
                return None
            t, e = self.truth, self.estimate
            return Transform.planar(t.x, t.y, t.yaw) * Transform.planar(e.x, e.y, e.yaw).inverse()
        from ballbot_localization.tf_buffer import TransformError
        gf, of = self.frames
        try:
            t = self.tf.lookup(gf, of, None)
        except TransformError:
            return None
        newest = self.tf.latest_stamp(of)
        if newest is not None and self.state_ns - newest > self.p["transform_timeout"] * 1e9:
            return None
        return t

    def _in_map(self, frame: str):
        """map <- ``frame`` (the newest), through odom when /tf has no direct path; None
        when no transform is available."""
        from ballbot_localization.tf_buffer import TransformError
        frame = frame.lstrip("/")
        gf, of = self.frames
        if frame == gf:
            return Transform()
        map_odom = self.map_from_odom()
        if frame == of:
            return map_odom
        try:
            return self.tf.lookup(gf, frame, None)
        except TransformError:
            pass
        try:
            return None if map_odom is None else map_odom * self.tf.lookup(of, frame, None)
        except TransformError:
            return None

    # ================================================================ state
    def _on_truth(self, msg: BallbotState) -> None:
        self.truth = msg
        if self.p["state_source"] == "ground_truth":
            self._check(stamp_ns(msg.header.stamp), np.array([msg.x, msg.y, msg.vx, msg.vy]),
                        float(msg.yaw))

    def _on_state(self, msg: BallbotState) -> None:
        self.estimate = msg
        self.mode = msg.mode
        if self.p["state_source"] != "localization":
            return
        k = stamp_ns(msg.header.stamp)
        self.state_ns = max(self.state_ns, k)
        T = self.map_from_odom()
        if T is None:
            return
        c, s = math.cos(T.yaw), math.sin(T.yaw)
        p = T.apply(np.array([[msg.x, msg.y, 0.0]]))[0]
        self._check(k, np.array([p[0], p[1], c * msg.vx - s * msg.vy, s * msg.vx + c * msg.vy]),
                    float(msg.yaw + T.yaw))

    def _check(self, k: int, z: np.ndarray, yaw: float) -> None:
        """A supervisor check at ``k`` (ns) with the state in the map, at supervisor.rate."""
        self.state_ns = max(self.state_ns, k)
        if self.core is None or k - self.last_check_ns < self.check_ns:
            return
        self.last_check_ns = k
        before = (self.core.state, self.core.status().active)
        self._run(self.core.update(k, z, yaw, self.mode))
        if not self.pose_known:
            self.pose_known = True
            self._apply_pending()
        if (self.core.state, self.core.status().active) != before:
            self._publish_status()
            self._check_action_end()

    # ================================================================ commands
    def _run(self, commands: list) -> None:
        self._log_events()
        for c in commands:
            if isinstance(c, Follow):
                self._publish_reference(c)
            elif isinstance(c, RequestMode):
                self._request_mode(c.mode)
            elif isinstance(c, SetHeading):
                T = self.map_from_odom() or Transform()
                self.pub_heading.publish(Float64(data=float(c.yaw - T.yaw)))

    def _log_events(self) -> None:
        """The supervisor's new events on the log (switches at debug level)."""
        if self.core is None:
            return
        new = self.core.events[self._events_logged:]
        self._events_logged = len(self.core.events)
        log = self.get_logger()
        for t, kind, text in new:
            line = f"[{t:.2f} s] {kind}: {text}"
            if kind == "switch":
                log.debug(line)
            elif kind == "failed":
                log.warn(line)
            else:
                log.info(line)

    def _publish_reference(self, f: Follow) -> None:
        if not f.graceful or self.odom_from_map is None:
            self.odom_from_map = (self.map_from_odom() or Transform()).inverse()
        T = self.odom_from_map
        a = f.arrays
        pos = T.apply(np.column_stack([a["position"], np.zeros(len(a["position"]))]))[:, :2]
        c, s = math.cos(T.yaw), math.sin(T.yaw)
        rot = lambda v: np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]])
        msg = reference_trajectory(self.frames[1], f.t, pos, rot(a["velocity"]), rot(a["acceleration"]),
                                   rotate_shape_by(a["body_angles"], T.yaw),
                                   rotate_shape_by(a["body_rates"], T.yaw),
                                   rotate_shape_by(a["body_accels"], T.yaw), stamp_ns=f.start_ns)
        msg.policy = self._policy_id(f.label)
        self.pub_ref.publish(msg)
        self.stats["references"] += 1
        self._publish_plan()

    def _request_mode(self, mode: str) -> None:
        if not self.cli_mode.service_is_ready():
            self._run(self.core.on_mode_refused(mode, "service set_mode is not available"))
            return
        future = self.cli_mode.call_async(SetMode.Request(mode=mode))

        def done(fut, mode=mode):
            try:
                res = fut.result()
            except Exception as exc:          # the call failed (service gone)
                res = SetMode.Response(success=False, message=str(exc))
            if not res.success and self.core is not None:
                self._run(self.core.on_mode_refused(mode, res.message))
                self._publish_status()
                self._check_action_end()
        future.add_done_callback(done)

    # ================================================================ goals
    def _on_goal_pose(self, msg: PoseStamped) -> None:
        self._submit("point", msg, None)

    def _on_bad_goal(self, msg, problem: str) -> None:
        """A goal the input check refused (NaN, inf, absurd values, a bad stamp)."""
        self.stats["goals"] += 1
        reason = "wrong_frame" if problem.startswith("header.frame_id") else "not_finite"
        self._reject(GoalError(reason, f"the goal has a bad value: {problem}"))

    def _on_surveillance(self, msg: PoseArray) -> None:
        if not msg.poses:
            if self.core is not None:
                self._run(self.core.cancel(self.state_ns, "surveillance cancelled (empty goal list)"))
            self._publish_status()
            return
        self._submit("surveillance", msg, None)

    def _submit(self, kind: str, msg, run_: _ActionRun | None) -> str:
        """Accept a goal (preempting the current one) or refuse it: '' or the reason."""
        self.stats["goals"] += 1
        try:
            data = self._goal_in_map(kind, msg)
        except GoalError as exc:
            return self._reject(exc)
        if self.core is None or not self.pose_known:
            # planned from where the robot is: a goal before the library or the first
            # pose waits (else it would be planned from the origin)
            if self.pending is not None and self.pending[2] is not None:
                self._end_action(self.pending[2], False, "preempted by a new goal")
            self.pending = (kind, data, run_)
            if run_ is not None:
                self._adopt_action(run_)
            self.get_logger().info("goal kept until the policy library is built and the "
                                   "robot's pose is known")
            self._publish_status()
            return ""
        return self._apply_goal(kind, data, run_)

    def _apply_pending(self) -> None:
        if self.pending is not None:
            kind, data, run_ = self.pending
            self.pending = None
            self._apply_goal(kind, data, run_)

    def _apply_goal(self, kind: str, data, run_: _ActionRun | None) -> str:
        try:
            if kind == "point":
                self.core.set_goal(self.state_ns, *data)
            else:
                self.core.set_surveillance(self.state_ns, data)
        except GoalError as exc:
            text = self._reject(exc)
            if run_ is not None:
                self._end_action(run_, False, text)
            return text
        self._adopt_action(run_)
        self.last_error = ""
        self._log_events()
        self._publish_status()
        return ""

    def _reject(self, exc: GoalError) -> str:
        text = f"goal rejected ({exc.reason}): {exc}"
        self.stats["goals_rejected"] += 1
        self.last_error = text
        if self.core is not None:
            self.core.last_error = text
        self.get_logger().warn(text)
        self._publish_status()
        return text

    def _goal_in_map(self, kind: str, msg):
        """(x, y, yaw) (a PoseStamped) or (K, 3) (a PoseArray) in the map frame."""
        poses = [msg.pose] if kind == "point" else list(msg.poses)
        frame = msg.header.frame_id.strip()
        if not frame:
            raise GoalError("wrong_frame", f"the goal has no header.frame_id (give it in "
                                           f"{self.frames[0]!r})")
        values = [(p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
                   p.orientation.z, p.orientation.w) for p in poses]
        if not np.all(np.isfinite(values)):
            raise GoalError("not_finite", "the goal pose has a value that is NaN or infinite")
        for v in values:
            if np.linalg.norm(v[3:]) < 1e-9:
                raise GoalError("not_finite", "the goal's orientation quaternion has zero length")
        T = self._in_map(frame)
        if T is None:
            raise GoalError("wrong_frame", f"goal in frame {frame!r}: no transform from it to "
                                           f"{self.frames[0]!r} is available (give the goal in "
                                           f"{self.frames[0]!r})")
        out = []
        for p in poses:
            xy = T.apply(np.array([[p.position.x, p.position.y, p.position.z]]))[0]
            out.append((float(xy[0]), float(xy[1]), _yaw_of(p.orientation) + T.yaw))
        return out[0] if kind == "point" else np.array(out)

    # ================================================================ the action
    async def _execute_action(self, handle):
        run_ = _ActionRun(handle, time.monotonic())
        text = self._submit("point", handle.request.pose, run_)
        if text and not run_.done.done():
            run_.done.set_result((False, text))
        success, message = await run_.done
        result = NavigateToPose.Result(success=bool(success), message=message,
                                       time_taken=time.monotonic() - run_.started)
        try:
            if handle.is_cancel_requested and not success:
                handle.canceled()
            elif success:
                handle.succeed()
            else:
                handle.abort()
        except InvalidHandle:               # the node is being destroyed
            pass
        return result

    def _adopt_action(self, run_: _ActionRun | None) -> None:
        """``run_`` now owns the navigation; the one before it is preempted."""
        if self.action is not None and self.action is not run_:
            self._end_action(self.action, False, "preempted by a new goal")
        self.action = run_

    def _end_action(self, run_: _ActionRun, success: bool, message: str) -> None:
        if not run_.done.done():
            run_.done.set_result((success, message))
        if self.action is run_:
            self.action = None

    def _finish_action(self, success: bool, message: str) -> None:
        if self.action is not None:
            self._end_action(self.action, success, message)

    def _check_action_end(self) -> None:
        if self.action is None or self.core is None or self.pending is not None:
            return
        st = self.core.state
        if st == "succeeded":
            self._end_action(self.action, True, self.core.detail)
        elif st == "failed":
            self._end_action(self.action, False, self.core.last_error)
        elif st == "idle":
            self._end_action(self.action, False, self.core.detail or "cancelled")

    # ================================================================ outputs
    def _on_status_timer(self) -> None:
        if self.action is not None and self.action.handle.is_cancel_requested:
            if self.core is not None:
                self._run(self.core.cancel(self.state_ns, "cancelled by the action client"))
            self._end_action(self.action, False, "cancelled")
        self._check_action_end()
        msg = self._publish_status()
        if self.action is not None:
            fb = NavigateToPose.Feedback(state=msg.state, active_policy=msg.active_policy,
                                         cost_to_goal=msg.cost_to_goal,
                                         distance_remaining=msg.distance_remaining)
            self.action.handle.publish_feedback(fb)

    def _policy_id(self, label) -> MotionPolicyId:
        if label is None:
            return MotionPolicyId(id=-1, palette_index=-1, primitive="")
        return MotionPolicyId(id=int(label.node), palette_index=int(label.palette_index),
                              primitive=label.primitive, x=label.x, y=label.y, heading=label.heading)

    def _publish_status(self) -> NavigatorStatus:
        msg = NavigatorStatus()
        msg.header.stamp = to_stamp(self.state_ns)
        msg.header.frame_id = self.frames[0]
        if self.core is None:
            msg.state = "planning" if self.pending is not None else "idle"
            msg.active_policy = -1
            msg.active_policy_id = self._policy_id(None)
            msg.cost_to_goal = msg.distance_remaining = math.nan
            msg.last_error = self.build_error or self.last_error
            if self.pending is not None and self.pending[0] == "point":
                msg.goal = pose_stamped(self.frames[0], self.state_ns, *self.pending[1])
        else:
            st = self.core.status()
            msg.state = st.state
            if st.goal is not None:
                msg.goal = pose_stamped(self.frames[0], self.state_ns, *st.goal)
            msg.active_policy = int(st.active.node) if st.active is not None else -1
            msg.active_policy_id = self._policy_id(st.active)
            msg.cost_to_goal = float(st.cost_to_goal)
            msg.distance_remaining = float(st.distance_remaining)
            msg.last_error = st.last_error
        self.pub_status.publish(msg)
        return msg

    def _publish_plan(self) -> None:
        if self.core is None:
            return
        path = Path()
        path.header.frame_id = self.frames[0]
        path.header.stamp = to_stamp(self.state_ns)
        for x, y in self.core.plan_path():
            path.poses.append(pose_stamped(self.frames[0], self.state_ns, x, y, 0.0))
        self.pub_plan.publish(path)

    def _publish_markers(self) -> None:
        if self.core is None or not self.pub_markers.has_audience():
            return
        view = self.core.view(self.p["markers_radius"])
        stamp = to_stamp(self.state_ns)
        markers = [Marker(action=Marker.DELETEALL)]
        styles = {"active": (0.03, (1.0, 0.4, 0.0, 0.9)), "plan": (0.03, (0.1, 0.4, 1.0, 0.9)),
                  "start_sets": (0.01, (0.2, 0.8, 0.2, 0.6)), "policies": (0.01, (0.5, 0.5, 0.5, 0.6))}
        for ns, width_rgba in styles.items():
            width, rgba = width_rgba
            lines = view[ns]
            for i, line in enumerate(lines):
                m = Marker(ns=ns, id=i, type=Marker.LINE_STRIP, action=Marker.ADD)
                m.header.frame_id, m.header.stamp = self.frames[0], stamp
                m.scale.x = width
                m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
                m.pose.orientation.w = 1.0
                m.points = [Point(x=float(x), y=float(y), z=0.02) for x, y in line]
                markers.append(m)
        cells = view.get("laser_obstacles")
        if cells is not None and len(cells):
            g = self.planner.library.grid
            m = Marker(ns="laser_obstacles", id=0, type=Marker.CUBE_LIST, action=Marker.ADD)
            m.header.frame_id, m.header.stamp = self.frames[0], stamp
            m.scale.x = m.scale.y = g.resolution
            m.scale.z = 0.05
            m.color = ColorRGBA(r=0.9, g=0.1, b=0.1, a=0.8)
            m.pose.orientation.w = 1.0
            m.points = [Point(x=float(x), y=float(y), z=0.025) for x, y in cells]
            markers.append(m)
        self.pub_markers.publish(MarkerArray(markers=markers))

    def _on_scan(self, msg: LaserScan) -> None:
        if self.planner is None:
            return
        self.stats["scans"] += 1
        k = stamp_ns(msg.header.stamp)
        pose = self._laser_pose(msg.header.frame_id, k)
        if pose is None:
            self.stats["scans_without_pose"] += 1
            return
        t0 = time.perf_counter()
        try:
            report = self.planner.integrate_scan(msg.ranges, msg.angle_min, msg.angle_increment,
                                                 msg.range_min, msg.range_max, pose)
        except ValueError as exc:
            self.get_logger().warn(f"scan refused: {exc}", throttle_duration_sec=5.0)
            return
        if report.change.occupied.size:
            grid = self.planner.laser.grid
            rows, cols = np.divmod(report.change.occupied, grid.shape[1])
            xy = grid.cell_centers(rows, cols)
            self.get_logger().info(
                f"laser: {xy.shape[0]} new obstacle cell(s) in x [{xy[:, 0].min():.2f}, "
                f"{xy[:, 0].max():.2f}], y [{xy[:, 1].min():.2f}, {xy[:, 1].max():.2f}] m; "
                f"laser at ({pose[0]:.2f}, {pose[1]:.2f}, {math.degrees(pose[2]):.1f} deg)",
                throttle_duration_sec=1.0)
        if report.repairs:
            self._run(self.core.on_tree_changed())
            ms = (time.perf_counter() - t0) * 1e3
            self.stats["replans"] += 1
            self.replan_ms = (self.replan_ms + [ms])[-100:]
            self.replan_ms_max = max(self.replan_ms_max, ms)

    def _laser_pose(self, frame: str, k: int):
        """(x, y, yaw) of the laser in the map at the scan: odom <- laser at its stamp
        (or the newest within 0.1 s), then map <- odom (the localizer's newest, which it
        dates ahead of its scan)."""
        from ballbot_localization.tf_buffer import TransformError
        try:
            odom_laser = self.tf.lookup(self.frames[1], frame.lstrip("/"), k,
                                        max_extrapolation_ns=100_000_000)
        except TransformError:
            return None
        T = self.map_from_odom()
        if T is None:
            return None
        t = T * odom_laser
        return float(t.translation[0]), float(t.translation[1]), float(t.yaw)

    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus(name="navigator", hardware_id="ballbot")
        values = dict(self.stats)
        if self.planner is not None:
            lib = self.planner.library
            values.update(instances=lib.size, edges=self.planner.graph.edges,
                          spacing_m=lib.spacing, build_s=f"{self.build_seconds:.3f}",
                          dynamic_cells=int(self.planner.laser.dynamic.sum()),
                          trees_built=self.planner.trees_built)
            if self.planner.coverage_history:
                values["coverage"] = f"{self.planner.coverage_history[-1]['coverage']:.3f}"
        if self.replan_ms:
            values.update(replan_ms_last=f"{self.replan_ms[-1]:.2f}",
                          replan_ms_mean=f"{np.mean(self.replan_ms):.2f}",
                          replan_ms_max=f"{self.replan_ms_max:.2f}")
        if self.core is not None:
            s = self.core.status()
            jump = self.core.max_graceful_jump()
            kinds = [w.kind for w in self.core.switches]
            values.update(state=s.state, detail=s.detail,
                          active=s.active.primitive if s.active else "",
                          graceful_switches=jump["switches"],
                          max_jump_position=f"{jump['position']:.3g}",
                          max_jump_velocity=f"{jump['velocity']:.3g}",
                          max_jump_acceleration=f"{jump['acceleration']:.3g}",
                          domain_exits=kinds.count("domain_exit"), backups=kinds.count("backup"),
                          arrivals=self.core.arrivals, loops=self.core.loops)
        if self.build_error:
            st.level, st.message = DiagnosticStatus.ERROR, f"no policy library: {self.build_error}"
        elif self.core is None:
            st.level, st.message = DiagnosticStatus.WARN, "waiting for the map (or building the library)"
        elif self.core.state == "failed":
            st.level, st.message = DiagnosticStatus.WARN, f"failed: {self.core.last_error}"
        elif self.p["state_source"] == "localization" and self.map_from_odom() is None:
            st.level, st.message = DiagnosticStatus.WARN, "no fresh map -> odom (is the localizer running?)"
        else:
            st.level, st.message = DiagnosticStatus.OK, self.core.state
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = to_stamp(self.get_clock().now().nanoseconds)
        self.pub_diag.publish(arr)


    def destroy_node(self):
        for run_ in [self.action, self.pending[2] if self.pending else None]:
            if run_ is not None:
                self._end_action(run_, False, "the navigator is shutting down")
        self.action_server.destroy()
        return super().destroy_node()


def main(args=None):
    run(NavigatorNode, args, user_errors=(ParameterError,))


if __name__ == "__main__":
    main()
