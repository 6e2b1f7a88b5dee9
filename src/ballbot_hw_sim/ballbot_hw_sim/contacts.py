"""Collisions of the robot's body and ball with obstacles: where they may touch. ROS-free.

Shapes. The ball: a sphere of radius r about the ball centre. The body: a cylinder of
the robot description's radius around the body axis, from ``body_bottom`` above the ball
centre to the body top. Obstacles are prisms as tall as the robot: the map's occupied
cells (squares; beyond the map's edge everything is occupied) and the dynamic obstacles
of ``hw_sim/set_obstacles`` (circles, boxes). So every distance is a horizontal one: the
ball centre's to an obstacle, and the body axis' (its horizontal projection, sampled
every 2 cm; a tilted cylinder's cross-section is taken as its circle, 1.5 % off at 10
deg).

``ContactFinder.candidates`` (once per control period, before the physics steps)
returns, for each part, the nearest point of each obstacle within ``margin`` of
touching (of the map: the nearest cell and the nearest whose direction differs by more
than 45 deg, for corners), as a contact *plane*: unit normal n from the obstacle towards
the robot, offset d0 = n . q at the obstacle's closest point q, the obstacle's velocity,
and for the body the height along the axis where it is closest. Over the period the
plant integrates the contact force against these planes (``plant.py``): a spring-damper
on the penetration, k pen + c pen', never pulling, plus Coulomb friction mu F_n against
the sliding velocity of the robot's surface point (smoothed over ``friction_smoothing``),
through the point's Jacobian (the body's point moves with the body and its yaw, the
ball's with its rolling). Far from every obstacle (the map's distance transform at the
ball centre) nothing is computed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ContactConfig", "ContactPlane", "ContactFinder", "SLOTS", "SLOT_SIZE", "slots_array"]

#: contact planes the plant integrates at once, and the numbers per plane:
#: [active, body (1) or ball (0), h (m above the ball centre), n_x, n_y, d0 (m), v_x, v_y (m/s)]
SLOTS = 8
SLOT_SIZE = 8
SAMPLE_SPACING = 0.02         # m along the horizontal projection of the body axis


@dataclass(frozen=True)
class ContactConfig:
    enabled: bool               # collide with the map and the dynamic obstacles
    stiffness: float            # N/m, contact spring
    damping: float              # N s/m, contact damper (only while penetrating)
    friction: float             # Coulomb coefficient robot/obstacle
    friction_smoothing: float   # m/s, sliding speed at which friction reaches mu F_n
    margin: float               # m, obstacles this much beyond touching are planes for the period


@dataclass
class ContactPlane:
    """A contact the plant integrates over one control period (map frame)."""
    part: str                   # "ball" | "body"
    obstacle: str               # "map" | a dynamic obstacle's id
    height: float               # m above the ball centre along the body axis (0: the ball)
    normal: np.ndarray          # (2,) unit, from the obstacle towards the robot
    offset: float               # m: the plane is n . p = offset
    velocity: np.ndarray        # (2,) m/s, the obstacle's
    gap: float                  # m, distance minus radius at the period's start (< 0: penetrating)


def _boxes_signed_distance(P: np.ndarray, boxes: np.ndarray):
    """Signed distances (N, C) of points P (N, 2) to boxes (C, 5: cx, cy, yaw, half_x,
    half_y) and the closest points (N, C, 2); inside a box the distance is minus the
    depth to its nearest face and the closest point is on that face."""
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    d = P[:, None, :] - boxes[None, :, :2]
    lx = c * d[..., 0] + s * d[..., 1]
    ly = -s * d[..., 0] + c * d[..., 1]
    hx, hy = boxes[:, 3], boxes[:, 4]
    qx, qy = np.clip(lx, -hx, hx), np.clip(ly, -hy, hy)
    outside = np.hypot(lx - qx, ly - qy)
    inside = (np.abs(lx) <= hx) & (np.abs(ly) <= hy)
    depth_x, depth_y = hx - np.abs(lx), hy - np.abs(ly)
    to_x = depth_x <= depth_y
    qx = np.where(inside & to_x, np.sign(lx + 1e-300) * hx, qx)
    qy = np.where(inside & ~to_x, np.sign(ly + 1e-300) * hy, qy)
    dist = np.where(inside, -np.minimum(depth_x, depth_y), outside)
    closest = np.stack([boxes[:, 0] + c * qx - s * qy, boxes[:, 1] + s * qx + c * qy], -1)
    return dist, closest


def _circles_signed_distance(P: np.ndarray, circles: np.ndarray):
    d = P[:, None, :] - circles[None, :, :2]
    norm = np.hypot(d[..., 0], d[..., 1])
    unit = d / np.maximum(norm, 1e-12)[..., None]
    closest = circles[None, :, :2] + unit * circles[None, :, 2, None]
    return norm - circles[None, :, 2], closest


class ContactFinder:
    """Contact planes of the robot against a map (``OccupancyMap`` or None) and the
    dynamic obstacles (module doc)."""

    def __init__(self, grid, ball_radius: float, body_radius: float, body_bottom: float,
                 body_top: float, margin: float):
        self.r, self.R = float(ball_radius), float(body_radius)
        self.bottom, self.top = float(body_bottom), float(body_top)
        self.margin = float(margin)
        self.grid = grid
        if grid is not None:
            from scipy.ndimage import distance_transform_edt
            self.res = float(grid.resolution)
            # beyond the map is solid: a robot shoved into a thin outer wall meets more
            # wall past its midline instead of being pushed out of the map
            self.pad = int(math.ceil((max(self.R, self.r) + self.margin) / self.res)) + 2
            occupied = np.pad(grid.occupied(), self.pad, constant_values=True)
            self.occupied = occupied
            # distance (m) from each cell centre to the nearest occupied cell centre
            self.clearance = distance_transform_edt(~occupied) * self.res if occupied.any() \
                else np.full(occupied.shape, np.inf)

    # -- the map -----------------------------------------------------------------------
    def _map_clearance(self, x: float, y: float) -> float:
        col, row = self.grid.world_to_cell(x, y)
        i, j = int(math.floor(row)) + self.pad, int(math.floor(col)) + self.pad
        rows, cols = self.occupied.shape
        if not (0 <= i < rows and 0 <= j < cols):
            return 0.0                                     # far off the map: look closely
        return float(self.clearance[i, j])

    def _cells_near(self, points: np.ndarray, reach: float) -> np.ndarray:
        """Occupied cells (C, 5 boxes) within ``reach`` of the points' bounding box."""
        g = self.grid
        cols, rows = g.world_to_cell(points[:, 0], points[:, 1])
        cols, rows = cols + self.pad, rows + self.pad         # in the padded grid
        height, width = self.occupied.shape
        pad = reach / self.res + 1
        i0, i1 = int(max(0, math.floor(rows.min() - pad))), int(min(height, math.ceil(rows.max() + pad)))
        j0, j1 = int(max(0, math.floor(cols.min() - pad))), int(min(width, math.ceil(cols.max() + pad)))
        if i0 >= i1 or j0 >= j1:
            return np.zeros((0, 5))
        ii, jj = np.nonzero(self.occupied[i0:i1, j0:j1])
        if ii.size == 0:
            return np.zeros((0, 5))
        ox, oy, yaw = g.origin
        u = (jj + j0 - self.pad + 0.5) * self.res
        v = (ii + i0 - self.pad + 0.5) * self.res
        c, s = math.cos(yaw), math.sin(yaw)
        h = np.full(u.size, 0.5 * self.res)
        return np.stack([ox + c * u - s * v, oy + s * u + c * v, np.full(u.size, yaw), h, h], 1)

    # -- candidates ---------------------------------------------------------------------
    def _part_points(self, center, bottom, top):
        """Sample points (N, 2) and their heights for the ball (1) and the body axis."""
        length = math.hypot(top[0] - bottom[0], top[1] - bottom[1])
        n = max(2, int(math.ceil(length / SAMPLE_SPACING)) + 1)
        u = np.linspace(0.0, 1.0, n)
        body = np.asarray(bottom)[None, :] + u[:, None] * (np.asarray(top) - np.asarray(bottom))[None, :]
        return np.asarray(center, float).reshape(1, 2), body, self.bottom + u * (self.top - self.bottom)

    def _planes(self, part, name, points, heights, radius, dist, closest, velocity, spread):
        """The nearest plane (and with ``spread`` the nearest one whose direction differs
        from it by more than 45 deg: the other wall of a corner)."""
        gap = (dist - radius).ravel()
        near = np.nonzero(gap <= self.margin)[0]
        if near.size == 0:
            return []
        k, c = np.unravel_index(near, dist.shape)
        d = points[k] - closest[k, c]
        norm = np.hypot(d[:, 0], d[:, 1])
        ok = norm > 1e-9                          # (a point deep inside has no direction)
        near, k, d, norm = near[ok], k[ok], d[ok], norm[ok]
        if near.size == 0:
            return []
        n = d / norm[:, None]
        out, mask = [], np.ones(near.size, bool)
        for _ in range(2 if spread else 1):
            if not mask.any():
                break
            i = int(np.flatnonzero(mask)[np.argmin(gap[near][mask])])
            q = points[k[i]] - d[i]                    # the obstacle's closest point
            out.append(ContactPlane(part, name, float(heights[k[i]]), n[i], float(n[i] @ q),
                                    np.asarray(velocity, float), float(gap[near[i]])))
            mask &= (n @ n[i]) < math.cos(math.pi / 4)
        return out

    def candidates(self, center, bottom, top, circles, boxes, circle_ids, box_ids,
                   circle_velocities, box_velocities) -> list[ContactPlane]:
        """Contact planes (map frame) for the ball centre ``center`` (x, y) and the body
        axis from ``bottom`` to ``top`` (x, y of its ends), the dynamic obstacles given as
        arrays (circles (C, 3): x, y, radius; boxes (B, 5): x, y, yaw, half sizes) with
        their ids and velocities; the closest first, at most ``SLOTS``."""
        ball, body, heights = self._part_points(center, bottom, top)
        reach = max(self.R, self.r) + self.margin
        planes: list[ContactPlane] = []
        parts = (("ball", ball, np.zeros(1), self.r), ("body", body, heights, self.R))
        if self.grid is not None:
            extent = max(math.hypot(*(np.asarray(p) - np.asarray(center))) for p in (bottom, top))
            if self._map_clearance(*center) - self.res <= extent + reach:
                cells = self._cells_near(np.vstack([ball, body]), reach)
                if len(cells):
                    for part, pts, hs, radius in parts:
                        dist, closest = _boxes_signed_distance(pts, cells)
                        planes += self._planes(part, "map", pts, hs, radius, dist, closest,
                                               (0.0, 0.0), spread=True)
        for shapes, ids, vels, fn in ((circles, circle_ids, circle_velocities, _circles_signed_distance),
                                      (boxes, box_ids, box_velocities, _boxes_signed_distance)):
            for k in range(len(shapes)):
                for part, pts, hs, radius in parts:
                    dist, closest = fn(pts, np.asarray(shapes[k:k + 1], float))
                    planes += self._planes(part, ids[k], pts, hs, radius, dist, closest,
                                           vels[k], spread=False)
        planes.sort(key=lambda p: p.gap)
        return planes[:SLOTS]


def slots_array(planes, x0: float, y0: float, yaw0: float) -> np.ndarray:
    """The plant's slot inputs (SLOTS * SLOT_SIZE,) for ``planes`` (map frame) in the
    drive-unit frame at (x0, y0, yaw0)."""
    out = np.zeros(SLOTS * SLOT_SIZE)
    c, s = math.cos(yaw0), math.sin(yaw0)
    for i, p in enumerate(planes[:SLOTS]):
        nx, ny = c * p.normal[0] + s * p.normal[1], -s * p.normal[0] + c * p.normal[1]
        offset = p.offset - (p.normal[0] * x0 + p.normal[1] * y0)
        vx, vy = c * p.velocity[0] + s * p.velocity[1], -s * p.velocity[0] + c * p.velocity[1]
        out[i * SLOT_SIZE:(i + 1) * SLOT_SIZE] = (1.0, 1.0 if p.part == "body" else 0.0,
                                                  p.height, nx, ny, offset, vx, vy)
    return out
