"""Physical human-robot interaction (thesis 3.6) in the one-process closed loop, ROS-free.

* ``LearnRepeatAgent``: the shape_planner node's learn and repeat
  (``ballbot_planner.learn_repeat.LearnRepeat``) as a closed-loop agent: it sees each
  period's estimated state, records while learning, and hands the repeat's plan to the
  stack (the node publishes it on ``reference_trajectory``).
* Scenarios, each returning its figures (every one measured on the simulator's ground
  truth): ``learn_repeat_l`` (an L pushed, then repeated), ``teleop`` (a scripted twist
  sequence), ``ramp_station`` (station keeping on an inclined floor), ``wall`` (driving
  into a wall), ``shove_and_kick`` (pushes at the shoulder and at the ball).
``bench/phri.py`` reports them; the tests assert on them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ballbot_control.outer_loop import Reference
from ballbot_dynamics.config import node_defaults

from .closed_loop import ClosedLoop, CmdVel, Mode, Push, make_simulator, make_stack

__all__ = ["LearnRepeatAgent", "learn_repeat_l", "teleop", "TeleopSegment", "ramp_station",
           "wall", "wall_map", "shove_and_kick", "PUSHES"]


def _reference(arrays) -> Reference:
    return Reference(arrays.t, arrays.position, arrays.velocity, arrays.acceleration,
                     arrays.body_angles, arrays.body_rates, arrays.body_accels)


class LearnRepeatAgent:
    """The shape_planner node's learn and repeat beside the control stack."""

    def __init__(self, overrides: dict | None = None):
        from ballbot_dynamics import load_model
        from ballbot_planner.learn_repeat import LearnRepeat
        from ballbot_planner.planning_service import PlanningService, ServiceConfig
        values = {**node_defaults("ballbot_planner", "shape_planner"), **(overrides or {})}
        config = ServiceConfig.from_values(values)
        planner = PlanningService(config).planner(values["repeat.model"],
                                                  config.default_sample_period)
        self.core = LearnRepeat.from_values(values, planner)
        self.plans: list = []            # (t, RepeatPlan) handed to the stack
        self.errors: list = []           # (t, text) repeats refused

    def tick(self, loop: ClosedLoop, commands) -> None:
        s = commands.state
        plan = self.core.observe(s.stamp_ns * 1e-9, s.x, s.y, s.mode)
        if plan is not None:
            loop.stack.follow(_reference(plan.reference))
            self.plans.append((loop.t, plan))
            loop.events.append((loop.t, "shape_planner", plan.message))
        elif self.core.error and s.mode == "repeat" and not self.errors:
            self.errors.append((loop.t, self.core.error))
            loop.events.append((loop.t, "shape_planner", f"repeat refused: {self.core.error}"))


def _loop(seed: int = 0, hw: dict | None = None, controllers: dict | None = None,
          agents=(), legs_down: bool = False) -> ClosedLoop:
    sim = make_simulator(seed=seed, legs_down=legs_down, overrides=hw)
    return ClosedLoop(sim, make_stack(sim, True, controllers), agents=agents)


# ------------------------------------------------------------------------------ learn
def learn_repeat_l(leg_x: float = 1.2, leg_y: float = 0.8, force: float = 30.0,
                   seed: int = 0) -> dict:
    """Push the robot along an L in learn mode (a steady push along +x, then along +y,
    each long enough for the leg), then repeat it: the figures compare the repeated
    ball path (truth, map) with the one recorded while learning."""
    agent = LearnRepeatAgent()
    loop = _loop(seed, agents=[agent])
    speed = 0.32 * force / 30.0                      # m/s a steady push gives (learn_damping 1)
    tx, ty = leg_x / speed, leg_y / speed
    t_y = 2.0 + tx + 3.0
    t_repeat = t_y + ty + 3.0
    loop.run_until(t_repeat, [(1.0, Mode("learn")), (2.0, Push(force, 0.0, tx)),
                              (t_y, Push(0.0, force, ty))])
    i_learn = _first(loop, lambda k: loop.rec.mode[k] == "learn")
    learned_xy = _truth_xy(loop, i_learn, len(loop.rec.t))
    loop.apply(Mode("repeat"))
    loop.run_until(t_repeat + 0.2)
    if not agent.plans:
        raise RuntimeError(f"no repeat plan: {agent.errors}")
    t_plan, plan = agent.plans[0]
    t_fwd = t_plan + plan.forward_start
    loop.run_until(t_plan + plan.reference.duration + 3.0)
    log = loop.log()
    from ballbot_planner.learn_repeat import path_deviation
    fwd = log.window(t_fwd, math.inf)
    repeated = np.stack([log.truth["x"][fwd], log.truth["y"][fwd]], 1)
    dev = path_deviation(repeated, learned_xy)
    back_dev = path_deviation(learned_xy, repeated)
    recorded = agent.core.recorder.path
    return {"rms_deviation_m": float(np.sqrt(np.mean(dev ** 2))),
            "max_deviation_m": float(np.max(dev)),
            "rms_coverage_m": float(np.sqrt(np.mean(back_dev ** 2))),
            "learned_length_m": float(recorded.length), "recorded_points": len(recorded),
            "legs": len(plan.legs), "repeat_duration_s": plan.reference.duration,
            "forward_start_s": plan.forward_start, "fallen": log.fallen,
            "peak_lean_deg": float(np.degrees(np.max(log.lean()))),
            "learned": learned_xy, "repeated": repeated, "log": log, "plan": plan}


def _first(loop: ClosedLoop, predicate) -> int:
    for k in range(len(loop.rec.t)):
        if predicate(k):
            return k
    raise ValueError("no such tick")


def _truth_xy(loop: ClosedLoop, i0: int, i1: int) -> np.ndarray:
    return np.stack([loop.rec.truth["x"][i0:i1], loop.rec.truth["y"][i0:i1]], 1).astype(float)


# ------------------------------------------------------------------------------ teleop
@dataclass(frozen=True)
class TeleopSegment:
    """cmd_vel (vx, vy m/s heading frame, wz rad/s) at ``rate`` Hz for ``duration`` s."""
    vx: float
    vy: float
    wz: float
    duration: float


TELEOP_SEQUENCE = (TeleopSegment(0.4, 0.0, 0.0, 4.0), TeleopSegment(0.0, 0.3, 0.5, 4.0),
                   TeleopSegment(0.3, 0.0, 0.0, 4.0))


def teleop(segments=TELEOP_SEQUENCE, rate: float = 20.0, start: float = 2.0, seed: int = 0,
           settle: float = 2.0, stop_speed: float = 0.05) -> dict:
    """A scripted twist sequence as teleop_twist_* publish it (``rate`` Hz while a key is
    held), then silence. Figures per segment: the largest heading-frame velocity error
    from 2 s after the segment's start to its end, relative to the commanded speed;
    after the last twist: when the mode leaves teleop (the timeout), when the ball first
    slows below ``stop_speed`` and when it stays below it."""
    events, t = [], start
    for seg in segments:
        n = int(round(seg.duration * rate))
        events += [(t + i / rate, CmdVel(seg.vx, seg.vy, seg.wz)) for i in range(n)]
        t += seg.duration
    last = events[-1][0]
    loop = _loop(seed)
    loop.run_until(last + settle + 1.0, events)
    log = loop.log()
    h, vx, vy = log.truth["heading"], log.truth["vx"], log.truth["vy"]
    forward, left = np.cos(h) * vx + np.sin(h) * vy, -np.sin(h) * vx + np.cos(h) * vy
    out = {"segments": []}
    t = start
    for seg in segments:
        m = log.window(t + 2.0, t + seg.duration)
        speed = math.hypot(seg.vx, seg.vy)
        err = np.hypot(forward[m] - seg.vx, left[m] - seg.vy)
        rate_err = np.abs(log.truth["yaw_rate"][m] - seg.wz)
        out["segments"].append({"command": (seg.vx, seg.vy, seg.wz),
                                "max_velocity_error": float(np.max(err) / speed),
                                "max_yaw_rate_error": float(np.max(rate_err))})
        t += seg.duration
    timeout = node_defaults("ballbot_control", "leg_controller")["teleop_timeout"]
    modes = log.mode_changes()
    ended = [tm for tm, m in modes if tm > last and m != "teleop"]
    speed = np.hypot(vx, vy)
    after = log.t >= last + timeout
    below = np.nonzero(after & (speed < stop_speed))[0]
    above = np.nonzero(after & (speed >= stop_speed))[0]
    out.update({
        "timeout_s": timeout, "last_cmd_vel_s": last,
        "teleop_end_after_timeout_s": (ended[0] - last - timeout) if ended else math.nan,
        "first_below_stop_speed_s": float(log.t[below[0]] - last - timeout) if below.size else math.nan,
        "settled_below_stop_speed_s": float(log.t[above[-1]] - last - timeout + log.t[1] - log.t[0])
        if above.size else 0.0,
        "speed_at_timeout": float(np.interp(last + timeout, log.t, speed)),
        "peak_speed_after_timeout": float(np.max(speed[after])),
        "final_mode": log.mode[-1], "fallen": log.fallen, "log": log,
        "events": [e for e in log.events if e[1] in ("leg_controller", "outer_loop")]})
    return out


# ------------------------------------------------------------------------------ ramps
def ramp_station(incline_deg: float = 4.0, direction: float = 0.0, seconds: float = 60.0,
                 seed: int = 0, drive: bool = True) -> dict:
    """Stand up from rest on a ramp (``incline_deg`` rising towards ``direction`` rad),
    keep station for ``seconds``, then (``drive``) teleoperate up, down and across it.
    Figures: the ball's largest and RMS distance from the station point over the
    station keeping (truth; the station point taken to the map frame through the
    estimate's offset when station keeping starts), the lean from the vertical and from
    the floor normal it needed, the lean bias the outer loop holds, the analytic lean,
    and the velocity errors driving on the ramp."""
    from ballbot_dynamics import load_params
    from ballbot_hw_sim.floor import Floor
    incline = math.radians(incline_deg)
    loop = _loop(seed, hw={"floor.incline": incline, "floor.incline_direction": direction},
                 legs_down=True)
    loop.run_until(1.0)
    loop.apply(Mode("station_keep"))
    loop.run_until(30.0)                               # stands up within a few seconds
    modes = _changes(loop)
    t0 = next(t for t, m in modes if m == "station_keep")
    loop.run_until(t0 + seconds)
    rec = loop.rec
    k0 = int(np.searchsorted(rec.t, t0))
    station = loop.stack.outer.loop.station
    offset = np.array([rec.truth["x"][k0] - rec.est["x"][k0], rec.truth["y"][k0] - rec.est["y"][k0]])
    truth = _truth_xy(loop, k0, len(rec.t))
    dist = np.hypot(*(truth - (station + offset)).T)
    pitch = np.asarray(rec.truth["pitch"][k0:], float)
    roll = np.asarray(rec.truth["roll"][k0:], float)
    uphill = np.array([math.cos(direction), math.sin(direction)])
    # lean into the slope (plane leans [pitch, -roll] along the uphill direction; yaw0 = 0)
    lean_vertical = float(np.mean(np.stack([pitch, -roll], 1) @ uphill))
    p = load_params("ballbot_3d")
    out = {"incline_deg": incline_deg, "station_seconds": seconds,
           "max_station_error_m": float(dist.max()), "rms_station_error_m": float(np.sqrt(np.mean(dist ** 2))),
           "lean_from_vertical_deg": math.degrees(lean_vertical),
           "lean_from_floor_normal_deg": math.degrees(lean_vertical + incline),
           "lean_bias_deg": math.degrees(float(loop.stack.outer.loop.lean_bias @ uphill)),
           "static_lean_deg": math.degrees(Floor.static_lean(incline, p["m_b"] + p["m_w"], p["r"],
                                                             p["m_b"], p["l"])),
           "stood_up_s": t0, "fallen": loop.sim.status == "fallen",
           "events": [e for e in loop.events if "slope" in e[2]]}
    if drive:
        segments = (TeleopSegment(0.3 * uphill[0], 0.3 * uphill[1], 0.0, 4.0),
                    TeleopSegment(-0.3 * uphill[0], -0.3 * uphill[1], 0.0, 4.0),
                    TeleopSegment(-0.3 * uphill[1], 0.3 * uphill[0], 0.0, 4.0))
        out["drive"] = _drive(loop, segments, loop.t + 1.0)
        out["fallen"] = loop.sim.status == "fallen"
    return out


def _changes(loop: ClosedLoop) -> list:
    out, last = [], None
    for t, m in zip(loop.rec.t, loop.rec.mode):
        if m != last:
            out.append((float(t), m))
            last = m
    return out


def _drive(loop: ClosedLoop, segments, start: float, rate: float = 20.0, settle: float = 3.0) -> dict:
    """Teleoperate ``segments`` (heading frame) from ``start``; the largest velocity error
    of each, relative to its speed, from 2 s after its start to its end (truth)."""
    events, t = [], start
    for seg in segments:
        n = int(round(seg.duration * rate))
        events += [(t + i / rate, CmdVel(seg.vx, seg.vy, seg.wz)) for i in range(n)]
        t += seg.duration
    loop.run_until(t + settle, events)
    rec, errors, t = loop.rec, [], start
    tt = np.asarray(rec.t)
    h, vx, vy = (np.asarray(rec.truth[k], float) for k in ("heading", "vx", "vy"))
    forward, left = np.cos(h) * vx + np.sin(h) * vy, -np.sin(h) * vx + np.cos(h) * vy
    for seg in segments:
        m = (tt >= t + 2.0) & (tt <= t + seg.duration)
        err = np.hypot(forward[m] - seg.vx, left[m] - seg.vy) / math.hypot(seg.vx, seg.vy)
        errors.append(float(err.max()))
        t += seg.duration
    return {"max_velocity_errors": errors, "final_mode": rec.mode[-1]}


# ------------------------------------------------------------------------------ collisions
WALL_X = 1.5                     # m, map frame: the face of the test wall


def wall_map():
    """A 6 m x 4 m floor with a 0.2 m thick wall whose face is at x = WALL_X."""
    from ballbot_hw_sim.maps import OccupancyMap
    res = 0.05
    data = np.zeros((80, 120), np.int8)              # origin (-2, -2)
    col = int(round((WALL_X + 2.0) / res))
    data[:, col:col + 4] = 100
    return OccupancyMap(data, res, (-2.0, -2.0, 0.0), source="wall")


def wall(speed: float, gap: float = 0.6, push_on: float = 1.5, seed: int = 0,
         grid=None) -> dict:
    """Drive into a wall at ``speed`` m/s: teleoperated at that speed, the robot is put
    rolling at it with its body ``gap`` m from the wall (a rolling start, so that it hits
    the wall at that speed: from rest the velocity loop overshoots on the way, to 1.4
    m/s for a 1 m/s command), and the twist goes on for
    ``push_on`` s after it would reach the wall, then stops. Outcome: ``recovered``
    (balancing and at rest again) or ``fallen`` (and the simulator's report), with the
    speed at the first contact, the peak contact force and penetration and lean."""
    from ballbot_dynamics.robot import load_robot
    from ballbot_hw_sim.sim_config import sim_config
    from ballbot_hw_sim.simulator import Simulator
    from .closed_loop import Reset
    values = {"model": "ballbot_3d", "control_rate": 200, "physics_rate": 1000, "seed": seed,
              "initial.legs_down": False, "initial.x": 0.0, "initial.y": 0.0}
    sim = Simulator(sim_config(values), grid=wall_map() if grid is None else grid)
    loop = ClosedLoop(sim, make_stack(sim, True), stop_when_fallen=False)
    x0 = WALL_X - load_robot("ballbot_3d").body_radius - gap
    t_contact = 1.0 + gap / speed
    t_end = t_contact + push_on
    events = [(t, CmdVel(speed, 0.0, 0.0)) for t in np.arange(0.5, t_end, 0.05)]
    events.append((1.0, Reset(x0, 0.0, vx=speed)))
    loop.run_until(t_end + 4.0, events)
    log = loop.log()
    finite = all(np.all(np.isfinite(v)) for v in log.truth.values()) and np.all(np.isfinite(log.contact))
    touching = np.nonzero(log.contact[:, 0] > 0)[0]
    before = touching[0] - 1 if touching.size else 0
    speed_now = np.hypot(log.truth["vx"], log.truth["vy"])
    fallen = log.fallen
    reported = [e[2] for e in log.events if e[1] == "hw_sim" and e[2].startswith("fallen")]
    recovered = (not fallen and log.mode[-1] in ("balance", "station_keep")
                 and float(speed_now[-1]) < 0.05)
    return {"speed": speed, "outcome": "fallen" if fallen else ("recovered" if recovered else "moving"),
            "fall_reported": reported[0] if reported else "",
            "impact_speed": float(speed_now[before]) if touching.size else math.nan,
            "contacts": int(sum(1 for e in log.events if e[2].startswith("contact:"))),
            "peak_contact_force_n": float(log.contact[:, 0].max()),
            "max_penetration_m": float(log.contact[:, 1].max()),
            "peak_lean_deg": float(np.degrees(np.max(log.lean()))),
            "closest_ball_to_wall_m": float(WALL_X - np.max(log.truth["x"])),
            "final_mode": log.mode[-1], "finite": bool(finite), "log": log}


# ------------------------------------------------------------------------------ shoves, kicks
#: (name, force N, duration s, height m): shoves at the shoulder, kicks at the ball
PUSHES = (("soft shove at the shoulder", 30.0, 0.2, 1.3), ("hard shove at the shoulder", 60.0, 0.2, 1.3),
          ("soft kick at the ball", 400.0, 0.1, -0.05), ("hard kick at the ball", 1000.0, 0.3, -0.05))


def shove_and_kick(pushes=PUSHES, seed: int = 0, settle: float = 6.0) -> list[dict]:
    """Each push (along +x) on the robot keeping station: whether intent detection read
    it as a hard push (the station moved to where the robot stopped) or kept station,
    with the peak ball speed and lean, the distance the station moved and where the
    ball ended from the first station point."""
    out = []
    for name, force, duration, height in pushes:
        loop = _loop(seed)
        loop.run_until(1.0, [(0.5, Mode("station_keep"))])
        first = loop.stack.outer.loop.station.copy()
        loop.run_until(1.0 + duration + settle, [(1.0, Push(force, 0.0, duration, height))])
        log = loop.log()
        after = log.window(1.0, math.inf)
        station = loop.stack.outer.loop.station
        end = np.array([log.estimate["x"][-1], log.estimate["y"][-1]])
        out.append({"push": name, "force_n": force, "duration_s": duration, "height_m": height,
                    "hard_push_detected": any("hard push" in e[2] for e in log.events),
                    "station_moved_m": float(np.hypot(*(station - first))),
                    "final_distance_from_first_station_m": float(np.hypot(*(end - first))),
                    "final_distance_from_station_m": float(np.hypot(*(end - station))),
                    "peak_speed": float(np.max(np.hypot(log.truth["vx"][after], log.truth["vy"][after]))),
                    "peak_lean_deg": float(np.degrees(np.max(log.lean()[after]))),
                    "fallen": log.fallen})
    return out
