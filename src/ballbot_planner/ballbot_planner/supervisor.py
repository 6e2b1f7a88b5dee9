"""The navigator's hybrid supervisor (thesis 5.3.3) with connecting motions. ROS-free.

The supervisor runs the policy tree of a ``PolicyPlanner``: it is told the robot's
position state z = (x, y, x', y') (map frame), heading and mode at every check
(``update``) and answers with commands for the control stack: :class:`Follow` (a
reference for the outer loop), :class:`RequestMode` (``set_mode``), :class:`SetHeading`.

The rules (5.3.3):

* a policy starts only when the state lies in its start set S (at a switch, in D(t)
  of the next policy at the switch time);
* it continues while the state stays in D'(t); at t_f the supervisor switches to the
  tree's ``next_to_goal``. The switch is graceful by construction of the
  gracefully-prepares graph, and the reference the outer loop tracks is continuous in
  position, velocity and acceleration: the supervisor sends one reference through the
  coming policies (``reference.horizon`` seconds ahead) and re-sends it, unchanged on
  the part already under way, when it runs short or the plan changes;
* on a domain exit (a push) it switches to the policy whose S holds the state with the
  least cost to the goal; if there is none it hands over to the backup controller
  (``set_mode station_keep``: the outer loop's stopping controller, then station
  keeping) and retries from there (state ``recovering``). These switches are not
  graceful: the disturbance is not.

Beyond the thesis, which waits in the backup controller:

* a robot at rest (speed below ``supervisor.rest_speed``) at a state no valid start
  set covers makes a shape-planned connecting motion into the nearest valid start set
  (at rest) of a policy that reaches the goal (``connecting``);
* a goal that is not the centre of a rest policy's goal set is reached exactly: the
  goal node is the nearest valid rest node within ``goal.connect_radius`` whose
  connecting motion from its lattice point to the goal is collision-free, and that
  motion follows it;
* both connecting motions are collision-checked like policies (the footprint grown by
  their tube on the static map and the laser's obstacles) and show in the status
  (``active`` label ``connect_start`` / ``connect_goal``);
* after arriving within ``goal.tolerance`` (and below ``goal.speed_tolerance``) it
  turns the body to the goal's heading (``goal.align_heading``) and succeeds.

A new goal preempts the current one gracefully: the running policy finishes and the
new tree continues from its end. A new tree after a laser scan (dynamic replanning,
5.3.4) is taken the same way; a running policy that an obstacle invalidates is left at
once (as on a domain exit). Surveillance (5.4.5) follows one tree per goal through
constant-velocity trims and counts the goals reached (``arrivals``, ``loops``).

Bad goals raise ``GoalError`` with a distinct ``reason`` and leave the current run as
it was: ``not_finite``, ``outside_map``, ``in_obstacle`` (the footprint overlaps the map's
or the laser's obstacles), ``not_covered`` (no valid rest policy near it), ``unreachable``
(no sequence of policies from the robot), and the node adds ``wrong_frame``.

Times are simulated ns (stamps), positions m and velocities m/s in the map frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .connecting import ConnectionPlanner, point_clearance
from .policy_graph import GoalError, check_goal_state
from .segments import NS, Segment, SegmentLabel, connect_segment, join, policy_segment

__all__ = ["Supervisor", "SupervisorConfig", "Follow", "RequestMode", "SetHeading", "Status",
           "Switch", "STATES", "GoalError", "ellipse_outline"]

STATES = ("idle", "planning", "executing", "recovering", "succeeded", "failed")
BALANCING = ("balance", "station_keep", "velocity", "navigate", "standing_up")


@dataclass(frozen=True)
class SupervisorConfig:
    """``supervisor.*``, ``reference.*``, ``goal.*``, ``surveillance.*`` of navigator.yaml."""
    check_start_sets: bool = True
    rest_speed: float = 0.05            # m/s
    mode_timeout: float = 30.0          # s (simulated) to reach a requested mode
    retry_period: float = 0.5           # s between connecting-motion attempts in recovery
    recovery_timeout: float = 30.0      # s in the backup controller with no way to resume
    horizon: float = 8.0                # s of reference ahead of now
    resend_margin: float = 3.0          # s: extend the reference when less remains
    goal_tolerance: float = 0.1         # m
    goal_speed_tolerance: float = 0.05  # m/s
    settle_timeout: float = 5.0         # s
    align_heading: bool = True
    yaw_tolerance: float = 0.05         # rad
    align_timeout: float = 15.0         # s
    goal_connect_radius: float = 0.36   # m
    exact_goal_tolerance: float = 0.005  # m: closer goals need no connecting motion
    surveillance_speed: float = 0.5     # m/s

    @classmethod
    def from_params(cls, p: dict) -> "SupervisorConfig":
        keys = {"check_start_sets": "supervisor.check_start_sets",
                "rest_speed": "supervisor.rest_speed", "mode_timeout": "supervisor.mode_timeout",
                "retry_period": "supervisor.retry_period",
                "recovery_timeout": "supervisor.recovery_timeout", "horizon": "reference.horizon",
                "resend_margin": "reference.resend_margin", "goal_tolerance": "goal.tolerance",
                "goal_speed_tolerance": "goal.speed_tolerance",
                "settle_timeout": "goal.settle_timeout", "align_heading": "goal.align_heading",
                "yaw_tolerance": "goal.yaw_tolerance", "align_timeout": "goal.align_timeout",
                "goal_connect_radius": "goal.connect_radius",
                "exact_goal_tolerance": "goal.exact_tolerance",
                "surveillance_speed": "surveillance.speed"}
        return cls(**{k: p[v] for k, v in keys.items()})


# ------------------------------------------------------------------------------ commands
@dataclass(frozen=True)
class Follow:
    """Track this reference (map frame) from ``start_ns`` (``t`` s after it).
    ``graceful``: it continues exactly what is being tracked (same values wherever the
    two overlap), so it must be converted to odom with the same map -> odom as the one
    before it; otherwise take the current transform."""
    start_ns: int
    t: np.ndarray
    arrays: dict                        # segments.REFERENCE_FIELDS -> (N, 2)
    graceful: bool
    label: SegmentLabel

    @property
    def end_ns(self) -> int:
        return self.start_ns + int(round(float(self.t[-1]) * NS))


@dataclass(frozen=True)
class RequestMode:
    mode: str
    reason: str = ""


@dataclass(frozen=True)
class SetHeading:
    yaw: float                          # rad, map frame


@dataclass(frozen=True)
class Switch:
    """One change of the running motion: ``kind`` graceful (t_f of a policy, or a
    re-sent reference), entry, domain_exit, backup; the reference's jump there."""
    t: float                            # s (simulated)
    kind: str
    from_label: str
    to_label: str
    jump_position: float                # m
    jump_velocity: float                # m/s
    jump_acceleration: float            # m/s^2


@dataclass
class Status:
    state: str
    goal: tuple | None                  # (x, y, yaw) map frame of the current target
    active: SegmentLabel | None
    cost_to_goal: float
    distance_remaining: float
    last_error: str
    detail: str = ""                    # what the state is waiting for


class _Fail(Exception):
    pass


@dataclass
class _Goal:
    id: int
    kind: str                           # "point" | "surveillance"
    poses: np.ndarray                   # (K, 3) x, y, yaw
    states: np.ndarray                  # (K, 4) goal states of the trees
    #: point goals: the rest nodes the tree leads to (one per copy of the lattice) and the
    #: ConnectingMotion from each onto the exact goal (None: it is the goal)
    connects: dict = None


class Supervisor:
    """Runs a ``PolicyPlanner``'s trees (module doc)."""

    def __init__(self, planner, connector: ConnectionPlanner, config: SupervisorConfig | None = None):
        self.planner = planner
        self.library = planner.library
        self.connector = connector
        self.config = config or SupervisorConfig()
        lib = self.library
        kinds = lib.kind()
        rest_start = np.all(np.abs(lib.templates.start_center[lib.template, 2:]) < 1e-9, axis=1)
        self._rest_start_nodes = np.flatnonzero(rest_start)
        self._rest_start_xy = lib.start_state(self._rest_start_nodes)[:, :2] if self._rest_start_nodes.size else np.zeros((0, 2))
        self._rest_nodes = np.flatnonzero(kinds == "rest")
        self._rest_xy = lib.goal_state(self._rest_nodes)[:, :2] if self._rest_nodes.size else np.zeros((0, 2))
        self.radius = lib.config.footprint_radius
        self.state = "idle"
        self.detail = ""
        self.last_error = ""
        self.goal: _Goal | None = None
        self._goal_ids = 0
        self.plan: list[Segment] = []
        self.active = 0
        self.sent: Follow | None = None
        self.sent_last = -1                 # plan index of the last segment sent
        self._resend = False
        self._dead_end = False              # the plan stops short of the goal (new obstacles)
        self._recovering_since = 0
        self.now = 0
        self.z = np.zeros(4)
        self.yaw = 0.0
        self.mode = ""
        self.events: list[tuple[float, str, str]] = []
        self.switches: list[Switch] = []
        self.arrivals = 0
        self._waiting_mode: tuple[str, int] | None = None
        self._arrived_ns: int | None = None
        self._aligning_since: int | None = None
        self._next_retry = 0

    # ======================================================================== goals
    def set_goal(self, t_ns: int, x: float, y: float, yaw: float | None = None) -> None:
        """Go to (x, y) at rest (and turn to ``yaw`` there): GoalError if it cannot be
        planned to; the current run then goes on unchanged."""
        pose = np.array([x, y, math.nan if yaw is None else yaw], dtype=float)
        if not np.all(np.isfinite(pose[:2])) or (yaw is not None and not math.isfinite(yaw)):
            raise GoalError("not_finite", f"goal ({x}, {y}, yaw {yaw}) has a value that is NaN or infinite")
        check_goal_state(self.library, pose[:2])
        self._check_dynamic_clearance(pose[:2])
        connects = self._goal_nodes_for(pose[:2])
        nodes = np.array(list(connects), np.int64)
        saved = (self.planner.replanners, self.planner.surveillance)
        tree = self.planner.set_goal_node(nodes, [self._connect_cost(connects[n]) for n in nodes])
        if not self._reachable(tree, 0):
            self.planner.replanners, self.planner.surveillance = saved
            raise GoalError("unreachable", f"no sequence of policies leads from the robot at "
                                           f"({self.z[0]:.2f}, {self.z[1]:.2f}) m to the goal "
                                           f"({x:.3f}, {y:.3f}) m")
        self._goal_ids += 1
        self.goal = _Goal(self._goal_ids, "point", pose[None, :],
                          np.array([[pose[0], pose[1], 0.0, 0.0]]), connects)
        node = int(nodes[0])
        ox, oy = self.library.origin[node]
        motion = connects[node]
        self._new_goal(t_ns, f"goal ({x:.3f}, {y:.3f}) m: {len(nodes)} goal node(s), the nearest "
                             f"{node} ({self.library.placement(node).policy.name} at "
                             f"({ox:.3f}, {oy:.3f}) m"
                             + (f", then a {motion.duration:.2f} s connecting motion onto the goal)"
                                if motion is not None else ")"))

    def set_surveillance(self, t_ns: int, poses) -> None:
        """Cyclic goals (K, 3) x, y, heading of travel, passed at ``surveillance.speed``
        along the grid axis nearest to the heading that a cruise policy passes the goal
        along; repeated until a new goal or a cancel."""
        poses = np.asarray(poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) < 2:
            raise GoalError("not_finite", f"surveillance needs at least two poses (x, y, yaw), got "
                                          f"{len(poses) if poses.ndim else 0}")
        if not np.all(np.isfinite(poses)):
            raise GoalError("not_finite", "a surveillance pose has a value that is NaN or infinite")
        for p in poses:
            check_goal_state(self.library, p[:2])
            self._check_dynamic_clearance(p[:2])
        v = self.config.surveillance_speed
        heading = np.array([self._cruise_heading(p, v) for p in poses])
        states = np.column_stack([poses[:, :2], v * np.round(np.cos(heading)),
                                  v * np.round(np.sin(heading))])
        saved = (self.planner.replanners, self.planner.surveillance)
        self.planner.set_surveillance(states)
        if not self._reachable(self.planner.tree_for(0), 0):
            self.planner.replanners, self.planner.surveillance = saved
            raise GoalError("unreachable", "no sequence of policies leads from the robot to the "
                                           "first surveillance goal")
        self._goal_ids += 1
        self.goal = _Goal(self._goal_ids, "surveillance", np.column_stack([poses[:, :2], heading]),
                          states)
        self.arrivals = 0
        self._new_goal(t_ns, f"surveillance of {len(poses)} goals at {v:g} m/s")

    def _cruise_heading(self, pose, speed: float) -> float:
        """The grid axis nearest to the pose's heading along which a valid cruise
        policy passes the goal at ``speed`` (GoalError not_covered if none does)."""
        axes = sorted((k * math.pi / 2 for k in range(4)),
                      key=lambda a: abs(math.remainder(a - pose[2], 2 * math.pi)))
        for a in axes:
            z = (pose[0], pose[1], speed * round(math.cos(a)), speed * round(math.sin(a)))
            if self.library.nodes_containing(np.array(z, float), "goal", kinds=("cruise",),
                                             valid=self.planner.valid).size:
                return a
        raise GoalError("not_covered", f"no valid cruise policy at {speed:g} m/s passes the "
                                       f"surveillance goal ({pose[0]:.3f}, {pose[1]:.3f}) m "
                                       "along any grid axis")

    def cancel(self, t_ns: int, why: str = "cancelled") -> list:
        """Stop navigating: the backup controller brings the robot to rest."""
        self.now = t_ns
        out = []
        if self.state in ("planning", "executing", "recovering"):
            out.append(RequestMode("station_keep", why))
        self._log("cancel", why)
        self.state, self.detail = "idle", why
        self.plan, self.sent = [], None
        return out

    def _new_goal(self, t_ns: int, text: str) -> None:
        self.now = t_ns
        self.last_error = ""
        self._arrived_ns = self._aligning_since = None
        self._log("goal", text)
        if self.state == "executing" and self.plan:
            self._truncate_after_active()       # the running segment finishes gracefully
            self._resend = True
            self._dead_end = not self._plan_reaches_goal()
            self.detail = "new goal: continuing from the running policy"
        else:
            self.plan, self.sent = [], None
            self.state, self.detail = "planning", "waiting for mode navigate"

    def _goal_nodes_for(self, xy) -> dict:
        """{rest node: connecting motion onto ``xy`` (None: it is the goal)}: in each copy
        of the lattice (a halved spacing has several), the nearest valid rest node within
        goal.connect_radius whose motion to the goal is clear; nearest first."""
        c = self.config
        valid = self.planner.valid[self._rest_nodes]
        dist = np.linalg.norm(self._rest_xy - xy, axis=1)
        order = np.argsort(dist, kind="stable")
        order = order[valid[order] & (dist[order] <= c.goal_connect_radius)]
        out, done = {}, set()
        for i in order:
            node = int(self._rest_nodes[i])
            block = int(self.library.block[node])
            if block in done:
                continue
            motion = None if dist[i] <= c.exact_goal_tolerance else \
                self.connector.plan("connect_goal", self._rest_xy[i], xy)
            if motion is None or self._motion_clear(motion):
                out[node] = motion
                done.add(block)
        if not out:
            raise GoalError("not_covered", f"no valid rest policy within {c.goal_connect_radius:.2f} m "
                                           f"of the goal ({xy[0]:.3f}, {xy[1]:.3f}) m can reach it "
                                           "(near walls or obstacles the policies' domains do not fit)")
        return out

    def _connect_cost(self, motion) -> float:
        """A connecting motion's cost in the tree's unit (0 for none)."""
        if motion is None:
            return 0.0
        if self.planner.cost == "time":
            return motion.duration
        return float(np.sum(np.linalg.norm(np.diff(motion.position, axis=0), axis=1)))

    def _reachable(self, tree, leg: int) -> bool:
        if self.state == "executing" and self.plan:
            seg = self.plan[self.active]
            target = seg.node if seg.kind == "policy" else seg.meta.get("target", -1)
            if target >= 0 and tree.reaches(target):
                return True
        nodes = self.planner.covering_nodes(self.z)
        if nodes.size and np.isfinite(tree.cost_to_goal[nodes]).any():
            return True
        near = np.linalg.norm(self._rest_start_xy - self.z[:2], axis=1) <= self.connector.config.max_distance
        cand = self._rest_start_nodes[near]
        return bool(np.isfinite(tree.cost_to_goal[cand]).any())

    # ======================================================================== the loop
    def update(self, t_ns: int, z, yaw: float, mode: str) -> list:
        """One check at time ``t_ns`` with the state ``z`` (x, y, x', y'), heading ``yaw``
        (map frame) and the robot's mode: the commands to carry out now."""
        self.now, self.z, self.yaw, self.mode = int(t_ns), np.asarray(z, float), float(yaw), mode
        out: list = []
        try:
            if self.state in ("planning", "executing", "recovering") and mode in ("fallen", "watchdog"):
                raise _Fail(f"the robot is in mode {mode}")
            if self.state == "planning":
                self._plan_entry(out)
            elif self.state == "recovering":
                self._recover(out)
            elif self.state == "executing":
                self._execute(out)
        except _Fail as exc:
            self._fail(str(exc), out)
        return out

    def on_mode_refused(self, mode: str, message: str) -> list:
        """set_mode ``mode`` was refused: a run that needs it fails."""
        out: list = []
        if self.state in ("planning", "executing", "recovering"):
            self._fail(f"set_mode {mode} refused: {message}", out)
        return out

    def on_tree_changed(self) -> list:
        """The trees were repaired (new obstacles): re-plan from the running segment."""
        out: list = []
        if self.state != "executing" or not self.plan:
            return out
        try:
            seg = self.plan[self.active]
            if not self._segment_clear(seg):
                if not self._remainder_clear(seg):
                    self._log("blocked", f"an obstacle is in the way of the running {seg.label.primitive}")
                    self._leave(out, "domain_exit", "the running motion is blocked by a new obstacle")
                    return out
                # the obstacle lies where the policy has been: it runs to its end and the
                # plan continues from there
                self._log("invalidated", f"an obstacle invalidates the running "
                                         f"{seg.label.primitive}, behind the robot")
            before = [s.label for s in self.plan[self.active + 1:self.sent_last + 1]]
            self._truncate_after_active()
            self._extend(self.now + int(self.config.horizon * NS))
            self._dead_end = not self._plan_reaches_goal()
            if self._dead_end and self._switch_to_cover(out, "the new tree leads nowhere from "
                                                             f"the running {seg.label.primitive}"):
                return out
            after = [s.label for s in self.plan[self.active + 1:self.sent_last + 1]]
            if after != before:
                self._log("replan", f"the tree changed the plan after {seg.label.primitive}")
                self._send(out, graceful=True)
        except _Fail as exc:
            self._fail(str(exc), out)
        return out

    # ---------------------------------------------------------------- states
    def _want_mode(self, mode: str, out: list, why: str) -> bool:
        """True once the robot is in ``mode``; else request it (once) and wait."""
        if self.mode == mode:
            self._waiting_mode = None
            return True
        if self._waiting_mode is None or self._waiting_mode[0] != mode:
            self._waiting_mode = (mode, self.now)
            out.append(RequestMode(mode, why))
        elif self.now - self._waiting_mode[1] > self.config.mode_timeout * NS:
            raise _Fail(f"the robot did not reach mode {mode} within {self.config.mode_timeout:g} s "
                        f"(mode {self.mode!r})")
        self.detail = f"waiting for mode {mode} (now {self.mode or 'unknown'})"
        return False

    def _plan_entry(self, out: list) -> None:
        if not self._want_mode("navigate", out, "navigating to a goal"):
            return
        self._enter(out, "entry")

    def _enter(self, out: list, kind: str) -> None:
        """Start the plan from the current state: a covering policy, else (at rest) a
        connecting motion, else the backup controller."""
        node = self._best_cover()
        if node is not None:
            self._start([self._policy(node, self._leg_now())], out, kind)
            return
        if self._speed() < self.config.rest_speed:
            seg = self._connect_to_start()
            if seg is not None:
                self._start([seg], out, kind)
                return
        self._backup(out, "no valid policy's start set holds the state")

    def _recover(self, out: list) -> None:
        """The backup controller runs; resume as soon as a policy's start set holds the
        state or, at rest, a connecting motion leads into one."""
        if self._waiting_mode is not None and self._waiting_mode[0] == "navigate":
            if self._want_mode("navigate", out, "resuming"):
                self._enter(out, "entry")
            return
        if not self._want_mode("station_keep", out, "backup controller"):
            return
        if self._best_cover() is not None:
            self._want_mode("navigate", out, "a policy's start set holds the state again")
            return
        if self._speed() < self.config.rest_speed and self.now >= self._next_retry:
            self._next_retry = self.now + int(self.config.retry_period * NS)
            if self._connect_to_start(announce=False) is not None:
                self._want_mode("navigate", out, "at rest: connecting motion into a start set")
                return
        if self.now - self._recovering_since > self.config.recovery_timeout * NS:
            raise _Fail(f"no policy or connecting motion could resume from "
                        f"({self.z[0]:.2f}, {self.z[1]:.2f}) m within "
                        f"{self.config.recovery_timeout:g} s of backup control")
        self.detail = "backup controller: waiting for a state a policy or connecting motion can start from"

    def _execute(self, out: list) -> None:
        if self.mode != "navigate":
            raise _Fail(f"the mode changed to {self.mode!r} during navigation")
        seg = self.plan[self.active]
        while self.now >= seg.end_ns:
            nxt = self._next(self.active)
            if nxt is None:
                if seg.terminal and seg.goal_id == self.goal.id:
                    self._arrive(out)
                    return
                self._leave(out, "entry", f"{seg.label.primitive} ended with no policy after it "
                                          "to the goal")
                return
            tau = (self.now - nxt.start_ns) / NS
            if self.config.check_start_sets and not nxt.contains(tau, self.z, outer=False):
                self._leave(out, "domain_exit", f"not in the start set of {nxt.label.primitive} "
                                                f"at its start (level {nxt.level(tau, self.z, False):.2f})")
                return
            self._record_junction(seg, nxt)
            self.active += 1
            self._count_arrival(seg, nxt)
            seg = nxt
        tau = (self.now - seg.start_ns) / NS
        if not seg.contains(tau, self.z, outer=True):
            self._leave(out, "domain_exit", f"left the domain of {seg.label.primitive} "
                                            f"(level {seg.level(tau, self.z):.2f})")
            return
        if self._dead_end and self._switch_to_cover(out, f"the running {seg.label.primitive} "
                                                         "leads nowhere"):
            return
        self.detail = f"running {seg.label.primitive}"
        if self._resend:
            self._send(out, graceful=True)
        elif self.sent is not None and self.sent.end_ns - self.now < self.config.resend_margin * NS:
            if self._extend(self.now + int(self.config.horizon * NS)) - 1 > self.sent_last:
                self._send(out, graceful=True)

    def _arrive(self, out: list) -> None:
        """The plan ran out at the goal: settle, turn to the goal heading, succeed."""
        c, g = self.config, self.goal
        seg = self.plan[self.active]
        tau = (self.now - seg.start_ns) / NS
        # at rest at the end: a policy's goal set holds it (its domain at t_f); after a
        # connecting motion (whose tube narrows to its end), the tube's full width
        away = (not seg.contains(tau, self.z, outer=True)) if seg.tube is None else \
            math.hypot(self.z[0] - g.poses[0, 0], self.z[1] - g.poses[0, 1]) > self.connector.config.tube_position
        if away:
            self._leave(out, "domain_exit", "pushed away from the goal")
            return
        if self._arrived_ns is None:
            self._arrived_ns = self.now
        err = math.hypot(self.z[0] - g.poses[0, 0], self.z[1] - g.poses[0, 1])
        if err > c.goal_tolerance or self._speed() > c.goal_speed_tolerance:
            if self.now - self._arrived_ns > c.settle_timeout * NS:
                raise _Fail(f"settled {err:.3f} m from the goal (tolerance {c.goal_tolerance:g} m)")
            self.detail = f"settling at the goal ({err:.3f} m)"
            return
        yaw = g.poses[0, 2]
        if c.align_heading and math.isfinite(yaw):
            dyaw = math.remainder(yaw - self.yaw, 2.0 * math.pi)
            if abs(dyaw) > c.yaw_tolerance:
                if self._aligning_since is None:
                    self._aligning_since = self.now
                    out.append(SetHeading(float(self.yaw + dyaw)))
                elif self.now - self._aligning_since > c.align_timeout * NS:
                    raise _Fail(f"the body did not turn to the goal heading ({dyaw:+.3f} rad off)")
                self.detail = f"turning to the goal heading ({dyaw:+.3f} rad)"
                return
        self.state, self.detail = "succeeded", f"at the goal, {err:.3f} m from it"
        self._log("succeeded", self.detail)

    # ---------------------------------------------------------------- switches
    def _leave(self, out: list, kind: str, why: str) -> None:
        """Stop the running motion (a domain exit, a blocked or dead-end plan): the
        covering policy that reaches the goal soonest, else (at rest) a connecting
        motion, else the backup controller."""
        self._log(kind, why)
        self._enter(out, kind)

    def _plan_reaches_goal(self) -> bool:
        """Whether the plan from the running segment goes on to the goal (surveillance:
        on round the goals), looking at most a few dozen segments ahead."""
        limit = 40 * (len(self.goal.poses) if self.goal.kind == "surveillance" else 10)
        i = self.active
        while i - self.active < limit:
            if self.plan[i].terminal:
                return True
            if self._next(i) is None:
                return False
            i += 1
        return True

    def _switch_to_cover(self, out: list, why: str) -> bool:
        """On a plan that leads nowhere (a new obstacle): switch at once to the covering
        policy that reaches the goal soonest, if one holds the state (else the running
        motion goes on, and the check repeats). True if it switched."""
        node = self._best_cover()
        seg = self.plan[self.active]
        if node is None or (seg.kind == "policy" and node == seg.node):
            return False
        self._log("replan", f"{why}: switching to {self.library.placement(node).policy.name}")
        self._start([self._policy(node, self._leg_now())], out, "replan")
        return True

    def _backup(self, out: list, why: str) -> None:
        self._log("backup", f"backup controller (station keeping): {why}")
        prev = self.plan[self.active].label.primitive if self.plan else "-"
        self.switches.append(Switch(self.now / NS, "backup", prev, "station_keep", math.nan,
                                    math.nan, math.nan))
        self.state = "recovering"
        self.plan, self.sent, self.sent_last = [], None, -1
        self._waiting_mode = None
        self._next_retry = self._recovering_since = self.now
        self._want_mode("station_keep", out, f"backup controller: {why}")
        self.detail = f"backup controller: {why}"

    def _start(self, first: list[Segment], out: list, kind: str) -> None:
        for s in first:
            s.start_ns = self.now
        self.plan, self.active = list(first), 0
        self.state = "executing"
        self._dead_end = not self._plan_reaches_goal()
        self._arrived_ns = self._aligning_since = None
        self._send(out, graceful=False, kind=kind)

    def _send(self, out: list, graceful: bool, kind: str = "graceful") -> None:
        horizon = self.now + int(self.config.horizon * NS)
        self._extend(horizon)
        last = self.active
        while last + 1 < len(self.plan) and self.plan[last].end_ns < horizon:
            last += 1
        start, t, arrays = join(self.plan[self.active:last + 1], self.now)
        follow = Follow(start, t, arrays, graceful, self.plan[self.active].label)
        self._record_send(follow, kind if not graceful else "resend")
        self.sent, self.sent_last, self._resend = follow, last, False
        out.append(follow)

    def _record_send(self, new: Follow, kind: str) -> None:
        old = self.sent
        to = new.label.primitive
        if old is None:
            frm, jumps = "-", (math.nan,) * 3
        else:
            frm = old.label.primitive
            a, b = _follow_at(old, self.now), _follow_at(new, self.now)
            jumps = tuple(float(np.linalg.norm(x - y)) for x, y in zip(a, b))
        self.switches.append(Switch(self.now / NS, kind, frm, to, *jumps))

    def _record_junction(self, seg: Segment, nxt: Segment) -> None:
        """A switch at t_f: the jump between the end of one and the start of the next."""
        jumps = [float(np.linalg.norm(getattr(seg, f)[-1] - getattr(nxt, f)[0]))
                 for f in ("position", "velocity", "acceleration")]
        self.switches.append(Switch(nxt.start_ns / NS, "graceful", seg.label.primitive,
                                    nxt.label.primitive, *jumps))
        self._log("switch", f"{seg.label.primitive} -> {nxt.label.primitive}")

    def _count_arrival(self, seg: Segment, nxt: Segment) -> None:
        if self.goal.kind == "surveillance" and nxt.leg != seg.leg:
            self.arrivals += 1
            self._log("goal_reached", f"surveillance goal {seg.leg} reached "
                                      f"({self.arrivals} goals, {self.loops} loops)")

    @property
    def loops(self) -> int:
        """Complete surveillance loops."""
        return self.arrivals // len(self.goal.poses) if self.goal and self.goal.kind == "surveillance" else 0

    # ---------------------------------------------------------------- the plan
    def _leg_now(self) -> int:
        if self.goal is None or self.goal.kind != "surveillance":
            return 0
        return self.plan[self.active].leg if self.plan else self.arrivals % len(self.goal.poses)

    def _tree(self, leg: int):
        return self.planner.tree_for(leg)

    def _policy(self, node: int, leg: int) -> Segment:
        g = self.goal
        seg = policy_segment(self.library, node, self.planner.graph.cost[self.planner.cost][node])
        seg.leg, seg.goal_id = leg, g.id
        seg.terminal = g.kind == "point" and node in g.connects and g.connects[node] is None
        return seg

    def _truncate_after_active(self) -> None:
        del self.plan[self.active + 1:]

    def _next(self, i: int) -> Segment | None:
        if i + 1 < len(self.plan):
            return self.plan[i + 1]
        seg = self.plan[i]
        nxt = self._successor(seg)
        if nxt is not None:
            nxt.start_ns = seg.end_ns
            self.plan.append(nxt)
        return nxt

    def _extend(self, until_ns: int) -> int:
        """Plan segments until one ends at or after ``until_ns``: the plan's length."""
        i = len(self.plan) - 1
        while self.plan and self.plan[-1].end_ns < until_ns and not self.plan[-1].terminal:
            if self._next(i) is None:
                break
            i += 1
        return len(self.plan)

    def _successor(self, seg: Segment) -> Segment | None:
        """The segment after ``seg`` on the current goal's tree (None: none; a segment
        planned for an earlier goal continues on the new tree)."""
        g = self.goal
        leg = seg.leg if seg.goal_id == g.id else 0
        if seg.kind == "connect_goal":
            return None
        if seg.kind == "connect_start":
            node = seg.meta["target"]
            if not (self.planner.valid[node] and self._tree(leg).reaches(node)):
                return None
            return self._policy(node, leg)
        node = seg.node
        if g.kind == "surveillance":
            if node == self.planner.surveillance.goal_nodes[leg]:
                leg = (leg + 1) % len(g.poses)
        elif node in g.connects:
            motion = g.connects[node]
            if motion is None or seg.terminal or not self._motion_clear(motion):
                return None                 # (a new obstacle on the way onto the goal: re-enter)
            nxt = connect_segment(motion, self._connect_cost(motion))
            nxt.goal_id, nxt.terminal = g.id, True
            return nxt
        tree = self._tree(leg)
        nxt = int(tree.next_to_goal[node])
        if nxt < 0 and not self.planner.valid[node]:
            nxt = self._best_successor(node, tree)   # an invalidated policy run to its end
        if nxt < 0:
            return None
        return self._policy(nxt, leg)

    def _best_successor(self, node: int, tree) -> int:
        """The valid successor of ``node`` in the graph that reaches the goal soonest
        (-1: none)."""
        succ = self.planner.graph.successors(node)
        succ = succ[self.planner.valid[succ]]
        if succ.size == 0:
            return -1
        cost = tree.cost_to_goal[succ]
        return int(succ[np.argmin(cost)]) if np.isfinite(cost).any() else -1

    def _best_cover(self) -> int | None:
        if self.goal is None:
            return None
        return self.planner.best_start(self.z, self._leg_now())

    # ---------------------------------------------------------------- connecting motions
    def _connect_to_start(self, announce: bool = True) -> Segment | None:
        """A connecting motion from the robot (at rest) into the start set of the valid
        rest-start node that reaches the goal soonest (connecting time + cost to go)."""
        c = self.connector.config
        leg = self._leg_now()
        tree = self._tree(leg)
        p = self.z[:2]
        dist = np.linalg.norm(self._rest_start_xy - p, axis=1)
        nodes = self._rest_start_nodes
        ok = (dist <= c.max_distance) & self.planner.valid[nodes] & np.isfinite(tree.cost_to_goal[nodes])
        if not ok.any():
            return None
        idx = np.flatnonzero(ok)
        move = np.array([self.connector.duration(d) for d in dist[idx]]) \
            if self.planner.cost == "time" else dist[idx]
        score = move + tree.cost_to_goal[nodes[idx]]
        # the robot stands at the start: the tube there is what room it has (at most
        # tube_end, at least 2 cm), widening as the motion leaves
        room = float(self._clearance(p[None, :], self.radius + c.tube_end)[0]) - self.radius
        start_tube = min(c.tube_end, room - 0.005)
        if start_tube < 0.02:
            return None
        for i in idx[np.argsort(score, kind="stable")][:c.candidates]:
            motion = self.connector.plan("connect_start", p, self._rest_start_xy[i], start_tube)
            if not self._motion_clear(motion):
                continue
            seg = connect_segment(motion, self._connect_cost(motion))
            seg.meta["target"] = int(nodes[i])
            seg.leg, seg.goal_id = leg, self.goal.id
            if announce:
                self._log("connect", f"connecting motion from ({p[0]:.3f}, {p[1]:.3f}) m into the "
                                     f"start set of {self.library.placement(nodes[i]).policy.name} "
                                     f"at ({self._rest_start_xy[i][0]:.3f}, {self._rest_start_xy[i][1]:.3f}) m "
                                     f"({motion.duration:.2f} s)")
            return seg
        return None

    def occupancy(self) -> np.ndarray:
        """(rows, cols) bool: the static collision grid and the laser's obstacles."""
        return self.library.grid.occupied | self.planner.laser.dynamic

    def _clearance(self, points, within: float) -> np.ndarray:
        g = self.library.grid
        return point_clearance(self.occupancy(), g.resolution, g.origin, points, within)

    def _motion_clear(self, motion) -> bool:
        """Every point within the footprint radius plus the tube's radius of the
        motion's path is free (the path sampled every quarter cell)."""
        pts, tube = _path_points(motion.position, motion.tube, 0.25 * self.library.grid.resolution)
        need = self.radius + tube
        return bool(np.all(self._clearance(pts, float(need.max())) >= need))

    def _segment_clear(self, seg: Segment) -> bool:
        if seg.kind == "policy":
            return bool(self.planner.valid[seg.node])
        return self._motion_clear(seg)

    def _remainder_clear(self, seg: Segment) -> bool:
        """Whether the part of the running segment still ahead (from now to its end)
        keeps its domain, grown by the footprint, clear of the map's and the laser's
        obstacles (each sample's D' taken as the disc of its largest half-axis)."""
        k0 = seg._index((self.now - seg.start_ns) / NS)
        ks = np.arange(k0, len(seg.t), 5)
        if ks[-1] != len(seg.t) - 1:
            ks = np.append(ks, len(seg.t) - 1)
        reach = np.array([math.sqrt(float(np.linalg.eigvalsh(seg.outline_covariance(seg.t[k]))[-1]))
                          for k in ks]) + self.radius
        return bool(np.all(self._clearance(seg.position[ks], float(reach.max())) >= reach))

    def _check_dynamic_clearance(self, xy) -> None:
        if self._clearance(np.asarray(xy, float)[None, :], self.radius)[0] < self.radius:
            raise GoalError("in_obstacle", f"goal ({xy[0]:.3f}, {xy[1]:.3f}) m: the robot's footprint "
                                           f"({self.radius:.3f} m) overlaps an obstacle the laser sees")

    # ---------------------------------------------------------------- helpers
    def _speed(self) -> float:
        return float(math.hypot(self.z[2], self.z[3]))

    def _fail(self, why: str, out: list) -> None:
        self._log("failed", why)
        if self.state in ("executing", "recovering", "planning") and self.mode in BALANCING \
                and self.mode != "station_keep":
            out.append(RequestMode("station_keep", f"navigation failed: {why}"))
        self.state, self.detail, self.last_error = "failed", why, why
        self.plan, self.sent = [], None

    def _log(self, kind: str, text: str) -> None:
        self.events.append((self.now / NS, kind, text))

    # ---------------------------------------------------------------- reports
    def status(self) -> Status:
        g = self.goal
        seg = self.plan[self.active] if self.plan and self.state == "executing" else None
        leg = seg.leg if seg is not None else (self.arrivals % len(g.poses) if g is not None else 0)
        goal = tuple(float(v) for v in g.poses[leg]) if g is not None else None
        cost = math.nan
        if seg is not None:
            elapsed = max(0.0, (self.now - seg.start_ns) / NS)
            left = max(0.0, seg.cost - (elapsed if self.planner.cost == "time" else 0.0))
            if seg.kind == "policy":
                cost = float(self._tree(seg.leg).cost_to_goal[seg.node]) - seg.cost + left
            elif seg.kind == "connect_start":
                cost = left + float(self._tree(seg.leg).cost_to_goal[seg.meta["target"]])
            else:
                cost = left
        elif self.state == "succeeded":
            cost = 0.0
        dist = math.hypot(self.z[0] - goal[0], self.z[1] - goal[1]) if goal else math.nan
        return Status(self.state, goal, seg.label if seg is not None else None, cost, dist,
                      self.last_error, self.detail)

    def plan_path(self, max_points: int = 2000, max_segments: int = 200) -> np.ndarray:
        """(M, 2) the reference positions from now to the goal (surveillance: about one
        loop), at most ``max_points``."""
        if not self.plan or self.state != "executing":
            return np.zeros((0, 2))
        first = self.plan[self.active]
        k0 = first._index((self.now - first.start_ns) / NS)
        pts, i, legs = [first.position[k0:]], self.active, {first.leg}
        while i - self.active < max_segments and not self.plan[i].terminal:
            nxt = self._next(i)
            if nxt is None:
                break
            i += 1
            pts.append(nxt.position)
            if self.goal.kind == "surveillance":
                if nxt.leg == first.leg and len(legs) == len(self.goal.poses):
                    break
                legs.add(nxt.leg)
        path = np.concatenate(pts)
        step = max(1, int(math.ceil(len(path) / max_points)))
        return np.vstack([path[::step], path[-1:]])

    def view(self, radius: float, slices: int = 5) -> dict:
        """Polylines (map frame, (M, 2) arrays) of what the markers show: ``active``, the
        running segment's D' at ``slices`` times from now to its end; ``plan``, the
        reference to the goal; ``start_sets`` and ``policies``, the start sets and
        motions of the tree's nodes that start within ``radius`` of the robot;
        ``laser_obstacles``, (K, 2) centres of the cells the laser marked as obstacles."""
        rows, cols = np.nonzero(self.planner.laser.dynamic)
        out = {"active": [], "plan": [], "start_sets": [], "policies": [],
               "laser_obstacles": self.library.grid.cell_centers(rows, cols)}
        if self.state == "executing" and self.plan:
            seg = self.plan[self.active]
            now = max(0.0, (self.now - seg.start_ns) / NS)
            for tau in np.linspace(min(now, seg.duration), seg.duration, slices):
                out["active"].append(ellipse_outline(seg.state(tau)[:2], seg.outline_covariance(tau)))
            path = self.plan_path(max_points=500)
            if len(path):
                out["plan"].append(path)
        if self.goal is None or not self.planner.replanners:
            return out
        lib = self.library
        tree = self._tree(self._leg_now())
        near = np.flatnonzero((np.linalg.norm(lib.origin - self.z[:2], axis=1) <= radius)
                              & self.planner.valid & np.isfinite(tree.cost_to_goal))
        for node in near[:200]:
            pl = lib.placement(int(node))
            S = pl.D(0)
            out["start_sets"].append(ellipse_outline(S.center[:2], np.linalg.inv(S.shape)[:2, :2], 16))
            pos = pl.position()
            out["policies"].append(pos[::max(1, len(pos) // 20)].tolist() + [pos[-1].tolist()])
        out["policies"] = [np.asarray(p) for p in out["policies"]]
        return out

    def max_graceful_jump(self) -> dict:
        """Largest reference jump (position m, velocity m/s, acceleration m/s^2) over the
        graceful switches so far: policy junctions at t_f and re-sent references."""
        g = [s for s in self.switches if s.kind in ("graceful", "resend")
             and math.isfinite(s.jump_position)]
        return {"switches": len(g),
                "position": max((s.jump_position for s in g), default=0.0),
                "velocity": max((s.jump_velocity for s in g), default=0.0),
                "acceleration": max((s.jump_acceleration for s in g), default=0.0)}


def ellipse_outline(center, cov: np.ndarray, points: int = 24) -> np.ndarray:
    """(points + 1, 2) closed outline of {c + p : p^T cov^-1 p <= 1}."""
    L = np.linalg.cholesky(0.5 * (cov + cov.T) + 1e-12 * np.eye(2))
    a = np.linspace(0.0, 2.0 * math.pi, points + 1)
    return np.asarray(center, float) + np.stack([np.cos(a), np.sin(a)], 1) @ L.T


def _follow_at(f: Follow, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the outer loop takes from a reference at ``t_ns``: the interpolated sample
    inside it, its last position at rest after it."""
    tau = (t_ns - f.start_ns) / NS
    if tau >= float(f.t[-1]):
        return f.arrays["position"][-1], np.zeros(2), np.zeros(2)
    tau = max(tau, 0.0)
    return tuple(np.array([np.interp(tau, f.t, f.arrays[k][:, 0]), np.interp(tau, f.t, f.arrays[k][:, 1])])
                 for k in ("position", "velocity", "acceleration"))


def _path_points(position: np.ndarray, radius: np.ndarray, spacing: float):
    """Points along a sampled path no farther apart than ``spacing`` (m), with the
    per-sample ``radius`` at each (the smaller of the two samples around it)."""
    step = np.linalg.norm(np.diff(position, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    n = max(2, int(math.ceil(s[-1] / spacing)) + 1)
    q = np.linspace(0.0, s[-1], n)
    pts = np.column_stack([np.interp(q, s, position[:, 0]), np.interp(q, s, position[:, 1])])
    return pts, np.interp(q, s, radius)
