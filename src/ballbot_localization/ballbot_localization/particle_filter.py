"""The particle filter of Monte Carlo localization (ROS-free).

Particles are base_footprint poses (x, y, yaw) in the map with normalized weights.

* ``predict``: every particle moves by the odometry motion with sampled noise
  (``motion_model``).
* ``correct``: weights times the likelihood-field likelihood of the scan. The scan's
  fit, the mean over the particles weighted after the scan of their geometric-mean
  beam likelihood (1/m, independent of the number of beams: how well the hypotheses the
  scan supports explain it, whatever random particles are around), feeds two averages w_slow and w_fast
  (``alpha_slow`` < ``alpha_fast``); when the fast one drops below the slow one the
  robot has probably been moved (kidnapped), and a fraction 1 - w_fast / w_slow of the
  next resampling is drawn uniformly over the free space (Augmented MCL, Probabilistic
  Robotics 8.3.5). Unlike there, w_slow follows a rising fit at the fast rate and only
  a falling one at the slow rate, so it holds the fit of a localized robot instead of
  the poor first fit of a fresh particle set (which would let a filter that locked
  onto a partial match stay there). Fractions below ``recovery_min_fraction`` are the fit's own
  scan-to-scan noise and inject nothing. Unlike AMCL the averages are not restarted
  after an injection: it goes on, growing towards a global localization, for as long as
  the fit stays below what it was, and stops once the particles found the robot again.
* ``resample`` when the effective sample size falls below ``resample_threshold`` of
  the count: ``kld`` draws i.i.d. samples until their number reaches the KLD bound
  for the histogram bins they occupy (Fox 2003: with probability 1 - ``kld_delta``
  the sampled distribution is within ``kld_error`` of the true one), between
  ``min_particles`` and ``max_particles``; ``fixed`` keeps ``min_particles`` particles
  with low-variance (systematic) resampling.
* ``estimate``: particles grouped in connected clusters of histogram bins
  (``cluster_bin_xy``, ``cluster_bin_yaw``, the heading wrapping around); the pose is
  the weighted mean of the heaviest cluster (circular mean of the heading), with its
  covariance, so two hypotheses far apart (a symmetric room) are never averaged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.stats import norm

from .likelihood_field import LikelihoodField
from .motion_model import OdometryNoise, sample_motion, wrap_angle

__all__ = ["FilterConfig", "Estimate", "ParticleFilter", "kld_bound"]

RESAMPLING = ("kld", "fixed")


@dataclass(frozen=True)
class FilterConfig:
    min_particles: int = 500
    max_particles: int = 5000
    resampling: str = "kld"
    kld_error: float = 0.05
    kld_delta: float = 0.01
    kld_bin_xy: float = 0.1
    kld_bin_yaw: float = math.radians(10.0)
    resample_threshold: float = 0.5
    alpha_slow: float = 0.001
    alpha_fast: float = 0.1
    recovery_min_fraction: float = 0.05
    cluster_bin_xy: float = 0.2
    cluster_bin_yaw: float = math.radians(20.0)

    def __post_init__(self):
        if not 1 <= self.min_particles <= self.max_particles:
            raise ValueError("need 1 <= min_particles <= max_particles")
        if self.resampling not in RESAMPLING:
            raise ValueError(f"resampling must be one of {RESAMPLING}, got {self.resampling!r}")
        if not (0 < self.kld_error < 1 and 0 < self.kld_delta < 1):
            raise ValueError("kld_error and kld_delta must lie in (0, 1)")
        for name in ("kld_bin_xy", "kld_bin_yaw", "cluster_bin_xy", "cluster_bin_yaw"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if not 0 < self.resample_threshold <= 1:
            raise ValueError("resample_threshold must lie in (0, 1]")
        if not (0 <= self.alpha_slow <= 1 and 0 <= self.alpha_fast <= 1):
            raise ValueError("alpha_slow and alpha_fast must lie in [0, 1]")
        if self.alpha_slow > 0 and not self.alpha_slow < self.alpha_fast:
            raise ValueError("alpha_slow must be below alpha_fast (or 0: no recovery)")
        if not 0 <= self.recovery_min_fraction < 1:
            raise ValueError("recovery_min_fraction must lie in [0, 1)")


@dataclass(frozen=True)
class Estimate:
    """The pose of the heaviest cluster: (x, y, yaw) in the map, its 3x3 covariance
    (m^2, rad^2), the cluster's share of the weight and the number of clusters."""
    pose: tuple[float, float, float]
    covariance: np.ndarray
    weight: float
    clusters: int


def kld_bound(k, error: float, z: float) -> np.ndarray:
    """Samples needed for ``k`` occupied bins (Fox 2003, Wilson-Hilferty chi-square
    approximation; 1 for a single bin). Works elementwise on arrays."""
    k = np.asarray(k, dtype=float)
    a = 2.0 / (9.0 * np.maximum(k - 1.0, 1.0))
    n = (k - 1.0) / (2.0 * error) * (1.0 - a + np.sqrt(a) * z) ** 3
    return np.where(k > 1, np.ceil(n), 1.0)


def _bins(poses: np.ndarray, bin_xy: float, bin_yaw: float):
    """Integer bin indices (ix, iy, iyaw) and the number of heading bins."""
    n_yaw = max(1, int(round(2.0 * math.pi / bin_yaw)))
    ix = np.floor(poses[:, 0] / bin_xy).astype(np.int64)
    iy = np.floor(poses[:, 1] / bin_xy).astype(np.int64)
    iw = np.floor((wrap_angle(poses[:, 2]) + math.pi) / (2.0 * math.pi) * n_yaw).astype(np.int64) % n_yaw
    return ix, iy, iw, n_yaw


class ParticleFilter:
    def __init__(self, field: LikelihoodField, config: FilterConfig, rng: np.random.Generator):
        self.field, self.config, self.rng = field, config, rng
        self._z = float(norm.ppf(1.0 - config.kld_delta))
        free_i, free_j = np.nonzero(field.grid.free)
        self._free_cells = np.stack([free_j, free_i], axis=1).astype(float)   # (col, row)
        self.poses = np.zeros((0, 3))
        self.weights = np.zeros(0)
        self.w_slow = self.w_fast = 0.0
        self.last_fit = math.nan
        self.last_beams_skipped = 0

    # ------------------------------------------------------------------ initialization
    def _set(self, poses: np.ndarray) -> None:
        self.poses = poses
        self.weights = np.full(len(poses), 1.0 / len(poses))
        self.w_slow = self.w_fast = 0.0

    def init_gaussian(self, pose, covariance, count: int | None = None) -> None:
        """Particles drawn about ``pose`` (x, y, yaw) with the 3x3 ``covariance``."""
        cov = np.asarray(covariance, dtype=float).reshape(3, 3)
        if not np.all(np.isfinite(cov)) or not np.all(np.isfinite(pose)):
            raise ValueError("initial pose and covariance must be finite")
        cov = 0.5 * (cov + cov.T)
        if np.min(np.linalg.eigvalsh(cov)) < -1e-12:
            raise ValueError("initial pose covariance must be positive semi-definite")
        n = count or self.config.max_particles
        draw = self.rng.multivariate_normal(np.zeros(3), cov, size=n, method="eigh")
        poses = np.asarray(pose, dtype=float)[None, :] + draw
        poses[:, 2] = wrap_angle(poses[:, 2])
        self._set(poses)

    def uniform_poses(self, n: int) -> np.ndarray:
        """``n`` poses uniform over the free cells and all headings."""
        cells = self._free_cells[self.rng.integers(0, len(self._free_cells), size=n)]
        u = self.rng.random((n, 2))
        x, y = self.field.grid.cell_to_world(cells[:, 0] + u[:, 0], cells[:, 1] + u[:, 1])
        return np.stack([x, y, self.rng.uniform(-math.pi, math.pi, size=n)], axis=1)

    def init_uniform(self, count: int | None = None) -> None:
        """Global localization: particles anywhere in the free space, any heading."""
        self._set(self.uniform_poses(count or self.config.max_particles))

    @property
    def count(self) -> int:
        return len(self.poses)

    @property
    def n_eff(self) -> float:
        return float(1.0 / np.sum(self.weights ** 2)) if self.count else 0.0

    # ------------------------------------------------------------------ the filter
    def predict(self, motion, noise: OdometryNoise) -> None:
        self.poses = sample_motion(self.poses, motion, noise, self.rng)

    def correct(self, endpoints: np.ndarray, range_max: float) -> float:
        """Weight the particles by the scan (beam endpoints (B, 2) in the base frame, the
        laser's ``range_max`` in m); returns the scan's fit (see module docstring)."""
        if self.count == 0 or len(endpoints) == 0:
            return math.nan
        ll, used = self.field.scan_log_likelihood(self.poses, endpoints, range_max, self.weights)
        self.last_beams_skipped = len(endpoints) - used
        w = self.weights * np.exp(ll - ll.max())
        self.weights = w / w.sum()
        fit = float(np.dot(self.weights, np.exp(ll / max(used, 1))))
        cfg = self.config
        if self.w_slow == 0.0:
            self.w_slow = self.w_fast = fit
        else:
            rise = cfg.alpha_fast if fit > self.w_slow else cfg.alpha_slow
            self.w_slow += rise * (fit - self.w_slow)
            self.w_fast += cfg.alpha_fast * (fit - self.w_fast)
        self.last_fit = fit
        return fit

    def random_fraction(self) -> float:
        """Share of the next resampling drawn uniformly (0 without recovery)."""
        cfg = self.config
        if cfg.alpha_slow <= 0.0 or self.w_slow <= 0.0:
            return 0.0
        frac = max(0.0, 1.0 - self.w_fast / self.w_slow)
        return frac if frac >= cfg.recovery_min_fraction else 0.0

    def needs_resampling(self) -> bool:
        return (self.n_eff < self.config.resample_threshold * self.count
                or self.random_fraction() > 0.0)

    def resample(self) -> int:
        """Resample (KLD or fixed size, with random particles per ``random_fraction``);
        returns the number of random particles drawn."""
        cfg = self.config
        frac = self.random_fraction()
        if cfg.resampling == "fixed":
            n = cfg.min_particles
            positions = (self.rng.random() + np.arange(n)) / n        # systematic
            idx = np.minimum(np.searchsorted(np.cumsum(self.weights), positions), self.count - 1)
            new = self.poses[idx]
            is_random = self.rng.random(n) < frac
            new[is_random] = self.uniform_poses(int(is_random.sum()))
        else:
            new, is_random = self._kld_draw(frac)
        self.poses = new
        self.weights = np.full(len(new), 1.0 / len(new))
        return int(is_random.sum())

    def _kld_draw(self, frac: float):
        cfg = self.config
        m = cfg.max_particles
        idx = np.minimum(np.searchsorted(np.cumsum(self.weights), self.rng.random(m)), self.count - 1)
        cand = self.poses[idx]
        is_random = self.rng.random(m) < frac
        cand[is_random] = self.uniform_poses(int(is_random.sum()))
        ix, iy, iw, n_yaw = _bins(cand, cfg.kld_bin_xy, cfg.kld_bin_yaw)
        ix, iy = ix - ix.min(), iy - iy.min()
        keys = (ix * (int(iy.max()) + 1) + iy) * n_yaw + iw
        _, first = np.unique(keys, return_index=True)
        new_bin = np.zeros(m, dtype=np.int64)
        new_bin[first] = 1
        bound = kld_bound(np.cumsum(new_bin), cfg.kld_error, self._z)   # after n + 1 samples
        n_samples = np.arange(1, m + 1)
        enough = (n_samples >= bound) & (n_samples >= cfg.min_particles)
        n = int(np.argmax(enough)) + 1 if np.any(enough) else m
        return cand[:n], is_random[:n]

    # ------------------------------------------------------------------ the estimate
    def estimate(self) -> Estimate | None:
        if self.count == 0:
            return None
        cfg = self.config
        labels, n_clusters = self._cluster_labels(cfg.cluster_bin_xy, cfg.cluster_bin_yaw)
        totals = np.bincount(labels, weights=self.weights, minlength=n_clusters)
        best = int(np.argmax(totals))
        sel = labels == best
        w = self.weights[sel] / totals[best]
        p = self.poses[sel]
        yaw = math.atan2(float(np.dot(w, np.sin(p[:, 2]))), float(np.dot(w, np.cos(p[:, 2]))))
        mean = np.array([float(np.dot(w, p[:, 0])), float(np.dot(w, p[:, 1])), yaw])
        d = p - mean
        d[:, 2] = wrap_angle(d[:, 2])
        cov = (d * w[:, None]).T @ d
        return Estimate((float(mean[0]), float(mean[1]), float(mean[2])), cov,
                        float(totals[best]), int(n_clusters))

    def _cluster_labels(self, bin_xy: float, bin_yaw: float):
        """Connected components of the occupied bins (26-neighbourhood, heading wraps)."""
        ix, iy, iw, n_yaw = _bins(self.poses, bin_xy, bin_yaw)
        ix, iy = ix - ix.min() + 1, iy - iy.min() + 1
        ny = int(iy.max()) + 2

        def key(a, b, c):
            return (a * ny + b) * n_yaw + c

        keys = key(ix, iy, iw)
        uniq, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        ux, uy, uw = ix[first], iy[first], iw[first]
        rows, cols = [], []
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dw in (-1, 0, 1):
                    if (dx, dy, dw) == (0, 0, 0):
                        continue
                    nk = key(ux + dx, uy + dy, (uw + dw) % n_yaw)
                    pos = np.minimum(np.searchsorted(uniq, nk), len(uniq) - 1)
                    hit = uniq[pos] == nk
                    rows.append(np.nonzero(hit)[0])
                    cols.append(pos[hit])
        r, c = np.concatenate(rows), np.concatenate(cols)
        graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(len(uniq), len(uniq)))
        n_clusters, bin_labels = connected_components(graph, directed=False)
        return bin_labels[inverse.reshape(-1)], int(n_clusters)
