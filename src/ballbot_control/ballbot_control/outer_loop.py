"""Outer loop core: ball position/velocity -> desired body lean (ROS-free).

Modes (thesis 3.5, Fig. 4.1):

* ``station_keep``: saturated PD on the ball position error,
  ``lean = b + kp (p_s - p) - kd v`` (position error clipped to ``max_position_error``).
  ``b``, the *lean bias*, is the lean the floor needs: on a ramp the robot must lean
  into the slope to stay (0.64 deg at 4 deg), which a PD only gets from a position
  error (10 cm at 4 deg). While keeping station within ``bias_band`` of the station
  point and slower than ``bias_max_speed`` (settled there, not on the way) the bias
  integrates the PD's position term, ``b' = kp (p_s - p) /
  station_integral_time`` (norm at most ``max_lean_bias``; 0 s: off), and it is added to
  every law below, so a velocity command or a learned path on the ramp starts from it.
* ``velocity``: saturated PI on the velocity error. The commanded velocity (cmd_vel,
  clipped to ``max_velocity``) is shaped into a reference with bounded acceleration and
  jerk; ``lean = a_ref / k_acc + kd (v_ref - v) + kp int(v_ref - v)``; the integral
  (= x_ref - x) is clipped to ``max_position_error`` (anti-windup).
* ``trajectory``: the planned shape plus a feedback position-tracking compensation,
  ``lean = lean_plan + sat(kp (p_plan - p) + kd (v_plan - v), max_compensation)``;
  after the last point the robot keeps station at the last planned position.
  In teleop the command turns with the body's heading at ``frame_rate`` (rad/s): the
  reference turns with it and its feedforward includes that turn (w x v_ref).
* ``stopping``: velocity control to zero (used by intent detection and when leaving the
  velocity mode); the station point is set where the robot comes to rest.
* ``compliant`` (learn and repeat, thesis 3.6.4): ``lean = -c kd v``, a damper on the
  ball velocity only, no station and no velocity reference: the robot balances and goes
  where it is pushed, slowing down by itself once let go (c = ``compliance``, a
  fraction of the velocity loop's kd; a steady push F moves it at a steady speed).

The lean is a 2-vector per plane (x plane: pitch, y plane: -roll, see lqr.py); its norm
is always saturated (``max_lean``, trajectory mode ``max_lean_trajectory``). Gains
kp, kd and the lean-to-acceleration factor k_acc come from ``lqr.design``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .balance import AngleCommand
from .intent import IntentDetector
from .lqr import PlaneDesign
from .pid import saturate_norm

__all__ = ["Reference", "OuterLoop", "OuterLimits", "ArmCompensation"]


class ArmCompensation:
    """The body lean that cancels the arms' static effect on the ball (thesis 4.2.4).

    With the arms at shape q_a, the constant-shape map Gamma'(q_s) = -M_sux^-1 G_su
    (ballbot_dynamics ``f_gamma_prime``) gives the ball acceleration the robot needs to
    hold that shape; the lean phi with Gamma'(q_a, phi) = 0 keeps the whole robot's
    centre of mass over the ball (solved by Newton's method, warm-started). Returned as
    plane leans [phi_y, -phi_x].
    """

    def __init__(self, model):
        from ballbot_dynamics.fastcall import FastFunction
        names = [model.q_names[i] for i in model.shape_idx]
        self.arm_pos = [names.index(n) for n in ("arm_left_1", "arm_left_2", "arm_right_1", "arm_right_2")]
        self.ix, self.iy = names.index("phi_x"), names.index("phi_y")
        self.f = FastFunction(model.f_gamma_prime)
        self.qs = np.zeros(len(names))
        self.phi = np.zeros(2)

    def _g(self, phi):
        self.qs[self.ix], self.qs[self.iy] = phi
        return np.asarray(self.f(self.qs), dtype=float).ravel()

    def lean(self, arms) -> np.ndarray:
        self.qs[self.arm_pos] = np.asarray(arms, dtype=float)
        phi = self.phi.copy()
        for _ in range(4):
            g = self._g(phi)
            eps = 1e-6
            J = np.stack([(self._g(phi + [eps, 0.0]) - g) / eps, (self._g(phi + [0.0, eps]) - g) / eps], 1)
            step = np.linalg.solve(J, -g)
            phi = phi + step
            if np.max(np.abs(step)) < 1e-10:
                break
        if not np.all(np.isfinite(phi)) or np.max(np.abs(phi)) > 0.3:
            phi = np.zeros(2)
        self.phi = phi
        return np.array([phi[1], -phi[0]])


@dataclass
class Reference:
    """A sampled planned motion (ReferenceTrajectory), arrays over N samples."""
    t: np.ndarray               # s from the start
    position: np.ndarray        # (N, 2) m
    velocity: np.ndarray        # (N, 2) m/s
    acceleration: np.ndarray    # (N, 2) m/s^2
    body_angles: np.ndarray     # (N, 2) rad [roll, pitch]
    body_rates: np.ndarray      # (N, 2)
    body_accels: np.ndarray     # (N, 2)

    def __post_init__(self):
        n = len(self.t)
        if n == 0:
            raise ValueError("reference trajectory without points")
        if np.any(np.diff(self.t) <= 0):
            raise ValueError("reference trajectory times must increase")
        for name in ("position", "velocity", "acceleration", "body_angles", "body_rates",
                     "body_accels"):
            a = np.asarray(getattr(self, name), dtype=float).reshape(n, 2)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"reference trajectory {name} not finite")
            setattr(self, name, a)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def sample(self, tau: float):
        tau = min(max(tau, float(self.t[0])), float(self.t[-1]))
        out = []
        for a in (self.position, self.velocity, self.acceleration, self.body_angles,
                  self.body_rates, self.body_accels):
            out.append(np.array([np.interp(tau, self.t, a[:, 0]), np.interp(tau, self.t, a[:, 1])]))
        return out


@dataclass
class OuterLimits:
    """Saturations of the outer loop (outer_loop.yaml)."""
    max_lean: float                       # rad, station keeping / velocity
    max_lean_trajectory: float            # rad, trajectory tracking (planned shape + compensation)
    max_compensation: float               # rad, trajectory feedback compensation
    max_position_error: float             # m
    max_velocity: float                   # m/s
    max_accel: float                      # m/s^2 of the velocity reference
    max_jerk: float                       # m/s^3 of the velocity reference
    velocity_gain: float                  # 1/s, reference velocity approach rate
    station_integral_time: float          # s, lean bias integration (0: off)
    max_lean_bias: float                  # rad
    bias_band: float                      # m, the bias integrates only this close to the station
    bias_max_speed: float                 # m/s ... and this slow


def _lean_to_cmd(lean: np.ndarray, rate=None, accel=None) -> AngleCommand:
    rate = np.zeros(2) if rate is None else rate
    accel = np.zeros(2) if accel is None else accel
    return AngleCommand(roll=-float(lean[1]), pitch=float(lean[0]),
                        roll_rate=-float(rate[1]), pitch_rate=float(rate[0]),
                        roll_accel=-float(accel[1]), pitch_accel=float(accel[0]))


class OuterLoop:
    MODES = ("station_keep", "velocity", "trajectory", "stopping", "compliant", "off")

    def __init__(self, designs: dict[str, PlaneDesign], limits: OuterLimits,
                 intent: IntentDetector | None = None, compliance: float = 1.0):
        self.kp = np.array([designs["x"].outer.kp, designs["y"].outer.kp])
        self.kd = np.array([designs["x"].outer.kd, designs["y"].outer.kd])
        self.k_acc = np.array([designs["x"].plane.k_acc, designs["y"].plane.k_acc])
        self.lim = limits
        self.intent = intent
        if not (math.isfinite(compliance) and compliance >= 0):
            raise ValueError(f"compliance must be finite and >= 0, got {compliance!r}")
        self.compliance = float(compliance)
        self.mode = "off"
        self.station = np.zeros(2)
        self.v_cmd = np.zeros(2)
        self.v_ref = np.zeros(2)
        self.a_ref = np.zeros(2)
        self.frame_rate = 0.0
        self.lean_bias = np.zeros(2)           # plane leans (rad): what the floor needs
        self.x_ref = np.zeros(2)
        self.reference: Reference | None = None
        self.ref_t0 = 0.0
        self.saturated = False
        self.events: list[str] = []

    # ------------------------------------------------------------------ mode changes
    def off(self):
        self.mode = "off"

    def reset_bias(self) -> None:
        """Forget the lean bias (a new start: another floor maybe)."""
        self.lean_bias = np.zeros(2)

    def _integrate_bias(self, err, v, dt: float) -> None:
        lim = self.lim
        if (lim.station_integral_time > 0 and math.hypot(*err) <= lim.bias_band
                and math.hypot(*v) <= lim.bias_max_speed):
            self.lean_bias = saturate_norm(self.lean_bias + self.kp * err * dt
                                           / lim.station_integral_time, lim.max_lean_bias)

    def keep_station(self, point) -> None:
        self.mode = "station_keep"
        self.station = np.asarray(point, dtype=float).copy()

    def comply(self) -> None:
        """Follow pushes: damp the ball velocity, keep no station (learn)."""
        self.mode = "compliant"

    def stop(self, p, v) -> None:
        """Stopping controller: decelerate to rest, then keep station there."""
        self._start_velocity(p, v)
        self.v_cmd = np.zeros(2)
        self.mode = "stopping"

    def _start_velocity(self, p, v):
        self.x_ref = np.asarray(p, dtype=float).copy()
        self.v_ref = np.asarray(v, dtype=float).copy()
        self.a_ref = np.zeros(2)

    def start_velocity(self, p, v) -> None:
        if self.mode != "velocity":
            self._start_velocity(p, v)
        self.mode = "velocity"

    def set_velocity(self, v, frame_rate: float = 0.0) -> None:
        """Command velocity ``v`` (m/s, odom); ``frame_rate`` (rad/s): the rate at which
        the frame it was given in turns (teleop: the heading's)."""
        self.v_cmd = saturate_norm(v, self.lim.max_velocity)
        self.frame_rate = float(frame_rate)

    def follow(self, ref: Reference, t0: float) -> None:
        self.reference = ref
        self.ref_t0 = float(t0)
        self.mode = "trajectory"

    # ------------------------------------------------------------------ the law
    def _turn_reference(self, dt: float) -> None:
        """Turn the reference with the command's frame (teleop: the heading)."""
        c, s = math.cos(self.frame_rate * dt), math.sin(self.frame_rate * dt)
        R = np.array([[c, -s], [s, c]])
        self.v_ref, self.a_ref = R @ self.v_ref, R @ self.a_ref

    def _velocity_reference(self, dt: float) -> None:
        if self.frame_rate and self.mode == "velocity":
            self._turn_reference(dt)
        a_des = saturate_norm(self.lim.velocity_gain * (self.v_cmd - self.v_ref), self.lim.max_accel)
        da = saturate_norm(a_des - self.a_ref, self.lim.max_jerk * dt)
        self.a_ref = self.a_ref + da
        # never overshoot the commanded velocity
        v_new = self.v_ref + self.a_ref * dt
        for i in range(2):
            if (self.v_cmd[i] - self.v_ref[i]) * (self.v_cmd[i] - v_new[i]) < 0.0:
                v_new[i] = self.v_cmd[i]
                self.a_ref[i] = 0.0
        self.x_ref = self.x_ref + 0.5 * (self.v_ref + v_new) * dt
        self.v_ref = v_new

    def step(self, t: float, p, v, dt: float, lean_offset=None) -> AngleCommand | None:
        """Desired body angles for this period (None when off).

        ``lean_offset`` (plane leans) is added in station keeping and velocity control
        (e.g. ``ArmCompensation``; a planned reference already contains the arms' effect);
        the lean bias in every law.
        """
        off = self.lean_bias + (0.0 if lean_offset is None else np.asarray(lean_offset, dtype=float))
        p = np.asarray(p, dtype=float)
        v = np.asarray(v, dtype=float)
        self.events = []
        if self.mode == "off":
            return None
        if self.intent is not None and self.mode == "station_keep":
            if self.intent.push_detected(v):
                self.events.append(f"hard push detected (speed {math.hypot(v[0], v[1]):.3f} m/s): "
                                   "yielding, new station point where the robot stops")
                self.stop(p, v)
        if self.mode == "stopping":
            settled = self.intent.settled(t, v) if self.intent is not None else \
                math.hypot(v[0], v[1]) < 0.02
            if settled and math.hypot(*self.v_ref) < 1e-3:
                self.keep_station(p)
                self.events.append(f"stopped: station point moved to ({p[0]:.3f}, {p[1]:.3f})")
        if self.mode == "station_keep":
            err = saturate_norm(self.station - p, self.lim.max_position_error)
            self._integrate_bias(err, v, dt)
            lean = off + self.kp * err - self.kd * v
            return self._saturate(lean, self.lim.max_lean)
        if self.mode == "compliant":
            return self._saturate(off - self.compliance * self.kd * v, self.lim.max_lean)
        if self.mode in ("velocity", "stopping"):
            self._velocity_reference(dt)
            integral = self.x_ref - p
            clipped = saturate_norm(integral, self.lim.max_position_error)
            self.x_ref = p + clipped
            a_ff = self.a_ref
            if self.frame_rate and self.mode == "velocity":
                a_ff = a_ff + self.frame_rate * np.array([-self.v_ref[1], self.v_ref[0]])
            lean_ff = a_ff / self.k_acc
            lean = off + lean_ff + self.kd * (self.v_ref - v) + self.kp * clipped
            return self._saturate(lean, self.lim.max_lean)
        if self.mode == "trajectory":
            ref = self.reference
            tau = t - self.ref_t0
            pos, vel, _acc, ang, rate, accel = ref.sample(tau)
            plan = np.array([ang[1], -ang[0]])           # [roll, pitch] -> plane leans
            plan_rate = np.array([rate[1], -rate[0]])
            plan_accel = np.array([accel[1], -accel[0]])
            comp = saturate_norm(self.kp * (pos - p) + self.kd * (vel - v), self.lim.max_compensation)
            if tau >= ref.duration:
                self.keep_station(ref.position[-1])
                self.events.append("reference trajectory finished; keeping station at its end")
                plan_rate = plan_accel = None
            return self._saturate(plan + comp + self.lean_bias, self.lim.max_lean_trajectory,
                                  plan_rate, plan_accel)
        raise ValueError(f"unknown outer-loop mode {self.mode!r}")

    def _saturate(self, lean, limit, rate=None, accel=None) -> AngleCommand:
        sat = saturate_norm(lean, limit)
        self.saturated = bool(math.hypot(*lean) > limit)
        return _lean_to_cmd(sat, rate, accel)
