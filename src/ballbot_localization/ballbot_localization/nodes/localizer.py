"""localizer: Monte Carlo localization on ``map`` with ``scan`` and the ball odometry.

Subscribes ``map`` (nav_msgs/OccupancyGrid, transient local), ``scan``
(sensor_msgs/LaserScan, best effort so that any laser driver matches), ``odom``
(nav_msgs/Odometry of the state estimator: the pose of base_footprint in odom; its
child frame is not used), ``/tf`` and ``/tf_static`` (the laser's pose in base_footprint
at each scan, which follows the body tilt), ``initialpose``
(geometry_msgs/PoseWithCovarianceStamped in the map frame: RViz's "2D Pose Estimate").

Publishes, after each filter update, ``localization/pose``
(PoseWithCovarianceStamped in map, transient local, stamped as the scan) and
``particles`` (PoseArray); with every scan ``map -> odom`` on ``/tf``, dated
``transform_tolerance`` ahead of the scan (as AMCL) so that lookups of the robot in the
map at the newest odometry succeed between scans; ``diagnostics``.

Service ``~/global_localization`` (std_srvs/Empty, like AMCL's
``reinitialize_global_localization``): spread the particles over the whole free space.

A scan waits (at most ``input_timeout`` wall s) until the odometry and the laser's
transform at its stamp have arrived; after that it is processed with the newest
laser transform, or dropped (counted in the diagnostics) if the odometry still lacks
its stamp. The core is ``ballbot_localization.localizer.Localizer``.
"""
from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Empty
from tf2_msgs.msg import TFMessage

from ballbot_common.node_main import run
from ballbot_common.node import BallbotNode

from ..grid import Grid, GridError
from ..likelihood_field import Scan
from ..localizer import Localizer, LocalizerConfig
from ..motion_model import wrap_angle
from ..particle_filter import RESAMPLING
from ..tf_buffer import TransformBuffer, TransformError
from ballbot_common import qos

from .common import (PACKAGE, frame_name, in_unit_interval,
                     non_negative, ns_to_stamp, positive, stamp_ns, steady_timer,
                     transform_stamped, yaw_of)


DESCRIPTIONS = {
    "global_frame": "frame of the map and of localization/pose",
    "odom_frame": "frame of the odometry; map -> odom is published",
    "base_frame": "robot frame whose pose the particles are (ball centre on the floor, heading)",
    "seed": "random seed of the particle filter",
    "update_min_d": "m of odometry travel between filter updates",
    "update_min_a": "rad of odometry turn between filter updates",
    "transform_tolerance": "s by which map -> odom is dated ahead of its scan",
    "input_timeout": "wall s a scan waits for the odometry and laser transform at its stamp",
    "diagnostics_period": "wall s between diagnostics messages",
    "particles.min": "particles kept once localized; the count of fixed-size resampling",
    "particles.max": "particles of a global localization; KLD upper bound",
    "particles.resampling": f"resampling scheme: {' | '.join(RESAMPLING)}",
    "particles.kld_error": "KLD bound between the sampled and the true belief",
    "particles.kld_delta": "probability that the KLD bound is exceeded",
    "particles.kld_bin_xy": "m, histogram bin of the KLD count",
    "particles.kld_bin_yaw": "rad, histogram bin of the KLD count",
    "particles.resample_threshold": "resample when the effective sample size is below this share of the count",
    "laser.max_beams": "beams per scan used in the likelihood",
    "laser.sigma_hit": "m, standard deviation of a hit about the obstacle surface",
    "laser.z_hit": "weight of the hit component of the beam likelihood",
    "laser.z_rand": "weight of the uniform random reading",
    "laser.max_distance": "m, distance to an obstacle beyond which a beam counts as this far",
    "laser.beam_skip_distance": "m: a beam ending farther than this from the map's surfaces for most particles is skipped (0: no skipping)",
    "laser.beam_skip_threshold": "share of particles that must find a beam near a mapped surface for it to count",
    "laser.beam_skip_error_threshold": "share of skipped beams above which every beam counts (the filter is lost, not the world changed)",
    "laser.beam_skip_max_spread": "m, RMS spread of the particles above which every beam counts (a global localization)",
    "laser.use_tf": "true: the laser pose in base_frame from /tf at each scan; false: laser.fixed_*",
    "laser.fixed_x": "m, laser x in base_frame when /tf is not used or has none",
    "laser.fixed_y": "m, laser y in base_frame when /tf is not used or has none",
    "laser.fixed_yaw": "rad, laser heading in base_frame when /tf is not used or has none",
    "odometry.translation_per_m": "m/m, std of the odometry error along the motion per m travelled",
    "odometry.strafe_per_m": "m/m, std of the odometry error across the motion per m travelled",
    "odometry.translation_per_rad": "m/rad, std of the translation error per rad turned",
    "odometry.rotation_per_rad": "rad/rad, std of the heading error per rad turned",
    "odometry.rotation_per_m": "rad/m, std of the heading error per m travelled",
    "odometry.max_speed": "m/s, faster odometry steps are taken as a restart of odom",
    "odometry.max_yaw_rate": "rad/s, faster heading steps are taken as a restart of odom",
    "odometry.history": "s of odometry kept to interpolate at scan stamps",
    "recovery.alpha_slow": "rate of the slow average of the scan fit (0: no random particles)",
    "recovery.alpha_fast": "rate of the fast average of the scan fit",
    "recovery.min_fraction": "random-particle shares below this inject none",
    "estimate.cluster_bin_xy": "m, histogram bin joined into pose hypotheses",
    "estimate.cluster_bin_yaw": "rad, histogram bin joined into pose hypotheses",
    "initial_pose.set": "true: start about initial_pose.x/y/yaw; false: global localization",
    "initial_pose.x": "m, initial pose in the map",
    "initial_pose.y": "m, initial pose in the map",
    "initial_pose.yaw": "rad, initial heading in the map",
    "initial_pose.std_xy": "m, spread of an initial pose given without covariance",
    "initial_pose.std_yaw": "rad, heading spread of an initial pose given without covariance",
}
VALIDATORS = {
    "global_frame": frame_name, "odom_frame": frame_name, "base_frame": frame_name,
    "update_min_d": non_negative, "update_min_a": non_negative,
    "transform_tolerance": non_negative, "input_timeout": positive, "diagnostics_period": positive,
    "particles.min": positive, "particles.max": positive,
    "particles.resampling": lambda v: True if v in RESAMPLING else f"must be one of {list(RESAMPLING)}",
    "particles.kld_error": positive, "particles.kld_delta": positive,
    "particles.kld_bin_xy": positive, "particles.kld_bin_yaw": positive,
    "particles.resample_threshold": in_unit_interval,
    "laser.max_beams": lambda v: True if v >= 2 else "must be >= 2",
    "laser.sigma_hit": positive, "laser.z_hit": non_negative, "laser.z_rand": positive,
    "laser.max_distance": positive, "laser.beam_skip_distance": non_negative,
    "laser.beam_skip_threshold": in_unit_interval, "laser.beam_skip_error_threshold": in_unit_interval,
    "laser.beam_skip_max_spread": positive,
    "odometry.translation_per_m": non_negative, "odometry.strafe_per_m": non_negative,
    "odometry.translation_per_rad": non_negative, "odometry.rotation_per_rad": non_negative,
    "odometry.rotation_per_m": non_negative, "odometry.max_speed": positive,
    "odometry.max_yaw_rate": positive, "odometry.history": positive,
    "recovery.alpha_slow": in_unit_interval, "recovery.alpha_fast": in_unit_interval,
    "recovery.min_fraction": in_unit_interval,
    "estimate.cluster_bin_xy": positive, "estimate.cluster_bin_yaw": positive,
    "initial_pose.std_xy": positive, "initial_pose.std_yaw": positive,
}

#: a pose estimate counts as localized with this much of the weight in one cluster and
#: standard deviations below these
LOCALIZED_WEIGHT, LOCALIZED_STD_XY, LOCALIZED_STD_YAW = 0.9, 0.1, math.radians(5.0)


def covariance_6x6(cov3: np.ndarray) -> list[float]:
    """geometry_msgs PoseWithCovariance covariance (x, y, z, rot x, rot y, rot z) from
    the (x, y, yaw) covariance; the unobserved z, roll, pitch get 0."""
    out = np.zeros((6, 6))
    idx = [0, 1, 5]
    for a in range(3):
        for b in range(3):
            out[idx[a], idx[b]] = cov3[a, b]
    return [float(v) for v in out.reshape(-1)]


def _pose(x: float, y: float, yaw: float) -> Pose:
    p = Pose()
    p.position.x, p.position.y = float(x), float(y)
    p.orientation.z, p.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    return p


class LocalizerNode(BallbotNode):
    def __init__(self, **kwargs):
        super().__init__("localizer", **kwargs)
        p = self.declare_config(PACKAGE, DESCRIPTIONS, VALIDATORS)
        self.p = p
        try:
            config = LocalizerConfig.from_params(p)
        except ValueError as exc:
            from ballbot_common.node_params import ParameterError
            raise ParameterError(str(exc)) from None
        self.core = Localizer(config, seed=p["seed"])
        if p["initial_pose.set"]:
            self.core.set_initial_pose(p["initial_pose.x"], p["initial_pose.y"], p["initial_pose.yaw"])
        self.tf = TransformBuffer(cache_s=10.0)
        self.fixed_laser = (p["laser.fixed_x"], p["laser.fixed_y"], p["laser.fixed_yaw"])
        self.pending: list = []                 # (LaserScan, wall time received)
        self.stats = {"scans": 0, "updates": 0, "scans_dropped": 0, "laser_tf_fallbacks": 0,
                      "random_particles": 0}
        self.update_ms: list[float] = []
        self.map_error = ""
        self.last_fit = math.nan

        self.pub_pose = self.create_publisher(PoseWithCovarianceStamped, "localization/pose", qos.LATCHED)
        self.pub_particles = self.create_publisher(PoseArray, "particles", 1)
        self.pub_tf = self.create_publisher(TFMessage, "/tf", qos.TF)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_subscription(OccupancyGrid, "map", self._on_map, qos.LATCHED)
        self.create_subscription(LaserScan, "scan", self._on_scan, qos.SENSOR)
        self.create_subscription(Odometry, "odom", self._on_odom, qos.CONTROL)
        self.create_subscription(TFMessage, "/tf", self._on_tf, qos.TF)
        self.create_subscription(TFMessage, "/tf_static", self._on_tf_static, qos.LATCHED)
        self.create_subscription(PoseWithCovarianceStamped, "initialpose", self._on_initial_pose, 1)
        self.create_service(Empty, "~/global_localization", self._on_global_localization)
        self.poll_timer = steady_timer(self, 0.02, self._poll)
        self.diag_timer = steady_timer(self, p["diagnostics_period"], self._diagnostics)

    # ---------------------------------------------------------------- inputs
    def _on_map(self, msg: OccupancyGrid) -> None:
        o = msg.info.origin
        try:
            grid = Grid.from_message(msg.info.width, msg.info.height, msg.info.resolution,
                                     (o.position.x, o.position.y, yaw_of(o.orientation)), msg.data)
            self.core.set_map(grid)
        except (GridError, ValueError) as exc:
            self.map_error = str(exc)
            self.get_logger().error(f"map refused: {exc}")
            return
        self.map_error = ""
        self.get_logger().info(f"map {grid.width} x {grid.height} cells of {grid.resolution:g} m")

    def _on_odom(self, msg: Odometry) -> None:
        pose = msg.pose.pose
        try:
            if self.core.add_odometry(stamp_ns(msg.header.stamp), pose.position.x, pose.position.y,
                                      yaw_of(pose.orientation)):
                self.get_logger().info("odometry restarted (a jump or time going back): "
                                       "no motion is applied across it")
        except ValueError as exc:
            self.get_logger().warn(f"odom refused: {exc}", throttle_duration_sec=5.0)
        self._try_pending(force=False)

    def _on_tf(self, msg: TFMessage, static: bool = False) -> None:
        for error in self.tf.set_message(msg, static):
            self.get_logger().warn(f"transform refused: {error}", throttle_duration_sec=5.0)
        if not static:
            self._try_pending(force=False)

    def _on_tf_static(self, msg: TFMessage) -> None:
        self._on_tf(msg, static=True)

    def _on_initial_pose(self, msg: PoseWithCovarianceStamped) -> None:
        frame = msg.header.frame_id.lstrip("/")
        if frame != self.p["global_frame"]:
            self.get_logger().error(f"initialpose refused: frame {frame!r}, expected "
                                    f"{self.p['global_frame']!r}")
            return
        c = np.asarray(msg.pose.covariance, dtype=float).reshape(6, 6)
        cov = c[np.ix_([0, 1, 5], [0, 1, 5])]
        pose = msg.pose.pose
        try:
            self.core.set_initial_pose(pose.position.x, pose.position.y, yaw_of(pose.orientation), cov)
        except ValueError as exc:
            self.get_logger().error(f"initialpose refused: {exc}")
            return
        self.get_logger().info(f"initial pose ({pose.position.x:.3f}, {pose.position.y:.3f}, "
                               f"{yaw_of(pose.orientation):.3f})")

    def _on_global_localization(self, request, response):
        self.core.request_global_localization()
        self.get_logger().info("global localization: particles over the whole free space")
        return response

    # ---------------------------------------------------------------- scans
    def _on_scan(self, msg: LaserScan) -> None:
        self.stats["scans"] += 1
        self.pending.append((msg, time.monotonic()))
        while len(self.pending) > 1:            # a newer scan: the older one waits no longer
            self._process(self.pending.pop(0)[0])
        self._try_pending(force=False)

    def _poll(self) -> None:
        self._try_pending(force=False)
        if self.pending and time.monotonic() - self.pending[0][1] > self.p["input_timeout"]:
            self._try_pending(force=True)

    def _try_pending(self, force: bool) -> None:
        if not self.pending:
            return
        msg, _ = self.pending[0]
        if force or self._inputs_ready(msg):
            self.pending.pop(0)
            self._process(msg)

    def _laser_lookup(self, msg: LaserScan, stamp: int | None):
        return self.tf.lookup(self.p["base_frame"], msg.header.frame_id.lstrip("/"), stamp)

    def _inputs_ready(self, msg: LaserScan) -> bool:
        k = stamp_ns(msg.header.stamp)
        if not self.core.odometry_covers(k):
            return False
        if not self.p["laser.use_tf"]:
            return True
        try:
            self._laser_lookup(msg, k)
        except TransformError:
            return False
        return True

    def _laser_pose(self, msg: LaserScan, k: int) -> tuple[float, float, float]:
        if not self.p["laser.use_tf"]:
            return self.fixed_laser
        for stamp in (k, None):
            try:
                t = self._laser_lookup(msg, stamp)
            except TransformError:
                continue
            if stamp is None:
                self.stats["laser_tf_fallbacks"] += 1
            return t.translation[0], t.translation[1], t.yaw
        self.stats["laser_tf_fallbacks"] += 1
        return self.fixed_laser

    def _process(self, msg: LaserScan) -> None:
        k = stamp_ns(msg.header.stamp)
        ranges = np.asarray(msg.ranges, dtype=float)
        scan = Scan(ranges, float(msg.angle_min), float(msg.angle_increment),
                    float(msg.range_min), float(msg.range_max))
        if not (math.isfinite(scan.angle_increment) and math.isfinite(scan.range_max)
                and scan.range_max > 0):
            self.stats["scans_dropped"] += 1
            self.get_logger().warn("scan refused: non-finite angle increment or range_max",
                                   throttle_duration_sec=5.0)
            return
        t0 = time.perf_counter()
        out = self.core.process_scan(k, scan, self._laser_pose(msg, k))
        if out.status == "updated":
            self.update_ms.append((time.perf_counter() - t0) * 1e3)
            self.stats["updates"] += 1
            self.stats["random_particles"] += out.random_particles
            self.last_fit = out.fit
            self._publish_estimate(k)
        elif out.status in ("no_odometry", "no_map"):
            self.stats["scans_dropped"] += 1
        if out.map_to_odom is not None:
            tol = int(self.p["transform_tolerance"] * 1e9)
            self.pub_tf.publish(TFMessage(transforms=[transform_stamped(
                self.p["global_frame"], self.p["odom_frame"], k + tol, out.map_to_odom)]))

    def _publish_estimate(self, k: int) -> None:
        e = self.core.estimate
        if e is None:
            return
        msg = PoseWithCovarianceStamped()
        msg.header.stamp, msg.header.frame_id = ns_to_stamp(k), self.p["global_frame"]
        msg.pose.pose = _pose(*e.pose)
        msg.pose.covariance = covariance_6x6(e.covariance)
        self.pub_pose.publish(msg)
        if not self.pub_particles.has_audience():
            return                    # up to max particles: not built for nobody
        pf = self.core.filter
        arr = PoseArray()
        arr.header = msg.header
        arr.poses = [_pose(x, y, yaw) for x, y, yaw in pf.poses]
        self.pub_particles.publish(arr)

    # ---------------------------------------------------------------- health
    def _diagnostics(self) -> None:
        st = DiagnosticStatus(name="localizer: particle filter", hardware_id="ballbot")
        e, pf = self.core.estimate, self.core.filter
        values = dict(self.stats, odometry_restarts=self.core.odometry.restarts,
                      fit=f"{self.last_fit:.3f}")
        if self.update_ms:
            values.update(update_ms_mean=f"{np.mean(self.update_ms):.2f}",
                          update_ms_max=f"{np.max(self.update_ms):.2f}")
            self.update_ms = self.update_ms[-50:]
        if pf is not None:
            values.update(particles=pf.count, n_eff=f"{pf.n_eff:.0f}",
                          beams_skipped=pf.last_beams_skipped)
        localized = False
        if e is not None:
            sx, sy, syaw = np.sqrt(np.maximum(np.diag(e.covariance), 0.0))
            localized = (e.weight >= LOCALIZED_WEIGHT and max(sx, sy) <= LOCALIZED_STD_XY
                         and syaw <= LOCALIZED_STD_YAW)
            values.update(x=f"{e.pose[0]:.3f}", y=f"{e.pose[1]:.3f}",
                          yaw=f"{float(wrap_angle(e.pose[2])):.3f}", std_x=f"{sx:.3f}",
                          std_y=f"{sy:.3f}", std_yaw=f"{syaw:.3f}", clusters=e.clusters,
                          cluster_weight=f"{e.weight:.2f}", localized=localized)
        if self.map_error:
            st.level, st.message = DiagnosticStatus.ERROR, f"map refused: {self.map_error}"
        elif pf is None:
            st.level, st.message = DiagnosticStatus.WARN, "waiting for the map"
        elif self.stats["scans"] == 0:
            st.level, st.message = DiagnosticStatus.WARN, "no scans yet"
        elif not localized:
            st.level, st.message = DiagnosticStatus.WARN, "not localized (several or wide hypotheses)"
        else:
            st.level, st.message = DiagnosticStatus.OK, "localized"
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = ns_to_stamp(self.get_clock().now().nanoseconds)
        self.pub_diag.publish(arr)


def main(args=None):
    run(LocalizerNode, args)


if __name__ == "__main__":
    main()
