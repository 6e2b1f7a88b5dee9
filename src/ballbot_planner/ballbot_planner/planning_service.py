"""Request handling of the ``shape_planner/plan`` service, ROS-free (duck-typed request).

``PlanningService.handle(request)`` validates a PlanShapeTrajectory request (any object
with its field names), plans, and returns ``(plan, error)``: a ``ShapePlan`` and None, or
None and a message naming the offending field. The node only converts to messages.
``ServiceConfig`` holds the parameters of config/shape_planner.yaml (the node passes its
declared values; the default is the file itself). Planners are cached per (model,
sample period); every request takes the planner's cold path, so a duration nobody
prepared costs no compilation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ballbot_dynamics import MODEL_NAMES, load_model

from . import weights as wlib
from .shape_planner import (AccelerationBounds, ArmConstraint, PlanningError, ShapePlanner,
                            planner_config)
from .trajectories import AccelerationBoundError, Nonic, Spline, TrajectoryError

__all__ = ["PlanningService", "ServiceConfig", "RequestError"]


class RequestError(ValueError):
    pass


@dataclass
class ServiceConfig:
    """The service's parameters; names, units and meaning as in config/shape_planner.yaml."""

    default_sample_period: float
    min_sample_period: float
    max_samples: int
    sse_period: float
    sse_tolerance: float
    function_tolerance: float
    max_iterations: int
    acceleration_bound_body: float
    acceleration_bound_arm: float
    switch_acceleration_tolerance: float
    weight_blend_time: float
    shape_map: str
    integration_intervals: int

    @classmethod
    def from_values(cls, values: dict | None = None) -> "ServiceConfig":
        """From a parameter dict (e.g. the node's declared values; extra keys ignored),
        by default the YAML's."""
        values = planner_config() if values is None else values
        return cls(**{f.name: values[f.name] for f in fields(cls)})


def _floats(values, field: str) -> np.ndarray:
    a = np.asarray(list(values), dtype=float)
    if not np.all(np.isfinite(a)):
        raise RequestError(f"{field} must be finite")
    return a


class PlanningService:
    def __init__(self, config: ServiceConfig | None = None):
        self.config = ServiceConfig.from_values() if config is None else config
        self._planners: dict[tuple, ShapePlanner] = {}

    def planner(self, model_name: str, sample_period: float) -> ShapePlanner:
        key = (model_name, round(sample_period, 9))
        p = self._planners.get(key)
        if p is None:
            c = self.config
            p = self._planners[key] = ShapePlanner(
                load_model(model_name), sample_period=sample_period, sse_period=c.sse_period,
                tolerance=c.sse_tolerance, max_iterations=c.max_iterations,
                function_tolerance=c.function_tolerance,
                bounds=AccelerationBounds(c.acceleration_bound_body, c.acceleration_bound_arm,
                                          c.switch_acceleration_tolerance),
                shape_map=c.shape_map, integration_intervals=c.integration_intervals)
        return p

    def desired(self, req, nx: int):
        kind = (req.trajectory_type or "").strip().lower()
        if kind not in ("nonic", "spline"):
            raise RequestError(f"trajectory_type must be 'nonic' or 'spline', got {req.trajectory_type!r}")
        times = _floats(req.waypoint_times, "waypoint_times")
        pts = _floats(req.waypoints, "waypoints")
        if times.size < 2:
            raise RequestError(f"waypoint_times needs at least 2 entries, got {times.size}")
        if pts.size != 2 * times.size:
            raise RequestError(f"waypoints must have 2 x len(waypoint_times) = {2 * times.size} "
                               f"entries (row-major [x, y] per waypoint), got {pts.size}")
        if abs(times[0]) > 1e-12:
            raise RequestError(f"waypoint_times must start at 0, got {times[0]}")
        if np.any(np.diff(times) <= 0):
            raise RequestError("waypoint_times must be strictly increasing")
        P = pts.reshape(-1, 2)[:, :nx]
        if kind == "nonic":
            if times.size != 2:
                raise RequestError(f"a nonic goes from one start to one goal: waypoint_times "
                                   f"must have 2 entries, got {times.size}")
            return Nonic(float(times[1]), P[0], P[1])
        return Spline(times, P)

    def weights(self, req, planner: ShapePlanner, duration: float):
        model, ns = planner.model, planner.ns
        switches = _floats(req.weight_switch_times, "weight_switch_times")
        rows = _floats(req.phase_weights, "phase_weights")
        diag = _floats(req.weights, "weights")
        if switches.size or rows.size:
            if rows.size % ns or rows.size == 0:
                raise RequestError(f"phase_weights must have phases x {ns} entries (shape "
                                   f"variables {planner.shape_names}), got {rows.size}")
            phases = rows.size // ns
            if switches.size == phases and phases and abs(switches[0]) < 1e-12:
                switches = switches[1:]
            if switches.size != phases - 1:
                raise RequestError(f"{phases} phase weight rows need {phases - 1} "
                                   f"weight_switch_times, got {switches.size}")
            try:
                Ws = [wlib.from_diagonal(model, r) for r in rows.reshape(phases, ns)]
                return wlib.PhaseSchedule(Ws, list(switches), self.config.weight_blend_time
                                          ).validate(model, duration)
            except wlib.WeightError as exc:
                raise RequestError(f"phase_weights: {exc}") from None
        if diag.size == 0:
            return None
        try:
            return wlib.PhaseSchedule.constant(wlib.from_diagonal(model, diag))
        except wlib.WeightError as exc:
            raise RequestError(f"weights: {exc}") from None

    @staticmethod
    def arm_constraint(req):
        c = req.arm_constraint
        names = list(c.shape_names)
        if not names:
            return None
        t = _floats(c.time, "arm_constraint.time")
        vals = _floats(c.values, "arm_constraint.values")
        rates = _floats(c.rates, "arm_constraint.rates")
        accels = _floats(c.accels, "arm_constraint.accels")
        return ArmConstraint(names, t, vals, rates if rates.size else None,
                             accels if accels.size else None)

    def handle(self, req):
        """(ShapePlan, None) or (None, message)."""
        try:
            name = (req.model or "").strip()
            if name not in MODEL_NAMES:
                raise RequestError(f"model must be one of {list(MODEL_NAMES)}, got {req.model!r}")
            c = self.config
            dt = float(req.sample_period)
            if not math.isfinite(dt) or dt < 0:
                raise RequestError(f"sample_period must be finite and >= 0, got {req.sample_period}")
            dt = dt or c.default_sample_period
            if dt < c.min_sample_period or dt > c.sse_period:
                raise RequestError(f"sample_period must lie in [{c.min_sample_period:g}, "
                                   f"{c.sse_period:g}] s, got {dt:g}")
            times = _floats(req.waypoint_times, "waypoint_times")
            if times.size and times[-1] / dt + 1 > c.max_samples:
                raise RequestError(f"waypoint_times: {times[-1]:g} s at sample_period {dt:g} s "
                                   f"exceeds max_samples = {c.max_samples}")
            planner = self.planner(name, dt)
            desired = self.desired(req, planner.nx)
            W = self.weights(req, planner, desired.duration)
            plan = planner.plan(desired, weights=W, arm_constraint=self.arm_constraint(req),
                                optimize=bool(req.optimize))
            if not np.all(np.isfinite(plan.qs)) or not np.all(np.isfinite(plan.position)):
                raise RequestError("the plan is not finite (desired motion outside the planner's range)")
            return plan, None
        except AccelerationBoundError as exc:
            return None, f"waypoints: {exc}"
        except (RequestError, PlanningError, TrajectoryError, wlib.WeightError) as exc:
            return None, str(exc)
