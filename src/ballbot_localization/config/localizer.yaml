# localizer: Monte Carlo localization on the map with the laser and the ball-encoder
# odometry (ballbot_localization.localizer). Lengths in m, angles in rad, times in s
# of message stamps unless said "wall".
localizer:
  ros__parameters:
    global_frame: map            # frame of the map and of localization/pose
    odom_frame: odom             # frame of the odometry (state estimator)
    base_frame: base_footprint   # the robot frame the particles are poses of
    seed: 0                      # random seed of the filter (same inputs + seed = same estimate)
    update_min_d: 0.02           # m of odometry travel between filter updates
    update_min_a: 0.03           # rad of odometry turn between filter updates
    transform_tolerance: 0.1     # s the map -> odom transform is dated ahead of the scan it comes from
    input_timeout: 0.3           # wall s a scan waits for the odometry and the laser's transform at its stamp
    diagnostics_period: 1.0      # wall s
    particles:
      min: 500                   # particles kept once localized (the fixed count with resampling: fixed)
      max: 5000                  # particles of a global localization and the KLD upper bound
      resampling: kld            # kld | fixed
      kld_error: 0.05            # KLD bound between the sampled and the true belief
      kld_delta: 0.01            # probability that the bound is exceeded
      kld_bin_xy: 0.1            # m, histogram bin of the KLD count
      kld_bin_yaw: 0.17453292519943295   # rad (10 deg)
      resample_threshold: 0.5    # resample when the effective sample size is below this share of the count
    laser:
      max_beams: 60              # beams per scan used in the likelihood
      sigma_hit: 0.05            # m, std of a hit about the obstacle surface (map cells are 0.05 m)
      z_hit: 0.9                 # weight of the hit component
      z_rand: 0.1                # weight of the uniform random reading
      max_distance: 1.0          # m, distance to an obstacle beyond which a beam counts as this far
      beam_skip_distance: 0.15   # m (3 sigma_hit): a beam this far from every mapped surface for most particles sees an unmapped obstacle and is skipped (0: off)
      beam_skip_threshold: 0.3   # share of particles that must find a beam near a mapped surface for it to count
      beam_skip_error_threshold: 0.9   # share of skipped beams above which every beam counts (lost, not a changed world)
      beam_skip_max_spread: 0.5  # m, RMS spread of the particles above which every beam counts (a global localization)
      use_tf: true               # true: the laser's pose in base_frame from /tf at each scan (follows the body tilt); false: the fixed pose below
      fixed_x: 0.2               # m, laser in base_frame when use_tf is false (or /tf has none yet)
      fixed_y: 0.0
      fixed_yaw: 0.0
    odometry:
      translation_per_m: 0.05    # m/m, std of the error along the motion per m travelled
      strafe_per_m: 0.05         # m/m, across the motion per m travelled
      translation_per_rad: 0.01  # m/rad, translation error per rad turned
      rotation_per_rad: 0.05     # rad/rad, heading error per rad turned
      rotation_per_m: 0.02       # rad/m, heading error per m travelled
      max_speed: 3.0             # m/s, faster odometry steps are a restart of odom (no motion)
      max_yaw_rate: 10.0         # rad/s, faster heading steps are a restart of odom
      history: 2.0               # s of odometry kept to interpolate at the scans' stamps
    recovery:
      alpha_slow: 0.001          # rate of the slow average of the scan fit (0: no random particles)
      alpha_fast: 0.1            # rate of the fast average
      min_fraction: 0.05         # random-particle shares below this are fit noise: none drawn
    estimate:
      cluster_bin_xy: 0.2        # m, bins joined into pose hypotheses
      cluster_bin_yaw: 0.3490658503988659   # rad (20 deg)
    initial_pose:
      set: false                 # true: start about x, y, yaw; false: global localization on the first map
      x: 0.0
      y: 0.0
      yaw: 0.0
      std_xy: 0.1                # m, spread of an initial pose given without covariance
      std_yaw: 0.1               # rad
