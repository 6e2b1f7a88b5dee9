outer_loop:
  ros__parameters:
    control_rate: 200.0
    model: ballbot_3d            # ballbot_3d_arms with the arms
    design_file: design.yaml     # LQR weights shared with balance_controller
    max_lean: 0.12               # rad (6.9 deg) station keeping / velocity
    max_lean_trajectory: 0.26    # rad (15 deg) planned shape + compensation
    max_compensation: 0.05       # rad
    max_position_error: 0.5      # m
    max_velocity: 1.0            # m/s
    max_accel: 0.8               # m/s^2
    max_jerk: 4.0                # m/s^3
    velocity_gain: 3.0           # 1/s
    station_integral_time: 4.0   # s, lean bias (the lean a ramp needs) integrates the station PD's position term; 0: off
    max_lean_bias: 0.035         # rad (2 deg): a 5 deg ramp needs 0.8 deg plus the ball's friction
    bias_band: 0.15              # m, the bias integrates only this close to the station point
    bias_max_speed: 0.02         # m/s ... and this slow (settled there, not on the way)
    bias_from_legs: true         # standing up: the lean bias starts at the lean the slope the legs measure needs
    arm_compensation: true       # arms model only
    cmd_vel_timeout: 0.5         # s without cmd_vel before velocity mode's command falls to zero
    learn_damping: 1.0           # learn mode: lean = -learn_damping kd v (fraction of the velocity loop's kd)
    intent:
      enabled: true
      speed_threshold: 0.42      # m/s (50 N x 0.2 s pushes stay below, 80 N exceed)
      settle_speed: 0.03         # m/s
      settle_time: 0.5           # s
    diagnostics_period: 1.0
