"""The simulated ballbot hardware, ROS-free: the Simulator class.

It integrates the ``ballbot_dynamics`` model (``ballbot_3d`` or ``ballbot_3d_arms``)
with the plant of ``plant.py`` at ``physics_rate``, holds the commands of one control
period, validates them, and produces the sensors of every control tick. Simulated time
is an integer physics tick count; stamps are ``control tick x control period`` in ns.

Frames: the model's coordinates are in the drive-unit frame, whose heading is fixed at
the reset yaw ``yaw0`` (the drive unit does not yaw). The map-frame ball centre is
``(x0, y0) + Rz(yaw0) c(q)``; the body's heading is ``yaw0 + psi``. The floor may be
inclined (``floor.incline``, or the map's ``incline``; ``floor.py``): the map and the
drive-unit frame then lie in the floor's plane, gravity has a component along it, and
the body lean the IMU, the ground truth and ``reset`` speak of is the lean from the
vertical (the model's angles are from the floor's normal).

Commands (validated; refused ones are never integrated, see ``CommandResult``):
* ball motor currents (4, A) [x_pos, x_neg, y_pos, y_neg], saturated at the drive's
  ``max_current`` (the actuator limits are the robot description's, ``load_robot``),
  mapped by ``ballbot_dynamics.drive``: pair torques tau = K_t (i_a + i_b) / 2, generalized
  forces [J, J_phi]^T tau (``drive_jacobian_full``; the J_phi body-row part only with
  ``drive.body_reaction``);
* yaw torque (N m), saturated at the yaw motor's ``max_torque``;
* leg speeds (3, m/s), saturated at the screws' ``max_speed``;
* arm torques (by joint name, N m), saturated at the joints' ``max_torque``.

Safety: the watchdog fires when no valid ball command arrived for ``watchdog_timeout``
(simulated): all motors off, the legs deploy (extend at ``deploy_speed`` until their
hoof switch closes); a new valid ball command clears it. A fall (body lean beyond
``fall_angle``) is latched until reset: motors off and the robot frozen where it fell
(the simple lying-on-the-floor model). ``status`` is ``ok``, ``watchdog`` or ``fallen``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

from ballbot_dynamics import drive, load_model
from ballbot_dynamics import legs as legs_mod
from ballbot_dynamics.fastcall import FastFunction
from ballbot_dynamics.kinematics import body_angular_velocity, body_rotation
from ballbot_dynamics.robot import Robot, load_robot

from .contacts import SLOT_SIZE, SLOTS, ContactFinder, ContactPlane, slots_array
from .floor import Floor
from .laser import Laser
from .maps import OccupancyMap, load_map
from .obstacles import Obstacle, ObstacleSet
from .plant import Plant, PlantConfig, rz_sym
from .sensors import ImuModel, ImuReading, quantize_each, rot_z
from .sim_config import MODELS, SimConfig, sim_config

__all__ = ["Simulator", "CommandResult", "Measurement", "ARM_JOINTS", "MODELS",
           "STATUS_OK", "STATUS_WATCHDOG", "STATUS_FALLEN"]

ARM_JOINTS = ("arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2")
STATUS_OK, STATUS_WATCHDOG, STATUS_FALLEN = "ok", "watchdog", "fallen"


@dataclass
class CommandResult:
    """Outcome of a command: ``accepted`` False means refused (not integrated)."""
    accepted: bool
    saturated: bool = False
    message: str = ""


@dataclass
class Measurement:
    """Everything the sensors give at one control tick (plus the ground truth)."""
    tick: int                          # control tick k
    stamp_ns: int
    imu: ImuReading
    joint_names: list[str]
    joint_position: np.ndarray
    joint_velocity: np.ndarray
    joint_effort: np.ndarray
    hoof_contact: np.ndarray           # bool (3,)
    scan: np.ndarray | None            # ranges, on laser ticks only
    truth: dict = field(default_factory=dict)


def _finite(values) -> bool:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        return False
    return bool(np.all(np.isfinite(arr)))


class Simulator:
    """Fixed-step simulation of the ballbot hardware (see module docstring).

    ``config``: a ``SimConfig`` (default: config/hw_sim.yaml's); ``grid``: the map the
    laser sees (default: the configured map, unless ``load_grid`` is False: no walls).
    """

    def __init__(self, config: SimConfig | None = None, grid: OccupancyMap | None = None,
                 load_grid: bool = True):
        cfg = sim_config() if config is None else config
        if not isinstance(cfg, SimConfig):
            raise TypeError(f"Simulator takes a SimConfig (sim_config(...)), got {type(cfg).__name__}")
        self.config = cfg
        self.physics_rate, self.control_rate = cfg.physics_rate, int(cfg.control_rate)
        self.dt = 1.0 / cfg.physics_rate
        self.dt_ns = 1_000_000_000 // cfg.physics_rate
        self.substeps = cfg.physics_rate // self.control_rate
        self.control_period_ns = self.dt_ns * self.substeps
        self.laser_every = int(round(self.control_rate / cfg.laser.rate))

        self.model = load_model(cfg.model, {"coulomb_smoothing": cfg.coulomb_smoothing})
        self.params = self.model.params
        self.robot: Robot = load_robot(cfg.model)
        self.has_arms = cfg.model == "ballbot_3d_arms"
        self.leg_geometry = self.robot.legs
        if grid is None and load_grid and cfg.map:
            grid = load_map(cfg.map)
        self.grid = grid
        self.floor = self._floor(cfg, grid)
        plant_cfg = PlantConfig(
            friction=cfg.friction, yaw_viscous=cfg.yaw.viscous, yaw_coulomb=cfg.yaw.coulomb,
            yaw_smoothing=cfg.yaw.smoothing, leg_stiffness=cfg.legs.stiffness,
            leg_damping=cfg.legs.damping, leg_stall_force=self.robot.leg_stall_force,
            arm_lower=self.robot.arm_lower, arm_upper=self.robot.arm_upper,
            arm_limit_stiffness=cfg.arms.limit_stiffness,
            arm_limit_damping=cfg.arms.limit_damping,
            contact_stiffness=cfg.contacts.stiffness, contact_damping=cfg.contacts.damping,
            contact_friction=cfg.contacts.friction,
            contact_smoothing=cfg.contacts.friction_smoothing,
            body_radius=self.robot.body_radius)
        self._plant_config = plant_cfg
        self.plant = Plant(self.model, self.leg_geometry, plant_cfg, self.dt)
        self._contact_plant: Plant | None = None       # built the first time an obstacle is near
        r = float(self.model.params["r"])
        self.contact_finder = ContactFinder(
            grid, r, self.robot.body_radius, self.robot.body_bottom,
            self.robot.body_height - r, cfg.contacts.margin) if cfg.contacts.enabled else None
        self._build_sensor_function()

        self.imu = ImuModel(cfg.imu)
        self.laser = Laser(cfg.laser, grid)
        self.obstacles = ObstacleSet()
        self.joint_names = ["ball_x", "ball_y", "yaw", "leg_1", "leg_2", "leg_3"]
        if self.has_arms:
            self.joint_names += list(ARM_JOINTS)
            self.arm_q_idx = [self.model.q_names.index(nm) for nm in ARM_JOINTS]
            self.arm_u_idx = [int(np.nonzero(self.model.B[i])[0][0]) for i in self.arm_q_idx]
        self.theta_u_idx = [int(np.nonzero(self.model.B[i])[0][0]) for i in self.plant.i_theta]

        enc = cfg.encoders
        self._resolutions = np.array([enc.ball_resolution] * 2 + [enc.yaw_resolution]
                                     + [enc.leg_resolution] * 3
                                     + ([enc.arm_resolution] * 4 if self.has_arms else []))
        self._watchdog_ticks = int(round(cfg.safety.watchdog_timeout * cfg.physics_rate))
        self._command_ticks = int(round(cfg.safety.command_timeout * cfg.physics_rate))
        self._cos_fall = math.cos(cfg.safety.fall_angle)
        self._zero4 = np.zeros(4)
        self._zero3 = np.zeros(3)
        self._drive_currents = None
        self._drive_forces = None
        p = self.params
        self._weight = (p["m_b"] + p["m_w"] + (2 * p["m_a"] if self.has_arms else 0.0)) * p["g"]
        self._liftoff = False
        self.tick = 0                  # physics ticks since start (never reset)
        self.seed(cfg.seed)
        init = cfg.initial
        result = self.reset(init.x, init.y, init.yaw, init.roll, init.pitch, init.legs_down)
        if not result.accepted:
            raise ValueError(f"hw_sim initial state: {result.message}")

    # -- construction helpers -----------------------------------------------------------
    def _floor(self, cfg: SimConfig, grid: OccupancyMap | None) -> Floor:
        """``floor.incline`` when set, else the map's incline (flat without)."""
        g = float(self.model.params["g"])
        if cfg.floor.incline > 0.0 or grid is None:
            return Floor(cfg.floor.incline, cfg.floor.incline_direction, g)
        return Floor(grid.incline, grid.incline_direction, g)

    def _build_sensor_function(self) -> None:
        """CasADi kinematics of the sensors from the model's conventions (kinematics.py)."""
        model, n = self.model, self.model.n
        q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
        psi, psid, psidd = ca.SX.sym("psi"), ca.SX.sym("psid"), ca.SX.sym("psidd")
        gravity = ca.SX.sym("gravity", 3)            # m/s^2, drive-unit frame
        Q, QD, QDD = ca.vertcat(q, psi), ca.vertcat(qd, psid), ca.vertcat(qdd, psidd)
        R = body_rotation(q[self.plant.i_phi_x], q[self.plant.i_phi_y])
        Rb = ca.mtimes(R, rz_sym(psi))
        center = ca.vertcat(model.f_position(q), 0)
        imu = center + ca.mtimes(Rb, ca.DM([0, 0, self.robot.imu_height]))
        J = ca.jacobian(imu, Q)
        v = ca.mtimes(J, QD)
        a = ca.jtimes(v, Q, QD) + ca.mtimes(J, QDD)
        f_body = ca.mtimes(Rb.T, a - gravity)
        w_body = body_angular_velocity(Rb, Q, QD)
        r = float(self.params["r"])
        laser = center + ca.mtimes(Rb, ca.DM([self.robot.laser_forward, 0,
                                              self.robot.laser_height - r]))
        vc = ca.jtimes(center, q, qd)
        self._sensor_f = ca.Function(
            "hw_sim_sensors", [q, qd, qdd, psi, psid, psidd, gravity],
            [ca.densify(ca.reshape(Rb, 9, 1)), ca.densify(w_body), ca.densify(f_body),
             ca.densify(laser), ca.densify(center), ca.densify(vc)])
        self._sensors = FastFunction(self._sensor_f)

    def seed(self, seed: int) -> None:
        """Reseed every noise source (IMU and laser use separate streams)."""
        ss = np.random.SeedSequence(int(seed))
        imu_seed, laser_seed = ss.spawn(2)
        if hasattr(self, "imu"):
            self.imu.rng = np.random.default_rng(imu_seed)
            self.laser.rng = np.random.default_rng(laser_seed)
        self._seed_sequences = (imu_seed, laser_seed)

    # -- state ------------------------------------------------------------------------
    def reset(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, roll: float = 0.0,
              pitch: float = 0.0, legs_down: bool = True, vx: float = 0.0,
              vy: float = 0.0) -> CommandResult:
        """Put the robot at (x, y, yaw) in the map, body lean (roll, pitch) from the
        vertical, the ball rolling at (vx, vy) m/s (map frame; only while balancing, legs
        up) with the body not rotating; refused (nothing changes) with the reason when
        impossible."""
        values = dict(x=x, y=y, yaw=yaw, roll=roll, pitch=pitch, vx=vx, vy=vy)
        for key, value in values.items():
            if not _finite([value]):
                return CommandResult(False, message=f"reset: {key} must be finite, got {value!r}")
        if legs_down and (vx or vy):
            return CommandResult(False, message="reset: a rolling start needs legs_down false")
        fall = self.config.safety.fall_angle
        if math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch)))) >= fall:
            return CommandResult(False, message=f"reset: lean beyond the fall angle {fall:.3f} rad")
        phi_x, phi_y = self.floor.lean_from_normal(roll, pitch, yaw)   # the model's angles
        if self.contact_finder is not None:
            inside = [p for p in self._planes_at((x, y), phi_x, phi_y, yaw) if p.gap < 0.0]
            if inside:
                return CommandResult(False, message=f"reset: the robot's {inside[0].part} would "
                                                    f"overlap {inside[0].obstacle} at ({x:g}, {y:g}) "
                                                    f"by {-inside[0].gap:.3f} m")
        lengths = np.zeros(3)
        if legs_down:
            lengths = legs_mod.touch_lengths(self.leg_geometry, phi_x, phi_y)
            if np.any(lengths < 0.0) or np.any(lengths > self.leg_geometry.max_length):
                return CommandResult(False, message=f"reset: the legs cannot reach the floor "
                                                    f"at roll {roll}, pitch {pitch} (need {lengths})")
        n = self.model.n
        X = np.zeros(self.plant.nx)
        X[self.plant.i_phi_x] = phi_x
        X[self.plant.i_phi_y] = phi_y
        X[self.plant.sl_s] = lengths
        # ball angles that put the ball centre at the drive frame's origin (c is r theta
        # plus a lean term, linear in theta with slope r)
        r = float(self.params["r"])
        X[self.plant.i_theta] -= self.model.position(X[:n]) / r
        # the ball rolls at v (drive-unit frame) under a body that does not rotate:
        # x' = r (theta_x' + phi_y'), y' = r (theta_y' - phi_x') with phi' = 0
        c, s = math.cos(yaw), math.sin(yaw)
        X[n + self.plant.i_theta[0]] = (c * vx + s * vy) / r
        X[n + self.plant.i_theta[1]] = (-s * vx + c * vy) / r
        self.X = X
        self.x0, self.y0, self.yaw0 = float(x), float(y), float(yaw)
        # gravity in this drive-unit frame: the plant's uniform field, the sensors' g,
        # the vertical the fall and lean are measured from, the IMU's world rotation
        self.gravity = self.floor.gravity(self.yaw0)
        for plant in (self.plant, getattr(self, "_contact_plant", None)):
            if plant is not None:
                plant.set_gravity_change(self.floor.gravity_change(self.yaw0))
        self._up = self.floor.up(self.yaw0)
        self._R_wd = self.floor.world_rotation(self.yaw0)
        self.qdd = np.zeros(n)
        self.psidd = 0.0
        self.currents = np.zeros(4)
        self.tau_yaw = 0.0
        self.v_leg = np.zeros(3)
        self.arm_torque = np.zeros(4)
        self.applied = dict(currents=np.zeros(4), tau_yaw=0.0, v_leg=np.zeros(3),
                            arm_torque=np.zeros(4))
        self.last_ball_cmd_tick = self.tick
        #: actuator -> tick of its latest valid command (yaw, legs, arms)
        self.last_cmd_tick = {"yaw_cmd": self.tick, "leg_cmd": self.tick, "arm_cmd": self.tick}
        self.silent: set[str] = set()           # actuators stopped for want of commands
        self.watchdog = False
        self.fallen = False
        self.events: list[tuple[str, str]] = []     # (level, text) since last take_events()
        self.push_force = np.zeros(3)
        self.push_force_map = (0.0, 0.0)  # N, the same push in the map frame (reported)
        self.push_height = 0.0
        self.push_ticks_left = 0
        self.contact_planes: list[ContactPlane] = []
        self.contacts: list[dict] = []      # the contact forces of the last physics step (map frame)
        self._slots = None
        self._touching: set = set()
        self.N, self.heights = np.zeros(3), np.zeros(3)
        _, self.N, self.heights = self.plant.step(self.X, self._input_vector(np.zeros(self.model.m),
                                                                               np.zeros(self.model.n)))
        self._prev_encoders = None
        self.measurement = self._measure()
        return CommandResult(True, message="reset")

    @property
    def q(self) -> np.ndarray:
        return self.X[self.plant.sl_q]

    @property
    def qd(self) -> np.ndarray:
        return self.X[self.plant.sl_qd]

    @property
    def psi(self) -> float:
        return float(self.X[self.plant.i_psi])

    @property
    def leg_positions(self) -> np.ndarray:
        return self.X[self.plant.sl_s].copy()

    @property
    def time(self) -> float:
        return self.tick * self.dt

    @property
    def control_tick(self) -> int:
        return self.tick // self.substeps

    @property
    def stamp_ns(self) -> int:
        return self.control_tick * self.control_period_ns

    @property
    def status(self) -> str:
        if self.fallen:
            return STATUS_FALLEN
        return STATUS_WATCHDOG if self.watchdog else STATUS_OK

    @property
    def hoof_contact(self) -> np.ndarray:
        return self.heights <= self.config.legs.switch_travel

    def ball_motion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ball centre position (m), velocity (m/s) and acceleration (m/s^2, the mean
        over the last physics step) in the map frame, from the model's position map
        x = r (theta_x + phi_y), y = r (theta_y - phi_x) (no sensor involved)."""
        pl, r = self.plant, float(self.params["r"])
        q, qd, qdd = self.q, self.qd, self.qdd
        ix, iy, px, py = pl.i_theta[0], pl.i_theta[1], pl.i_phi_x, pl.i_phi_y
        R = rot_z(self.yaw0)[:2, :2]
        p = R @ [r * (q[ix] + q[py]), r * (q[iy] - q[px])] + [self.x0, self.y0]
        v = R @ [r * (qd[ix] + qd[py]), r * (qd[iy] - qd[px])]
        a = R @ [r * (qdd[ix] + qdd[py]), r * (qdd[iy] - qdd[px])]
        return p, v, a

    def _cos_lean(self, phi_x: float, phi_y: float) -> float:
        """Cosine of the body axis' angle from the vertical (model angles)."""
        u = self._up
        cx = math.cos(phi_x)
        return cx * math.sin(phi_y) * u[0] - math.sin(phi_x) * u[1] + cx * math.cos(phi_y) * u[2]

    def lean_angle(self) -> float:
        """Angle (rad) between the body axis and the vertical."""
        c = self._cos_lean(self.q[self.plant.i_phi_x], self.q[self.plant.i_phi_y])
        return math.acos(max(-1.0, min(1.0, c)))

    def take_events(self) -> list[tuple[str, str]]:
        """Events (level 'warn'|'error'|'info', text) since the last call."""
        events, self.events = self.events, []
        return events

    # -- commands -----------------------------------------------------------------------
    def _event(self, level: str, text: str) -> None:
        self.events.append((level, text))
        if len(self.events) > 200:              # nobody collects them: keep the newest
            del self.events[:100]

    def _saturate(self, values, limit: float, what: str) -> tuple[np.ndarray, bool]:
        arr = np.asarray(values, float)
        peak = float(np.max(np.abs(arr)))         # (np.clip costs more than the check)
        saturated = peak > limit
        clipped = np.minimum(np.maximum(arr, -limit), limit) if saturated else arr.copy()
        if saturated:
            self._event("warn", f"{what} saturated at +-{limit:g}: {arr.tolist()}")
        return clipped, saturated

    def _refuse(self, text: str) -> CommandResult:
        self._event("error", text)
        return CommandResult(False, message=text)

    def set_ball_currents(self, currents: Sequence[float]) -> CommandResult:
        """Four motor currents (A); refused unless four finite values; saturated."""
        try:
            arr = np.asarray(currents, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return self._refuse(f"ball_motor_cmd refused: not numbers: {currents!r}")
        if arr.size != 4:
            return self._refuse(f"ball_motor_cmd refused: expected 4 currents, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            return self._refuse(f"ball_motor_cmd refused: non-finite currents {arr.tolist()}")
        self.currents, sat = self._saturate(arr, self.robot.drive_max_current,
                                            "ball_motor_cmd currents")
        self.last_ball_cmd_tick = self.tick
        if self.watchdog and not self.fallen:
            self.watchdog = False
            self.events.append(("info", "watchdog cleared: ball commands resumed"))
        return CommandResult(True, sat)

    def _commanded(self, actuator: str) -> None:
        self.last_cmd_tick[actuator] = self.tick
        if actuator in self.silent:
            self.silent.discard(actuator)
            self._event("info", f"{actuator} resumed")

    def _silence(self) -> None:
        """Stop each actuator (yaw, legs, arms) whose commands stopped for
        ``safety.command_timeout`` (a dead or stalled controller must not leave its last
        torque or speed applied), reported once per silence."""
        for actuator, last in self.last_cmd_tick.items():
            if (actuator not in self.silent and self.tick - last >= self._command_ticks
                    and (actuator != "arm_cmd" or self.has_arms)):
                self.silent.add(actuator)
                self._event("error", f"{actuator} silent for {(self.tick - last) * self.dt:.3f} s: "
                                     "actuator stopped")
        if "yaw_cmd" in self.silent:
            self.tau_yaw = 0.0
        if "leg_cmd" in self.silent:
            self.v_leg = self._zero3
        if "arm_cmd" in self.silent:
            self.arm_torque = self._zero4

    def set_yaw_torque(self, torque: float) -> CommandResult:
        try:
            value = float(torque)
        except (TypeError, ValueError):
            return self._refuse(f"yaw_cmd refused: not a number: {torque!r}")
        if not math.isfinite(value):
            return self._refuse(f"yaw_cmd refused: non-finite torque {torque!r}")
        limit = self.robot.yaw_max_torque
        sat = abs(value) > limit
        if sat:
            self._event("warn", f"yaw_cmd torque saturated at +-{limit:g}: {value!r}")
        self.tau_yaw = max(-limit, min(limit, value))
        self._commanded("yaw_cmd")
        return CommandResult(True, sat)

    def set_leg_velocities(self, velocities: Sequence[float]) -> CommandResult:
        try:
            arr = np.asarray(velocities, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return self._refuse(f"leg_cmd refused: not numbers: {velocities!r}")
        if arr.size != 3 or not np.all(np.isfinite(arr)):
            return self._refuse(f"leg_cmd refused: expected 3 finite speeds, got {arr.tolist()}")
        self.v_leg, sat = self._saturate(arr, self.robot.leg_max_speed, "leg_cmd speeds")
        self._commanded("leg_cmd")
        return CommandResult(True, sat)

    def set_arm_torques(self, names: Sequence[str], efforts: Sequence[float]) -> CommandResult:
        if not self.has_arms:
            return self._refuse("arm_cmd refused: the simulated model has no arms")
        names = list(names)
        try:
            arr = np.asarray(efforts, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return self._refuse(f"arm_cmd refused: not numbers: {efforts!r}")
        if len(names) != arr.size:
            return self._refuse(f"arm_cmd refused: {len(names)} names but {arr.size} efforts")
        unknown = [nm for nm in names if nm not in ARM_JOINTS]
        if unknown or len(set(names)) != len(names):
            return self._refuse(f"arm_cmd refused: unknown or repeated joints {names}")
        if not np.all(np.isfinite(arr)):
            return self._refuse(f"arm_cmd refused: non-finite efforts {arr.tolist()}")
        arr, sat = self._saturate(arr, self.robot.arm_max_torque, "arm_cmd efforts")
        torque = self.arm_torque.copy()
        for nm, value in zip(names, arr):
            torque[ARM_JOINTS.index(nm)] = value
        self.arm_torque = torque
        self._commanded("arm_cmd")
        return CommandResult(True, sat)

    def apply_disturbance(self, force_x: float, force_y: float, duration: float,
                          height: float = 0.0) -> CommandResult:
        """Push the robot with (force_x, force_y) N (map frame) for ``duration`` s.

        ``height``: m above the ball centre along the body axis (a shove; 0 = the body
        CoM height ``l``), or below 0, down to -r: a kick at the ball, on its surface
        facing the force, that far below its centre. Starts with the next physics step;
        replaces an active push.
        """
        if not _finite([force_x, force_y, duration, height]):
            return CommandResult(False, message="apply_disturbance: values must be finite")
        limits = self.config.disturbance
        fmax = limits.max_force
        if math.hypot(force_x, force_y) > fmax:
            return CommandResult(False, message=f"apply_disturbance: |F| above {fmax:g} N")
        if not 0.0 < duration <= limits.max_duration:
            return CommandResult(False, message=f"apply_disturbance: duration must be in "
                                                f"(0, {limits.max_duration:g}] s")
        r = float(self.params["r"])
        if not -r <= height <= limits.max_height:
            return CommandResult(False, message=f"apply_disturbance: height must be in "
                                                f"[{-r:g}, {limits.max_height:g}] m (below 0: "
                                                f"a kick at the ball)")
        if self.fallen:
            return CommandResult(False, message="apply_disturbance: the robot has fallen (reset it)")
        ticks = max(1, int(round(duration * self.physics_rate)))
        c, s = math.cos(self.yaw0), math.sin(self.yaw0)
        # map frame -> drive-unit frame
        self.push_force = np.array([c * force_x + s * force_y, -s * force_x + c * force_y, 0.0])
        self.push_height = float(height) if height != 0.0 else float(self.params["l"])
        self.push_force_map = (float(force_x), float(force_y))
        replaced = self.push_ticks_left > 0
        self.push_ticks_left = ticks
        where = (f"the ball, {-height:g} m below its centre" if height < 0 else
                 f"{self.push_height:g} m above the ball centre")
        return CommandResult(True, message=f"pushing ({force_x:g}, {force_y:g}) N for "
                                           f"{ticks * self.dt:g} s at {where}"
                                           + (" (replaced the active push)" if replaced else ""))

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> CommandResult:
        """Replace the dynamic obstacles; positions are taken as of now."""
        stamped = [Obstacle(**{**o.__dict__, "t0": self.time}) for o in obstacles]
        try:
            self.obstacles.replace(stamped)
        except ValueError as exc:
            return CommandResult(False, message=f"set_obstacles: {exc}")
        return CommandResult(True, message=f"{len(stamped)} obstacles set")

    # -- integration ----------------------------------------------------------------
    def _input_vector(self, u: np.ndarray, qb: np.ndarray) -> np.ndarray:
        pl = self.plant
        P = np.zeros(pl.np_)
        P[pl.sl_u] = u
        P[pl.sl_qb] = qb
        P[pl.i_tau_yaw] = self.applied["tau_yaw"]
        P[pl.sl_vleg] = self.applied["v_leg"]
        if self.push_ticks_left > 0:
            P[pl.sl_force] = self.push_force
            P[pl.i_height] = self.push_height
        return P

    def _physics_tick(self) -> None:
        pl = self.plant
        if self.fallen:
            self.tick += 1
            return
        if not self.watchdog and self.tick - self.last_ball_cmd_tick >= self._watchdog_ticks:
            self.watchdog = True
            self.events.append(("error", f"watchdog: no ball motor command for "
                                         f"{(self.tick - self.last_ball_cmd_tick) * self.dt:.3f} s: "
                                         f"motors off, legs deploying"))
        if self.silent or self.tick % self.substeps == 0:
            self._silence()
        if self.watchdog:
            currents = self._zero4
            tau_yaw, arm = 0.0, self._zero4
            v_leg = np.where(self.hoof_contact, 0.0, self.config.legs.deploy_speed)
        else:
            currents, tau_yaw, arm, v_leg = self.currents, self.tau_yaw, self.arm_torque, self.v_leg
        self.applied = dict(currents=currents, tau_yaw=tau_yaw, v_leg=v_leg, arm_torque=arm)
        if (currents is not self._drive_currents or self.tick % self.substeps == 0
                or self._drive_forces is None):
            self._drive_currents = currents
            self._drive_forces = self._drive_generalized_forces(currents)
        u, qb = self._drive_forces
        u = u.copy()
        if self.has_arms:
            u[self.arm_u_idx] = arm
        if self.contact_finder is not None and self.tick % self.substeps == 0:
            self._find_contacts()
        P = self._input_vector(u, qb)
        X = self.X
        qd_before = X[pl.sl_qd].copy()
        psid_before = X[pl.i_psid]
        if self._slots is not None:
            pl = self._contact_plant
            X, self.N, self.heights = pl.step(X, np.concatenate([P, self._slots]))
            self._record_contacts(pl.contact_output)
            self._advance_planes()
        else:
            X, self.N, self.heights = pl.step(X, P)
        self.X = X
        self.qdd = (X[pl.sl_qd] - qd_before) * self.physics_rate
        self.psidd = (X[pl.i_psid] - psid_before) * self.physics_rate
        self.tick += 1
        if self.push_ticks_left > 0:
            self.push_ticks_left -= 1
        if self._cos_lean(X[pl.i_phi_x], X[pl.i_phi_y]) < self._cos_fall:
            self.fallen = True
            self.X[pl.sl_qd] = 0.0
            self.X[pl.i_psid] = 0.0
            self.qdd[:] = 0.0
            self.psidd = 0.0
            self.push_ticks_left = 0
            self.events.append(("error", f"fallen: body lean {math.degrees(self.lean_angle()):.1f} "
                                         f"deg beyond {math.degrees(self.config.safety.fall_angle):.1f} "
                                         f"deg at t = {self.time:.3f} s; motors off"))

    # -- obstacle contacts (contacts.py) --------------------------------------------
    def _planes_at(self, center, phi_x: float, phi_y: float, yaw0: float) -> list[ContactPlane]:
        """Contact planes (map frame) for the ball centre ``center`` (map) and the model's
        body angles in a drive-unit frame of heading ``yaw0``."""
        r = float(self.params["r"])
        axis = self._body_rotation(phi_x, phi_y)[:2, 2]
        c, s = math.cos(yaw0), math.sin(yaw0)
        axis = np.array([c * axis[0] - s * axis[1], s * axis[0] + c * axis[1]])
        ends = [np.asarray(center) + h * axis
                for h in (self.robot.body_bottom, self.robot.body_height - r)]
        t = self.time
        obs = self.obstacles.obstacles
        circles = [o for o in obs if o.shape == 0]
        boxes = [o for o in obs if o.shape == 1]
        return self.contact_finder.candidates(
            center, ends[0], ends[1], self.obstacles.circles(t),
            np.array([(*o.position(t), o.yaw, 0.5 * o.size_x, 0.5 * o.size_y) for o in boxes],
                     float).reshape(-1, 5),
            [o.id for o in circles], [o.id for o in boxes], [(o.vx, o.vy) for o in circles],
            [(o.vx, o.vy) for o in boxes])

    def _find_contacts(self) -> None:
        """Contact planes for this control period, in the drive-unit frame (or none)."""
        pl = self.plant
        q = self.q
        planes = self._planes_at(self._to_map(*self.model.position(q)), q[pl.i_phi_x],
                                 q[pl.i_phi_y], self.yaw0)
        self.contact_planes = planes
        if not planes:
            self._slots = None
            self.contacts = []
            self._report_touching(set())
            return
        if self._contact_plant is None:
            self._contact_plant = Plant(self.model, self.leg_geometry, self._plant_config,
                                        self.dt, contacts=True)
            self._contact_plant.set_gravity_change(self.floor.gravity_change(self.yaw0))
        self._slots = slots_array(planes, self.x0, self.y0, self.yaw0)

    @staticmethod
    def _body_rotation(phi_x: float, phi_y: float) -> np.ndarray:
        cx, sx, cy, sy = math.cos(phi_x), math.sin(phi_x), math.cos(phi_y), math.sin(phi_y)
        return np.array([[cy, sy * sx, sy * cx], [0.0, cx, -sx], [-sy, cy * sx, cy * cx]])

    def _advance_planes(self) -> None:
        """Moving obstacles: their planes move on by one physics step."""
        slots = self._slots.reshape(SLOTS, SLOT_SIZE)
        slots[:, 5] += (slots[:, 3] * slots[:, 6] + slots[:, 4] * slots[:, 7]) * self.dt

    def _record_contacts(self, output: np.ndarray) -> None:
        """The forces of the step (drive frame) as map-frame contacts; events on touch."""
        c, s = math.cos(self.yaw0), math.sin(self.yaw0)
        r = float(self.params["r"])
        q = self.q
        center = np.asarray(self.model.position(q), float)
        axis = self._body_rotation(q[self.plant.i_phi_x], q[self.plant.i_phi_y])[:, 2]
        contacts = []
        for plane, (fx, fy, fz, pen) in zip(self.contact_planes, output):
            if pen <= 0.0:
                continue
            n = plane.normal
            if plane.part == "ball":
                px, py, pz = *(np.array(self._to_map(*center)) - r * n), r
            else:
                a = center + plane.height * axis[:2]
                px, py = np.array(self._to_map(*a)) - self.robot.body_radius * n
                pz = r + plane.height * axis[2]
            contacts.append({"part": plane.part, "obstacle": plane.obstacle,
                             "point": (float(px), float(py), float(pz)),
                             "normal": (float(n[0]), float(n[1])), "penetration": float(pen),
                             "force": (float(c * fx - s * fy), float(s * fx + c * fy), float(fz))})
        self.contacts = contacts
        self._report_touching({(k["part"], k["obstacle"]) for k in contacts})

    def _report_touching(self, touching: set) -> None:
        for part, obstacle in sorted(touching - self._touching):
            _, v, _ = self.ball_motion()
            self._event("info", f"contact: {part} touches {obstacle} at t = {self.time:.3f} s "
                                f"(ball speed {math.hypot(*v):.2f} m/s)")
        for part, obstacle in sorted(self._touching - touching):
            self._event("info", f"contact ended: {part} and {obstacle} at t = {self.time:.3f} s")
        self._touching = touching

    def _drive_generalized_forces(self, currents) -> tuple[np.ndarray, np.ndarray]:
        """(u, Q_b) of the four-roller drive (ballbot_dynamics.drive) at the current body
        angles: pair torques, then virtual work through [J, J_phi]. Evaluated at the
        start of each control period (the amplifiers get one command per period) and
        held over its physics steps: J changes by O(phi phi' dt), below 1e-4 relative."""
        pl = self.plant
        u = np.zeros(self.model.m)
        qb = np.zeros(self.model.n)
        if currents is self._zero4 or not np.any(currents):
            return u, qb
        q = self.X[pl.sl_q]
        tx, ty = drive.currents_to_ball_torques(currents, self.params)
        Jfull = drive.drive_jacobian_full(q[pl.i_phi_x], q[pl.i_phi_y])      # (2, 4)
        Q4 = Jfull.T @ np.array([tx, ty])          # on [theta_x, theta_y, phi_x, phi_y]
        u[self.theta_u_idx] = Q4[:2]
        if self.config.drive.body_reaction:
            qb[pl.i_phi_x] = Q4[2]
            qb[pl.i_phi_y] = Q4[3]
        return u, qb

    def _check_liftoff(self) -> None:
        """Warn when the hoofs push harder than the robot weighs: the ball would lift off
        the floor, which the model (ball always on the floor) cannot represent."""
        total = float(np.sum(self.N))
        if total > self._weight and not self._liftoff:
            self._liftoff = True
            self._event("warn", f"hoof forces {total:.0f} N exceed the robot's weight "
                                f"{self._weight:.0f} N: the ball would lift off (not modelled; "
                                f"set the legs consistently, e.g. with K_leg)")
        elif total < 0.9 * self._weight:
            self._liftoff = False

    def _check_finite(self) -> None:
        if not np.all(np.isfinite(self.X)):
            raise FloatingPointError(f"simulation diverged at t = {self.time:.3f} s")

    def step_physics(self) -> None:
        """One physics step with the held commands (no sensor update): for callers that
        observe the motion between control ticks; ``measure()`` ends the period."""
        self._physics_tick()
        self._check_finite()

    def measure(self) -> Measurement:
        """The sensors at the current control tick (after the physics steps of a period)."""
        self._check_liftoff()
        self.measurement = self._measure()
        return self.measurement

    def step_control(self) -> Measurement:
        """Advance one control period and return the sensors of the new control tick."""
        for _ in range(self.substeps):
            self._physics_tick()
        self._check_finite()
        return self.measure()

    # -- sensors ------------------------------------------------------------------------
    def kinematics(self) -> dict:
        """True body rotation (drive frame), rates, IMU specific force, laser position."""
        pl = self.plant
        Rb, w, f, laser, center, vc = self._sensors(self.q, self.qd, self.qdd, self.psi,
                                                    self.X[pl.i_psid], self.psidd, self.gravity)
        return dict(R_db=Rb.reshape(3, 3, order="F"), omega_body=w, specific_force=f,
                    laser=laser, center=center, center_velocity=vc)

    def _measure(self) -> Measurement:
        pl = self.plant
        kin = self.kinematics()
        R_wb = self._R_wd @ kin["R_db"]
        imu = self.imu.measure(R_wb, kin["omega_body"], kin["specific_force"])
        q, qd = self.q, self.qd
        positions = [q[pl.i_theta[0]], q[pl.i_theta[1]], self.psi, *self.leg_positions]
        efforts = [*drive.currents_to_ball_torques(self.applied["currents"], self.params),
                   self.applied["tau_yaw"], *self.N]
        if self.has_arms:
            positions += [q[i] for i in self.arm_q_idx]
            efforts += list(self.applied["arm_torque"])
        pos = quantize_each(np.array(positions, float), self._resolutions)
        period = self.substeps * self.dt
        if self._prev_encoders is None:
            # just reset: the encoders read as if the motion had been going on
            rates = [qd[pl.i_theta[0]], qd[pl.i_theta[1]], float(self.X[pl.i_psid]), 0.0, 0.0, 0.0]
            if self.has_arms:
                rates += [qd[i] for i in self.arm_q_idx]
            self._prev_encoders = quantize_each(np.array(positions, float)
                                                - period * np.array(rates), self._resolutions)
        vel = (pos - self._prev_encoders) / period
        self._prev_encoders = pos
        k = self.control_tick
        scan = None
        if k % self.laser_every == 0:
            lx, ly = self._to_map(kin["laser"][0], kin["laser"][1])
            t = self.time
            scan = self.laser.scan(lx, ly, self.yaw0 + self.psi, self.obstacles.circles(t),
                                   self.obstacles.boxes(t))
        return Measurement(tick=k, stamp_ns=self.stamp_ns, imu=imu, joint_names=list(self.joint_names),
                           joint_position=pos, joint_velocity=vel, joint_effort=np.array(efforts, float),
                           hoof_contact=self.hoof_contact.copy(), scan=scan, truth=self.ground_truth(kin))

    def _to_map(self, x: float, y: float) -> tuple[float, float]:
        c, s = math.cos(self.yaw0), math.sin(self.yaw0)
        return self.x0 + c * x - s * y, self.y0 + s * x + c * y

    def ground_truth(self, kin: dict | None = None) -> dict:
        """True state in the map frame (ball centre, velocities, body lean from the
        vertical, yaw, legs). On an inclined floor the lean rates are the model's (from
        the normal; the difference is second order in the incline)."""
        pl = self.plant
        kin = kin or self.kinematics()
        cx, cy = kin["center"][0], kin["center"][1]
        vx, vy = kin["center_velocity"][0], kin["center_velocity"][1]
        c, s = math.cos(self.yaw0), math.sin(self.yaw0)
        q, qd = self.q, self.qd
        out = dict(x=self.x0 + c * cx - s * cy, y=self.y0 + s * cx + c * cy,
                   vx=c * vx - s * vy, vy=s * vx + c * vy,
                   heading=self.yaw0 + self.psi, yaw_rate=float(self.X[pl.i_psid]), psi=self.psi,
                   **dict(zip(("roll", "pitch"), self.floor.lean_from_vertical(
                       float(q[pl.i_phi_x]), float(q[pl.i_phi_y]), self.yaw0))),
                   roll_rate=float(qd[pl.i_phi_x]), pitch_rate=float(qd[pl.i_phi_y]),
                   theta_x=float(q[pl.i_theta[0]]), theta_y=float(q[pl.i_theta[1]]),
                   theta_x_rate=float(qd[pl.i_theta[0]]), theta_y_rate=float(qd[pl.i_theta[1]]),
                   legs=self.leg_positions, hoof_contact=self.hoof_contact.copy(),
                   omega_body=kin["omega_body"], z=float(self.params["r"]))
        if self.has_arms:
            out["arms"] = np.array([q[i] for i in self.arm_q_idx])
            out["arm_rates"] = np.array([qd[i] for i in self.arm_q_idx])
        return out
