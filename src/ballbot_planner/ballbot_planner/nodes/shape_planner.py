"""Node ``shape_planner``: the shape trajectory planning service (thesis 4.2).

Serves ``shape_planner/plan`` (ballbot_msgs/srv/PlanShapeTrajectory): validates the
request (bad ones get success=false and a message naming the field), plans with
``ballbot_planner.shape_planner.ShapePlanner`` (shape map from the ``shape_map``
parameter: ``second_order`` by default, ``thesis`` for 4.33) and returns the planned shape, the
predicted position trajectory with the planned shape as a ReferenceTrajectory, K_qx,
the SSE (m^2 at the sse_period instants), the solve time and a message. With
``publish`` the reference goes out on ``reference_trajectory`` for ``outer_loop``.
Publishes ``diagnostics`` (1 Hz) with the last request's outcome.
"""
from __future__ import annotations

import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from ballbot_dynamics import MODEL_NAMES
from ballbot_common.node_params import declare_from_config
from ballbot_common.node_main import run
from ballbot_common.node import BallbotNode
from ballbot_msgs.msg import ReferenceTrajectory, ShapeTrajectory
from ballbot_msgs.srv import PlanShapeTrajectory

from ..planning_service import PlanningService, ServiceConfig
from .messages import reference_trajectory
from ..shape_planner import SHAPE_MAPS
from ..trajectories import Spline, straight_line

PACKAGE = "ballbot_planner"
ARM_NAMES = ["arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2"]
BODY_INDEX = {"phi_x": 0, "phi_y": 1, "phi": 1}   # planar models lean in the x-z plane: pitch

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
}


def shape_message(plan) -> ShapeTrajectory:
    return ShapeTrajectory(model=plan.model, shape_names=list(plan.shape_names),
                           time=plan.t.tolist(), values=plan.qs.ravel().tolist(),
                           rates=plan.qsd.ravel().tolist(), accels=plan.qsdd.ravel().tolist())


def reference_message(plan, frame_id: str, stamp=None) -> ReferenceTrajectory:
    names = plan.shape_names
    body = [(k, BODY_INDEX[nm]) for k, nm in enumerate(names) if nm in BODY_INDEX]
    arms = [(k, ARM_NAMES.index(nm)) for k, nm in enumerate(names) if nm in ARM_NAMES]
    N, nx = plan.position.shape

    def xy(a):
        out = np.zeros((N, 2))
        out[:, :nx] = a
        return out

    ba, br, bac = np.zeros((N, 2)), np.zeros((N, 2)), np.zeros((N, 2))
    aa, ar = np.zeros((N, 4)), np.zeros((N, 4))
    for k, j in body:
        ba[:, j], br[:, j], bac[:, j] = plan.qs[:, k], plan.qsd[:, k], plan.qsdd[:, k]
    for k, j in arms:
        aa[:, j], ar[:, j] = plan.qs[:, k], plan.qsd[:, k]
    msg = reference_trajectory(frame_id, plan.t, xy(plan.position), xy(plan.velocity),
                               xy(plan.acceleration), ba, br, bac,
                               aa if arms else None, ar if arms else None)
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

    def publish_diagnostics(self):
        text, level = self._last
        status = DiagnosticStatus(level=level, name="shape_planner", message=text[:200],
                                  hardware_id="ballbot")
        status.values = [KeyValue(key="requests", value=str(self.requests))]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)


def main(args=None):
    run(ShapePlannerNode, args)


if __name__ == "__main__":
    main()
