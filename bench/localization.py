"""Benchmark of the localization (``./ballbot bench localization``), without ROS.

A closed loop on the ``Simulator`` core (nonlinear 3D model, friction, IMU and laser
noise on, quantized encoders, the lab map): the state estimator, outer loop, balance
and yaw controller cores with their nodes' configuration files, and the localizer core
(``ballbot_localization.localizer.Localizer`` with config/localizer.yaml) fed as the
graph feeds the node: the estimator's odometry every control period, the 10 Hz scans,
and the laser's pose in base_footprint from the estimated tilt
(``ballbot_dynamics.frames.body_tilt``, what frame_publisher puts on /tf). Motions are
shape-planned (``ShapePlanner``, rest-to-rest nonics) between map waypoints that the
robot converts to odom with the localizer's own ``map -> odom``, so a lost localizer
would show as a robot going astray. The error is that of ``map -> odom * odom`` (what a
/tf lookup of base_footprint in map gives) against the simulator's ground truth, every
control period.

* ``lab_60s.*``: 60 s through the lab (nine 5 s moves round the room and through its
  middle, heading turns, a 60 N push while moving and an 80 N push at rest). Targets:
  RMS position error <= 3 cm, heading <= 2 deg; the maxima are reported.
  ``lab_60s.odometry_errors.*``: the same with worse odometry than the simulator's: the
  estimator's ball radius 2 % off (the coat compresses) and a 0.25 deg/s drift of the
  odometry heading (the drive unit turning on the floor, which the model omits).
  ``lab_60s.no_tilt_compensation.*``: the same as the first with the laser taken at its
  upright mount (the localizer's ``laser.use_tf: false``): what following the body tilt
  through /tf buys.
* ``kidnapped.*``: the robot localized and moving, then ``Simulator.reset`` to a
  random free pose (the kidnapped robot; the estimator re-anchors odom, the localizer
  sees an odometry restart); it then moves (planned hops and a turn chosen from the
  true pose so that it stays clear of the walls). ``on_request``: the global
  localization is asked for at the reset (the ``~/global_localization`` service);
  ``automatic``: nobody tells the filter. Converged: within 0.1 m and 5 deg of the true
  pose or of its mirror twin (the lab map is point-symmetric about its centre, so the
  laser cannot tell the two apart) and staying so to the end of the trial (15 s).
  Reported: the median and worst time to converge (target 10 s), the share of trials
  that converged, and the share that found the true pose rather than the twin.
* ``update.*``: the filter's update (predict, correct with 60 beams, resample, cluster
  estimate) on the scans and odometry recorded in the tracking run, replayed with a
  fixed 500 particles: mean and 95th-percentile CPU time per update (thread CPU time,
  insensitive to other load; the wall time is in the note) and the CPU share of one
  core at 10 Hz (target <= 20 %).
"""
from __future__ import annotations

import math
import os
import time

import numpy as np

RATE = 200.0
DT = 1.0 / RATE
#: map waypoints of the tracking run (the lab's free area is [0, 3.5]^2, boxes at
#: [1, 1.5] x [2, 2.5] and [2, 2.5] x [1, 1.5])
TOUR = [(1.7, 0.6), (3.0, 0.6), (3.0, 1.75), (2.9, 2.9), (1.75, 3.0), (0.55, 2.9), (0.6, 1.75),
        (1.75, 1.75), (0.6, 0.6)]
MOVE_S = 5.0
LASER_EVERY = 20                  # control periods per scan (10 Hz)
CONVERGED_M, CONVERGED_RAD = 0.1, math.radians(5.0)
TRIAL_S = 15.0                    # s of a kidnapped trial after the reset


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Controllers:
    """The control cores as the graph wires them (nodes' configuration files)."""

    def __init__(self, planner):
        from ballbot_common.node_params import node_defaults
        from ballbot_control import lqr
        from ballbot_control.balance import BalanceController
        from ballbot_control.outer_loop import OuterLimits, OuterLoop
        from ballbot_control.yaw import YawController, YawGains
        from ballbot_dynamics import load_params

        bc = node_defaults("ballbot_control", "balance_controller")
        oc = node_defaults("ballbot_control", "outer_loop")
        yc = node_defaults("ballbot_control", "yaw_controller")
        params = load_params("ballbot_3d")
        design = lqr.design("ballbot_3d", lqr.load_design(bc["design_file"]), DT,
                            outer_lag=bool(bc["outer_loop_lag"]))
        self.balance = BalanceController(design, params, bc["max_current"], bc["integral_limit"],
                                         bc["friction_viscous"], bc["friction_coulomb"],
                                         bc["friction_smoothing"], bc["use_feedforward"],
                                         bc["friction_torque_smoothing"])
        self.outer = OuterLoop(design, OuterLimits(
            oc["max_lean"], oc["max_lean_trajectory"], oc["max_compensation"],
            oc["max_position_error"], oc["max_velocity"], oc["max_accel"], oc["max_jerk"],
            oc["velocity_gain"]), None)
        self.yaw = YawController(YawGains.from_bandwidths(
            params["I_zz"] + yc["extra_inertia"], yc["rate_bandwidth"], yc["angle_bandwidth"],
            yc["kd_angle"], yc["max_rate"], yc["max_torque"]))
        self.lag = bool(bc["outer_loop_lag"])
        self.cmd_prev = None
        self.heading = 0.0
        self.planner = planner

    def step(self, t, s):
        from ballbot_control.balance import BodyState
        cmd = self.outer.step(t, (s.x, s.y), (s.vx, s.vy), DT)
        use = (self.cmd_prev if self.lag else cmd) or cmd
        self.cmd_prev = cmd
        currents = self.balance.step(BodyState(s.roll, s.pitch, s.roll_rate, s.pitch_rate,
                                               s.theta_x_rate, s.theta_y_rate), use, DT)
        return currents, self.yaw.step(s.yaw, s.yaw_rate, self.heading, DT)

    def plan_move(self, t, start, goal, duration=MOVE_S):
        """Follow a shape-planned rest-to-rest move from ``start`` to ``goal`` (odom)."""
        from ballbot_control.outer_loop import Reference
        from ballbot_planner.trajectories import Nonic

        plan = self.planner.plan(Nonic(duration, np.asarray(start, float), np.asarray(goal, float)))
        ang = np.zeros((plan.t.size, 2))
        rat, acc = np.zeros_like(ang), np.zeros_like(ang)
        for k, name in enumerate(plan.shape_names):
            j = {"phi_x": 0, "phi_y": 1}[name]
            ang[:, j], rat[:, j], acc[:, j] = plan.qs[:, k], plan.qsd[:, k], plan.qsdd[:, k]
        self.outer.follow(Reference(plan.t, plan.position, plan.velocity, plan.acceleration,
                                    ang, rat, acc), t)


class DriftingOdometry:
    """The estimator's odometry integrated again with its heading drifting at
    ``drift`` rad/s: body-frame increments re-accumulated in a turning frame."""

    def __init__(self, drift: float):
        self.drift, self.prev, self.pose = drift, None, None

    def __call__(self, x, y, yaw, restarted: bool):
        if self.prev is None or restarted or self.drift == 0.0:
            self.prev, self.pose = (x, y, yaw), [x, y, yaw]
            return x, y, yaw
        px, py, pyaw = self.prev
        c, s = math.cos(pyaw), math.sin(pyaw)
        bx, by = c * (x - px) + s * (y - py), -s * (x - px) + c * (y - py)
        o = self.pose
        co, so = math.cos(o[2]), math.sin(o[2])
        o[0] += co * bx - so * by
        o[1] += so * bx + co * by
        o[2] += _wrap(yaw - pyaw) + self.drift * DT
        self.prev = (x, y, yaw)
        return tuple(o)


class LocalizationRun:
    """The simulated robot, its controllers and estimator, and the localizer core."""

    def __init__(self, seed=0, start=(0.5, 0.5, 0.0), radius_error=0.0, heading_drift=0.0,
                 follow_tilt=True, localizer_overrides=None, planner=None):
        from ballbot_common.node_params import node_defaults
        from ballbot_control.estimator import StateEstimator
        from ballbot_dynamics.description import robot_geometry
        from ballbot_hw_sim.simulator import Simulator, default_config
        from ballbot_localization.grid import Grid
        from ballbot_localization.localizer import Localizer, LocalizerConfig

        cfg = default_config({"model": "ballbot_3d", "initial.x": start[0], "initial.y": start[1],
                              "initial.yaw": start[2], "initial.legs_down": False, "seed": seed,
                              "map": "lab"})
        self.sim = Simulator(cfg)
        ec = node_defaults("ballbot_control", "state_estimator")
        self.geometry = robot_geometry("ballbot_3d")
        self._estimator = lambda: StateEstimator(self.geometry.ball_radius * (1.0 + radius_error),
                                                 ec["velocity_filter_tau"], ec["rate_filter_tau"],
                                                 ec["yaw_rate_from_gyro"])
        self.est = self._estimator()
        self.odometry = DriftingOdometry(heading_drift)
        lp = {**node_defaults("ballbot_localization", "localizer"), "seed": seed,
              **(localizer_overrides or {})}
        self.loc = Localizer(LocalizerConfig.from_params(lp), seed=seed)
        g = self.sim.grid
        self.loc.set_map(Grid(g.data, g.resolution, g.origin))
        self.loc.set_initial_pose(*start)
        self.follow_tilt = follow_tilt
        self._planner = planner
        self.ctl = Controllers(planner)
        self.t = 0.0
        self.reset_ns = None
        self.log = []                       # (t, truth x, y, heading, est x, y, yaw)
        self.replay = []                    # (stamp, odometry, scan, laser pose) per scan
        self.state = None
        self._restarted = False
        self._measure()
        self.ctl.outer.keep_station((self.state.x, self.state.y))

    # ---------------------------------------------------------------- loop
    def _measure(self):
        from ballbot_localization.likelihood_field import Scan
        m = self.sim.measurement
        joints = {n: (float(p), float(v)) for n, p, v in
                  zip(m.joint_names, m.joint_position, m.joint_velocity)}
        s = self.est.update(m.stamp_ns, m.imu.orientation, m.imu.angular_velocity, joints,
                            reset_ns=self.reset_ns)
        self.state = s
        odom = self.odometry(s.x, s.y, s.yaw, self._restarted)
        self._restarted = False
        self.loc.add_odometry(m.stamp_ns, *odom)
        if m.scan is not None:
            lc = self.sim.laser.config
            scan = Scan(m.scan, lc.angle_min, lc.angle_increment, lc.range_min, lc.range_max)
            laser = self._laser_pose(s)
            self.loc.process_scan(m.stamp_ns, scan, laser)
            self.replay.append((m.stamp_ns, odom, scan, laser))
        m2o = self.loc.map_to_odom
        if m2o is not None:
            from ballbot_dynamics.transforms import Transform
            pose = m2o * Transform.planar(*odom)
            tr = m.truth
            self.log.append((self.t, tr["x"], tr["y"], tr["heading"],
                             pose.translation[0], pose.translation[1], pose.yaw))

    def _laser_pose(self, s):
        from ballbot_dynamics.frames import body_tilt
        from ballbot_dynamics.transforms import Transform
        mount = Transform(self.geometry.laser_in_base_link)
        if not self.follow_tilt:
            return mount.translation[0], mount.translation[1], 0.0
        t = body_tilt(s.roll, s.pitch, s.yaw, self.geometry.ball_radius) * mount
        return t.translation[0], t.translation[1], t.yaw

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds * RATE))):
            currents, tau = self.ctl.step(self.t, self.state)
            self.sim.set_ball_currents(currents)
            self.sim.set_yaw_torque(tau)
            self.sim.step_control()
            self.t += DT
            self._measure()
            if self.sim.status == "fallen":
                raise RuntimeError(f"the robot fell at t = {self.t:.2f} s")

    # ---------------------------------------------------------------- what a user does
    def map_pose(self):
        """The robot in the map as the localizer has it (x, y, heading)."""
        return self.log[-1][4:7]

    def goto(self, x: float, y: float, heading: float | None = None, duration: float = MOVE_S):
        """Move to map (x, y) (and turn to a map heading) through the localizer's map -> odom."""
        m2o = self.loc.map_to_odom
        goal = m2o.inverse().apply([x, y, 0.0])[:2]
        if heading is not None:
            self.ctl.heading = self.state.yaw + _wrap(heading - m2o.yaw - self.state.yaw)
        self.ctl.plan_move(self.t, (self.state.x, self.state.y), goal, duration)
        self.run(duration + 1.0)

    def hop(self, dx: float, dy: float, dyaw: float = 0.0, duration: float = 3.0):
        """A planned move by (dx, dy) in odom and a turn by dyaw (rad)."""
        start = (self.state.x, self.state.y)
        self.ctl.heading = self.state.yaw + dyaw
        self.ctl.plan_move(self.t, start, (start[0] + dx, start[1] + dy), duration)
        self.run(duration + 0.5)

    def push(self, fx: float, fy: float, duration: float = 0.2) -> None:
        result = self.sim.apply_disturbance(fx, fy, duration)
        if not result.accepted:
            raise RuntimeError(result.message)

    def kidnap(self, x: float, y: float, yaw: float, tell: bool) -> None:
        """``hw_sim/reset`` to (x, y, yaw), balancing; the estimator re-anchors odom at
        the first tick after it and the controllers start over (as in the graph)."""
        result = self.sim.reset(x, y, yaw, legs_down=False)
        if not result.accepted:
            raise RuntimeError(result.message)
        self.reset_ns = self.sim.stamp_ns + self.sim.control_period_ns
        self._restarted = True
        self.ctl = Controllers(self._planner)     # odom restarts at the reset pose
        self.ctl.outer.keep_station((0.0, 0.0))
        self.run(DT)                              # the estimator re-anchors here
        self.ctl.heading = self.state.yaw
        if tell:
            self.loc.request_global_localization()

    def errors(self, since: float = 0.0) -> np.ndarray:
        """(position m, heading rad) error per control period after ``since`` s."""
        a = np.array([r for r in self.log if r[0] >= since])
        pos = np.hypot(a[:, 4] - a[:, 1], a[:, 5] - a[:, 2])
        head = np.abs(_wrap(a[:, 6] - a[:, 3]))
        return np.stack([pos, head], axis=1)


def _planner():
    from ballbot_dynamics import load_model
    from ballbot_planner.shape_planner import ShapePlanner
    return ShapePlanner(load_model("ballbot_3d"), sample_period=0.01)


# ------------------------------------------------------------------------- tracking
def tour(run: LocalizationRun, quick: bool = False) -> LocalizationRun:
    """The 60 s tracking run (30 s quick): moves, turns, two pushes."""
    run.run(1.0)
    stops = TOUR[:4] if quick else TOUR
    headings = [0.0, math.pi / 2, math.pi / 2, math.pi, -math.pi / 2, -math.pi / 2, 0.0, -2.3, 0.0]
    for k, ((x, y), h) in enumerate(zip(stops, headings)):
        if k == 1:
            run.push(0.0, 60.0)            # across the motion, at its start
        run.goto(x, y, h)
        if k == 3:
            run.push(-80.0, 0.0)           # at rest
            run.run(2.0)
    run.run(60.0 - run.t if not quick else 1.0)
    return run


def _tracking_records(prefix: str, run: LocalizationRun, note: str) -> list[dict]:
    e = run.errors()
    rms = np.sqrt(np.mean(e ** 2, axis=0))
    mx = e.max(axis=0)
    return [
        {"metric": f"{prefix}.position_rms_m", "value": float(rms[0]), "unit": "m",
         "target": 0.03, "better": "lower", "note": note + f"; {run.t:.0f} s simulated"},
        {"metric": f"{prefix}.position_max_m", "value": float(mx[0]), "unit": "m",
         "target": None, "better": "lower"},
        {"metric": f"{prefix}.heading_rms_deg", "value": math.degrees(rms[1]), "unit": "deg",
         "target": 2.0, "better": "lower"},
        {"metric": f"{prefix}.heading_max_deg", "value": math.degrees(mx[1]), "unit": "deg",
         "target": None, "better": "lower"},
    ]


# ------------------------------------------------------------------------- kidnapping
def _clear(grid, x, y, margin) -> bool:
    """No obstacle within ``margin`` of (x, y) (12 points on a circle and the centre)."""
    return not any(grid.is_occupied_at(x + r * math.cos(a), y + r * math.sin(a))
                   for r in (0.0, margin) for a in np.linspace(0, 2 * math.pi, 12, endpoint=False))


def _free_pose(rng, grid, margin=0.5):
    while True:
        x, y = rng.uniform(margin, 3.5 - margin, size=2)
        if _clear(grid, x, y, margin):
            return float(x), float(y), float(rng.uniform(-math.pi, math.pi))


def _clear_direction(grid, x, y, length, first, margin=0.4):
    """The first of 16 map directions from ``first`` whose segment of ``length`` stays
    ``margin`` clear of obstacles (the operator knows where the robot is; the filter not)."""
    for k in range(16):
        a = first + k * math.pi / 8
        if all(_clear(grid, x + f * length * math.cos(a), y + f * length * math.sin(a), margin)
               for f in (0.25, 0.5, 0.75, 1.0)):
            return a
    raise RuntimeError(f"no clear direction from ({x:.2f}, {y:.2f})")


def _converged(run, since, twin_ok=True):
    """(seconds after ``since`` from which the estimate stays within the bounds of the
    truth or its twin, or None; True if of the truth itself)."""
    a = np.array([r for r in run.log if r[0] >= since])
    tx, ty, th, ex, ey, eh = (a[:, i] for i in range(1, 7))

    def within(x, y, h):
        return (np.hypot(ex - x, ey - y) <= CONVERGED_M) & (np.abs(_wrap(eh - h)) <= CONVERGED_RAD)

    for ok, real in ((within(tx, ty, th), True), (within(3.5 - tx, 3.5 - ty, th + math.pi), False)):
        if not twin_ok and not real:
            continue
        if ok[-1]:
            bad = np.nonzero(~ok)[0]
            first = 0 if bad.size == 0 else bad[-1] + 1
            return float(a[first, 0] - since), real
    return None, False


def kidnap_trial(seed: int, tell: bool, planner) -> tuple[float | None, bool]:
    from ballbot_hw_sim.maps import load_map
    rng = np.random.default_rng(100 + seed)
    grid = load_map("lab")
    run = LocalizationRun(seed=seed, start=(0.6, 0.6, 0.0), planner=planner)
    run.run(0.5)
    run.goto(1.5, 0.6, 0.0, duration=3.0)           # localized and moving
    x, y, yaw = _free_pose(rng, grid)
    run.kidnap(x, y, yaw, tell)
    t0 = run.t
    direction = math.atan2(1.75 - y, 1.75 - x)
    for length, turn in ((0.4, 1.2), (0.35, -1.2), (0.4, 0.8)):
        tr = run.sim.ground_truth()
        direction = _clear_direction(grid, tr["x"], tr["y"], length, direction)
        a = direction - yaw                     # odom axes: the drive unit at the reset heading
        run.hop(length * math.cos(a), length * math.sin(a), turn)
        direction += math.pi / 2
    run.run(max(0.0, t0 + TRIAL_S - run.t))
    return _converged(run, t0)


def _kidnap_records(mode: str, results) -> list[dict]:
    times = [t for t, _ in results if t is not None]
    real = [r for t, r in results if t is not None]
    n = len(results)
    worst = max(t if t is not None else TRIAL_S for t, _ in results)
    return [
        {"metric": f"kidnapped.{mode}.median_convergence_s",
         "value": float(np.median(times)) if times else TRIAL_S, "unit": "s", "target": 10.0,
         "better": "lower", "note": f"{n} trials; converged = within 0.1 m and 5 deg of the "
                                    f"true pose or its mirror twin until the trial's end "
                                    f"({TRIAL_S:g} s); median of the converged ones"},
        {"metric": f"kidnapped.{mode}.worst_convergence_s", "value": float(worst), "unit": "s",
         "target": 10.0, "better": "lower",
         "note": f"a trial that did not converge counts as its length, {TRIAL_S:g} s"},
        {"metric": f"kidnapped.{mode}.converged_share", "value": len(times) / n, "unit": "1",
         "target": None, "better": "higher"},
        {"metric": f"kidnapped.{mode}.true_pose_share", "value": (sum(real) / len(real)) if real else 0.0,
         "unit": "1", "target": None, "better": "higher",
         "note": "of the converged trials, those on the true pose (the rest: its twin, "
                 "indistinguishable on the point-symmetric lab map)"},
    ]


# ------------------------------------------------------------------------- cost
def update_cost(replay, particles: int = 500, seed: int = 0) -> dict:
    """Replays recorded scans and odometry through a fixed-size filter."""
    from ballbot_common.node_params import node_defaults
    from ballbot_hw_sim.maps import load_map
    from ballbot_localization.grid import Grid
    from ballbot_localization.localizer import Localizer, LocalizerConfig

    lp = {**node_defaults("ballbot_localization", "localizer"), "particles.resampling": "fixed",
          "particles.min": particles, "particles.max": particles, "update_min_d": 0.0,
          "update_min_a": 0.0}
    loc = Localizer(LocalizerConfig.from_params(lp), seed=seed)
    g = load_map("lab")
    loc.set_map(Grid(g.data, g.resolution, g.origin))
    loc.set_initial_pose(*replay[0][1])     # any pose: the cost does not depend on it
    cpu, wall = [], []
    for stamp, odom, scan, laser in replay:
        loc.add_odometry(stamp, *odom)
        c0, w0 = time.thread_time(), time.perf_counter()
        out = loc.process_scan(stamp, scan, laser)
        c1, w1 = time.thread_time(), time.perf_counter()
        if out.status == "updated":
            cpu.append(c1 - c0)
            wall.append(w1 - w0)
    cpu, wall = np.array(cpu[1:]), np.array(wall[1:])     # the first builds caches
    return {"cpu_mean": float(cpu.mean()), "cpu_p95": float(np.percentile(cpu, 95)),
            "wall_mean": float(wall.mean()), "updates": int(cpu.size), "count": loc.filter.count}


def run(quick: bool = False) -> list[dict]:
    planner = _planner()
    records = []
    t0 = time.perf_counter()
    base = tour(LocalizationRun(seed=0, planner=planner), quick)
    records += _tracking_records("lab_60s", base, "odometry as simulated (quantized encoders, "
                                 "IMU noise), laser noise 0.01 m")
    if not quick:
        worse = tour(LocalizationRun(seed=1, radius_error=0.02, heading_drift=math.radians(0.25),
                                     planner=planner))
        records += _tracking_records("lab_60s.odometry_errors", worse,
                                     "ball radius 2 % off in the estimator, odometry heading "
                                     "drifting 0.25 deg/s")
        upright = tour(LocalizationRun(seed=0, follow_tilt=False, planner=planner))
        records += _tracking_records("lab_60s.no_tilt_compensation", upright,
                                     "laser at its upright mount, not following the body tilt")
        for r in records[-4:]:
            r["target"] = None
    trials = 2 if quick else 8
    for mode, tell in (("on_request", True), ("automatic", False)):
        records += _kidnap_records(mode, [kidnap_trial(s, tell, planner) for s in range(trials)])
    cost = update_cost(base.replay)
    share = cost["cpu_mean"] * 10.0
    records += [
        {"metric": "update.500_particles.cpu_mean_ms", "value": cost["cpu_mean"] * 1e3, "unit": "ms",
         "target": None, "better": "lower",
         "note": f"{cost['updates']} updates, wall mean {cost['wall_mean'] * 1e3:.2f} ms"},
        {"metric": "update.500_particles.cpu_p95_ms", "value": cost["cpu_p95"] * 1e3, "unit": "ms",
         "target": None, "better": "lower"},
        {"metric": "update.500_particles.core_share_at_10hz", "value": share, "unit": "1",
         "target": 0.2, "better": "lower", "note": "mean CPU time per update x 10 Hz"},
    ]
    records.append({"metric": "bench.wall_s", "value": time.perf_counter() - t0, "unit": "s",
                    "target": None, "better": "lower"})
    return records


if __name__ == "__main__":
    for r in run(quick="--quick" in os.sys.argv):
        print(f"{r['metric']:55s} {r['value']:10.4g} {r['unit']}  {r.get('note', '')}")
