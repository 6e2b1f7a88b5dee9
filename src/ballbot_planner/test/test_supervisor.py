"""The hybrid supervisor (ROS-free) against an ideal robot that tracks every reference
exactly, on the lab-like map with the synthetic stand-in palette: the rules of 5.3.3,
the connecting motions, preemption, replanning, surveillance and bad goals."""
import math

import numpy as np
import pytest

from graph_fixtures import full_palette
from ballbot_dynamics import load_model
from ballbot_planner.connecting import ConnectConfig, ConnectionPlanner
from ballbot_planner.instantiation import planner_config
from ballbot_planner.occupancy import GridMap
from ballbot_planner.policy_planner import PolicyPlanner
from ballbot_planner.procedural_maps import fill_box, lab_like_map
from ballbot_planner.shape_planner import ShapePlanner
from ballbot_planner.supervisor import (Follow, GoalError, RequestMode, SetHeading, Supervisor,
                                        SupervisorConfig)

NS = 1_000_000_000
STEP = 20_000_000                      # 50 Hz checks


@pytest.fixture(scope="module")
def connector():
    p = planner_config()
    return ConnectionPlanner(ShapePlanner(load_model("ballbot_3d"), sample_period=0.01),
                             ConnectConfig.from_params(p))


def make(connector, grid=None):
    planner = PolicyPlanner.from_config(full_palette(), grid if grid is not None else lab_like_map())
    return planner, Supervisor(planner, connector, SupervisorConfig.from_params(planner_config()))


class IdealRobot:
    """Tracks the last reference exactly (holds its end), obeys set_mode at once; a
    ``push`` moves it off the reference (it then keeps the displaced state)."""

    def __init__(self, xy, mode="balance"):
        self.follow, self.mode, self.xy, self.yaw = None, mode, np.asarray(xy, float), 0.0
        self.offset = np.zeros(4)
        self.follows, self.modes = [], []

    def state(self, t):
        if self.follow is None:
            return np.concatenate([self.xy, [0.0, 0.0]]) + self.offset
        f = self.follow
        tau = (t - f.start_ns) / NS
        a = f.arrays
        if tau >= f.t[-1]:
            z = np.concatenate([a["position"][-1], [0.0, 0.0]])
        else:
            tau = max(tau, 0.0)
            z = np.array([np.interp(tau, f.t, a[k][:, i]) for k in ("position", "velocity") for i in (0, 1)])
        return z + self.offset

    def apply(self, commands, t):
        for c in commands:
            if isinstance(c, RequestMode):
                self.modes.append(c.mode)
                if c.mode == "station_keep":      # the backup controller holds it where it is
                    z = self.state(t)
                    self.xy, self.follow, self.offset = z[:2], None, np.zeros(4)
                self.mode = c.mode
            elif isinstance(c, Follow):       # tracked exactly from now on
                self.follow, self.offset = c, np.zeros(4)
                self.follows.append(c)
            elif isinstance(c, SetHeading):
                self.yaw = c.yaw


def run(sup, robot, t, until, stop=("succeeded", "failed"), hook=None):
    while t < until and sup.state not in stop:
        if hook is not None:
            hook(t)
        robot.apply(sup.update(t, robot.state(t), robot.yaw, robot.mode), t)
        t += STEP
    return t


def test_an_ideal_run_follows_the_tree_with_continuous_references(connector):
    planner, sup = make(connector)
    robot = IdealRobot((0.5, 0.5))
    sup.set_goal(0, 2.0, 2.0, 0.5)
    t = run(sup, robot, 0, 60 * NS)
    assert sup.state == "succeeded", sup.events
    assert robot.modes[0] == "navigate"
    z = robot.state(t)
    assert np.hypot(z[0] - 2.0, z[1] - 2.0) < 1e-9 and abs(robot.yaw - 0.5) < 1e-12
    # the policies run are exactly the tree's path from the first one
    ran = [s.from_label for s in sup.switches if s.kind == "graceful"]
    first = robot.follows[0].label.node
    names = [planner.library.placement(n).policy.name for n in planner.tree.path(first)]
    assert ran == names[:-1] and sup.switches[-1].to_label == names[-1]
    jump = sup.max_graceful_jump()
    assert jump["switches"] >= 3
    assert jump["position"] < 1e-9 and jump["velocity"] < 1e-9 and jump["acceleration"] < 1e-9
    # the whole plan went out as one reference, extended only when it ran short
    assert all(f.graceful for f in robot.follows[1:])


def test_a_push_out_of_the_domain_switches_to_the_cheapest_covering_policy(connector):
    planner, sup = make(connector)
    robot = IdealRobot((0.5, 0.5))
    sup.set_goal(0, 2.0, 2.0)
    pushed = {}

    def push(t):                 # mid-run, carried to rest at another lattice point
        if "t" not in pushed and sup.state == "executing" and t > 5 * NS:
            z = robot.state(t)
            lib = planner.library
            rest = np.flatnonzero((lib.kind() == "rest") & np.isfinite(planner.tree.cost_to_goal))
            d = np.linalg.norm(lib.origin[rest] - z[:2], axis=1)
            target = lib.origin[rest[np.argmin(np.where(d > 0.4, d, np.inf))]]
            robot.offset = np.concatenate([target, [0.0, 0.0]]) - z
            pushed["t"], pushed["z"] = t, robot.state(t)
    run(sup, robot, 0, 60 * NS, hook=push)
    assert sup.state == "succeeded"
    exit_ = next(s for s in sup.switches if s.kind == "domain_exit")
    assert exit_.t == pytest.approx(pushed["t"] / NS)
    follow = next(f for f in robot.follows if f.start_ns == pushed["t"])
    assert not follow.graceful
    assert follow.label.node == planner.best_start(pushed["z"])
    assert exit_.jump_position > 0.1                     # not graceful: the push is not


def test_an_uncovered_rest_start_connects_into_a_start_set_then_runs_policies(connector):
    planner, sup = make(connector)
    start = (0.72, 0.83)
    assert planner.set_goal((2.0, 2.0)) is not None and planner.best_start([*start, 0, 0]) is None
    robot = IdealRobot(start)
    sup.set_goal(0, 2.0, 2.0)
    run(sup, robot, 0, 60 * NS)
    assert sup.state == "succeeded"
    first = robot.follows[0]
    assert first.label.primitive == "connect_start"
    assert np.allclose(first.arrays["position"][0], start) and not first.graceful
    # at rest at both ends, zero shape there: a graceful junction with the policy after it
    for k in ("velocity", "acceleration", "body_angles", "body_rates", "body_accels"):
        assert np.abs(first.arrays[k][[0]]).max() < 1e-9
    junction = next(s for s in sup.switches if s.from_label == "connect_start")
    assert junction.kind == "graceful" and junction.jump_position < 1e-9 \
        and junction.jump_velocity < 1e-9 and junction.jump_acceleration < 1e-9
    # collision-checked like a policy: the footprint grown by the tube stays clear
    cfg = connector.config
    from ballbot_planner.connecting import point_clearance
    g = planner.library.grid
    end = sup.plan[1].position[0]
    motion = connector.plan("connect_start", start, end)
    n = len(motion.t)
    assert np.allclose(first.arrays["position"][:n], motion.position)
    need = planner.library.config.footprint_radius + motion.tube
    assert motion.tube[0] == cfg.tube_end and motion.tube.max() <= cfg.tube_position
    assert np.all(point_clearance(g.occupied, g.resolution, g.origin, motion.position,
                                  need.max()) >= need)


def test_a_goal_off_the_lattice_is_reached_exactly(connector):
    planner, sup = make(connector)
    robot = IdealRobot((0.5, 0.5))
    sup.set_goal(0, 2.12, 1.93, None)
    t = run(sup, robot, 0, 60 * NS)
    assert sup.state == "succeeded"
    last = [s for s in sup.switches if s.kind == "graceful"][-1]
    assert last.to_label == "connect_goal" and last.jump_acceleration < 1e-9
    assert np.allclose(robot.state(t)[:2], (2.12, 1.93), atol=1e-12)
    assert sup.status().distance_remaining < 1e-9


def test_bad_goals_have_distinct_reasons_and_leave_the_run_going(connector):
    occ = lab_like_map().occupied.copy()
    planner, sup = make(connector)
    robot = IdealRobot((0.5, 0.5))
    sup.set_goal(0, 2.0, 2.0)
    t = run(sup, robot, 0, 3 * NS)
    assert sup.state == "executing"
    active = sup.status().active
    cases = {"not_finite": (math.nan, 1.0), "outside_map": (7.0, 1.0),
             "in_obstacle": (1.25, 2.25), "not_covered": (0.21, 3.29)}
    messages = {}
    for reason, (x, y) in cases.items():
        with pytest.raises(GoalError) as err:
            sup.set_goal(t, x, y)
        assert err.value.reason == reason
        messages[reason] = str(err.value)
        assert sup.state == "executing" and sup.status().active == active
    assert len(set(messages.values())) == len(cases)
    with pytest.raises(GoalError) as err:
        sup.set_goal(t, 1.0, 1.0, math.inf)
    assert err.value.reason == "not_finite"
    t = run(sup, robot, t, 60 * NS)
    assert sup.state == "succeeded"
    assert np.hypot(*(robot.state(t)[:2] - (2.0, 2.0))) < 1e-9
    # a goal behind a wall: policies reach it, none from the robot
    fill_box(occ, 0.05, (-0.1, -0.1), 1.7, -0.1, 1.8, 3.6)
    planner, sup = make(connector, GridMap(occ, 0.05, (-0.1, -0.1)))
    sup.update(0, np.array([0.5, 0.5, 0.0, 0.0]), 0.0, "balance")
    with pytest.raises(GoalError) as err:
        sup.set_goal(0, 3.0, 3.0)
    assert err.value.reason == "unreachable" and sup.state == "idle"


def test_moving_uncovered_states_hand_over_to_the_backup_controller(connector):
    planner, sup = make(connector)
    robot = IdealRobot((0.5, 0.5))
    sup.set_goal(0, 2.0, 2.0)
    t = run(sup, robot, 0, 4 * NS)
    robot.offset = np.array([1.25, 0.8, 0.9, -0.7]) - robot.state(t)     # shoved, moving fast
    cmds = sup.update(t, robot.state(t), 0.0, "navigate")
    assert sup.state == "recovering" and RequestMode("station_keep", cmds[0].reason) in cmds
    assert planner.best_start(robot.state(t)) is None
    robot.apply(cmds, t)                  # held at rest where it was
    t = run(sup, robot, t + STEP, 60 * NS)
    assert sup.state == "succeeded"
    assert robot.modes[-2:] == ["station_keep", "navigate"]
    assert any(s.kind == "backup" for s in sup.switches)


def test_a_new_goal_preempts_gracefully_from_the_running_policy(connector):
    planner, sup = make(connector)
    robot = IdealRobot((0.5, 0.5))
    sup.set_goal(0, 2.0, 2.0)
    t = run(sup, robot, 0, 3 * NS)
    running = sup.status().active
    sup.set_goal(t, 3.0, 0.5)
    t = run(sup, robot, t, 60 * NS)
    assert sup.state == "succeeded" and np.hypot(*(robot.state(t)[:2] - (3.0, 0.5))) < 1e-9
    resend = [s for s in sup.switches if s.kind == "resend"]
    assert resend and resend[0].to_label == running.primitive
    assert max(s.jump_position for s in resend) < 1e-9
    assert sup.max_graceful_jump()["acceleration"] < 1e-9
    assert not any(s.kind in ("domain_exit", "entry") for s in sup.switches[1:])


def test_a_new_obstacle_on_the_route_repairs_the_plan_without_a_jump(connector):
    planner, sup = make(connector)
    robot = IdealRobot((0.5, 0.5))
    sup.set_goal(0, 2.0, 2.0)
    t = run(sup, robot, 0, 2 * NS)
    g = planner.library.grid
    here = robot.state(t)[:2]
    for target in [s for s in sup.plan[sup.active + 1:] if s.kind == "policy"]:
        cells = planner.library.cells_of(target.node)
        xy = g.cell_centers(cells[:, 0], cells[:, 1])
        far = (np.linalg.norm(xy - (2.0, 2.0), axis=1) > 0.7) & (np.linalg.norm(xy - here, axis=1) > 0.7)
        if far.any():                  # a cell on the route, away from the robot and the goal
            cell = cells[np.flatnonzero(far)[0]]
            break
    grid = np.zeros(g.shape, bool)
    grid[cell[0], cell[1]] = True
    report = planner.set_dynamic_obstacles(grid)
    assert target.node in report.newly_invalid
    robot.apply(sup.on_tree_changed(), t)
    assert robot.follows[-1].graceful
    assert target.node not in [s.node for s in sup.plan]
    t = run(sup, robot, t, 60 * NS)
    assert sup.state == "succeeded" and sup.max_graceful_jump()["position"] < 1e-9
    assert all(planner.valid[s.node] for s in sup.plan if s.kind == "policy")


def test_surveillance_passes_the_goals_in_a_cycle(connector):
    planner, sup = make(connector)
    robot = IdealRobot((0.5, 0.5))
    goals = [(2.0, 0.5, 0.0), (3.0, 2.0, math.pi / 2), (1.5, 3.0, math.pi), (0.5, 1.5, -math.pi / 2)]
    sup.set_surveillance(0, goals)
    t = 0
    while t < 200 * NS and sup.loops < 2 and sup.state != "failed":
        robot.apply(sup.update(t, robot.state(t), 0.0, robot.mode), t)
        t += STEP
    assert sup.state == "executing" and sup.loops == 2, sup.events[-5:]
    reached = [e for e in sup.events if e[1] == "goal_reached"]
    assert len(reached) == 8
    assert sup.max_graceful_jump()["acceleration"] < 1e-9
    assert sup.status().goal is not None


def test_an_obstacle_behind_the_running_policy_lets_it_finish(connector):
    planner, sup = make(connector)
    robot = IdealRobot((0.5, 0.5))
    sup.set_goal(0, 2.0, 2.0)
    t, cell = 0, None
    while t < 30 * NS and cell is None:           # a policy already 0.45 m under way
        robot.apply(sup.update(t, robot.state(t), 0.0, robot.mode), t)
        t += STEP
        seg = sup.plan[sup.active] if sup.plan else None
        if seg is not None and seg.kind == "policy" and \
                np.linalg.norm(robot.state(t)[:2] - seg.position[0]) > 0.45:
            cell = planner.library.grid.cell_of(seg.position[0])
    running = sup.plan[sup.active]
    grid = np.zeros(planner.library.grid.shape, bool)
    grid[cell[0], cell[1]] = True                 # where it started: now behind the robot
    assert running.node in planner.set_dynamic_obstacles(grid).newly_invalid
    robot.apply(sup.on_tree_changed(), t)
    assert sup.events[-1][1] in ("invalidated", "replan") and sup.plan[sup.active] is running
    t = run(sup, robot, t, 60 * NS)
    assert sup.state == "succeeded"
    assert not any(s.kind in ("domain_exit", "backup", "replan") for s in sup.switches)
    assert sup.max_graceful_jump()["acceleration"] < 1e-9
