"""The particle filter and the localizer core on the lab map with the simulator's laser."""
import math

import numpy as np
import pytest
from scipy.stats import chi2, norm

from ballbot_dynamics.transforms import Transform
from ballbot_localization.likelihood_field import LaserModel, LikelihoodField
from ballbot_localization.localizer import Localizer, LocalizerConfig
from ballbot_localization.motion_model import OdometryNoise
from ballbot_localization.particle_filter import FilterConfig, ParticleFilter, kld_bound

from loc_support import LASER_FORWARD, lab_circle, lab_twin, pose_error

LASER = (LASER_FORWARD, 0.0, 0.0)
STEP_NS = 100_000_000          # 10 Hz scans


def make_filter(grid, seed=0, **cfg):
    return ParticleFilter(LikelihoodField(grid, LaserModel()), FilterConfig(**cfg),
                          np.random.default_rng(seed))


def test_kld_bound_follows_the_chi_square_quantile():
    for k in (10, 100, 1000):
        exact = chi2.ppf(0.99, k - 1) / (2 * 0.05)
        assert kld_bound(k, 0.05, norm.ppf(0.99)) == pytest.approx(exact, rel=0.01)
    assert kld_bound(1, 0.05, 2.3) == 1


def test_kld_resampling_adapts_the_count(lab):
    _, grid = lab
    pf = make_filter(grid, min_particles=300, max_particles=4000)
    pf.init_uniform()
    pf.resample()
    assert pf.count == 4000            # spread over the room: as many as allowed
    pf.init_gaussian((1.0, 1.0, 0.0), np.diag([1e-4, 1e-4, 1e-4]))
    pf.resample()
    assert pf.count == 300             # a tight cloud: the minimum
    fixed = make_filter(grid, min_particles=300, max_particles=4000, resampling="fixed")
    fixed.init_uniform()
    fixed.resample()
    assert fixed.count == 300


def test_estimate_takes_the_heavier_hypothesis_and_wraps_the_heading(lab):
    _, grid = lab
    pf = make_filter(grid)
    rng = np.random.default_rng(2)
    a = np.column_stack([rng.normal(1.0, 0.02, 300), rng.normal(1.0, 0.02, 300),
                         rng.normal(math.pi, 0.03, 300)])
    a[:, 2] = (a[:, 2] + math.pi) % (2 * math.pi) - math.pi      # straddles +-pi
    b = np.column_stack([rng.normal(2.5, 0.02, 200), rng.normal(2.5, 0.02, 200), np.zeros(200)])
    pf.poses = np.vstack([a, b])
    pf.weights = np.full(500, 1 / 500)
    e = pf.estimate()
    assert e.clusters == 2 and e.weight == pytest.approx(0.6)
    assert pose_error(e.pose, (1.0, 1.0, math.pi)) < (0.01, 0.01)
    assert math.sqrt(e.covariance[2, 2]) == pytest.approx(0.03, rel=0.2)   # not 2 pi wide
    pf.weights = np.r_[np.full(300, 0.2 / 300), np.full(200, 0.8 / 200)]
    assert pose_error(pf.estimate().pose, (2.5, 2.5, 0.0))[0] < 0.01


def _run(loc, laser, poses, odometry=lambda p: p, t0=0):
    """Feed odometry and scans along true ``poses``; returns (outcome, the robot's pose
    in the map as map -> odom * odometry gives it) per scan."""
    out = []
    for k, truth in enumerate(poses):
        t = t0 + (k + 1) * STEP_NS
        odom = odometry(truth)
        loc.add_odometry(t, *odom)
        res = loc.process_scan(t, laser.scan(truth), LASER)
        pose = None
        if res.map_to_odom is not None:
            chained = res.map_to_odom * Transform.planar(*odom)
            pose = (chained.translation[0], chained.translation[1], chained.yaw)
        out.append((res, pose))
    return out


def _drifting_odometry(scale=1.03, drift=0.0005, origin=(0.4, -0.2, 0.3)):
    """Odometry with a 3 % distance error and a heading drift of ``drift`` rad per
    step (0.3 deg/s at 10 Hz: a drive unit turning slowly on the floor), in a frame
    offset from the map (as odom is)."""
    state = {"prev": None, "odom": np.array(origin, float)}

    def odometry(truth):
        truth = np.asarray(truth, float)
        if state["prev"] is not None:
            prev = state["prev"]
            c, s = math.cos(prev[2]), math.sin(prev[2])
            d = truth[:2] - prev[:2]
            body = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]]) * scale
            o = state["odom"]
            co, so = math.cos(o[2]), math.sin(o[2])
            o[:2] += [co * body[0] - so * body[1], so * body[0] + co * body[1]]
            o[2] += (truth[2] - prev[2]) + drift
        state["prev"] = truth
        return tuple(state["odom"])
    return odometry


def started(grid, seed, pose=None):
    """A localizer on ``grid``, started about ``pose`` (None: global localization)."""
    loc = Localizer(LocalizerConfig(), seed=seed)
    loc.set_map(grid)
    if pose is not None:
        loc.set_initial_pose(*pose)
    return loc


def test_tracks_the_pose_despite_drifting_odometry(lab, lab_laser):
    poses = lab_circle(300)
    loc = started(lab[1], 1, poses[0])
    results = _run(loc, lab_laser, poses, _drifting_odometry())
    errors = np.array([pose_error(pose, p) for (_, pose), p in zip(results, poses)])[20:]
    rms = np.sqrt(np.mean(errors ** 2, axis=0))
    assert rms[0] < 0.015 and rms[1] < math.radians(1.0)
    assert errors.max(axis=0)[0] < 0.04
    updates = [r for r, _ in results if r.status == "updated"]
    assert len(updates) > 100
    # the estimate itself (at the updates) is the chained pose there
    res, pose = next((r, p) for r, p in reversed(results) if r.status == "updated")
    assert pose_error(pose, res.estimate.pose) < (1e-9, 1e-9)
    # odom drifted from the map (0.15 rad over the run): map -> odom followed it
    drift = abs(results[-1][0].map_to_odom.yaw - results[20][0].map_to_odom.yaw)
    assert drift == pytest.approx(0.14, abs=0.03)


def test_odometry_jump_is_a_restart_not_a_motion(lab, lab_laser):
    poses = lab_circle(40)
    loc = started(lab[1], 2, poses[0])
    _run(loc, lab_laser, poses)
    before = loc.estimate.pose
    t = 41 * STEP_NS
    assert loc.add_odometry(t, 10.0, -5.0, 2.0)          # 11 m in 0.1 s: odom restarted
    res = loc.process_scan(t, lab_laser.scan(poses[-1]), LASER)
    assert res.status == "updated" and loc.odometry.restarts == 1
    assert pose_error(res.estimate.pose, before)[0] < 0.02   # particles not teleported
    _run(loc, lab_laser, poses[::-1], odometry=lambda p: (p[0] + 9.0, p[1] - 6.0, p[2]), t0=t)
    assert pose_error(loc.estimate.pose, poses[0])[0] < 0.03


def test_global_localization_finds_the_robot_or_its_symmetric_twin(lab, lab_laser):
    loc = started(lab[1], 3)                       # no initial pose: global at the map
    assert loc.filter.count == LocalizerConfig().filter.max_particles
    poses = lab_circle(80, start_angle=1.0, step=0.03)
    results = _run(loc, lab_laser, poses)
    final = results[-1][0].estimate
    errors = min(pose_error(final.pose, poses[-1]), pose_error(final.pose, lab_twin(poses[-1])))
    assert errors[0] < 0.05 and errors[1] < math.radians(3.0)
    assert final.weight > 0.45
    assert loc.filter.count < 2000                 # KLD shrank the set once localized


def test_kidnapped_robot_recovers_without_being_told(lab, lab_laser):
    """Carried away without odometry (a simulator reset): the fit drops, random
    particles flow in, and the filter finds the robot again (or its twin)."""
    poses = lab_circle(60)
    loc = started(lab[1], 4, poses[0])
    _run(loc, lab_laser, poses)
    kidnapped = lab_circle(150, start_angle=3.0, step=0.03)
    results = _run(loc, lab_laser, kidnapped, odometry=lambda p: (p[0] - 1.0, p[1] + 0.5, p[2]),
                   t0=61 * STEP_NS)
    assert sum(r.random_particles for r, _ in results) > 100
    final = results[-1][0].estimate
    errors = min(pose_error(final.pose, kidnapped[-1]), pose_error(final.pose, lab_twin(kidnapped[-1])))
    assert errors[0] < 0.05 and errors[1] < math.radians(3.0)


def test_waits_for_the_map_and_the_odometry(lab, lab_laser):
    _, grid = lab
    loc = Localizer(LocalizerConfig(), seed=5)
    scan = lab_laser.scan((1.0, 0.5, 0.0))
    assert loc.process_scan(STEP_NS, scan, LASER).status == "no_map"
    loc.set_initial_pose(1.0, 0.5, 0.0)            # before the map: kept for it
    loc.set_map(grid)
    assert pose_error(loc.estimate.pose, (1.0, 0.5, 0.0))[0] < 0.02
    assert loc.process_scan(STEP_NS, scan, LASER).status == "no_odometry"
    loc.add_odometry(STEP_NS, 0.0, 0.0, 0.0)
    assert loc.process_scan(STEP_NS, scan, LASER).status == "updated"
    loc.add_odometry(2 * STEP_NS, 0.001, 0.0, 0.0)
    assert loc.process_scan(2 * STEP_NS, scan, LASER).status == "not_moved"
    with pytest.raises(ValueError):
        loc.set_initial_pose(math.nan, 0.0, 0.0)
    with pytest.raises(ValueError):
        LocalizerConfig(noise=OdometryNoise(), update_min_d=-1.0)
