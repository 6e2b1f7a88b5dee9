state_estimator:
  ros__parameters:
    control_rate: 200.0          # Hz
    model: ballbot_3d            # parameters (ball radius r) of this model
    velocity_filter_tau: 0.03    # s, low-pass on encoder rates (quantized finite differences)
    rate_filter_tau: 0.0         # s, low-pass on the gyro lean rates
    yaw_rate_from_gyro: true
    imu_timeout_periods: 4       # periods without IMU -> state mode watchdog
    sync_timeout: 0.02           # wall s to wait for a tick's IMU/hoof message
    diagnostics_period: 1.0      # wall s
