"""Node ``shape_planner``: the shape trajectory planning service (thesis 4.2).

Serves ``shape_planner/plan`` (ballbot_msgs/srv/PlanShapeTrajectory): validates the
request (bad ones get success=false and a message naming the field), plans with
``ballbot_planner.shape_planner.ShapePlanner`` (shape map from the ``shape_map``
parameter: ``second_order`` by default, ``thesis`` for 4.33) and returns the planned shape, the
predicted position trajectory with the planned shape as a ReferenceTrajectory, K_qx,
the SSE (m^2 at the sse_period instants), the solve time and a message. With
``publish`` the reference goes out on ``reference_trajectory`` for ``outer_loop``.
Publishes ``diagnostics`` (1 Hz) with the last request's outcome.

Learn and repeat (thesis 3.6.4, ``learn_repeat.LearnRepeat``): while ``mode`` is
``learn`` the node follows ``ballbot_state`` and records the ball path, published on
``learned_path`` (nav_msgs/Path, frame odom, transient-local; at most twice a second
while learning and once when learning ends); the first state in ``repeat`` has the
path planned through the shape planner from where the robot is, published on
``reference_trajectory`` (stamp zero: tracked from receipt). ``learned_path/save`` and
``learned_path/load`` (ballbot_msgs/srv/PathFile) write the path to a YAML file and
read it back (then published). ``ballbot_state`` is subscribed only in learn and
repeat.
"""
from __future__ import annotations

import math
import threading

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from std_msgs.msg import String

from ballbot_dynamics import MODEL_NAMES
from ballbot_common.node_params import declare_from_config
from ballbot_common.node_main import run
from ballbot_common.node import BallbotNode
from ballbot_common import qos
from ballbot_msgs.msg import BallbotState, ReferenceTrajectory, ShapeTrajectory
from ballbot_msgs.srv import PathFile, PlanShapeTrajectory

from ..learn_repeat import LearnedPath, LearnRepeat, PathFileError
from ..planning_service import PlanningService, ServiceConfig
from ..reference import ReferenceArrays
from ..shape_planner import SHAPE_MAPS
from ..trajectories import Spline, straight_line
from .messages import reference_trajectory

PACKAGE = "ballbot_planner"

DESCRIPTIONS = {
    "default_sample_period": "s, planning grid when a request's sample_period is 0",
    "min_sample_period": "s, smallest accepted request sample_period",
    "max_samples": "maximum samples per plan (duration / sample_period + 1)",
    "sse_period": "s, spacing of the instants at which the position SSE is evaluated",
    "sse_tolerance": "m^2, SSE at which the optimisation stops (Table 4.1: 1e-3)",
    "function_tolerance": "LM convergence: stop when a step lowers the SSE by less than this times (1 + SSE)",
    "max_iterations": "Levenberg-Marquardt iteration limit",
    "acceleration_bound_body": "m/s^2, peak desired ball acceleration the body may produce (4.2.6)",
    "acceleration_bound_arm": "m/s^2, peak desired ball acceleration each arm may produce (4.2.6)",
    "switch_acceleration_tolerance": "m/s^2, largest desired acceleration at an instantaneous weight switch",
    "weight_blend_time": "s, duration of the smooth blend between per-phase weight matrices (0: switch)",
    "shape_map": "second_order: q_s = W (K a + K2 a'') (default, SSE <= 1e-3 m^2 on all models); "
                 "thesis: q_s = W K a (4.33)",
    "integration_intervals": "minimum number of intervals of the 4th-order integration of the "
                             "predicted motion",
    "default_frame": "frame of the published reference trajectory when the request has none",
    "preload_models": "ballbot_dynamics models whose planners are built (and run once) at start-up",
    "learn.record_spacing": "m, learn mode: the learned path takes a point each time the ball has moved this far",
    "repeat.model": "ballbot_dynamics model the repeat of the learned path is planned for",
    "repeat.speed": "m/s, cruise speed of the repeat",
    "repeat.accel": "m/s^2, peak acceleration of the repeat's smooth trapezoidal timing",
    "repeat.waypoint_spacing": "m between the waypoints of the repeat's splines",
    "repeat.corner_angle": "rad, a turn of the learned path sharper than this is a corner where the repeat stops",
    "repeat.simplify_tolerance": "m, tolerance of the path simplification that finds the corners",
    "repeat.min_leg": "m, legs between corners shorter than this are dropped",
    "repeat.start_tolerance": "m, farther than this from the path's start the repeat first goes back along the path",
}


def _positive(v):
    return v > 0 or "must be > 0"


def _non_negative(v):
    return v >= 0 or "must be >= 0"


VALIDATORS = {
    "default_sample_period": _positive, "min_sample_period": _positive, "max_samples": _positive,
    "sse_period": _positive, "sse_tolerance": _non_negative, "function_tolerance": _non_negative,
    "max_iterations": _non_negative, "acceleration_bound_body": _positive,
    "acceleration_bound_arm": _positive, "switch_acceleration_tolerance": _non_negative,
    "weight_blend_time": _non_negative, "integration_intervals": _positive,
    "shape_map": lambda v: v in SHAPE_MAPS or f"must be one of {list(SHAPE_MAPS)}",
    "preload_models": lambda v: all(m in MODEL_NAMES for m in v) or f"models must be in {list(MODEL_NAMES)}",
    "learn.record_spacing": _positive, "repeat.speed": _positive, "repeat.accel": _positive,
    "repeat.waypoint_spacing": _positive, "repeat.simplify_tolerance": _positive,
    "repeat.min_leg": _non_negative, "repeat.start_tolerance": _non_negative,
    "repeat.corner_angle": lambda v: 0 < v < math.pi or "must be in (0, pi)",
    "repeat.model": lambda v: v in MODEL_NAMES or f"must be one of {list(MODEL_NAMES)}",
}

#: s between learned_path publications while learning
PATH_PERIOD = 0.5


def shape_message(plan) -> ShapeTrajectory:
    return ShapeTrajectory(model=plan.model, shape_names=list(plan.shape_names),
                           time=plan.t.tolist(), values=plan.qs.ravel().tolist(),
                           rates=plan.qsd.ravel().tolist(), accels=plan.qsdd.ravel().tolist())


def _time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def reference_message(plan, frame_id: str, stamp=None) -> ReferenceTrajectory:
    """A ``ShapePlan`` (or ``ReferenceArrays``) as a ReferenceTrajectory."""
    ref = plan if isinstance(plan, ReferenceArrays) else ReferenceArrays.from_plan(plan)
    msg = reference_trajectory(frame_id, ref.t, ref.position, ref.velocity, ref.acceleration,
                               ref.body_angles, ref.body_rates, ref.body_accels,
                               ref.arm_angles if ref.has_arms else None,
                               ref.arm_rates if ref.has_arms else None)
    if stamp is not None:
        msg.header.stamp = stamp
    return msg


class ShapePlannerNode(BallbotNode):
    def __init__(self, **kwargs):
        super().__init__("shape_planner", **kwargs)
        values = declare_from_config(self, PACKAGE, DESCRIPTIONS, VALIDATORS)
        self.default_frame = values["default_frame"]
        config = ServiceConfig.from_values(values)
        self.service = PlanningService(config)
        for name in values["preload_models"]:
            self._preload(name, config.default_sample_period)
        self._lock = threading.Lock()
        self._last = ("no request yet", DiagnosticStatus.OK)
        self.requests = 0
        self.reference_pub = self.create_publisher(ReferenceTrajectory, "reference_trajectory", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.srv = self.create_service(PlanShapeTrajectory, "shape_planner/plan", self.on_plan)
        self._setup_learn_repeat(values, config)
        self.create_timer(1.0, self.publish_diagnostics)
        self.get_logger().info(f"shape_planner ready (preloaded {values['preload_models']})")

    def _preload(self, model: str, sample_period: float) -> None:
        """Build the model's planner (loads its compiled Gamma from the disk cache) and run
        one plan, so the first request pays no first-use costs."""
        planner = self.service.planner(model, sample_period)
        planner.plan(straight_line(1.0, 10.0, direction=(1.0,) if planner.nx == 1 else (1.0, 0.0)))
        # spline requests: scipy.interpolate takes about 0.6 s to import; here, not on the
        # first such request
        Spline([0.0, 5.0, 10.0], np.zeros((3, planner.nx)))

    def on_plan(self, request, response):
        with self._lock:
            self.requests += 1
            plan, error = self.service.handle(request)
            if plan is None:
                response.success = False
                response.message = error
                self._last = (error, DiagnosticStatus.WARN)
                self.get_logger().warning(f"plan request rejected: {error}")
                return response
            frame = request.frame_id or self.default_frame
            response.success = True
            response.message = plan.message
            response.shape = shape_message(plan)
            response.reference = reference_message(plan, frame)
            response.k_matrix = plan.K.ravel().tolist()
            response.sse = float(plan.sse)
            response.solve_time = float(plan.solve_time)
            if request.publish:
                self.reference_pub.publish(response.reference)
            self._last = (f"{plan.model}: {plan.message}", DiagnosticStatus.OK)
            return response

    # -- learn and repeat ---------------------------------------------------------------
    def _setup_learn_repeat(self, values, config):
        planner = self.service.planner(values["repeat.model"], config.default_sample_period)
        self.learn_repeat = LearnRepeat.from_values(values, planner)
        self.state_sub = None
        # the state subscription comes and goes with the mode: a multi-threaded executor
        # can still hold a message of it when it goes, and must not block the services
        # (their group) behind that one
        self.state_group = MutuallyExclusiveCallbackGroup()
        self.path_t0: int | None = None        # ns, stamp of the path's first point
        self.path_published = -math.inf        # s, simulated
        self.path_pub = self.create_publisher(Path, "learned_path", qos.LATCHED)
        self.create_subscription(String, "mode", self._on_mode, qos.LATCHED)
        self.create_service(PathFile, "learned_path/save", self._on_save)
        self.create_service(PathFile, "learned_path/load", self._on_load)

    def _on_mode(self, msg: String):
        """Follow ballbot_state only while it matters (learn, repeat)."""
        wanted = msg.data in ("learn", "repeat")
        if wanted and self.state_sub is None:
            self.state_sub = self.create_subscription(BallbotState, "ballbot_state",
                                                      self._on_state, qos.CONTROL,
                                                      callback_group=self.state_group)
        elif not wanted and self.state_sub is not None:
            self.destroy_subscription(self.state_sub)
            self.state_sub = None
            if self.learn_repeat.recorder.learning:
                self.learn_repeat.recorder.learning = False
                self._publish_path()              # the path as learned

    def _on_state(self, st: BallbotState):
        t = st.header.stamp.sec + st.header.stamp.nanosec * 1e-9
        recorder = self.learn_repeat.recorder
        was_learning = recorder.learning
        with self._lock:
            plan = self.learn_repeat.observe(t, st.x, st.y, st.mode)
        if recorder.learning and not was_learning:
            self.path_t0 = st.header.stamp.sec * 1_000_000_000 + st.header.stamp.nanosec
            self.get_logger().info("learn: recording the ball path (learned_path)")
        if recorder.learning and t - self.path_published >= PATH_PERIOD:
            self._publish_path()
            self.path_published = t
        elif was_learning and not recorder.learning:
            self._publish_path()
        if plan is not None:
            self.reference_pub.publish(reference_message(plan.reference, recorder.path.frame))
            self._last = (plan.message, DiagnosticStatus.OK)
            self.get_logger().info(plan.message)
        elif st.mode == "repeat" and self.learn_repeat.error and plan is None \
                and self._last[0] != f"repeat refused: {self.learn_repeat.error}":
            self._last = (f"repeat refused: {self.learn_repeat.error}", DiagnosticStatus.WARN)
            self.get_logger().warning(self._last[0])

    def _publish_path(self):
        path = self.learn_repeat.recorder.path
        msg = Path()
        msg.header.frame_id = path.frame if path is not None else "odom"
        t0 = self.path_t0 or 0
        msg.header.stamp = _time(t0)
        for t, (x, y) in zip(path.t, path.xy) if path is not None else ():
            pose = PoseStamped()
            pose.header.frame_id = msg.header.frame_id
            pose.header.stamp = _time(t0 + int(round(t * 1e9)))
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            pose.pose.orientation.w = 1.0
            msg.poses.append(pose)
        self.path_pub.publish(msg)

    def _on_save(self, request, response):
        path = self.learn_repeat.recorder.path
        try:
            if path is None or len(path) < 2:
                raise PathFileError("no learned path to save (set_mode learn and push the robot first)")
            path.save(request.path)
            response.success, response.message = True, (
                f"saved {len(path)} points ({path.length:.2f} m, frame {path.frame}) to {request.path}")
        except PathFileError as exc:
            response.success, response.message = False, str(exc)
        if response.success:
            self.get_logger().info(response.message)
        else:
            self.get_logger().warning(response.message)
        return response

    def _on_load(self, request, response):
        try:
            path = LearnedPath.load(request.path)
        except PathFileError as exc:
            response.success, response.message = False, str(exc)
            self.get_logger().warning(response.message)
            return response
        self.learn_repeat.recorder.set_path(path)
        self.path_t0 = None
        self._publish_path()
        response.success, response.message = True, (
            f"loaded {len(path)} points ({path.length:.2f} m, frame {path.frame}) from {request.path}")
        self.get_logger().info(response.message)
        return response

    def publish_diagnostics(self):
        text, level = self._last
        status = DiagnosticStatus(level=level, name="shape_planner", message=text[:200],
                                  hardware_id="ballbot")
        path = self.learn_repeat.recorder.path
        status.values = [KeyValue(key="requests", value=str(self.requests)),
                         KeyValue(key="learned_path_points", value=str(len(path) if path else 0)),
                         KeyValue(key="learning", value=str(self.learn_repeat.recorder.learning))]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)


def main(args=None):
    run(ShapePlannerNode, args)


if __name__ == "__main__":
    main()
