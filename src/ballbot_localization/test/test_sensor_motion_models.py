"""The sensor and motion models: likelihood field, odometry motion model, grid."""
import math

import numpy as np
import pytest

from ballbot_localization.grid import Grid, GridError
from ballbot_localization.likelihood_field import LaserModel, LikelihoodField, Scan, beam_endpoints
from ballbot_localization.motion_model import OdometryNoise, relative_motion, sample_motion

from loc_support import LASER_FORWARD


def test_signed_distance_is_zero_on_the_wall_surface(lab):
    """The lab's free area is [0, 3.5]^2; the walls start at x = 0 (cell edge)."""
    _, grid = lab
    field = LikelihoodField(grid, LaserModel())
    assert field.distance_at(0.0, 1.0) == pytest.approx(0.0, abs=1e-9)
    assert field.distance_at(0.3, 1.0) == pytest.approx(0.3, abs=1e-9)
    assert field.distance_at(-0.04, 1.0) == pytest.approx(-0.04, abs=1e-9)   # inside the wall
    # box [1.0, 1.5] x [2.0, 2.5]: 0.1 m left of its left face
    assert field.distance_at(0.9, 2.25) == pytest.approx(0.1, abs=1e-9)
    # far outside the map: the clipped maximum
    assert field.distance_at(50.0, 50.0) == pytest.approx(LaserModel().max_distance)


def test_scan_is_most_likely_at_the_true_pose(lab, lab_laser):
    _, grid = lab
    field = LikelihoodField(grid, LaserModel())
    truth = np.array([0.8, 0.7, 0.4])
    scan = lab_laser.scan(truth)
    ends = beam_endpoints(scan, (LASER_FORWARD, 0.0, 0.0), 60)
    offsets = np.array([[0, 0, 0], [0.05, 0, 0], [-0.05, 0, 0], [0, 0.05, 0], [0, -0.05, 0],
                        [0, 0, 0.05], [0, 0, -0.05]])
    ll = field.log_likelihood(truth + offsets, ends, scan.range_max)
    assert int(np.argmax(ll)) == 0
    assert ll[0] - ll[1:].max() > 5.0            # decisively (nats)


def test_only_returned_beams_enter():
    ranges = np.array([1.0, np.inf, -np.inf, np.nan, 0.01, 5.59, 5.6, 2.0])
    scan = Scan(ranges, -0.1, 0.05, 0.02, 5.6)
    r, a = scan.returned()
    assert r.tolist() == [1.0, 5.59, 2.0]
    np.testing.assert_allclose(a, [-0.1, 0.15, 0.25])
    ends = beam_endpoints(scan, (0.2, 0.0, math.pi / 2), 60)
    np.testing.assert_allclose(ends[0], [0.2 + math.cos(math.pi / 2 - 0.1), math.sin(math.pi / 2 - 0.1)])


def test_malformed_grids_are_refused():
    with pytest.raises(GridError, match="outside -1..100"):
        Grid(np.full((4, 4), 101), 0.05, (0, 0, 0))
    with pytest.raises(GridError, match="resolution"):
        Grid(np.zeros((4, 4)), 0.0, (0, 0, 0))
    with pytest.raises(GridError, match="values"):
        Grid.from_message(4, 4, 0.05, (0, 0, 0), [0] * 15)
    with pytest.raises(GridError, match="no occupied cell"):
        LikelihoodField(Grid(np.zeros((4, 4)), 0.05, (0, 0, 0)), LaserModel())


def test_grid_cells_and_world_points_agree_with_a_rotated_origin():
    grid = Grid(np.zeros((10, 20)), 0.1, (1.0, 2.0, 0.5))
    col, row = grid.world_to_cell(*grid.cell_to_world(3.25, 7.5))
    assert (col, row) == pytest.approx((3.25, 7.5))
    x, y = grid.cell_to_world(0.0, 0.0)
    assert (x, y) == pytest.approx((1.0, 2.0))


def test_relative_motion_is_the_motion_in_the_old_body_frame():
    old, new = (1.0, 2.0, 0.5), (1.3, 2.1, 0.9)
    dx, dy, dyaw = relative_motion(old, new)
    moved = sample_motion(np.array([old]), (dx, dy, dyaw), OdometryNoise(0, 0, 0, 0, 0),
                          np.random.default_rng(0))[0]
    np.testing.assert_allclose(moved, new, atol=1e-12)


def test_motion_noise_has_the_configured_spread():
    """1 m straight ahead: along-track std 0.05 m, cross-track 0.02 m, heading 0.03 rad."""
    noise = OdometryNoise(translation_per_m=0.05, strafe_per_m=0.02, translation_per_rad=0.0,
                          rotation_per_rad=0.0, rotation_per_m=0.03)
    poses = np.zeros((20000, 3))
    poses[:, 2] = math.pi / 2                     # facing +y: along-track is y
    out = sample_motion(poses, (1.0, 0.0, 0.0), noise, np.random.default_rng(1))
    assert np.mean(out[:, 1]) == pytest.approx(1.0, abs=0.002)
    assert np.std(out[:, 1]) == pytest.approx(0.05, rel=0.05)
    assert np.std(out[:, 0]) == pytest.approx(0.02, rel=0.05)
    assert np.std(out[:, 2]) == pytest.approx(0.03, rel=0.05)
    with pytest.raises(ValueError):
        OdometryNoise(translation_per_m=-0.1)


def test_beams_on_an_unmapped_obstacle_are_skipped(lab):
    """A box dropped where the map has none (as the demo does): the beams that end on it
    are far from every mapped surface for the particles about the robot, so they leave
    the likelihood; the beams on the walls stay."""
    import dataclasses
    from loc_support import LabLaser
    m, grid = lab
    data = np.array(m.data, copy=True)
    rows, cols = np.indices(data.shape)
    cx = m.origin[0] + (cols + 0.5) * m.resolution
    cy = m.origin[1] + (rows + 0.5) * m.resolution
    data[np.hypot(cx - 3.0, cy - 1.15) < 0.15] = 100
    seen = LabLaser(dataclasses.replace(m, data=data))
    truth = np.array([2.2, 0.52, 0.0])
    scan = seen.scan(truth)
    ends = beam_endpoints(scan, (LASER_FORWARD, 0.0, 0.0), 60)
    rng = np.random.default_rng(0)
    particles = truth + rng.normal(0.0, [0.05, 0.05, 0.03], (500, 3))
    field = LikelihoodField(grid, LaserModel(beam_skip_distance=0.15))
    c, s = math.cos(truth[2]), math.sin(truth[2])
    world = truth[:2] + ends @ np.array([[c, s], [-s, c]])
    on_box = np.hypot(world[:, 0] - 3.0, world[:, 1] - 1.15) < 0.25
    assert on_box.sum() >= 2
    wx = particles[:, 0:1] + np.cos(particles[:, 2:3]) * ends[:, 0] - np.sin(particles[:, 2:3]) * ends[:, 1]
    wy = particles[:, 1:2] + np.sin(particles[:, 2:3]) * ends[:, 0] + np.cos(particles[:, 2:3]) * ends[:, 1]
    keep = field.kept_beams(field.distance_at(wx, wy))
    assert not keep[on_box].any() and keep[~on_box].mean() > 0.9
    ll, used = field.scan_log_likelihood(particles, ends, scan.range_max)
    assert used == keep.sum() and ll.shape == (500,)
    # off, every beam counts
    off = LikelihoodField(grid, LaserModel())
    assert off.scan_log_likelihood(particles, ends, scan.range_max)[1] == len(ends)


def test_no_beam_is_skipped_while_the_particles_are_spread(lab, lab_laser):
    """A global localization: the hypotheses far from the truth must not vote the true
    pose's beams away."""
    _, grid = lab
    truth = np.array([0.8, 0.7, 0.4])
    ends = beam_endpoints(lab_laser.scan(truth), (LASER_FORWARD, 0.0, 0.0), 60)
    rng = np.random.default_rng(1)
    spread = np.column_stack([rng.uniform(0.2, 3.3, 2000), rng.uniform(0.2, 3.3, 2000),
                              rng.uniform(-math.pi, math.pi, 2000)])
    field = LikelihoodField(grid, LaserModel(beam_skip_distance=0.15))
    assert field.scan_log_likelihood(spread, ends, 5.6)[1] == len(ends)
    near = truth + rng.normal(0.0, [0.02, 0.02, 0.01], (500, 3))
    assert field.scan_log_likelihood(near, ends, 5.6)[1] == len(ends)   # the map explains them all
