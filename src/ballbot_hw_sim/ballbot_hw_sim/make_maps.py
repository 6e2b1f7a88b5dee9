"""Generate the shipped maps (``maps/<name>.yaml`` + ``.pgm``); the output is committed.

    python -m ballbot_hw_sim.make_maps [OUTPUT_DIR]

All maps: 0.05 m cells, a 0.1 m wall around the free area, map frame origin chosen so
the free area's coordinates are the round numbers below.

* ``lab``: 3.5 m x 3.5 m free area [0, 3.5] x [0, 3.5] (thesis 5.4, the point-to-point
  experiment: goal (2, 2) reached from four starts around two static obstacles), with
  two 0.5 m x 0.5 m boxes aligned with the 0.5 m policy grid at
  [1.0, 1.5] x [2.0, 2.5] and [2.0, 2.5] x [1.0, 1.5].
* ``empty``: 10 m x 10 m free area [-5, 5] x [-5, 5].
* ``corridor``: 20 m x 2.4 m free area [0, 20] x [-1.2, 1.2].
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .maps import write_map

RESOLUTION = 0.05
WALL = 0.1

#: name -> (free area (x0, x1, y0, y1), obstacle boxes [(x0, x1, y0, y1), ...]) in m
MAPS = {
    "lab": ((0.0, 3.5, 0.0, 3.5), [(1.0, 1.5, 2.0, 2.5), (2.0, 2.5, 1.0, 1.5)]),
    "empty": ((-5.0, 5.0, -5.0, 5.0), []),
    "corridor": ((0.0, 20.0, -1.2, 1.2), []),
}


def build(free_area, boxes, resolution=RESOLUTION, wall=WALL):
    """(occupied grid (rows, cols), origin) for a walled free area with boxes."""
    x0, x1, y0, y1 = free_area
    ox, oy = x0 - wall, y0 - wall
    cols = int(round((x1 - x0 + 2 * wall) / resolution))
    rows = int(round((y1 - y0 + 2 * wall) / resolution))
    xc = ox + (np.arange(cols) + 0.5) * resolution     # cell centres
    yc = oy + (np.arange(rows) + 0.5) * resolution
    X, Y = np.meshgrid(xc, yc)
    occupied = (X < x0) | (X > x1) | (Y < y0) | (Y > y1)
    for bx0, bx1, by0, by1 in boxes:
        occupied |= (X > bx0) & (X < bx1) & (Y > by0) & (Y < by1)
    return occupied, (ox, oy, 0.0)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent.parent / "maps"
    out.mkdir(parents=True, exist_ok=True)
    for name, (area, boxes) in MAPS.items():
        occupied, origin = build(area, boxes)
        write_map(out / f"{name}.yaml", occupied, RESOLUTION, origin)
        print(f"wrote {out / name}.yaml ({occupied.shape[1]} x {occupied.shape[0]} cells)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
