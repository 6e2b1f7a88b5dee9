"""The control stack's parts: each controller with its mode and safety rules (ROS-free).

One part per controller node, holding everything the node decides, so a node only
converts messages and the one-process ``stack.ControlStack`` runs the very same parts:

=================  ==========================================================  ==========
part               inputs -> outputs (per control period)                      node
=================  ==========================================================  ==========
``EstimatorPart``  ``Sensors``, mode -> ``EstimatedState`` with its mode        state_estimator
``BalancePart``    state, the outer loop's lean command -> 4 currents (A)      balance_controller
``OuterPart``      state (+ cmd_vel, references) -> lean command               outer_loop
``YawPart``        state (+ heading command) -> yaw torque (N m)               yaw_controller
``LegPart``        state, hw status (+ mode requests) -> leg speeds, mode      leg_controller
``ArmPart``        state (+ arm trajectory) -> 4 arm torques (N m)             arm_controller
=================  ==========================================================  ==========

Every part is built by ``load(overrides)`` from its node's ``config/<node>.yaml`` (the
same values the node declares as ROS parameters), or by ``from_values`` from values a
node declared. Each part reports ``faults`` (name -> text, shown in diagnostics) and
``events`` (log lines of the last step).

Rules that used to live in the nodes:

* estimator: the mode in the state is the leg controller's, overridden by ``fallen`` /
  ``watchdog`` from hw_sim, and by ``watchdog`` once the IMU has been missing for more
  than ``imu_timeout_periods`` (the controllers then go to their safe state);
* balance: zero currents (integrators reset) unless the mode is a balancing one; a lean
  command older than ``stale_periods`` (plus the lag) is replaced by upright, reported;
* outer loop: mode -> law (station keeping in standing_up / balance / station_keep /
  sitting_down, with intent detection in balance and station_keep; velocity control on
  ``cmd_vel``: in velocity the twist is in the odom frame and falls to zero after
  ``cmd_vel_timeout``, in teleop it is in the body's heading frame (the leg controller
  ends teleop after its ``teleop_timeout``); compliance in learn (lean against the ball
  velocity only: the robot follows pushes and no station is kept); tracking a reference
  in navigate and repeat; leaving velocity, teleop, learn or tracking runs the stopping
  controller, which keeps station where the robot comes to rest);
* yaw: in teleop ``cmd_vel.angular.z`` is the yaw rate (limited to ``max_rate`` and
  ``max_yaw_accel``); otherwise the heading is held or follows ``heading_cmd``;
* legs: the mode, and teleop started by a cmd_vel in balance / station_keep (refused,
  with the reason, at rest, navigating, learning, repeating);
* every part restarts what it holds in odom (station, heading, integrators) when time
  goes back or odom is re-anchored (``hw_sim/reset``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ballbot_dynamics import load_model, load_params
from ballbot_dynamics.config import build, node_defaults
from ballbot_dynamics.legs import leg_linearization, tilt_from_lengths
from ballbot_dynamics.robot import load_robot

from . import lqr
from .arms import ARM_JOINTS, ArmController, ArmGains, JointTrajectorySampler
from .balance import AngleCommand, BalanceController, BodyState
from .estimator import EstimatedState, StateEstimator
from .intent import IntentDetector
from .legs import LegController, LegInputs, LegParams
from .outer_loop import ArmCompensation, OuterLimits, OuterLoop, Reference
from .pid import clamp, saturate_norm
from .yaw import YawController, YawGains

__all__ = ["Sensors", "BALANCING_MODES", "STATION_MODES", "TRACKING_MODES", "Restarts", "EstimatorPart", "BalancePart",
           "OuterPart", "YawPart", "LegPart", "ArmPart", "node_values", "ArmTrajectory"]

PACKAGE = "ballbot_control"

#: modes in which the balance controller drives the ball (the others: currents off)
BALANCING_MODES = ("standing_up", "balance", "station_keep", "velocity", "navigate",
                   "sitting_down", "learn", "repeat", "teleop")
#: modes in which the outer loop keeps station (rather than velocity or tracking)
STATION_MODES = ("standing_up", "balance", "station_keep", "sitting_down")
#: modes in which the outer loop tracks a reference trajectory (keeps station without one)
TRACKING_MODES = ("navigate", "repeat")
SAFE_MODES = ("watchdog", "fallen")


def node_values(node: str, overrides: Mapping[str, Any] | None = None) -> dict:
    """``config/<node>.yaml``'s values with ``overrides`` (an unknown name is an error)."""
    values = node_defaults(PACKAGE, node)
    for key, value in (overrides or {}).items():
        if key not in values:
            raise KeyError(f"{node} declares no parameter {key!r}")
        values[key] = value
    return values


@dataclass
class Sensors:
    """What hw_sim's sensors give at one control tick (the estimator's input)."""
    stamp_ns: int
    orientation: tuple | None          # IMU quaternion (x, y, z, w); None: no IMU this tick
    angular_velocity: tuple | None     # IMU body rates (rad/s)
    joints: dict                       # name -> (position, velocity or None)
    hoof_contact: tuple | None         # 3 bools; None: not received
    reset_ns: int = 0                  # stamp of the first tick after the latest reset
    hw_status: str = "ok"              # ok | watchdog | fallen


class Restarts:
    """Whether a controller must forget what it holds in odom: time went back (a
    restarted simulator) or odom was re-anchored (the state's ``odom_reset_ns``)."""

    def __init__(self):
        self.last_stamp: int | None = None
        self.last_reset: int | None = None

    def check(self, stamp_ns: int, odom_reset_ns: int) -> bool:
        restart = ((self.last_stamp is not None and stamp_ns < self.last_stamp)
                   or (self.last_reset is not None and odom_reset_ns != self.last_reset))
        self.last_stamp, self.last_reset = int(stamp_ns), int(odom_reset_ns)
        return restart


class _Part:
    """Faults (name -> text, kept until cleared) and the last step's events."""

    def __init__(self):
        self.faults: dict[str, str] = {}
        self.events: list[str] = []

    def fault(self, name: str, text: str | None) -> None:
        if text:
            self.faults[name] = text
        else:
            self.faults.pop(name, None)


# ---------------------------------------------------------------------------- estimator
@dataclass(frozen=True)
class EstimatorConfig:
    control_rate: float            # Hz
    model: str                     # whose ball radius r is used
    velocity_filter_tau: float     # s
    rate_filter_tau: float         # s
    yaw_rate_from_gyro: bool
    imu_timeout_periods: int       # periods without IMU before the state says watchdog


class EstimatorPart(_Part):
    """IMU + encoders -> the estimated state with the mode (state_estimator)."""

    def __init__(self, cfg: EstimatorConfig):
        super().__init__()
        self.cfg = cfg
        self.period_ns = int(round(1e9 / cfg.control_rate))
        self.core = StateEstimator(load_params(cfg.model)["r"], cfg.velocity_filter_tau,
                                   cfg.rate_filter_tau, cfg.yaw_rate_from_gyro)
        self.last_imu_ns: int | None = None
        self.last_imu = ((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> "EstimatorPart":
        return cls(build(EstimatorConfig, values, where="state_estimator"))

    @classmethod
    def load(cls, overrides=None) -> "EstimatorPart":
        return cls.from_values(node_values("state_estimator", overrides))

    def imu_stale_periods(self, k: int) -> float:
        if self.last_imu_ns is None:
            return math.inf
        return (k - self.last_imu_ns) / self.period_ns

    def has_attitude(self, s: Sensors) -> bool:
        """Whether a state can be estimated at ``s``: it carries an IMU sample, or an
        earlier one arrived. Before the first one the attitude is unknown: no state is
        published, and hw_sim re-sends tick 0 until it is answered (across processes a
        tick's encoders can arrive before its IMU; a "watchdog" for that would latch)."""
        return s.orientation is not None or self.last_imu_ns is not None

    def step(self, s: Sensors, mode: str) -> EstimatedState:
        self.events = []
        k = int(s.stamp_ns)
        if s.orientation is not None:
            if self.last_imu_ns is not None and k < self.last_imu_ns:
                self.last_imu_ns = None                      # time went back: a restart
            self.last_imu_ns = k
            self.last_imu = (tuple(s.orientation), tuple(s.angular_velocity))
        stale = self.imu_stale_periods(k)
        imu_lost = stale > self.cfg.imu_timeout_periods
        self.fault("imu", None if not imu_lost else (
            "no IMU data " + ("yet" if math.isinf(stale) else f"for {stale:.0f} periods")
            + ": state reports watchdog"))
        if self.core.reanchor_due(k, s.reset_ns):
            self.events.append(f"hw_sim/reset: odom re-anchored at t = {k * 1e-9:.3f} s")
        quat, gyro = self.last_imu
        state = self.core.update(k, quat, gyro, s.joints, s.hoof_contact, reset_ns=s.reset_ns)
        if s.hw_status in SAFE_MODES:
            state.mode = s.hw_status
        elif imu_lost:
            state.mode = "watchdog"
        else:
            state.mode = mode
        state.odom_reset_ns = self.core.anchor_reset_ns or 0
        return state


# ---------------------------------------------------------------------------- balance
@dataclass(frozen=True)
class BalanceConfig:
    control_rate: float                # Hz
    model: str
    design_file: str
    integral_limit: float              # N m
    friction_viscous: float            # fraction of D_v compensated
    friction_coulomb: float            # fraction of D_c compensated
    friction_smoothing: float          # rad/s
    friction_torque_smoothing: float   # N m
    use_feedforward: bool
    max_lean_command: float            # rad, clamp of the incoming lean
    stale_periods: int                 # a lean command this much older than due: upright
    outer_loop_lag: str                # on | off | auto: tick k uses the outer loop's command of k-1


class BalancePart(_Part):
    """Body-angle tracking -> the four roller currents, with its safe states."""

    def __init__(self, cfg: BalanceConfig):
        super().__init__()
        self.cfg = cfg
        self.lag_reason = f"outer_loop_lag {cfg.outer_loop_lag}"
        self.period = 1.0 / cfg.control_rate
        self.period_ns = int(round(1e9 / cfg.control_rate))
        lagged = self._lagged(cfg)
        self.lag_ns = self.period_ns if lagged else 0
        self.design = lqr.design(cfg.model, lqr.load_design(cfg.design_file), self.period,
                                 outer_lag=lagged)
        # the commands stay within the drive's amplifier limit (the robot description)
        self.core = BalanceController(self.design, load_params(cfg.model),
                                      load_robot().drive_max_current,
                                      cfg.integral_limit, cfg.friction_viscous,
                                      cfg.friction_coulomb, cfg.friction_smoothing,
                                      cfg.use_feedforward, cfg.friction_torque_smoothing)
        self.restarts = Restarts()
        self.commanded = False              # a lean command has arrived at some point
        self.safe = ""

    def _lagged(self, cfg: BalanceConfig) -> bool:
        """Whether the lean command of the tick before is tracked (``outer_loop_lag``)."""
        if cfg.outer_loop_lag not in ("on", "off", "auto"):
            raise ValueError(f"outer_loop_lag must be on, off or auto, got {cfg.outer_loop_lag!r}")
        if cfg.outer_loop_lag != "auto":
            return cfg.outer_loop_lag == "on"
        weights = lqr.load_design(cfg.design_file)
        rho = max(d.spectral_radius for d in lqr.design(cfg.model, weights, self.period,
                                                        check=False, outer_lag=True).values())
        self.lag_reason = (f"outer_loop_lag auto: {'on' if rho < 1 else 'off'} (spectral radius "
                           f"with the lag {rho:.4f} at {cfg.control_rate:g} Hz)")
        return rho < 1.0

    @classmethod
    def from_values(cls, values) -> "BalancePart":
        return cls(build(BalanceConfig, values, where="balance_controller"))

    @classmethod
    def load(cls, overrides=None) -> "BalancePart":
        return cls.from_values(node_values("balance_controller", overrides))

    def command_due_ns(self, k: int) -> int:
        """The stamp of the lean command tick ``k`` uses (the lag of the diagram)."""
        return k - self.lag_ns

    def step(self, state: EstimatedState, command: AngleCommand | None,
             command_stamp_ns: int | None = None) -> np.ndarray:
        """Currents [i_px, i_mx, i_py, i_my] (A) for tick ``state.stamp_ns``; ``command``
        is the newest lean command stamped at or before the one due (None: none yet)."""
        k = state.stamp_ns
        stale = command is None or (self.command_due_ns(k) - int(command_stamp_ns)
                                    > self.cfg.stale_periods * self.period_ns)
        self.commanded = self.commanded or command is not None
        self.fault("body_angle_cmd", "outer loop silent: balancing upright"
                   if stale and self.commanded else None)
        cmd = AngleCommand()
        if not stale:
            lim = self.cfg.max_lean_command
            cmd = AngleCommand(clamp(command.roll, lim), clamp(command.pitch, lim),
                               command.roll_rate, command.pitch_rate, command.roll_accel,
                               command.pitch_accel)
        if self.restarts.check(k, state.odom_reset_ns):
            self.core.reset()                # a new start: integrators from zero
        if state.mode in BALANCING_MODES:
            self.safe = ""
            self.fault("mode", None)
            body = BodyState(state.roll, state.pitch, state.roll_rate, state.pitch_rate,
                             state.theta_x_rate, state.theta_y_rate)
            return self.core.step(body, cmd, self.period)
        self.safe = f"mode {state.mode}: currents off" if state.mode in SAFE_MODES else ""
        self.fault("mode", self.safe or None)
        self.core.reset()
        return np.zeros(4)


# ---------------------------------------------------------------------------- outer loop
@dataclass(frozen=True)
class IntentConfig:
    enabled: bool
    speed_threshold: float         # m/s
    settle_speed: float            # m/s
    settle_time: float             # s


@dataclass(frozen=True)
class OuterConfig:
    control_rate: float            # Hz
    model: str
    design_file: str
    arm_compensation: bool
    cmd_vel_timeout: float         # s (simulated), velocity mode
    learn_damping: float           # learn: lean = -learn_damping kd v (fraction of the design's kd)
    bias_from_legs: bool           # standing up: the lean bias from the slope the legs measure


@dataclass
class ArmTrajectory:
    """Arm joint trajectory (the planned arms of a reference, or a JointTrajectory)."""
    names: list
    times: np.ndarray              # (N,) s from the start
    positions: np.ndarray          # (N, len(names)) rad
    velocities: np.ndarray | None  # (N, len(names)) rad/s or None
    start_ns: int                  # 0: start on receipt


class OuterPart(_Part):
    """Station keeping, velocity control and trajectory tracking -> the lean command."""

    def __init__(self, cfg: OuterConfig, limits: OuterLimits, intent: IntentConfig):
        super().__init__()
        self.cfg = cfg
        self.period = 1.0 / cfg.control_rate
        design = lqr.design(cfg.model, lqr.load_design(cfg.design_file), self.period)
        self.intent_enabled = intent.enabled
        self.intent = IntentDetector(intent.speed_threshold, intent.settle_speed,
                                     intent.settle_time, intent.enabled)
        self.loop = OuterLoop(design, limits, self.intent, compliance=cfg.learn_damping)
        model = load_model(cfg.model)
        self.comp = ArmCompensation(model) if (
            cfg.arm_compensation and cfg.model == "ballbot_3d_arms") else None
        self.legs_geometry = load_robot(cfg.model).legs
        p = model.params
        mass = p["m_w"] + p["m_b"] + (2 * p["m_a"] if "m_a" in p else 0.0)
        # lean from the vertical per floor slope at rest: M r / (sum m_i z_i), upright
        self.slope_lean = mass * p["r"] / float(np.asarray(model.f_mass_moment(np.zeros(model.n)))[2, 0])
        self.restarts = Restarts()
        self.prev_mode = ""
        self.cmd_vel = np.zeros(2)
        self.cmd_vel_t: float | None = None     # s (simulated) of the last cmd_vel
        self.last_t = 0.0
        self.pending: tuple[Reference, int, ArmTrajectory | None] | None = None
        self.ref_has_arms = False
        self.arm_reference: ArmTrajectory | None = None   # set when a reference starts

    @classmethod
    def from_values(cls, values) -> "OuterPart":
        where = "outer_loop"
        return cls(build(OuterConfig, values, where=where), build(OuterLimits, values, where=where),
                   build(IntentConfig, values, "intent.", where))

    @classmethod
    def load(cls, overrides=None) -> "OuterPart":
        return cls.from_values(node_values("outer_loop", overrides))

    # -- inputs -------------------------------------------------------------------------
    def set_cmd_vel(self, vx: float, vy: float) -> bool:
        """A velocity command (m/s): linear x, y of cmd_vel, in the odom frame in velocity
        mode, in the body's heading frame in teleop; False (ignored, reported) if not
        finite."""
        v = np.array([vx, vy], dtype=float)
        if not np.all(np.isfinite(v)):
            self.fault("cmd_vel", "non-finite cmd_vel ignored")
            return False
        self.fault("cmd_vel", None)
        self.cmd_vel = v
        self.cmd_vel_t = self.last_t
        return True

    def set_reference(self, ref: Reference, start_ns: int = 0,
                      arms: ArmTrajectory | None = None) -> None:
        """A planned motion to track from ``start_ns`` (0: the next tick), in navigate."""
        self.pending = (ref, int(start_ns), arms)

    # -- the step -----------------------------------------------------------------------
    def _choose_law(self, mode: str, p, v, t: float, yaw: float, yaw_rate: float) -> None:
        loop = self.loop
        if mode not in BALANCING_MODES:
            loop.off()
            return
        entering = self.prev_mode not in BALANCING_MODES
        moving = loop.mode in ("velocity", "trajectory", "compliant")
        if mode in STATION_MODES:
            if entering or loop.mode == "off":
                loop.keep_station(p)
            elif self.prev_mode not in STATION_MODES and moving:
                loop.stop(p, v)
        elif mode == "velocity":
            loop.start_velocity(p, v)
            fresh = self.cmd_vel_t is not None and t - self.cmd_vel_t <= self.cfg.cmd_vel_timeout
            loop.set_velocity(self.cmd_vel if fresh else np.zeros(2))
        elif mode == "teleop":
            loop.start_velocity(p, v)
            c, s = math.cos(yaw), math.sin(yaw)
            vx, vy = self.cmd_vel
            loop.set_velocity(np.array([c * vx - s * vy, s * vx + c * vy]), yaw_rate)
        elif mode == "learn":
            loop.comply()
        elif mode in TRACKING_MODES:
            if entering or loop.mode == "off":
                loop.keep_station(p)
            elif loop.mode in ("velocity", "compliant") or (
                    loop.mode == "trajectory" and self.prev_mode != mode):
                loop.stop(p, v)

    def _bias_from_legs(self, state: EstimatedState) -> None:
        """Standing up with every hoof on the floor: the legs measure the floor's slope
        (the body's tilt from the floor normal, ``tilt_from_lengths``, against its tilt
        from the vertical, the IMU's), and the lean bias starts at the lean that slope
        needs, so the ball does not first roll down a ramp while the bias learns it."""
        if not all(state.hoof_contact):
            return
        roll_f, pitch_f, _ = tilt_from_lengths(self.legs_geometry, state.leg_position)
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        roll_g, pitch_g = c * state.roll + s * state.pitch, -s * state.roll + c * state.pitch
        # the floor normal's lean from the vertical (heading frame) and the lean it needs
        lean_r, lean_p = -self.slope_lean * (roll_g - roll_f), -self.slope_lean * (pitch_g - pitch_f)
        roll_d, pitch_d = c * lean_r - s * lean_p, s * lean_r + c * lean_p
        self.loop.lean_bias = saturate_norm(np.array([pitch_d, -roll_d]),
                                            self.loop.lim.max_lean_bias)
        self.events.append(f"the legs measure a floor slope of {math.degrees(math.hypot(roll_g - roll_f, pitch_g - pitch_f)):.1f} deg: "
                           f"leaning {math.degrees(math.hypot(*self.loop.lean_bias)):.2f} deg into it")

    def _start_pending(self, mode: str, k: int) -> None:
        if self.pending is None:
            return
        if mode not in TRACKING_MODES:
            self.fault("reference", f"reference ignored in mode {mode!r} (set_mode navigate)")
            self.pending = None
            return
        ref, start_ns, arms = self.pending
        self.pending = None
        start = start_ns or k
        self.loop.follow(ref, start * 1e-9)
        self.ref_has_arms = arms is not None
        self.arm_reference = None if arms is None else ArmTrajectory(
            arms.names, arms.times, arms.positions, arms.velocities, start)
        self.fault("reference", None)

    def step(self, state: EstimatedState) -> AngleCommand:
        """The desired lean for tick ``state.stamp_ns`` (zero when not balancing)."""
        self.events = []
        self.arm_reference = None
        k = state.stamp_ns
        t = k * 1e-9
        if self.restarts.check(k, state.odom_reset_ns):
            self.loop.off()                  # a new station point from here
            self.loop.reset_bias()
            self.prev_mode = ""
        self.last_t = t
        p = np.array([state.x, state.y])
        v = np.array([state.vx, state.vy])
        mode = state.mode
        if mode == "standing_up" and self.prev_mode == "rest" and self.cfg.bias_from_legs:
            self._bias_from_legs(state)
        self._choose_law(mode, p, v, t, state.yaw, state.yaw_rate)
        self._start_pending(mode, k)
        self.intent.enabled = self.intent_enabled and mode in ("balance", "station_keep")
        offset = None
        if self.comp is not None and not (self.loop.mode == "trajectory" and self.ref_has_arms):
            offset = self.comp.lean(state.arm_position)
        cmd = self.loop.step(t, p, v, self.period, offset)
        self.events += self.loop.events
        self.prev_mode = mode
        return AngleCommand() if cmd is None else cmd


# ---------------------------------------------------------------------------- yaw
@dataclass(frozen=True)
class YawConfig:
    control_rate: float            # Hz
    model: str                     # whose I_zz sets the gains
    extra_inertia: float           # kg m^2
    rate_bandwidth: float          # rad/s
    angle_bandwidth: float         # rad/s
    kd_angle: float
    max_rate: float                # rad/s
    max_yaw_accel: float           # rad/s^2, teleop yaw-rate reference
    max_torque: float              # N m
    active_at_rest: bool


class YawPart(_Part):
    """Heading hold and heading commands -> the yaw drive torque."""

    def __init__(self, cfg: YawConfig):
        super().__init__()
        self.cfg = cfg
        self.period = 1.0 / cfg.control_rate
        inertia = load_params(cfg.model)["I_zz"] + cfg.extra_inertia
        self.core = YawController(YawGains.from_bandwidths(
            inertia, cfg.rate_bandwidth, cfg.angle_bandwidth, cfg.kd_angle, cfg.max_rate,
            cfg.max_torque))
        self.heading: float | None = None      # rad, odom frame, continuous
        self.commanded: float | None = None
        self.active = False
        self.restarts = Restarts()
        self.yaw_rate_cmd = 0.0                  # rad/s, cmd_vel.angular.z (teleop)
        self.rate_ref = 0.0                      # rad/s, its accel-limited reference

    @classmethod
    def from_values(cls, values) -> "YawPart":
        return cls(build(YawConfig, values, where="yaw_controller"))

    @classmethod
    def load(cls, overrides=None) -> "YawPart":
        return cls.from_values(node_values("yaw_controller", overrides))

    def set_heading(self, heading: float) -> bool:
        """A desired heading (rad, odom, continuous); False (ignored) if not finite."""
        if not math.isfinite(heading):
            self.fault("heading_cmd", "non-finite heading ignored")
            return False
        self.fault("heading_cmd", None)
        self.commanded = self.heading = float(heading)
        return True

    def set_yaw_rate(self, rate: float) -> bool:
        """cmd_vel.angular.z (rad/s), the yaw rate in teleop; False (ignored) if not finite."""
        if not math.isfinite(rate):
            self.fault("cmd_vel", "non-finite cmd_vel angular.z ignored")
            return False
        self.fault("cmd_vel", None)
        self.yaw_rate_cmd = float(rate)
        return True

    def _teleop_rate(self, mode: str) -> float:
        """The yaw-rate reference: angular.z in teleop (else zero), limited to max_rate,
        reached at max_yaw_accel."""
        cfg = self.cfg
        target = clamp(self.yaw_rate_cmd, cfg.max_rate) if mode == "teleop" else 0.0
        step = cfg.max_yaw_accel * self.period
        self.rate_ref += clamp(target - self.rate_ref, step)
        return self.rate_ref

    def step(self, state: EstimatedState) -> float:
        if self.restarts.check(state.stamp_ns, state.odom_reset_ns):
            self.heading = self.commanded = None     # forget the old heading
            self.active = False
            self.rate_ref = 0.0
            self.core.reset()
        active = state.mode in BALANCING_MODES or (self.cfg.active_at_rest and state.mode == "rest")
        if active and not self.active:
            self.core.reset()
            if self.commanded is None:
                self.heading = state.yaw
        if active and self.heading is None:
            self.heading = state.yaw
        self.active = active
        if not active:
            self.rate_ref = 0.0
            return 0.0
        rate = self._teleop_rate(state.mode)
        if rate:
            self.heading += rate * self.period
            self.commanded = self.heading
        return self.core.step(state.yaw, state.yaw_rate, self.heading, self.period, rate)


# ---------------------------------------------------------------------------- legs
class LegPart(_Part):
    """Legs and the rest/balance transitions; owns the mode (leg_controller)."""

    def __init__(self, params: LegParams):
        super().__init__()
        self.core = LegController(params)

    @classmethod
    def from_values(cls, values) -> "LegPart":
        robot = load_robot(values["model"])
        K, c = leg_linearization(robot.legs)
        return cls(build(LegParams, values, where="leg_controller",
                         given={"K_leg": K, "c_leg": c, "max_length": robot.legs.max_length}))

    @classmethod
    def load(cls, overrides=None) -> "LegPart":
        return cls.from_values(node_values("leg_controller", overrides))

    @property
    def mode(self) -> str:
        return self.core.mode

    def inputs(self, state: EstimatedState, hw_status: str) -> LegInputs:
        """The leg controller's view: tilt in the heading frame, the worst status.

        The state's mode is this controller's own mode reported back by the estimator,
        overridden by a safe mode (hw_sim's, or the estimator's IMU watchdog). A safe
        mode equal to our own is that echo, not news: counting it would latch
        ``fallen`` / ``watchdog`` forever after hw_sim is ``ok`` again."""
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        tilt = (c * state.roll + s * state.pitch, -s * state.roll + c * state.pitch)
        rate = (c * state.roll_rate + s * state.pitch_rate,
                -s * state.roll_rate + c * state.pitch_rate)
        from_state = state.mode in SAFE_MODES and state.mode != self.core.mode
        status = hw_status if hw_status in SAFE_MODES else (state.mode if from_state else "ok")
        return LegInputs(state.stamp_ns * 1e-9, tilt, rate, tuple(state.leg_position),
                         tuple(bool(h) for h in state.hoof_contact),
                         math.hypot(state.vx, state.vy), status)

    def request(self, mode: str) -> tuple[bool, str]:
        """Serve set_mode: (success, message)."""
        return self.core.request(mode.strip())

    def cmd_vel(self) -> tuple[bool, str]:
        """A cmd_vel arrived (now: the last tick's time): (taken, why not); starts
        teleoperation from balance / station_keep (``legs.LegController.cmd_vel``)."""
        return self.core.cmd_vel()

    def step(self, state: EstimatedState, hw_status: str = "ok") -> np.ndarray:
        speeds = self.core.step(self.inputs(state, hw_status))
        self.events = list(self.core.events)
        self.fault("legs", self.core.fault or None)
        return speeds


# ---------------------------------------------------------------------------- arms
class ArmPart(_Part):
    """Arm trajectory tracking: computed torque + PID per joint (arm_controller)."""

    def __init__(self, model: str, gains: ArmGains, control_rate: float):
        super().__init__()
        self.period = 1.0 / control_rate
        m = load_model(model)
        self.names = list(m.q_names)
        self.core = ArmController(m, gains)
        self.sampler: JointTrajectorySampler | None = None
        self.t0 = 0.0
        self.pending: ArmTrajectory | None = None
        self.hold: np.ndarray | None = None
        self.last_error = np.zeros(4)
        self.last_t = -1.0

    @classmethod
    def from_values(cls, values) -> "ArmPart":
        if values["model"] != "ballbot_3d_arms":
            raise ValueError(f"arm_controller: model must be ballbot_3d_arms, got {values['model']!r}")
        return cls(values["model"], build(ArmGains, values, where="arm_controller"),
                   float(values["control_rate"]))

    @classmethod
    def load(cls, overrides=None) -> "ArmPart":
        return cls.from_values(node_values("arm_controller", overrides))

    def set_trajectory(self, trajectory: ArmTrajectory) -> None:
        self.pending = trajectory

    def _take_pending(self, t: float) -> None:
        traj, self.pending = self.pending, None
        try:
            start = self.sampler.sample(t - self.t0)[0] if self.sampler else self.hold
            self.sampler = JointTrajectorySampler(traj.names, traj.times, traj.positions,
                                                  traj.velocities, start)
            self.t0 = traj.start_ns * 1e-9 if traj.start_ns else t
            self.fault("arm_trajectory", None)
        except (ValueError, IndexError) as exc:
            self.fault("arm_trajectory", f"rejected: {exc}")

    def _state_vectors(self, st: EstimatedState):
        values = {"theta_x": (st.theta_x, st.theta_x_rate), "theta_y": (st.theta_y, st.theta_y_rate),
                  "phi_x": (st.roll, st.roll_rate), "phi_y": (st.pitch, st.pitch_rate)}
        for i, n in enumerate(ARM_JOINTS):
            values[n] = (st.arm_position[i], st.arm_velocity[i])
        return (np.array([values[n][0] for n in self.names]),
                np.array([values[n][1] for n in self.names]))

    def step(self, state: EstimatedState) -> np.ndarray:
        t = state.stamp_ns * 1e-9
        arm = np.array(state.arm_position, dtype=float)
        if t < self.last_t:
            self.sampler, self.hold = None, None
        self.last_t = t
        if self.hold is None:
            self.hold = arm.copy()
        if self.pending is not None:
            self._take_pending(t)
        if self.sampler is not None:
            q_d, qd_d, qdd_d = self.sampler.sample(t - self.t0)
        else:
            q_d, qd_d, qdd_d = self.hold, np.zeros(4), np.zeros(4)
        self.last_error = q_d - arm
        if state.mode in SAFE_MODES:
            self.core.reset()
            return np.zeros(4)
        q, qd = self._state_vectors(state)
        return self.core.step(q, qd, q_d, qd_d, qdd_d, self.period)
