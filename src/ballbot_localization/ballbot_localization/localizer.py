"""The localizer's core: the particle filter fed with odometry and scans (ROS-free).

Time is in integer nanoseconds (message stamps). Poses are base_footprint (x, y, yaw):
in ``odom`` from the odometry, in ``map`` from the filter.

* Odometry (``add_odometry``) is kept for ``odometry_history`` s and interpolated at a
  scan's stamp. A step faster than ``max_odom_speed`` / ``max_odom_yaw_rate`` is not a
  motion but a restart of odom (the state estimator re-anchors it at a simulator
  reset): the filter does not move its particles across it. Time going back (a
  restarted simulation) clears the history.
* A scan (``process_scan``) updates the filter when the odometry moved at least
  ``update_min_d`` or turned ``update_min_a`` since the last update (or the filter was
  just initialized): predict with the motion since then, correct with the scan,
  resample when needed, then ``map -> odom`` = estimate * (odometry at the scan)^-1.
  Otherwise ``map -> odom`` stays (the odometry carries the pose).
* ``set_initial_pose`` (RViz's "2D Pose Estimate", ``initialpose``) and
  ``request_global_localization`` reinitialize the particles; before a map has arrived
  the request waits for it. Without either, the first map starts a global localization.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ballbot_dynamics.frames import map_to_odom
from ballbot_dynamics.transforms import Transform

from .grid import Grid
from .likelihood_field import LaserModel, LikelihoodField, Scan, beam_endpoints
from .motion_model import OdometryNoise, relative_motion, wrap_angle
from .particle_filter import Estimate, FilterConfig, ParticleFilter

__all__ = ["LocalizerConfig", "Localizer", "ScanOutcome", "OdometryHistory"]


@dataclass(frozen=True)
class LocalizerConfig:
    filter: FilterConfig = field(default_factory=FilterConfig)
    laser: LaserModel = field(default_factory=LaserModel)
    noise: OdometryNoise = field(default_factory=OdometryNoise)
    update_min_d: float = 0.02          # m
    update_min_a: float = 0.03          # rad
    max_odom_speed: float = 3.0         # m/s
    max_odom_yaw_rate: float = 10.0     # rad/s
    odometry_history: float = 2.0       # s
    initial_std_xy: float = 0.1         # m, for an initial pose without covariance
    initial_std_yaw: float = 0.1        # rad

    def __post_init__(self):
        for name in ("update_min_d", "update_min_a"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0")
        for name in ("max_odom_speed", "max_odom_yaw_rate", "odometry_history",
                     "initial_std_xy", "initial_std_yaw"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")

    @classmethod
    def from_params(cls, p: dict) -> "LocalizerConfig":
        """From the localizer's flat parameters (config/localizer.yaml)."""
        return cls(
            FilterConfig(p["particles.min"], p["particles.max"], p["particles.resampling"],
                         p["particles.kld_error"], p["particles.kld_delta"],
                         p["particles.kld_bin_xy"], p["particles.kld_bin_yaw"],
                         p["particles.resample_threshold"], p["recovery.alpha_slow"],
                         p["recovery.alpha_fast"], p["recovery.min_fraction"],
                         p["estimate.cluster_bin_xy"], p["estimate.cluster_bin_yaw"]),
            LaserModel(p["laser.sigma_hit"], p["laser.z_hit"], p["laser.z_rand"],
                       p["laser.max_distance"], p["laser.max_beams"],
                       p["laser.beam_skip_distance"], p["laser.beam_skip_threshold"],
                       p["laser.beam_skip_error_threshold"], p["laser.beam_skip_max_spread"]),
            OdometryNoise(p["odometry.translation_per_m"], p["odometry.strafe_per_m"],
                          p["odometry.translation_per_rad"], p["odometry.rotation_per_rad"],
                          p["odometry.rotation_per_m"]),
            p["update_min_d"], p["update_min_a"], p["odometry.max_speed"],
            p["odometry.max_yaw_rate"], p["odometry.history"], p["initial_pose.std_xy"],
            p["initial_pose.std_yaw"])


class OdometryHistory:
    """Odometry poses by stamp, the heading unwrapped so that it interpolates."""

    def __init__(self, keep_s: float, max_speed: float, max_yaw_rate: float):
        self.keep_ns = int(keep_s * 1e9)
        self.max_speed, self.max_yaw_rate = max_speed, max_yaw_rate
        self.samples: deque = deque()       # (stamp_ns, x, y, yaw unwrapped)
        self.restarts = 0

    @property
    def latest_stamp(self) -> int | None:
        return self.samples[-1][0] if self.samples else None

    def add(self, stamp_ns: int, x: float, y: float, yaw: float) -> bool:
        """Add a sample; True when it starts a new odometry (a jump or time going back)."""
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ValueError(f"odometry pose must be finite, got {(x, y, yaw)}")
        restart = False
        if self.samples:
            t0, x0, y0, w0 = self.samples[-1]
            if stamp_ns < t0:
                restart = True
            elif stamp_ns == t0:
                return False                       # a repeated message
            else:
                dt = (stamp_ns - t0) * 1e-9
                dyaw = float(wrap_angle(yaw - w0))
                if (math.hypot(x - x0, y - y0) > self.max_speed * dt
                        or abs(dyaw) > self.max_yaw_rate * dt):
                    restart = True
                else:
                    yaw = w0 + dyaw
        if restart:
            self.samples.clear()
            self.restarts += 1
        self.samples.append((int(stamp_ns), float(x), float(y), float(yaw)))
        while self.samples and self.samples[0][0] < stamp_ns - self.keep_ns:
            self.samples.popleft()
        return restart

    def at(self, stamp_ns: int) -> tuple[float, float, float] | None:
        """The pose at ``stamp_ns`` (linear between samples); None outside the history."""
        s = self.samples
        if not s or stamp_ns > s[-1][0] or stamp_ns < s[0][0]:
            return None
        lo, hi = 0, len(s) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if s[mid][0] <= stamp_ns:
                lo = mid
            else:
                hi = mid
        a, b = s[lo], s[hi]
        if b[0] == a[0] or stamp_ns <= a[0]:
            return a[1], a[2], a[3]
        if stamp_ns >= b[0]:
            return b[1], b[2], b[3]
        f = (stamp_ns - a[0]) / (b[0] - a[0])
        return tuple(a[k] + f * (b[k] - a[k]) for k in (1, 2, 3))


@dataclass(frozen=True)
class ScanOutcome:
    """What a scan did: ``status`` one of ``updated``, ``not_moved`` (map -> odom kept),
    ``no_map``, ``no_odometry`` (none at the scan's stamp)."""
    status: str
    estimate: Estimate | None = None
    map_to_odom: Transform | None = None
    random_particles: int = 0
    fit: float = math.nan


class Localizer:
    def __init__(self, config: LocalizerConfig, seed: int = 0):
        self.config = config
        self.rng = np.random.default_rng(seed)
        self.odometry = OdometryHistory(config.odometry_history, config.max_odom_speed,
                                        config.max_odom_yaw_rate)
        self.filter: ParticleFilter | None = None
        self.grid: Grid | None = None
        self._pending: tuple | None = ("global",)   # initialization waiting for a map
        self._filter_odom: tuple | None = None       # odometry pose at the last update
        self._force_update = False
        self.estimate: Estimate | None = None
        self.map_to_odom: Transform | None = None
        self.updates = 0
        self.scans = 0

    # ---------------------------------------------------------------- inputs
    def set_map(self, grid: Grid) -> None:
        """Use ``grid``; the particles restart (from the pending request, or globally)."""
        self.grid = grid
        self.filter = ParticleFilter(LikelihoodField(grid, self.config.laser),
                                     self.config.filter, self.rng)
        self._apply(self._pending or ("global",))

    def set_initial_pose(self, x: float, y: float, yaw: float, covariance=None) -> None:
        """Particles about (x, y, yaw) in the map; ``covariance`` 3x3 over (x, y, yaw)
        (None or all zero: the configured initial standard deviations)."""
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ValueError(f"initial pose must be finite, got {(x, y, yaw)}")
        cov = np.zeros((3, 3)) if covariance is None else np.asarray(covariance, float).reshape(3, 3)
        if not np.any(cov):
            c = self.config
            cov = np.diag([c.initial_std_xy ** 2, c.initial_std_xy ** 2, c.initial_std_yaw ** 2])
        self._apply(("pose", (float(x), float(y), float(yaw)), cov))

    def request_global_localization(self) -> None:
        """Particles spread over the whole free space (the robot may be anywhere)."""
        self._apply(("global",))

    def _apply(self, request: tuple) -> None:
        if self.filter is None:
            self._pending = request
            return
        self._pending = None
        if request[0] == "pose":
            self.filter.init_gaussian(request[1], request[2])
        else:
            self.filter.init_uniform()
        self._force_update = True
        self.estimate = self.filter.estimate()

    def add_odometry(self, stamp_ns: int, x: float, y: float, yaw: float) -> bool:
        """An odometry pose of base_footprint in odom; True if odom restarted there."""
        restarted = self.odometry.add(stamp_ns, x, y, yaw)
        if restarted:
            self._filter_odom = None
        return restarted

    # ---------------------------------------------------------------- a scan
    def odometry_covers(self, stamp_ns: int) -> bool:
        latest = self.odometry.latest_stamp
        return latest is not None and latest >= stamp_ns

    def process_scan(self, stamp_ns: int, scan: Scan, laser_pose) -> ScanOutcome:
        """Update with a scan stamped ``stamp_ns``; ``laser_pose`` (x, y, yaw) of the
        laser in base_footprint at that time (m, rad)."""
        self.scans += 1
        if self.filter is None:
            return ScanOutcome("no_map")
        odom = self.odometry.at(stamp_ns)
        if odom is None:
            return ScanOutcome("no_odometry", self.estimate, self.map_to_odom)
        cfg = self.config
        if self._filter_odom is None:
            motion = (0.0, 0.0, 0.0)
            moved = True             # a new odometry: re-anchor on this scan
        else:
            motion = relative_motion(self._filter_odom, odom)
            moved = (math.hypot(motion[0], motion[1]) >= cfg.update_min_d
                     or abs(motion[2]) >= cfg.update_min_a)
        if not (moved or self._force_update):
            return ScanOutcome("not_moved", self.estimate, self.map_to_odom)
        pf = self.filter
        if any(motion):
            pf.predict(motion, cfg.noise)
        endpoints = beam_endpoints(scan, laser_pose, cfg.laser.max_beams)
        fit = pf.correct(endpoints, scan.range_max)
        n_random = pf.resample() if pf.needs_resampling() else 0
        self._filter_odom = odom
        self._force_update = False
        self.updates += 1
        self.estimate = pf.estimate()
        if self.estimate is not None:
            self.map_to_odom = map_to_odom(self.estimate.pose, odom)
        return ScanOutcome("updated", self.estimate, self.map_to_odom, n_random, fit)
