"""Occupancy grids for the policy library: adapters, conservative resampling, laser updates."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from ballbot_planner.occupancy import (GridMap, LaserHysteresis, MapFormatError, ScanOccupancy,
                                       as_grid_map)
from ballbot_planner.procedural_maps import lab_like_map, office_map, random_box_map

RULE = LaserHysteresis(hit_weight=2, miss_weight=1, occupied_level=4, free_level=1, max_level=6)


def _occupancy_grid(data, width, height, resolution=0.1, origin=(1.0, 2.0), yaw=0.0):
    q = SimpleNamespace(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    pose = SimpleNamespace(position=SimpleNamespace(x=origin[0], y=origin[1], z=0.0), orientation=q)
    info = SimpleNamespace(resolution=resolution, width=width, height=height, origin=pose)
    return SimpleNamespace(info=info, data=list(data))


def test_occupancy_grid_message_is_read_row_major_from_the_bottom():
    data = [0] * 12
    data[1 * 4 + 2] = 100       # row 1, col 2
    data[0] = -1                # unknown
    grid = as_grid_map(_occupancy_grid(data, 4, 3))
    assert grid.shape == (3, 4) and grid.origin == (1.0, 2.0)
    assert grid.occupied[1, 2] and grid.occupied[0, 0] and grid.occupied.sum() == 2
    assert not as_grid_map(_occupancy_grid(data, 4, 3), unknown_is_occupied=False).occupied[0, 0]
    assert tuple(grid.cell_of((1.25, 2.15))) == (1, 2)


def test_the_float32_resolution_of_a_message_resamples_without_spurious_cells():
    occ = np.zeros((74, 74), np.int8)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = 100          # 0.1 m walls
    as_float32 = float(np.float32(0.05))                                 # 0.0500000007
    grid = as_grid_map(_occupancy_grid(occ.ravel(), 74, 74, as_float32, (-0.1, -0.1)))
    assert grid.resolution == 0.05
    coarse = grid.resampled(0.1)
    assert coarse.shape == (37, 37) and coarse.occupied.sum() == 4 * 36   # the walls, no more


def test_simulator_style_map_objects_are_read():
    sim = SimpleNamespace(data=np.array([[0, 100], [0, 0]], np.int8), resolution=0.05,
                          origin=(-0.1, -0.1, 0.0), source="lab.yaml")
    grid = as_grid_map(sim)
    assert grid.occupied.tolist() == [[False, True], [False, False]]


@pytest.mark.parametrize("bad, match", [
    (_occupancy_grid([0] * 5, 2, 3), "5 data values"),
    (_occupancy_grid([0] * 6, 2, 3, yaw=0.3), "rotated"),
    (_occupancy_grid([0] * 6, 2, 3, resolution=float("nan")), "resolution"),
    (_occupancy_grid([0, 0, 0, 0, 0, 101], 2, 3), "-1..100"),
    (SimpleNamespace(data=np.zeros((2, 2), float), resolution=0.1, origin=(0, 0)), "integers"),
    ("lab", "cannot read a map"),
])
def test_malformed_maps_are_refused(bad, match):
    with pytest.raises(MapFormatError, match=match):
        as_grid_map(bad)


def test_gridmap_validates_its_fields():
    with pytest.raises(MapFormatError, match="boolean"):
        GridMap(np.zeros((2, 2), int), 0.1, (0, 0))
    with pytest.raises(MapFormatError, match="origin"):
        GridMap(np.zeros((2, 2), bool), 0.1, (0, float("inf")))


def test_resampling_never_loses_an_obstacle_and_marks_the_outside():
    rng = np.random.default_rng(3)
    fine = GridMap(rng.random((37, 41)) < 0.03, 0.05, (-0.07, 0.013))
    coarse = fine.resampled(0.1)
    assert coarse.origin == pytest.approx((-0.1, 0.0))
    # every fine obstacle lies in an occupied coarse cell
    r, c = np.nonzero(fine.occupied)
    for dx in (0.001, 0.049):
        for dy in (0.001, 0.049):
            pts = np.stack([fine.origin[0] + c * 0.05 + dx, fine.origin[1] + r * 0.05 + dy], 1)
            rc = coarse.cell_of(pts)
            assert coarse.occupied[rc[:, 0], rc[:, 1]].all()
    # a coarse cell reaching past the fine map's edge is occupied; an interior free one is not
    assert coarse.occupied[:, 0].all() and coarse.occupied[0, :].all()
    x0, x1, y0, y1 = fine.extent
    assert coarse.extent[1] >= x1 - 1e-9 and coarse.extent[3] >= y1 - 1e-9
    assert (~coarse.occupied).sum() > 0.5 * coarse.occupied.size


def test_lab_like_map_matches_the_description():
    lab = lab_like_map()
    for xy, occ in [((1.2, 2.2), True), ((2.2, 1.2), True), ((2.0, 2.0), False), ((0.05, 3.0), False),
                    ((-0.05, 1.0), True), ((1.7, 3.55), True)]:
        r, c = lab.cell_of(xy)
        assert lab.occupied[r, c] == occ, xy


def test_procedural_maps_are_deterministic_and_seeded():
    a, b, c = office_map(20, 20, seed=1), office_map(20, 20, seed=1), office_map(20, 20, seed=2)
    assert np.array_equal(a.occupied, b.occupied) and not np.array_equal(a.occupied, c.occupied)
    assert np.array_equal(random_box_map(3, 3, 4, 7).occupied, random_box_map(3, 3, 4, 7).occupied)


def test_office_rooms_are_connected_through_their_doors():
    from scipy.ndimage import label
    office = office_map(50, 50, seed=0)
    free = ~office.occupied & (office.clearance() >= 0.3)   # room for a 0.6 m wide body
    labels, n = label(free)
    sizes = np.bincount(labels.ravel())[1:]
    assert sizes.max() > 0.97 * sizes.sum()


def _scan_grid():
    occ = np.zeros((40, 40), bool)
    occ[:, 0] = occ[:, -1] = occ[0, :] = occ[-1, :] = True
    return GridMap(occ, 0.1, (0.0, 0.0))


def _beam(distance, n=1, max_range=3.0):
    return np.full(n, distance), 0.0, 0.0, 0.02, max_range


def test_laser_hits_mark_after_the_occupied_level_and_misses_clear_with_hysteresis():
    laser = ScanOccupancy(_scan_grid(), RULE)
    pose = (1.05, 2.05, 0.0)
    ranges, a0, da, rmin, rmax = _beam(1.0)
    first = laser.integrate(ranges, a0, da, rmin, rmax, pose)
    assert first.occupied.size == 0                      # score 2 < 4: not yet
    second = laser.integrate(ranges, a0, da, rmin, rmax, pose)
    cell = np.ravel_multi_index(laser.grid.cell_of((2.05, 2.05)), laser.grid.shape)
    assert second.occupied.tolist() == [cell]
    # the obstacle left: beams now pass through its cell; score 6 -> free only at <= 1
    far = _beam(2.5)[0]
    freed_after = None
    for k in range(8):
        change = laser.integrate(far, a0, da, rmin, rmax, pose)
        if change.freed.size:
            freed_after = k + 1
            assert change.freed.tolist() == [cell]
            break
    assert freed_after == 3                              # 4 (after 2 hits) -> 3, 2, 1: free
    assert not laser.dynamic.reshape(-1)[cell]


def test_laser_never_changes_static_cells_and_follows_rep117():
    grid = _scan_grid()
    laser = ScanOccupancy(grid, RULE)
    pose = (2.05, 2.05, math.pi)            # looking at the wall x = 0
    for _ in range(4):
        laser.integrate(np.array([2.0]), 0.0, 0.0, 0.02, 5.0, pose)
    assert not laser.dynamic.any()          # the hits are on the static wall
    laser.set_dynamic(np.pad(np.ones((1, 1), bool), ((20, 19), (15, 24))))
    assert laser.dynamic[20, 15]
    for ranges in ([np.nan], [-np.inf], [0.01]):   # invalid returns are ignored
        assert not laser.integrate(np.array(ranges), 0.0, 0.0, 0.02, 5.0, pose)
    for _ in range(5):                      # +inf: nothing within range: the beam clears
        change = laser.integrate(np.array([np.inf]), 0.0, 0.0, 0.02, 5.0, pose)
    assert not laser.dynamic[20, 15]
    with pytest.raises(ValueError, match="finite"):
        laser.integrate(np.array([1.0]), 0.0, 0.0, 0.02, 5.0, (np.nan, 0, 0))
    with pytest.raises(ValueError, match="range_min"):
        laser.integrate(np.array([1.0]), 0.0, 0.0, 1.0, 0.5, pose)
    with pytest.raises(ValueError, match="free_level"):
        LaserHysteresis(2, 1, 4, 4, 6)


def test_obstacle_distance_is_exact_to_the_cell_squares():
    occ = np.zeros((20, 20), bool)
    occ[10, 10] = True                      # the square [1.0, 1.1] x [1.0, 1.1]
    grid = GridMap(occ, 0.1, (0.0, 0.0))
    assert grid.obstacle_distance((1.05, 1.3), 0.5) == pytest.approx(0.2)
    assert grid.obstacle_distance((0.7, 0.7), 0.5) == pytest.approx(np.hypot(0.3, 0.3))
    assert grid.obstacle_distance((1.05, 1.05), 0.5) == 0.0
    assert grid.obstacle_distance((0.5, 1.5), 0.3) == np.inf
    assert grid.obstacle_distance((0.05, 1.5), 0.3) == pytest.approx(0.05)   # off-grid counts


def test_returns_next_to_the_static_map_are_the_map_not_new_obstacles():
    grid = _scan_grid()                     # walls: the outer ring of 0.1 m cells
    pose = (2.05, 2.05, math.pi)            # looking at the wall cells x in [0, 0.1]
    # returns a little in front of the wall's surface (range noise, localization error)
    ranges = np.array([1.93, 1.91, 1.94])
    for margin, marked in ((0.0, True), (0.15, False)):
        laser = ScanOccupancy(grid, RULE, static_margin=margin)
        for _ in range(3):
            laser.integrate(ranges, -0.01, 0.01, 0.02, 5.0, pose)
        assert laser.dynamic.any() == marked
    # an object a cell farther from the wall is still seen
    laser = ScanOccupancy(grid, RULE, static_margin=0.15)
    for _ in range(3):
        laser.integrate(np.array([1.6]), 0.0, 0.0, 0.02, 5.0, pose)
    row, col = laser.grid.cell_of((0.45, 2.05))
    assert laser.dynamic[row, col] and laser.dynamic.sum() == 1
    with pytest.raises(ValueError, match="static_margin"):
        ScanOccupancy(grid, RULE, static_margin=-0.1)
