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
    body_bottom: float          # m above the ball centre: the body shell's lower edge
    legs: LegGeometry
    imu_height: float           # m above the ball centre on the body axis
    laser_height: float         # m above the floor
    laser_forward: float        # m ahead of the body axis
    ball_radius: float          # m (model parameter r)
    drive_max_current: float    # A per roller motor
    yaw_max_torque: float       # N m
    leg_max_speed: float        # m/s per screw
    leg_stall_force: float      # N, an extending screw stalls at this hoof force
    arm_lower: tuple            # rad, arm_left_1, arm_left_2, arm_right_1, arm_right_2
    arm_upper: tuple            # rad
    arm_max_torque: float       # N m per joint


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
    limits = [_numbers(data, f"arms.{side}", 4) for side in ("lower", "upper")]
    robot = Robot(_number(data, "body.radius"), _number(data, "body.height"),
                  _number(data, "body.bottom"), legs,
                  _number(data, "imu.height"), _number(data, "laser.height"),
                  _number(data, "laser.forward"), r, _number(data, "drive.max_current"),
                  _number(data, "yaw.max_torque"), _number(data, "legs.max_speed"),
                  _number(data, "legs.stall_force"), *limits, _number(data, "arms.max_torque"))
    if not 0.0 <= robot.body_bottom < robot.body_height - r:
        raise ValueError("ballbot_dynamics/config/robot.yaml: body.bottom must lie between the "
                         "ball centre and the body top")
    for name in ("body_radius", "body_height", "imu_height", "laser_height", "drive_max_current",
                 "yaw_max_torque", "leg_max_speed", "leg_stall_force", "arm_max_torque"):
        if getattr(robot, name) <= 0.0:
            raise ValueError(f"ballbot_dynamics/config/robot.yaml: {name} must be > 0")
    if any(lo >= hi for lo, hi in zip(*limits)):
        raise ValueError("ballbot_dynamics/config/robot.yaml: arms.lower must be below arms.upper")
    return robot


def _numbers(tree: dict, path: str, n: int) -> tuple:
    node = tree
    for key in path.split("."):
        node = node.get(key) if isinstance(node, dict) else None
    if not isinstance(node, list) or len(node) != n:
        raise ValueError(f"ballbot_dynamics/config/robot.yaml: '{path}' must list {n} numbers")
    return tuple(_number({"v": v}, "v") for v in node)
