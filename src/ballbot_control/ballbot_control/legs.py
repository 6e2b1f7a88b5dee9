"""Leg controller and the rest/balance transitions (thesis 3.5, Fig. 3.20), ROS-free.

Leg laws (per leg, leg position s in m, 0 = retracted, positive speed extends):

* legs up: PI velocity control at ``-up_speed`` until the motor stalls at the body
  (the measured speed stays below ``stall_speed`` for ``stall_time``, or s ~ 0);
* legs down: outer PD on the leg position toward ``c_leg + down_overtravel`` giving a
  speed reference limited to ``down_speed``, inner PI velocity loop; each leg stops
  when its hoof switch closes;
* legs adjust: with all hoofs down the leg positions set the body tilt,
  s ~ K_leg [roll, pitch] + c_leg (heading frame); a PID on the tilt error gives a tilt
  rate, mapped to leg speeds through K_leg (a leg that lost contact extends slowly).

Phases and the published mode (BallbotState.MODE_*):

    REST          -- "rest"          legs down, balancing off
    ADJUST        -- "rest"          legs-adjust to the desired (zero) tilt, balancing off
    STANDING_UP   -- "standing_up"   balancing on, legs up
    BALANCING     -- target mode     "balance" | "station_keep" | "velocity" | "navigate" |
                                     "learn" | "repeat" | "teleop"
    SITTING_DOWN  -- "sitting_down"  balancing on, legs down until all hoofs touch
    WATCHDOG      -- "watchdog"      a watchdog tripped (hw_sim: no motor commands; or the
                                     IMU went stale): balancing off, legs down, latched
    FALLEN        -- "fallen"        hw_sim says fallen; only a reset recovers

A watchdog trip is latched: the phase stays WATCHDOG (whatever the status does
meanwhile) until the status has been ``ok`` for ``watchdog_recovery_time`` with every
hoof on the floor; then it is REST, and that recovery is reported as an event. The
robot then rests until a new request: a mode the user set is never replaced by another
one silently.

(ADJUST publishes "rest" because the balance controller turns on exactly in the
balancing modes, and "standing_up" means balancing with the legs going up.)
Requests (``request``) that are unsafe now are refused with the reason.

Teleoperation (``cmd_vel``): a cmd_vel while balancing in ``balance`` or
``station_keep`` switches the target mode to ``teleop`` (velocity control with the
twist in the body's heading frame, the ROS teleop convention); once no cmd_vel has
come for ``teleop_timeout`` the mode returns to the one it came from, where the outer
loop stops the robot and keeps station. In ``velocity`` (requested with set_mode) the
cmd_vel is the outer loop's, in the odom frame. In any other mode it is refused, and
the reason is reported once per burst of cmd_vel (or when it changes).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .pid import clamp

__all__ = ["LegInputs", "LegParams", "LegController", "TARGET_MODES", "REQUESTABLE", "TELEOP",
           "TELEOP_FROM"]

#: the balancing modes a request can ask for (the mode once the legs are up)
TARGET_MODES = ("balance", "station_keep", "velocity", "navigate", "learn", "repeat")
REQUESTABLE = ("rest",) + TARGET_MODES
#: the mode a cmd_vel switches to (not requestable: cmd_vel starts it, its timeout ends it)
TELEOP = "teleop"
#: the modes a cmd_vel takes over (teleoperation returns to the one it came from)
TELEOP_FROM = ("balance", "station_keep")


@dataclass
class LegInputs:
    t: float                              # s
    tilt: tuple[float, float]             # (roll, pitch) rad, the body's heading frame
    tilt_rate: tuple[float, float]        # rad/s
    leg_position: tuple[float, float, float]
    hoof_contact: tuple[bool, bool, bool]
    speed: float = 0.0                    # m/s ball speed
    status: str = "ok"                    # hw_sim status: ok | watchdog | fallen


@dataclass
class LegParams:
    """Leg controller settings (leg_controller.yaml) and the legs-adjust map (robot)."""
    K_leg: np.ndarray                     # (3, 2) m/rad
    c_leg: np.ndarray                     # (3,) m
    max_length: float                     # m, fully extended
    max_speed: float                      # m/s command limit
    up_speed: float                       # m/s, legs-up retraction speed
    down_speed: float                     # m/s, legs-down speed limit
    down_overtravel: float                # m beyond c_leg the position loop aims at
    down_kp: float                        # 1/s, position loop
    vel_kp: float                         # velocity loop (dimensionless)
    vel_ki: float                         # 1/s
    stall_speed: float                    # m/s
    stall_time: float                     # s
    retracted_tolerance: float            # m
    adjust_enabled: bool
    adjust_kp: float                      # 1/s
    adjust_ki: float                      # 1/s^2
    adjust_kd: float
    adjust_tolerance: float               # rad
    adjust_settle_time: float             # s
    adjust_timeout: float                 # s
    adjust_contact_speed: float           # m/s, a leg that lost its hoof contact extends
    max_stand_tilt: float                 # rad, refuse standing up beyond
    max_rest_speed: float                 # m/s, refuse resting above
    max_rest_tilt: float                  # rad
    sit_timeout: float                    # s, legs down without all contacts: a fault
    watchdog_recovery_time: float         # s of status ok with all hoofs down ending WATCHDOG
    teleop_timeout: float                 # s without cmd_vel ending teleoperation
    initial_mode: str                     # auto | rest | a TARGET_MODES mode


class _LegVelocityLoop:
    """PI velocity control of one screw: command = v_ref + kp e + ki int e."""

    def __init__(self):
        self.integral = 0.0
        self.prev_s: float | None = None
        self.speed = 0.0

    def measure(self, s: float, dt: float) -> float:
        if self.prev_s is not None and dt > 0:
            self.speed = (s - self.prev_s) / dt
        self.prev_s = s
        return self.speed

    def command(self, v_ref: float, kp: float, ki: float, limit: float, dt: float) -> float:
        e = v_ref - self.speed
        u = v_ref + kp * e + ki * self.integral
        if abs(u) < limit or u * e < 0:
            self.integral = clamp(self.integral + e * dt, limit / max(ki, 1e-9))
        return clamp(v_ref + kp * e + ki * self.integral, limit)

    def reset_integral(self):
        self.integral = 0.0


class LegController:
    def __init__(self, params: LegParams):
        self.p = params
        self.phase = "INIT"
        self.target_mode = "balance"
        self.loops = [_LegVelocityLoop() for _ in range(3)]
        self.phase_t0 = 0.0
        self.last_t: float | None = None
        self.stall_since = [None, None, None]
        self.adjust_int = np.zeros(2)
        self.adjust_prev_err: np.ndarray | None = None
        self.adjust_ok_since: float | None = None
        self.fault = ""
        self.events: list[str] = []
        self.queued: list[str] = []              # events between steps (cmd_vel): the next step's
        self.last_inputs: LegInputs | None = None
        self.ok_since: float | None = None       # WATCHDOG: status ok, hoofs down since
        self.transition_log: list[tuple[float, str, str]] = []
        self.teleop_return = "station_keep"      # the mode teleoperation came from
        self.cmd_vel_t: float | None = None      # s, the last cmd_vel
        self.cmd_vel_refusal = ""                # the reason reported for this burst

    # ----------------------------------------------------------------- mode
    @property
    def mode(self) -> str:
        return {"INIT": "rest", "REST": "rest", "ADJUST": "rest", "STANDING_UP": "standing_up",
                "SITTING_DOWN": "sitting_down", "WATCHDOG": "watchdog",
                "FALLEN": "fallen"}.get(self.phase, self.target_mode)

    @property
    def balancing(self) -> bool:
        return self.phase in ("STANDING_UP", "BALANCING", "SITTING_DOWN")

    def _enter(self, phase: str, t: float, why: str) -> None:
        if phase != self.phase:
            self.transition_log.append((t, self.phase, phase))
            self.events.append(f"{self.phase} -> {phase}: {why}")
        self.phase = phase
        self.phase_t0 = t
        self.stall_since = [None, None, None]
        for loop in self.loops:
            loop.reset_integral()
        if phase == "WATCHDOG":
            self.ok_since = None
        if phase == "ADJUST":
            self.adjust_int = np.zeros(2)
            self.adjust_prev_err = None
            self.adjust_ok_since = None

    def reinitialize(self, inp: LegInputs, why: str = "start") -> None:
        """Choose the phase from the measured state (start-up, simulator reset)."""
        mode = self.p.initial_mode
        if mode == "auto":
            mode = "rest" if any(inp.hoof_contact) else "balance"
        if inp.status in ("fallen",):
            self._enter("FALLEN", inp.t, f"{why}: hw_sim reports {inp.status}")
        elif mode == "rest":
            self._enter("REST", inp.t, f"{why}: legs on the floor")
        else:
            self.target_mode = mode if mode in TARGET_MODES else "balance"
            self._enter("BALANCING", inp.t, f"{why}: balancing, legs up")

    # ----------------------------------------------------------------- requests
    def request(self, mode: str, inp: LegInputs | None = None) -> tuple[bool, str]:
        """Serve set_mode: (success, message)."""
        inp = inp or self.last_inputs
        if mode not in REQUESTABLE:
            return False, f"unknown mode {mode!r}; expected one of {', '.join(REQUESTABLE)}"
        if inp is None:
            return False, "no state received yet"
        if self.phase == "FALLEN" or inp.status == "fallen":
            return False, "the robot has fallen (hw_sim status 'fallen'); reset the simulation first"
        if inp.status == "watchdog" or (self.phase == "WATCHDOG" and mode != "rest"):
            return False, ("refused: the watchdog tripped (motors off, legs down); it clears "
                           "once the robot rests on its legs with the motors answering again")
        if self.phase == "WATCHDOG":
            self._enter("REST", inp.t, "rest requested after a watchdog trip")
            return True, "watchdog cleared on request; at rest"
        tilt = float(np.hypot(*inp.tilt))
        t = inp.t
        if mode == "rest":
            if self.phase in ("REST", "INIT"):
                return True, "already at rest"
            if self.phase == "ADJUST":
                self._enter("REST", t, "rest requested during legs-adjust")
                return True, "legs-adjust aborted; at rest"
            if self.phase == "SITTING_DOWN":
                return True, "already sitting down"
            if inp.speed > self.p.max_rest_speed:
                return False, (f"refused: moving too fast to put the legs down "
                               f"({inp.speed:.3f} m/s > {self.p.max_rest_speed:.3f} m/s)")
            if tilt > self.p.max_rest_tilt:
                return False, (f"refused: body lean {math.degrees(tilt):.1f} deg exceeds "
                               f"{math.degrees(self.p.max_rest_tilt):.1f} deg for sitting down")
            self._enter("SITTING_DOWN", t, "rest requested")
            return True, "sitting down: legs down, balancing off when all hoofs touch"
        # a balancing mode
        if self.phase == "BALANCING":
            if mode == self.target_mode == "repeat":
                return True, "already repeating (set another mode first to repeat again)"
            self.target_mode = mode
            return True, f"mode {mode}"
        if self.phase in ("ADJUST", "STANDING_UP"):
            self.target_mode = mode
            return True, f"standing up, then {mode}"
        if self.phase == "SITTING_DOWN":
            return False, "refused: sitting down in progress; request again at rest"
        # REST / INIT
        if not all(inp.hoof_contact):
            return False, ("refused: not all hoofs are on the floor "
                           f"(contacts {list(map(bool, inp.hoof_contact))}); cannot stand up safely")
        if tilt > self.p.max_stand_tilt:
            return False, (f"refused: body tilt {math.degrees(tilt):.1f} deg exceeds "
                           f"{math.degrees(self.p.max_stand_tilt):.1f} deg for standing up")
        self.target_mode = mode
        self.fault = ""
        if self.p.adjust_enabled:
            self._enter("ADJUST", t, f"{mode} requested")
            return True, f"standing up (legs-adjust, balance on, legs up), then {mode}"
        self._enter("STANDING_UP", t, f"{mode} requested (legs-adjust disabled)")
        return True, f"standing up (balance on, legs up), then {mode}"

    # ----------------------------------------------------------------- teleoperation
    def _cmd_vel_refusal(self) -> str:
        """Why a cmd_vel is not taken in the current phase and mode ("" when it is)."""
        phase, mode = self.phase, self.target_mode
        if phase in ("INIT", "REST", "ADJUST"):
            return "resting on the legs: set_mode balance (or station_keep) to stand up first"
        if phase == "STANDING_UP":
            return "standing up: cmd_vel is taken once balancing"
        if phase == "SITTING_DOWN":
            return "sitting down"
        if phase == "WATCHDOG":
            return "the watchdog tripped (motors off)"
        if phase == "FALLEN":
            return "the robot has fallen"
        if mode == "navigate":
            return ("navigating: the navigator drives (cancel the goal or set_mode "
                    "station_keep to teleoperate)")
        if mode == "learn":
            return "learning a path: the robot follows pushes (set_mode station_keep to teleoperate)"
        if mode == "repeat":
            return "repeating the learned path (set_mode station_keep to teleoperate)"
        return ""

    def cmd_vel(self, t: float | None = None) -> tuple[bool, str]:
        """A cmd_vel arrived at simulated time ``t`` (s; default: the last tick's):
        (taken, why not). Starts teleoperation from balance or station_keep."""
        if t is None:
            t = self.last_t if self.last_t is not None else 0.0
        new_burst = self.cmd_vel_t is None or t - self.cmd_vel_t > self.p.teleop_timeout
        self.cmd_vel_t = t
        why = self._cmd_vel_refusal()
        if why:
            if new_burst or why != self.cmd_vel_refusal:
                self.queued.append(f"cmd_vel ignored: {why}")
            self.cmd_vel_refusal = why
            return False, why
        self.cmd_vel_refusal = ""
        if self.target_mode in TELEOP_FROM:
            self.teleop_return = self.target_mode
            self.target_mode = TELEOP
            self.transition_log.append((t, self.teleop_return, TELEOP))
            self.queued.append(f"cmd_vel: teleoperation from {self.teleop_return} (velocity "
                               f"control, twist in the heading frame; stops after "
                               f"{self.p.teleop_timeout:g} s without cmd_vel)")
            return True, "teleoperation"
        return True, self.target_mode                    # teleop or velocity

    def _check_teleop_timeout(self, t: float) -> None:
        if self.phase != "BALANCING" or self.target_mode != TELEOP:
            return
        if self.cmd_vel_t is None or t - self.cmd_vel_t > self.p.teleop_timeout:
            self.target_mode = self.teleop_return
            self.transition_log.append((t, TELEOP, self.target_mode))
            self.events.append(f"teleoperation ended: no cmd_vel for {self.p.teleop_timeout:g} s; "
                               f"stopping, then keeping station ({self.target_mode})")

    # ----------------------------------------------------------------- the loop
    def step(self, inp: LegInputs) -> np.ndarray:
        """Leg speed commands (m/s) for this period."""
        self.events, self.queued = self.queued, []
        dt = 0.0 if self.last_t is None else inp.t - self.last_t
        if self.last_t is not None and dt < 0:
            for loop in self.loops:
                loop.prev_s = None
            self.reinitialize(inp, "time went back (simulator reset)")
            dt = 0.0
        self.last_t = inp.t
        self.last_inputs = inp
        for loop, s in zip(self.loops, inp.leg_position):
            loop.measure(s, dt)
        if self.phase == "INIT":
            self.reinitialize(inp)
        if inp.status == "fallen" and self.phase != "FALLEN":
            self._enter("FALLEN", inp.t, "hw_sim reports fallen")
        elif self.phase == "FALLEN" and inp.status == "ok":
            self.reinitialize(inp, "hw_sim status ok again")
        elif inp.status == "watchdog" and self.phase not in ("WATCHDOG", "FALLEN"):
            self._enter("WATCHDOG", inp.t, f"watchdog tripped in mode {self.mode!r}: motors "
                                           "off, legs down; latched")
        self._check_teleop_timeout(inp.t)
        handler = getattr(self, "_" + self.phase.lower())
        return np.clip(handler(inp, dt), -self.p.max_speed, self.p.max_speed)

    def _fallen(self, inp, dt):
        return np.zeros(3)

    def _watchdog(self, inp, dt):
        """Legs down (the motors are off); leave for REST only after ``ok`` with every
        hoof down for ``watchdog_recovery_time`` (hysteresis: no flapping)."""
        p = self.p
        if inp.status == "ok" and all(inp.hoof_contact):
            if self.ok_since is None:
                self.ok_since = inp.t
            if inp.t - self.ok_since >= p.watchdog_recovery_time:
                self._enter("REST", inp.t, "watchdog recovered: motors answering and resting "
                                           "on the legs; set_mode to stand up again")
                return np.zeros(3)
        else:
            self.ok_since = None
        out = np.zeros(3)
        for i, s in enumerate(inp.leg_position):
            if not inp.hoof_contact[i] and s < p.max_length:
                out[i] = p.down_speed
        return out

    def _rest(self, inp, dt):
        # At rest with no hoof on the floor the robot stands on its ball alone (put there
        # by a simulator reset, or lifted): it must balance, so re-read the state.
        if not any(inp.hoof_contact) and inp.t - self.phase_t0 > 2 * max(dt, 1e-3):
            self.reinitialize(inp, "no hoof contact while resting")
            return np.zeros(3)
        # keep every hoof on the floor while resting (the body settles after balance off)
        out = np.zeros(3)
        for i in range(3):
            if not inp.hoof_contact[i] and inp.leg_position[i] < self.p.max_length:
                out[i] = self.p.adjust_contact_speed
        return out

    def _balancing(self, inp, dt):
        # All hoofs down with the legs extended while balancing: put on its legs (reset)
        if all(inp.hoof_contact) and min(inp.leg_position) > 0.5 * float(np.min(self.p.c_leg)):
            self._enter("REST", inp.t, "on the legs while balancing (all hoofs down, legs out)")
        return np.zeros(3)

    def _adjust(self, inp, dt):
        p = self.p
        if not any(inp.hoof_contact):
            self.fault = "legs-adjust: no hoof on the floor"
            self._enter("REST", inp.t, self.fault)
            return np.zeros(3)
        err = -np.asarray(inp.tilt, dtype=float)           # desired tilt is zero
        if dt > 0:
            self.adjust_int = np.clip(self.adjust_int + err * dt, -0.05, 0.05)
        rate = -np.asarray(inp.tilt_rate, dtype=float)
        omega = p.adjust_kp * err + p.adjust_ki * self.adjust_int + p.adjust_kd * rate
        v = p.K_leg @ omega
        for i in range(3):
            if not inp.hoof_contact[i]:
                v[i] = max(v[i], p.adjust_contact_speed)
        if float(np.max(np.abs(err))) < p.adjust_tolerance and all(inp.hoof_contact):
            if self.adjust_ok_since is None:
                self.adjust_ok_since = inp.t
            if inp.t - self.adjust_ok_since >= p.adjust_settle_time:
                self._enter("STANDING_UP", inp.t, "legs-adjust done: body level")
                return np.zeros(3)
        else:
            self.adjust_ok_since = None
        if inp.t - self.phase_t0 > p.adjust_timeout:
            self.fault = (f"legs-adjust did not level the body within {p.adjust_timeout:.1f} s "
                          f"(tilt {np.degrees(inp.tilt)} deg); standing up anyway")
            self._enter("STANDING_UP", inp.t, self.fault)
            return np.zeros(3)
        return v

    def _standing_up(self, inp, dt):
        p = self.p
        out = np.zeros(3)
        done = 0
        for i, (loop, s) in enumerate(zip(self.loops, inp.leg_position)):
            stalled = s <= p.retracted_tolerance
            if abs(loop.speed) < p.stall_speed and inp.t - self.phase_t0 > p.stall_time:
                if self.stall_since[i] is None:
                    self.stall_since[i] = inp.t
                stalled = stalled or inp.t - self.stall_since[i] >= p.stall_time
            else:
                self.stall_since[i] = None
            if stalled:
                done += 1
                continue
            out[i] = loop.command(-p.up_speed, p.vel_kp, p.vel_ki, p.max_speed, dt)
        if done == 3:
            self._enter("BALANCING", inp.t, "legs up (motors stalled at the body)")
        return out

    def _sitting_down(self, inp, dt):
        p = self.p
        out = np.zeros(3)
        for i, (loop, s) in enumerate(zip(self.loops, inp.leg_position)):
            if inp.hoof_contact[i]:
                continue
            target = float(p.c_leg[i]) + p.down_overtravel
            v_ref = clamp(p.down_kp * (target - s), p.down_speed)
            out[i] = loop.command(v_ref, p.vel_kp, p.vel_ki, p.max_speed, dt)
        if all(inp.hoof_contact):
            self._enter("REST", inp.t, "all hoofs on the floor: balancing off")
        elif inp.t - self.phase_t0 > p.sit_timeout:
            self.fault = f"legs down: hoofs {list(inp.hoof_contact)} after {p.sit_timeout:.0f} s"
        return out
