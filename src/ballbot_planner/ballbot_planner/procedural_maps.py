"""Deterministic procedural maps (seeded) for benchmarks and tests, as ``GridMap``.

``office_map(width, height, seed)``: an office floor. The floor is split recursively
(binary space partition) into rooms no narrower than ``min_room`` (m); each split is a
wall with one door whose centre lies on the 0.5 m lattice, so the lattice's straight
lanes pass through it; a share of the rooms gets a desk block away from its doors. The
outer wall closes the floor. Nothing random is drawn outside ``numpy.random.Generator``
seeded with ``seed``, so the same arguments give the same map on every machine.

``random_box_map(width, height, boxes, seed)``: a walled rectangle with random
axis-aligned boxes, for property tests.

``lab_like_map()``: the 3.5 m x 3.5 m room with two obstacles of the simulator's ``lab``
map, for tests that may not read the simulator's files.
"""
from __future__ import annotations

import math

import numpy as np

from .occupancy import GridMap

__all__ = ["office_map", "random_box_map", "lab_like_map", "fill_box"]


def fill_box(occupied: np.ndarray, resolution: float, origin, x0, y0, x1, y1) -> None:
    """Mark the cells whose centres lie in [x0, x1] x [y0, y1] (m, map frame)."""
    ox, oy = origin
    c0 = max(int(math.ceil((x0 - ox) / resolution - 0.5 - 1e-9)), 0)
    c1 = min(int(math.floor((x1 - ox) / resolution - 0.5 + 1e-9)), occupied.shape[1] - 1)
    r0 = max(int(math.ceil((y0 - oy) / resolution - 0.5 - 1e-9)), 0)
    r1 = min(int(math.floor((y1 - oy) / resolution - 0.5 + 1e-9)), occupied.shape[0] - 1)
    if c0 <= c1 and r0 <= r1:
        occupied[r0:r1 + 1, c0:c1 + 1] = True


def _walled(width: float, height: float, resolution: float, wall: float):
    cols = int(round((width + 2 * wall) / resolution))
    rows = int(round((height + 2 * wall) / resolution))
    occ = np.zeros((rows, cols), bool)
    origin = (-wall, -wall)
    for box in ((-wall, -wall, width + wall, 0.0), (-wall, height, width + wall, height + wall),
                (-wall, -wall, 0.0, height + wall), (width, -wall, width + wall, height + wall)):
        fill_box(occ, resolution, origin, *box)
    return occ, origin


def _cuts(lo, hi, min_room, lattice, doors, keep_clear):
    """Lattice positions for a wall across [lo, hi] leaving rooms >= min_room and staying
    ``keep_clear`` away from the doors on the walls it would end on."""
    c = np.arange(math.ceil((lo + min_room) / lattice), math.floor((hi - min_room) / lattice) + 1) * lattice
    for door in doors:
        c = c[np.abs(c - door) >= keep_clear]
    return c


def _split(rng, box, min_room, lattice, door, doors, walls, rooms):
    """Split ``box`` (x0, y0, x1, y1) recursively; ``doors`` are the (x, y) door centres
    on its boundary, which no new wall may end in front of."""
    x0, y0, x1, y1 = box
    keep_clear = door / 2 + 0.75
    on_bottom_top = [x for x, y in doors if abs(y - y0) < 1e-9 or abs(y - y1) < 1e-9]
    on_left_right = [y for x, y in doors if abs(x - x0) < 1e-9 or abs(x - x1) < 1e-9]
    options = [(True, _cuts(x0, x1, min_room, lattice, on_bottom_top, keep_clear)),
               (False, _cuts(y0, y1, min_room, lattice, on_left_right, keep_clear))]
    options = [(v, c) for v, c in options if c.size]
    if not options:
        rooms.append(box)
        return
    w, h = x1 - x0, y1 - y0
    if len(options) == 2 and abs(w - h) > 1e-9:
        options = [options[0] if w > h else options[1]]
    vertical, cuts = options[int(rng.integers(len(options)))]
    cut = float(rng.choice(cuts))
    lo, hi = (y0, y1) if vertical else (x0, x1)
    at = float(rng.choice(np.arange(math.ceil((lo + 1.0) / lattice),
                                    math.floor((hi - 1.0) / lattice) + 1) * lattice))
    walls.append((vertical, cut, lo, hi, at))
    new_door = (cut, at) if vertical else (at, cut)
    halves = (((x0, y0, cut, y1), (cut, y0, x1, y1)) if vertical
              else ((x0, y0, x1, cut), (x0, cut, x1, y1)))
    for half in halves:
        hx0, hy0, hx1, hy1 = half
        inside = [p for p in doors + [new_door]
                  if hx0 - 1e-9 <= p[0] <= hx1 + 1e-9 and hy0 - 1e-9 <= p[1] <= hy1 + 1e-9]
        _split(rng, half, min_room, lattice, door, inside, walls, rooms)


def office_map(width: float = 20.0, height: float = 20.0, seed: int = 0, resolution: float = 0.05,
               min_room: float = 4.0, wall: float = 0.1, door: float = 1.2,
               desk_share: float = 0.5, lattice: float = 0.5) -> GridMap:
    """An office floor of ``width`` x ``height`` m (module doc); the free floor spans
    [0, width] x [0, height] in the map frame, the outer wall lies just outside."""
    if min(width, height) < min_room or min_room < 2.0:
        raise ValueError(f"office_map: need width, height >= min_room >= 2 m, got {width}, {height}, {min_room}")
    rng = np.random.default_rng(seed)
    occ, origin = _walled(width, height, resolution, wall)
    walls, rooms = [], []
    _split(rng, (0.0, 0.0, width, height), min_room, lattice, door, [], walls, rooms)
    half_wall, half_door = wall / 2, door / 2
    for vertical, cut, lo, hi, at in walls:
        for a, b in ((lo, at - half_door), (at + half_door, hi)):
            if vertical:
                fill_box(occ, resolution, origin, cut - half_wall, a, cut + half_wall, b)
            else:
                fill_box(occ, resolution, origin, a, cut - half_wall, b, cut + half_wall)
    for x0, y0, x1, y1 in rooms:
        if rng.random() >= desk_share:
            continue
        dw, dh = (1.6, 0.8) if rng.random() < 0.5 else (0.8, 1.6)
        cx = x0 + (x1 - x0) * (0.3 + 0.4 * rng.random())
        cy = y0 + (y1 - y0) * (0.3 + 0.4 * rng.random())
        fill_box(occ, resolution, origin, cx - dw / 2, cy - dh / 2, cx + dw / 2, cy + dh / 2)
    return GridMap(occupied=occ, resolution=resolution, origin=origin)


def random_box_map(width: float, height: float, boxes: int, seed: int, resolution: float = 0.1,
                   size=(0.2, 0.8), wall: float = 0.1) -> GridMap:
    """A walled ``width`` x ``height`` m rectangle with ``boxes`` random boxes of sides
    drawn uniformly in ``size`` (m)."""
    rng = np.random.default_rng(seed)
    occ, origin = _walled(width, height, resolution, wall)
    for _ in range(boxes):
        w, h = rng.uniform(*size, 2)
        x, y = rng.uniform(0, width - w), rng.uniform(0, height - h)
        fill_box(occ, resolution, origin, x, y, x + w, y + h)
    return GridMap(occupied=occ, resolution=resolution, origin=origin)


def lab_like_map(resolution: float = 0.05) -> GridMap:
    """A 3.5 m x 3.5 m walled room with two box obstacles, like the simulator's lab."""
    occ, origin = _walled(3.5, 3.5, resolution, 0.1)
    fill_box(occ, resolution, origin, 1.0, 2.0, 1.5, 2.5)
    fill_box(occ, resolution, origin, 2.0, 1.0, 2.5, 1.5)
    return GridMap(occupied=occ, resolution=resolution, origin=origin)
