"""The laser's likelihood-field model on an occupancy grid (ROS-free).

A beam ending at a point that lies a distance d from the nearest obstacle surface has
the likelihood

    p(z) = z_hit N(d; 0, sigma_hit) + z_rand / range_max        (1/m)

(Thrun, Burgard, Fox, Probabilistic Robotics, 6.4): a Gaussian hit about the
surface plus a uniform random reading. d is a signed distance to the boundary
between occupied and non-occupied cells, from Euclidean distance transforms of both
sides: +res/2 at the centre of a free cell next to a wall, -res/2 at the centre of the
wall cell, so that bilinear interpolation between cell centres is zero on the cell
edge, where the laser sees the wall (the simulator's ray casting does the same). A
beam ending inside an obstacle is as unlikely as one ending as far in front of it.
Unknown cells and the outside of the map are at ``max_distance`` (about z_rand).

Beams with no return (beyond ``range_max``, non-finite) or below ``range_min`` do not
enter; ``max_beams`` evenly spaced returned beams are used per scan.

Beam skipping (as AMCL's ``do_beamskip``): a beam that ends farther than
``beam_skip_distance`` from every mapped surface for most particles (fewer than
``beam_skip_threshold`` of them agree with the map) sees something the map does not
hold, a person or a dropped box; it is left out of every particle's likelihood, so an
unmapped obstacle can not pull the particles onto a mapped surface it resembles. If
more than ``beam_skip_error_threshold`` of the beams would be skipped, the filter is
lost rather than the world changed, and every beam counts. Skipping needs a filter that
knows roughly where it is: while the particles spread wider than
``beam_skip_max_spread`` (a global localization) every beam counts, or the hypotheses
far from the truth would vote the true pose's beams away.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from .grid import Grid, GridError

__all__ = ["LaserModel", "LikelihoodField", "Scan", "beam_endpoints"]


@dataclass(frozen=True)
class LaserModel:
    sigma_hit: float = 0.05      # m, std of a hit about the obstacle surface
    z_hit: float = 0.9           # weight of the hit component
    z_rand: float = 0.1          # weight of the uniform component over [0, range_max]
    max_distance: float = 1.0    # m, distances beyond count as this far
    max_beams: int = 60          # beams used per scan
    beam_skip_distance: float = 0.0         # m; 0: no beam skipping
    beam_skip_threshold: float = 0.3        # share of particles that must agree with the map
    beam_skip_error_threshold: float = 0.9  # share of skipped beams above which none is
    beam_skip_max_spread: float = 0.5       # m, particle spread above which none is

    def __post_init__(self):
        if not (self.sigma_hit > 0 and self.max_distance > 0 and self.max_beams >= 2):
            raise ValueError("laser model: sigma_hit and max_distance must be > 0, max_beams >= 2")
        if not (self.z_hit >= 0 and self.z_rand > 0):
            raise ValueError("laser model: z_hit must be >= 0 and z_rand > 0")
        if not (self.beam_skip_distance >= 0 and 0 <= self.beam_skip_threshold <= 1
                and 0 <= self.beam_skip_error_threshold <= 1 and self.beam_skip_max_spread > 0):
            raise ValueError("laser model: beam_skip_distance must be >= 0, the beam-skip "
                             "thresholds in [0, 1], beam_skip_max_spread > 0")


@dataclass(frozen=True)
class Scan:
    """A planar scan (sensor_msgs/LaserScan fields): ranges (m) at angle_min + k increment."""
    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float

    def returned(self) -> tuple[np.ndarray, np.ndarray]:
        """(ranges, angles) of the beams with a return inside [range_min, range_max)."""
        r = np.asarray(self.ranges, dtype=float)
        ok = np.isfinite(r) & (r >= self.range_min) & (r < self.range_max)
        k = np.nonzero(ok)[0]
        return r[k], self.angle_min + self.angle_increment * k


def beam_endpoints(scan: Scan, laser_pose, max_beams: int) -> np.ndarray:
    """(B, 2) endpoints in the base frame of up to ``max_beams`` evenly spaced returned
    beams; ``laser_pose`` (x, y, yaw): the laser in the base frame (m, rad)."""
    r, a = scan.returned()
    if r.size > max_beams:
        pick = np.round(np.linspace(0, r.size - 1, max_beams)).astype(int)
        r, a = r[pick], a[pick]
    lx, ly, lyaw = laser_pose
    return np.stack([lx + r * np.cos(lyaw + a), ly + r * np.sin(lyaw + a)], axis=1)


class LikelihoodField:
    """Precomputed signed distances on a grid; ``log_likelihood`` of particle scans."""

    def __init__(self, grid: Grid, model: LaserModel):
        occ = grid.occupied
        if not occ.any():
            raise GridError("the map has no occupied cell: nothing for the laser to localize on")
        if not grid.free.any():
            raise GridError("the map has no free cell: nowhere for the robot to be")
        self.grid, self.model = grid, model
        res = grid.resolution
        outside = distance_transform_edt(~occ) * res - 0.5 * res    # free side, to the surface
        inside = distance_transform_edt(occ) * res - 0.5 * res      # wall side
        signed = np.where(occ, -inside, outside)
        unknown = ~occ & ~grid.free
        signed[unknown] = model.max_distance
        signed = np.clip(signed, -model.max_distance, model.max_distance)
        # one cell of margin at max_distance: lookups outside the map need no test
        self.distance = np.pad(signed, 1, constant_values=model.max_distance)
        self._norm = model.z_hit / (model.sigma_hit * math.sqrt(2.0 * math.pi))
        self._inv2s2 = 1.0 / (2.0 * model.sigma_hit ** 2)

    def distance_at(self, x, y) -> np.ndarray:
        """Signed distance (m) to the nearest obstacle surface, bilinear between cell centres."""
        col, row = self.grid.world_to_cell(x, y)
        h, w = self.distance.shape
        u = np.clip(np.asarray(col) + 0.5, 0.0, w - 1.000001)    # padded centre coordinates
        v = np.clip(np.asarray(row) + 0.5, 0.0, h - 1.000001)
        j, i = u.astype(np.intp), v.astype(np.intp)
        fu, fv = u - j, v - i
        d = self.distance
        top = d[i, j] * (1 - fu) + d[i, j + 1] * fu
        bottom = d[i + 1, j] * (1 - fu) + d[i + 1, j + 1] * fu
        return top * (1 - fv) + bottom * fv

    def beam_log_likelihood(self, d, range_max: float) -> np.ndarray:
        """log p(z) of beams ending a signed distance ``d`` (m) from a surface, for a
        laser reaching ``range_max`` (m)."""
        if not (math.isfinite(range_max) and range_max > 0):
            raise ValueError(f"range_max must be > 0, got {range_max!r}")
        d = np.asarray(d)
        return np.log(self._norm * np.exp(-(d * d) * self._inv2s2) + self.model.z_rand / range_max)

    def log_likelihood(self, poses: np.ndarray, endpoints: np.ndarray,
                       range_max: float) -> np.ndarray:
        """Sum over beams of log p(z) for each particle pose (N, 3) [x, y, yaw] in the map,
        the beam endpoints (B, 2) given in the particle's base frame."""
        return self.scan_log_likelihood(poses, endpoints, range_max)[0]

    def scan_log_likelihood(self, poses: np.ndarray, endpoints: np.ndarray, range_max: float,
                            weights: np.ndarray | None = None) -> tuple[np.ndarray, int]:
        """(log_likelihood (N,), beams used): the sum over the beams that beam skipping
        keeps (module doc); ``weights`` (N,) of the particles give their spread (equal
        weights if None)."""
        if endpoints.size == 0:
            return np.zeros(len(poses)), 0
        c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        ex, ey = endpoints[None, :, 0], endpoints[None, :, 1]
        wx = poses[:, 0:1] + c * ex - s * ey
        wy = poses[:, 1:2] + s * ex + c * ey
        d = self.distance_at(wx, wy)
        ll = self.beam_log_likelihood(d, range_max)
        keep = self.kept_beams(d) if self._spread(poses, weights) <= self.model.beam_skip_max_spread \
            else np.ones(len(endpoints), dtype=bool)
        return ll[:, keep].sum(axis=1), int(keep.sum())

    @staticmethod
    def _spread(poses: np.ndarray, weights: np.ndarray | None) -> float:
        """RMS distance (m) of the particles from their weighted mean position."""
        w = np.full(len(poses), 1.0 / len(poses)) if weights is None else weights
        mean = w @ poses[:, :2]
        return float(np.sqrt(w @ np.sum((poses[:, :2] - mean) ** 2, axis=1)))

    def kept_beams(self, d: np.ndarray) -> np.ndarray:
        """(B,) bool: the beams that enter, from their signed distances ``d`` (N, B) (m)
        at every particle."""
        m = self.model
        keep = np.ones(d.shape[1], dtype=bool)
        if m.beam_skip_distance <= 0.0 or len(d) == 0:
            return keep
        agree = np.mean(np.abs(d) < m.beam_skip_distance, axis=0)
        keep = agree >= m.beam_skip_threshold
        if np.mean(~keep) > m.beam_skip_error_threshold:
            keep[:] = True
        return keep
