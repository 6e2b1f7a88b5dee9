"""The robot description: body, legs and sensor mounts (``config/robot.yaml``), ROS-free.

``load_robot(model)`` joins the geometry with the model's ball radius; every package
reads the robot from here (the simulator's legs and sensors, the leg controller's
legs-adjust map, the planner's footprint, the URDF), so no number of the robot is
written twice.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .config import load_yaml
from .legs import LegGeometry
from .params import load_params

__all__ = ["Robot", "load_robot"]


@dataclass(frozen=True)
class Robot:
    body_radius: float          # m, the footprint radius of the cylindrical body
    body_height: float          # m, top of the body above the floor
    legs: LegGeometry
    imu_height: float           # m above the ball centre on the body axis
    laser_height: float         # m above the floor
    laser_forward: float        # m ahead of the body axis
    ball_radius: float          # m (model parameter r)


def _number(tree: dict, path: str) -> float:
    node = tree
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise ValueError(f"ballbot_dynamics/config/robot.yaml: missing '{path}'")
        node = node[key]
    if isinstance(node, bool) or not isinstance(node, (int, float)) or not math.isfinite(node):
        raise ValueError(f"ballbot_dynamics/config/robot.yaml: '{path}' must be a finite "
                         f"number, got {node!r}")
    return float(node)


def load_robot(model: str = "ballbot_3d") -> Robot:
    """The robot description with the ball radius of ``model``'s parameter set."""
    data = load_yaml("ballbot_dynamics", "robot.yaml") or {}
    r = float(load_params(model)["r"])
    azimuths = data.get("legs", {}).get("azimuths")
    if not isinstance(azimuths, list) or len(azimuths) != 3:
        raise ValueError("ballbot_dynamics/config/robot.yaml: 'legs.azimuths' must list 3 angles")
    legs = LegGeometry(tuple(float(a) for a in azimuths), _number(data, "legs.attach_radius"),
                       _number(data, "legs.attach_height"), _number(data, "legs.splay"),
                       _number(data, "legs.max_length"), r)
    robot = Robot(_number(data, "body.radius"), _number(data, "body.height"), legs,
                  _number(data, "imu.height"), _number(data, "laser.height"),
                  _number(data, "laser.forward"), r)
    for name in ("body_radius", "body_height", "imu_height", "laser_height"):
        if getattr(robot, name) <= 0.0:
            raise ValueError(f"ballbot_dynamics/config/robot.yaml: {name} must be > 0")
    return robot
