"""The closed loop in one process: the simulated robot and the control stack (ROS-free).

``simulate(duration, ...)`` steps ``ballbot_hw_sim.Simulator`` and
``ballbot_control.stack.ControlStack`` period by period, exactly as the node graph does
(sensors of tick k -> the stack -> the commands applied over period k), with scripted
inputs at given simulated times (``events``: pushes, mode requests, cmd_vel, headings,
references, arm trajectories) and returns the logged signals as arrays (``Log``).
It is bitwise deterministic for a seed: scenarios, benches, policy verification and
most control tests run here rather than through processes.

``simulate_policy(policy, start_offset, seed)`` runs one motion policy from a start
state near its start (the palette's verification), ``simulate_policies`` a chain.

Everything goes through the simulator's and the stack's public interfaces; the node
graph wraps the same two parts (hw_sim, the controller nodes).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ballbot_control.outer_loop import Reference
from ballbot_control.parts import ArmTrajectory, Sensors
from ballbot_control.stack import Commands, ControlStack
from ballbot_hw_sim.sim_config import sim_config
from ballbot_hw_sim.simulator import Measurement, Simulator

__all__ = ["simulate", "ClosedLoop", "make_stack", "Log", "Push", "Mode", "CmdVel", "Heading", "Follow", "Arms", "Reset",
           "Call", "sensors_of", "simulate_policy", "simulate_policies", "PolicyRun",
           "reference_of", "make_simulator"]


# ------------------------------------------------------------------------------ events
@dataclass(frozen=True)
class Push:
    """hw_sim/apply_disturbance: (fx, fy) N in the map frame for ``duration`` s at
    ``height`` m above the ball centre (0: the body's centre of mass)."""
    fx: float
    fy: float
    duration: float
    height: float = 0.0


@dataclass(frozen=True)
class Mode:
    """set_mode."""
    mode: str


@dataclass(frozen=True)
class CmdVel:
    """cmd_vel: linear (vx, vy) m/s in the mode's frame (velocity: odom; teleop: the
    body's heading) and the yaw rate wz rad/s (teleop); repeat it within the timeout."""
    vx: float
    vy: float
    wz: float = 0.0


@dataclass(frozen=True)
class Heading:
    """heading_cmd (rad, odom frame, continuous)."""
    yaw: float


@dataclass(frozen=True)
class Follow:
    """reference_trajectory: track ``reference`` (odom frame) from the next tick."""
    reference: Reference
    arms: ArmTrajectory | None = None


@dataclass(frozen=True)
class Arms:
    """arm_trajectory (arms model)."""
    trajectory: ArmTrajectory


@dataclass(frozen=True)
class Reset:
    """hw_sim/reset (map frame)."""
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    legs_down: bool = False
    vx: float = 0.0               # m/s, map frame: a rolling start (balancing)
    vy: float = 0.0


@dataclass(frozen=True)
class Call:
    """Anything else: ``fn(sim, stack)`` at that time (not picklable when a lambda)."""
    fn: Callable[[Simulator, ControlStack], Any]


# ------------------------------------------------------------------------------ log
TRUTH_KEYS = ("x", "y", "vx", "vy", "roll", "pitch", "heading", "yaw_rate")
EST_KEYS = ("x", "y", "vx", "vy", "roll", "pitch", "yaw")


@dataclass
class Log:
    """Signals at every control tick (arrays over M ticks; map frame for the truth,
    odom for the estimate). ``t`` is simulated time (s) of each tick's sensors."""
    t: np.ndarray
    truth: dict                 # TRUTH_KEYS -> (M,), "legs" (M, 3), "hoofs" (M, 3), "arms" (M, 4)
    estimate: dict              # EST_KEYS -> (M,)
    lean_command: np.ndarray    # (M, 2) [roll, pitch] the outer loop commanded, rad
    currents: np.ndarray        # (M, 4) A commanded
    yaw_torque: np.ndarray      # (M,) N m
    leg_speeds: np.ndarray      # (M, 3) m/s
    arm_torques: np.ndarray | None
    mode: list                  # (M,) the mode the state carried
    status: list                # (M,) hw_sim status
    push: np.ndarray            # (M, 2) N, the push being applied (map frame)
    events: list                # (t, source, text): requests, refusals, controller events,
                                # the simulator's contacts and fall
    physics: dict = field(default_factory=dict)   # record_physics: "t", "position", "velocity", "acceleration"
    contact: np.ndarray | None = None   # (M, 2): total obstacle contact force (N), deepest penetration (m)

    @property
    def fallen(self) -> bool:
        return "fallen" in self.status

    def lean(self) -> np.ndarray:
        """Body lean from vertical (rad) at each tick."""
        c = np.cos(self.truth["roll"]) * np.cos(self.truth["pitch"])
        return np.arccos(np.clip(c, -1.0, 1.0))

    def window(self, t0: float = -math.inf, t1: float = math.inf) -> np.ndarray:
        """Boolean mask of the ticks with t0 <= t <= t1; an empty window is an error."""
        mask = (self.t >= t0 - 1e-12) & (self.t <= t1 + 1e-12)
        if not np.any(mask):
            raise ValueError(f"no samples between {t0} and {t1} s (run: {self.t[0]}..{self.t[-1]} s)")
        return mask

    def mode_changes(self) -> list[tuple[float, str]]:
        out, last = [], None
        for t, m in zip(self.t, self.mode):
            if m != last:
                out.append((float(t), m))
                last = m
        return out


class _Recorder:
    def __init__(self, has_arms: bool):
        self.has_arms = has_arms
        self.t, self.mode, self.status, self.push = [], [], [], []
        self.truth = {k: [] for k in TRUTH_KEYS + ("legs", "hoofs") + (("arms",) if has_arms else ())}
        self.est = {k: [] for k in EST_KEYS}
        self.lean, self.cur, self.yaw, self.legs, self.arms = [], [], [], [], []
        self.contact = []

    def add(self, m: Measurement, sim: Simulator, c: Commands) -> None:
        tr = m.truth
        self.t.append(m.stamp_ns * 1e-9)
        for k in TRUTH_KEYS:
            self.truth[k].append(tr[k])
        self.truth["legs"].append(tr["legs"])
        self.truth["hoofs"].append(tr["hoof_contact"])
        if self.has_arms:
            self.truth["arms"].append(tr["arms"])
        s = c.state
        for k in EST_KEYS:
            self.est[k].append(getattr(s, k))
        self.lean.append((c.angle_command.roll, c.angle_command.pitch))
        self.cur.append(c.currents)
        self.yaw.append(c.yaw_torque)
        self.legs.append(c.leg_speeds)
        if c.arm_torques is not None:
            self.arms.append(c.arm_torques)
        self.mode.append(s.mode)
        self.status.append(sim.status)
        self.push.append(sim.push_force_map if sim.push_ticks_left > 0 else (0.0, 0.0))
        self.contact.append((sum(math.hypot(*c["force"]) for c in sim.contacts),
                             max((c["penetration"] for c in sim.contacts), default=0.0)))

    def log(self, events, physics) -> Log:
        a = np.asarray
        return Log(a(self.t), {k: a(v, dtype=float) for k, v in self.truth.items()},
                   {k: a(v, dtype=float) for k, v in self.est.items()}, a(self.lean).reshape(-1, 2),
                   a(self.cur).reshape(-1, 4), a(self.yaw), a(self.legs).reshape(-1, 3),
                   a(self.arms).reshape(-1, 4) if self.arms else None, self.mode, self.status,
                   a(self.push).reshape(-1, 2), events, physics,
                   a(self.contact, dtype=float).reshape(-1, 2))


# ------------------------------------------------------------------------------ the loop
def sensors_of(m: Measurement, sim: Simulator, reset_ns: int = 0) -> Sensors:
    """The estimator's input from the simulator's sensors of one tick (what hw_sim's
    imu/data, joint_states and hoof_contacts carry, and its status)."""
    joints = {n: (float(p), float(v)) for n, p, v in
              zip(m.joint_names, m.joint_position, m.joint_velocity)}
    return Sensors(m.stamp_ns, tuple(m.imu.orientation), tuple(float(w) for w in m.imu.angular_velocity),
                   joints, tuple(bool(h) for h in m.hoof_contact), reset_ns, sim.status)


def apply_commands(sim: Simulator, c: Commands) -> None:
    sim.set_ball_currents(c.currents)
    sim.set_yaw_torque(c.yaw_torque)
    sim.set_leg_velocities(c.leg_speeds)
    if c.arm_torques is not None:
        from ballbot_hw_sim.simulator import ARM_JOINTS
        sim.set_arm_torques(ARM_JOINTS, c.arm_torques)


def make_simulator(model: str = "ballbot_3d", rate: float = 200.0, seed: int = 0,
                   noise: bool = True, friction: bool = True, legs_down: bool = False,
                   x: float = 0.0, y: float = 0.0, yaw: float = 0.0,
                   overrides: Mapping[str, Any] | None = None, laser: bool = False) -> Simulator:
    """A Simulator from hw_sim's config with the closed loop's usual settings: no map
    (no laser) unless ``laser``, ``noise`` False zeroes the IMU and laser noise."""
    control = int(round(rate))
    physics = 1000 if 1000 % control == 0 else control * 5
    values = {"model": model, "control_rate": control, "physics_rate": physics, "seed": int(seed),
              "friction": bool(friction), "initial.legs_down": bool(legs_down),
              "initial.x": float(x), "initial.y": float(y), "initial.yaw": float(yaw)}
    if not noise:
        values.update({"imu.orientation_noise": 0.0, "imu.gyro_noise": 0.0,
                       "imu.accel_noise": 0.0, "laser.noise": 0.0})
    values.update(overrides or {})
    return Simulator(sim_config(values), load_grid=laser)


def _apply_event(ev, sim: Simulator, stack: ControlStack, t: float, events: list, reset) -> None:
    if isinstance(ev, Push):
        r = sim.apply_disturbance(ev.fx, ev.fy, ev.duration, ev.height)
        events.append((t, "hw_sim", r.message))
    elif isinstance(ev, Mode):
        ok, msg = stack.request_mode(ev.mode)
        events.append((t, "set_mode", f"{ev.mode}: {'ok' if ok else 'refused'}: {msg}"))
    elif isinstance(ev, CmdVel):
        stack.set_cmd_vel(ev.vx, ev.vy, ev.wz)
    elif isinstance(ev, Heading):
        stack.set_heading(ev.yaw)
    elif isinstance(ev, Follow):
        stack.follow(ev.reference, 0, ev.arms)
    elif isinstance(ev, Arms):
        stack.set_arm_trajectory(ev.trajectory)
    elif isinstance(ev, Reset):
        r = sim.reset(ev.x, ev.y, ev.yaw, ev.roll, ev.pitch, ev.legs_down, ev.vx, ev.vy)
        if r.accepted:
            reset[0] = sim.stamp_ns
        events.append((t, "hw_sim/reset", r.message))
    elif isinstance(ev, Call):
        ev.fn(sim, stack)
    else:
        raise TypeError(f"unknown closed-loop event {ev!r}")


class ClosedLoop:
    """The loop, stepped period by period: ``run_until(t)`` advances to simulated time
    t (s since the start), ``apply(event)`` acts now; ``log()`` returns what ran.

    ``agents``: the graph's other nodes that act on the stack, each with
    ``tick(loop, commands)`` called after every period's control step (e.g. the shape
    planner's learn and repeat, ``phri.LearnRepeatAgent``)."""

    def __init__(self, sim: Simulator, stack: ControlStack, stop_when_fallen: bool = True,
                 record_physics: bool = False, agents: Sequence = ()):
        self.sim, self.stack = sim, stack
        self.agents = list(agents)
        self.stop_when_fallen = stop_when_fallen
        self.rec = _Recorder(sim.has_arms)
        self.events: list = []
        self.reset_ns = [0]              # stamp of the first tick after the latest reset
        self.phys = {"t": [], "position": [], "velocity": [], "acceleration": []} \
            if record_physics else None
        self.t0 = sim.time
        self.measurement = sim.measurement
        self.stopped = False

    @property
    def t(self) -> float:
        """Simulated time (s) of the tick about to run."""
        return self.sim.time - self.t0

    def apply(self, event) -> None:
        _apply_event(event, self.sim, self.stack, self.t, self.events, self.reset_ns)
        self.measurement = self.sim.measurement

    def step(self) -> bool:
        """One control period; False once the run stopped (fallen)."""
        if self.stopped:
            return False
        sim, m = self.sim, self.measurement
        c = self.stack.step(sensors_of(m, sim, self.reset_ns[0]))
        self.events.extend((self.t, node, e) for node, e in self.stack.events)
        self.events.extend((self.t, "hw_sim", text) for level, text in sim.take_events()
                           if level == "info" or text.startswith("fallen"))
        for agent in self.agents:
            agent.tick(self, c)
        self.rec.add(m, sim, c)
        if self.stop_when_fallen and sim.status == "fallen":
            self.stopped = True
            return False
        apply_commands(sim, c)
        if self.phys is not None:
            _physics_period(sim, self.phys)
            self.measurement = sim.measure()
        else:
            self.measurement = sim.step_control()
        return True

    def run_until(self, t: float, events: Sequence[tuple[float, Any]] = ()) -> None:
        """Run the ticks with simulated time <= t; ``events`` apply at their times."""
        pending = sorted(((float(te), i, ev) for i, (te, ev) in enumerate(events)),
                         key=lambda e: e[:2])
        while self.t <= t + 1e-9 and not self.stopped:
            while pending and pending[0][0] <= self.t + 1e-9:
                self.apply(pending.pop(0)[2])
            self.step()

    def log(self) -> Log:
        physics = {k: np.asarray(v) for k, v in self.phys.items()} if self.phys else {}
        return self.rec.log(self.events, physics)


def simulate(duration: float, *, sim: Simulator | None = None, stack: ControlStack | None = None,
             model: str = "ballbot_3d", rate: float = 200.0, seed: int = 0, noise: bool = True,
             friction: bool = True, legs_down: bool = False,
             hw_overrides: Mapping[str, Any] | None = None,
             controller_overrides: Mapping[str, Mapping[str, Any]] | None = None,
             events: Sequence[tuple[float, Any]] = (), stop_when_fallen: bool = True,
             record_physics: bool = False) -> Log:
    """Run the closed loop for ``duration`` s of simulated time (module doc).

    ``sim`` / ``stack``: bring your own (then ``model`` ... ``legs_down`` and the
    overrides are not used); else they are made from the configs: the robot starts at
    the origin of the map frame, balancing (``legs_down`` False) or resting.
    ``events``: (t, event) pairs, applied before the tick at or after t.
    ``record_physics``: also log the ball motion at every physics step (``Log.physics``).
    """
    if sim is None:
        sim = make_simulator(model, rate, seed, noise, friction, legs_down, overrides=hw_overrides)
    if stack is None:
        stack = make_stack(sim, friction, controller_overrides)
    loop = ClosedLoop(sim, stack, stop_when_fallen, record_physics)
    loop.run_until(duration, events)
    return loop.log()


def make_stack(sim: Simulator, friction: bool = True,
               controller_overrides: Mapping[str, Mapping[str, Any]] | None = None) -> ControlStack:
    """The control stack for ``sim``'s model and rate from the nodes' configs; without
    friction nothing is compensated."""
    overrides = {k: dict(v) for k, v in (controller_overrides or {}).items()}
    if not friction:
        overrides.setdefault("balance_controller", {}).update(
            {"friction_viscous": 0.0, "friction_coulomb": 0.0})
    return ControlStack.load(sim.config.model, sim.control_rate, overrides)


def _physics_period(sim: Simulator, phys: dict) -> None:
    """One control period physics step by physics step, logging the ball's motion."""
    for _ in range(sim.substeps):
        sim.step_physics()
        b = sim.ball_motion()
        phys["t"].append(sim.time)
        phys["position"].append(b[0])
        phys["velocity"].append(b[1])
        phys["acceleration"].append(b[2])


# ------------------------------------------------------------------------------ policies
@dataclass
class PolicyRun:
    """One closed-loop run of a motion policy (policy frame)."""
    t: np.ndarray               # (M,) s from the policy's start, control rate
    z: np.ndarray               # (M, 4) true (x, y, x', y'), m and m/s
    lean: np.ndarray            # (M,) body lean from vertical, rad
    body_angles: np.ndarray     # (M, 2) true [roll, pitch], rad
    fallen: bool


def reference_of(policy) -> Reference:
    """The outer loop's reference for a ``ballbot_planner.policy.Policy`` (or any object
    with the same sampled fields)."""
    return Reference(np.asarray(policy.t, float), policy.position, policy.velocity,
                     policy.acceleration, policy.body_angles, policy.body_rates,
                     policy.body_accels)


def _policy_setup(start_state, seed: int, noise: bool, rate: float):
    x, y, vx, vy = (float(v) for v in start_state)
    sim = make_simulator("ballbot_3d", rate, seed, noise)
    result = sim.reset(x, y, 0.0, 0.0, 0.0, False, vx, vy)
    if not result.accepted:
        raise ValueError(result.message)
    # balancing in navigate from the first tick, so that the outer loop takes the
    # reference at tick 0: the leg controller starts there (a set_mode would need a state
    # first), and the estimator reads the stack's mode of the previous tick
    stack = ControlStack.load("ballbot_3d", rate,
                              overrides={"leg_controller": {"initial_mode": "navigate"}})
    stack.mode = "navigate"
    return sim, stack


def simulate_policies(policies: Sequence, start_offset, seed: int, noise: bool = True,
                      rate: float = 200.0) -> PolicyRun:
    """Run motion policies back to back (each placed where the previous one ends, as
    ``Placement`` objects or policies already in one frame) from sigma_1(0) plus
    ``start_offset`` (dx, dy, dvx, dvy). The references are joined into one and tracked
    by the outer loop from t = 0."""
    refs = [reference_of(p) for p in policies]
    t, parts = 0.0, []
    for i, r in enumerate(refs):
        keep = slice(0 if i == 0 else 1, None)      # a junction sample once
        parts.append((r.t[keep] + t, r))
        t += r.duration
    cat = lambda name: np.concatenate([getattr(r, name)[0 if i == 0 else 1:] for i, (_, r) in enumerate(parts)])
    ref = Reference(np.concatenate([tt for tt, _ in parts]), cat("position"), cat("velocity"),
                    cat("acceleration"), cat("body_angles"), cat("body_rates"), cat("body_accels"))
    start = np.concatenate([ref.position[0], ref.velocity[0]]) + np.asarray(start_offset, float)
    sim, stack = _policy_setup(start, seed, noise, rate)
    # odom starts where the robot starts: the reference in odom is shifted by that
    stack.follow(Reference(ref.t, ref.position - start[:2], ref.velocity, ref.acceleration,
                           ref.body_angles, ref.body_rates, ref.body_accels))
    log = simulate(ref.duration, sim=sim, stack=stack)
    z = np.stack([log.truth["x"], log.truth["y"], log.truth["vx"], log.truth["vy"]], 1)
    return PolicyRun(log.t - log.t[0], z, log.lean(),
                     np.stack([log.truth["roll"], log.truth["pitch"]], 1), log.fallen)


def simulate_policy(policy, start_offset, seed: int, noise: bool = True) -> PolicyRun:
    """One policy from sigma(0) + ``start_offset`` (dx, dy, dvx, dvy in its frame): the
    robot starts balancing upright there, tracking the policy's reference from t = 0
    for its duration (``ballbot_planner``'s verification calls this)."""
    return simulate_policies([policy], start_offset, seed, noise)


# ------------------------------------------------------------------------------ scenarios
class _Sample:
    """One tick of the truth, as GraphRun's observer records it."""
    __slots__ = ("t", "x", "y", "hoofs")

    def __init__(self, t, x, y, hoofs):
        self.t, self.x, self.y, self.hoofs = t, x, y, hoofs


class _Records:
    """GraphRun.rec's view of a closed loop's log (t, truth, modes, status)."""

    def __init__(self, loop: ClosedLoop):
        self.loop = loop

    def arrays(self, t0=-math.inf, t1=math.inf, source="truth") -> dict:
        rec = self.loop.rec
        t = np.asarray(rec.t)
        mask = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
        if source == "truth":
            src = {k: np.asarray(rec.truth[k]) for k in ("x", "y", "vx", "vy", "roll", "pitch")}
            src["yaw"] = np.asarray(rec.truth["heading"])
        else:
            src = {k: np.asarray(rec.est[k]) for k in EST_KEYS}
        out = {"t": t[mask], **{k: v[mask] for k, v in src.items()}}
        arms = rec.truth.get("arms")
        out["arms"] = np.asarray(arms)[mask] if arms else np.zeros((int(mask.sum()), 0))
        return out

    @property
    def truth(self) -> list:
        rec = self.loop.rec
        return [_Sample(rec.t[i], rec.truth["x"][i], rec.truth["y"][i], rec.truth["hoofs"][i])
                for i in (0, len(rec.t) - 1)] if rec.t else []

    @property
    def modes(self) -> list:
        return _changes(self.loop.rec.t, self.loop.rec.mode)

    @property
    def status(self) -> list:
        return _changes(self.loop.rec.t, self.loop.rec.status)


def _changes(t, values) -> list:
    out, last = [], None
    for ti, v in zip(t, values):
        if v != last:
            out.append((ti, v))
            last = v
    return out


class ClosedLoopRun:
    """A scenario driver with GraphRun's interface over the one-process closed loop
    (seeded IMU noise on, friction on): the same scenario code runs either way."""

    def __init__(self, rate: float = 200.0, model: str = "ballbot_3d", legs_down: bool = False,
                 seed: int = 0, hw_params: dict | None = None, node_params: dict | None = None,
                 arms: bool = False, log_dir=None):
        sim = make_simulator(model, rate, seed, True, True, legs_down, overrides=hw_params)
        self.loop = ClosedLoop(sim, make_stack(sim, True, node_params))
        self.rec = _Records(self.loop)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def wait_started(self) -> None:
        self.loop.step()

    def advance(self, t: float) -> None:
        self.loop.run_until(t)

    def now(self) -> float:
        return self.loop.rec.t[-1] if self.loop.rec.t else 0.0

    @property
    def latest_status(self) -> str:
        return self.loop.sim.status

    @property
    def latest_mode(self) -> str:
        return self.loop.stack.mode

    def set_mode(self, mode: str):
        return self.loop.stack.request_mode(mode)

    def push(self, fx: float, fy: float, duration: float = 0.2, height: float = 0.0):
        r = self.loop.sim.apply_disturbance(fx, fy, duration, height)
        return r.accepted, r.message

    def cmd_vel(self, vx: float, vy: float, wz: float = 0.0) -> None:
        self.loop.stack.set_cmd_vel(vx, vy, wz)

    def heading(self, yaw: float) -> None:
        self.loop.stack.set_heading(yaw)

    def arm_trajectory(self, trajectory: ArmTrajectory) -> None:
        self.loop.stack.set_arm_trajectory(trajectory)

    def station(self) -> tuple[float, float]:
        """The outer loop's station point (odom, m)."""
        s = self.loop.stack.outer.loop.station
        return float(s[0]), float(s[1])
