"""The simulator's typed configuration (ROS-free), built from config/hw_sim.yaml.

``sim_config(overrides)`` reads the ``hw_sim`` defaults through the one loader
(``ballbot_dynamics.config``) and applies overrides given by their parameter names
(``{"control_rate": 500, "imu.gyro_noise": 0.0}``); ``SimConfig.from_params`` builds
the same from the values a ROS node declared. The robot's geometry (legs, sensor
mounts) and actuator limits are not here: they are the robot description's
(``ballbot_dynamics.robot``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from ballbot_dynamics.config import ParameterError, build, node_defaults

from .contacts import ContactConfig
from .laser import LaserConfig
from .sensors import ImuConfig

__all__ = ["SimConfig", "InitialState", "FloorConfig", "DriveConfig", "YawDriveConfig", "LegDriveConfig",
           "ArmJointConfig", "SafetyConfig", "DisturbanceLimits", "EncoderConfig",
           "sim_config", "MODELS"]

PACKAGE = "ballbot_hw_sim"
MODELS = ("ballbot_3d", "ballbot_3d_arms")


@dataclass(frozen=True)
class InitialState:
    """The pose at start-up and after a default reset (map frame)."""
    x: float                    # m, ball centre
    y: float                    # m
    yaw: float                  # rad, heading of the drive unit and the body
    roll: float                 # rad, body
    pitch: float                # rad, body (positive leans toward +x)
    legs_down: bool             # at rest on the legs (else balancing, legs up)


@dataclass(frozen=True)
class DriveConfig:
    body_reaction: bool         # apply the drive's second-order body-row reaction


@dataclass(frozen=True)
class YawDriveConfig:
    viscous: float              # N m s/rad, bearing
    coulomb: float              # N m
    smoothing: float            # rad/s, tanh width of the Coulomb term


@dataclass(frozen=True)
class LegDriveConfig:
    stiffness: float            # N/m, hoof/floor contact spring
    damping: float              # N s/m
    switch_travel: float        # m, a hoof switch closes within this of the floor
    deploy_speed: float         # m/s, extension speed when the watchdog deploys the legs


@dataclass(frozen=True)
class ArmJointConfig:
    limit_stiffness: float      # N m/rad, joint-limit stop
    limit_damping: float        # N m s/rad


@dataclass(frozen=True)
class SafetyConfig:
    watchdog_timeout: float     # s (simulated) without a ball command: motors off, legs down
    command_timeout: float      # s (simulated) without a yaw, leg or arm command: that actuator off
    fall_angle: float           # rad, lean at which the robot has fallen (latched)


@dataclass(frozen=True)
class DisturbanceLimits:
    max_force: float            # N
    max_duration: float         # s
    max_height: float           # m above the ball centre


@dataclass(frozen=True)
class FloorConfig:
    incline: float              # rad, 0..5 deg; 0: the map's (its YAML's incline), else flat
    incline_direction: float    # rad, map frame: the direction in which the floor rises


@dataclass(frozen=True)
class EncoderConfig:
    ball_resolution: float      # rad
    yaw_resolution: float       # rad
    leg_resolution: float       # m
    arm_resolution: float       # rad


@dataclass(frozen=True)
class SimConfig:
    model: str                  # ballbot_3d | ballbot_3d_arms
    map: str                    # map name or YAML path ("" : none)
    seed: int                   # noise seed
    physics_rate: int           # Hz, fixed-step RK4
    control_rate: float         # Hz, sensors and command periods (a whole number)
    friction: bool              # ball friction D_c, D_v
    coulomb_smoothing: float    # rad/s, tanh width of the Coulomb sign
    floor: FloorConfig
    initial: InitialState
    drive: DriveConfig
    yaw: YawDriveConfig
    legs: LegDriveConfig
    arms: ArmJointConfig
    safety: SafetyConfig
    disturbance: DisturbanceLimits
    contacts: ContactConfig
    imu: ImuConfig
    encoders: EncoderConfig
    laser: LaserConfig

    def __post_init__(self):
        self.check()

    def check(self) -> None:
        """ParameterError naming the first inconsistent value."""
        def fail(name, why):
            raise ParameterError(f"hw_sim parameter '{name}': {why}")
        if self.model not in MODELS:
            fail("model", f"must be one of {MODELS}, got {self.model!r}")
        if self.physics_rate <= 0 or 1_000_000_000 % self.physics_rate:
            fail("physics_rate", "must be > 0 and divide 1e9 (integer-nanosecond steps)")
        if (self.control_rate <= 0 or self.control_rate != int(self.control_rate)
                or self.physics_rate % int(self.control_rate)):
            fail("control_rate", "must be a whole number > 0 dividing physics_rate")
        ratio = self.control_rate / self.laser.rate if self.laser.rate > 0 else 0.0
        if self.laser.rate <= 0 or abs(ratio - round(ratio)) > 1e-9:
            fail("laser.rate", "must be > 0 and divide control_rate")
        if self.laser.angle_max <= self.laser.angle_min:
            fail("laser.angle_max", "must exceed laser.angle_min")
        if not 0 < self.safety.fall_angle < math.pi / 2:
            fail("safety.fall_angle", "must be in (0, pi/2)")
        c = self.contacts
        if c.stiffness <= 0 or c.damping < 0 or c.friction < 0 or c.friction_smoothing <= 0 \
                or c.margin < 0:
            fail("contacts", "stiffness and friction_smoothing must be > 0, damping, friction "
                             "and margin >= 0")
        if not 0.0 <= self.floor.incline <= math.radians(5.0) + 1e-12:
            fail("floor.incline", f"must be in [0, 5 deg] (rad), got {self.floor.incline!r}")
        for name in ("orientation_bias", "gyro_bias", "accel_bias"):
            if len(getattr(self.imu, name)) != 3:
                fail(f"imu.{name}", "must have 3 entries")

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> "SimConfig":
        """From flat hw_sim parameter values (dotted names); others are ignored."""
        return build(cls, params, where="hw_sim parameters")

    @property
    def period_s(self) -> float:
        return 1.0 / self.control_rate


def sim_config(overrides: Mapping[str, Any] | None = None) -> SimConfig:
    """config/hw_sim.yaml's ``hw_sim`` defaults with ``overrides`` (parameter names;
    an unknown name is an error)."""
    values = node_defaults(PACKAGE, "hw_sim")
    for key, value in (overrides or {}).items():
        if key not in values:
            raise KeyError(f"unknown hw_sim parameter {key!r}")
        values[key] = value
    return SimConfig.from_params(values)
