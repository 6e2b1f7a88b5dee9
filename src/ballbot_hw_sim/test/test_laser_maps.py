"""Laser ray casting (analytic distances) and the Nav2 map loader."""
import math

import numpy as np
import pytest

from ballbot_hw_sim import maps
import dataclasses

from ballbot_hw_sim.laser import Laser, cast_rays, grid_segments
from ballbot_hw_sim.sim_config import sim_config
from ballbot_hw_sim.obstacles import BOX, CIRCLE, Obstacle, ObstacleSet


def _laser(**changes):
    """hw_sim's laser with ``changes``."""
    return dataclasses.replace(sim_config().laser, **changes)


def wall_map(tmp_path, wall_x=3.0, res=0.05):
    """A 6 m x 4 m map, origin (-1, -2), occupied for x >= wall_x."""
    cols, rows = int(6 / res), int(4 / res)
    xc = -1.0 + (np.arange(cols) + 0.5) * res
    occ = np.tile(xc >= wall_x, (rows, 1))
    maps.write_map(tmp_path / "wall.yaml", occ, res, (-1.0, -2.0, 0.0))
    return maps.load_map(str(tmp_path / "wall.yaml"))


def test_ranges_equal_analytic_distance_to_wall(tmp_path):
    grid = wall_map(tmp_path)
    laser = Laser(_laser(noise=0.0), grid)
    ox, oy, heading = 0.3, -0.4, 0.25
    ranges = laser.scan(ox, oy, heading)
    angles = heading + laser.config.angles
    expected = (3.0 - ox) / np.cos(angles)
    expected = np.where((np.cos(angles) > 0) & (expected <= 5.6), expected, np.inf)
    # beyond the map's y extent the wall ends: keep only rays hitting within it
    hit_y = oy + expected * np.sin(angles)
    inside = np.isfinite(expected) & (np.abs(hit_y) < 2.0 - 1e-9)
    assert inside.sum() > 100
    np.testing.assert_allclose(ranges[inside], expected[inside], atol=1e-9)
    assert np.all(np.isinf(ranges[np.cos(angles) < -1e-9]))
    assert laser.config.count == 501


def test_ranges_equal_analytic_distance_to_circle_and_box():
    obstacles = ObstacleSet()
    obstacles.replace([Obstacle("c", CIRCLE, 2.0, 0.5, radius=0.4, vx=0.5, t0=0.0)])
    laser = Laser(_laser(noise=0.0), None)
    t = 2.0                                                  # centre moved to (3.0, 0.5)
    ranges = laser.scan(0.0, 0.0, 0.0, obstacles.circles(t), obstacles.boxes(t))
    angles = laser.config.angles
    cx, cy, rad = 3.0, 0.5, 0.4
    b = np.cos(angles) * cx + np.sin(angles) * cy
    disc = b * b - (cx * cx + cy * cy - rad * rad)
    hit = disc >= 0
    assert hit.sum() > 5
    np.testing.assert_allclose(ranges[hit], (b - np.sqrt(np.maximum(disc, 0.0)))[hit], atol=1e-9)
    assert np.all(np.isinf(ranges[~hit]))
    # the ray through the centre sees the near surface
    k = np.argmin(np.abs(angles - math.atan2(cy, cx)))
    assert ranges[k] == pytest.approx(math.hypot(cx, cy) - rad, abs=2e-3)
    # a box of 1 m x 2 m at (2, 0) yawed 0: the front face is at x = 1.5
    obstacles.replace([Obstacle("b", BOX, 2.0, 0.0, size_x=1.0, size_y=2.0)])
    ranges = laser.scan(0.0, 0.0, 0.0, obstacles.circles(0.0), obstacles.boxes(0.0))
    front = np.abs(1.5 * np.tan(angles)) < 1.0
    np.testing.assert_allclose(ranges[front & (np.abs(angles) < 1.2)],
                               (1.5 / np.cos(angles))[front & (np.abs(angles) < 1.2)], atol=1e-9)


def test_range_limits_and_seeded_noise():
    cfg = _laser(noise=0.01, range_max=2.0)
    seg = np.array([[1.0, -10.0, 1.0, 10.0]])
    a = Laser(cfg, None, seed=3)
    a.static_segments = seg
    b = Laser(cfg, None, seed=3)
    b.static_segments = seg
    ra, rb = a.scan(0.0, 0.0, 0.0), b.scan(0.0, 0.0, 0.0)
    np.testing.assert_array_equal(ra, rb)
    finite = np.isfinite(ra)
    exact = 1.0 / np.cos(cfg.angles)
    assert np.all(exact[~finite] > 1.9)
    err = ra[finite] - exact[finite]
    assert 0.005 < err.std() < 0.02
    assert np.all(cast_rays((0.0, 0.0), np.array([0.0]), seg) == 1.0)


def test_grid_segments_lab_map():
    grid = maps.load_map("lab")
    assert grid.resolution == 0.05 and grid.size == pytest.approx((3.7, 3.7))
    segs = grid_segments(grid)
    # walls of the 3.5 m free area and two boxes: few merged segments
    assert 8 <= len(segs) <= 16
    laser = Laser(_laser(noise=0.0), grid)
    r = laser.scan(0.5, 0.5, 0.0)
    mid = laser.config.count // 2
    assert r[mid] == pytest.approx(3.0, abs=1e-9)           # east wall at x = 3.5
    r = laser.scan(1.25, 0.5, math.pi / 2)
    assert r[mid] == pytest.approx(1.5, abs=1e-9)           # box 1 bottom face at y = 2.0
    assert not grid.is_occupied_at(2.0, 2.0) and grid.is_occupied_at(1.25, 2.25)
    assert np.all(laser.scan(1.25, 2.25, 0.0) == -np.inf)    # inside a box: too close


@pytest.mark.parametrize("name,size", [("lab", (3.7, 3.7)), ("empty", (10.2, 10.2)),
                                       ("corridor", (20.2, 2.6))])
def test_shipped_maps_load(name, size):
    grid = maps.load_map(name)
    assert grid.size == pytest.approx(size)
    assert set(np.unique(grid.data)) <= {0, 100}


def test_map_roundtrip_and_pgm_orientation(tmp_path):
    occ = np.zeros((4, 6), bool)
    occ[0, 0] = True                                         # bottom-left cell
    maps.write_map(tmp_path / "m.yaml", occ, 0.1, (1.0, 2.0, 0.0))
    grid = maps.load_map(str(tmp_path / "m.yaml"))
    assert grid.data[0, 0] == 100 and grid.data.sum() == 100
    assert grid.is_occupied_at(1.05, 2.05) and not grid.is_occupied_at(1.05, 2.35)
    pixels, maxval = maps.read_pgm(tmp_path / "m.pgm")
    assert pixels[-1, 0] == 0 and maxval == 255               # PGM row 0 is the top


def _write(tmp_path, text, pgm=b"P5\n2 2\n255\n\x00\xfe\xfe\xfe"):
    (tmp_path / "m.pgm").write_bytes(pgm)
    path = tmp_path / "m.yaml"
    path.write_text(text)
    return str(path)


GOOD = "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


@pytest.mark.parametrize("text,pgm,problem", [
    (GOOD.replace("resolution: 0.1", "resolution: -1"), None, "resolution"),
    (GOOD.replace("origin: [0, 0, 0]", "origin: [0, 0]"), None, "origin"),
    (GOOD.replace("image: m.pgm\n", ""), None, "image"),
    (GOOD.replace("free_thresh: 0.196", "free_thresh: 0.9"), None, "free_thresh"),
    (GOOD.replace("m.pgm", "missing.pgm"), None, "cannot read"),
    (GOOD, b"P6\n2 2\n255\n\x00\x00\x00\x00", "not a PGM"),
    (GOOD, b"P5\n2 2\n255\n\x00", "truncated"),
    ("image: [unclosed\n", None, "not valid YAML"),
    ("- just\n- a list\n", None, "expected a mapping"),
])
def test_malformed_maps_are_rejected_with_clear_error(tmp_path, text, pgm, problem):
    path = _write(tmp_path, text, pgm or b"P5\n2 2\n255\n\x00\xfe\xfe\xfe")
    with pytest.raises(maps.MapError) as err:
        maps.load_map(path)
    assert problem in str(err.value)
    assert "m.yaml" in str(err.value) or "pgm" in str(err.value)


def test_good_small_map_and_unknown_name(tmp_path):
    grid = maps.load_map(_write(tmp_path, GOOD))
    assert grid.data.tolist() == [[0, 0], [100, 0]]         # bottom row first
    with pytest.raises(maps.MapError, match="known"):
        maps.load_map("no_such_map")


def test_obstacle_validation():
    s = ObstacleSet()
    with pytest.raises(ValueError, match="radius"):
        s.replace([Obstacle("c", CIRCLE, 0.0, 0.0, radius=0.0)])
    with pytest.raises(ValueError, match="duplicate"):
        s.replace([Obstacle("a", CIRCLE, 0, 0, radius=1), Obstacle("a", CIRCLE, 0, 0, radius=1)])
    with pytest.raises(ValueError, match="finite"):
        s.replace([Obstacle("b", BOX, math.inf, 0, size_x=1, size_y=1)])
    assert len(s) == 0
