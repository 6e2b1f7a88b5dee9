leg_controller:
  ros__parameters:
    control_rate: 200.0
    model: ballbot_3d
    max_speed: 0.1               # m/s
    up_speed: 0.08               # m/s
    down_speed: 0.06             # m/s
    down_overtravel: 0.03        # m
    down_kp: 4.0                 # 1/s
    vel_kp: 0.5
    vel_ki: 5.0                  # 1/s
    stall_speed: 0.005           # m/s
    stall_time: 0.1              # s
    retracted_tolerance: 0.001   # m
    adjust_enabled: true
    adjust_kp: 3.0               # 1/s
    adjust_ki: 1.0               # 1/s^2
    adjust_kd: 0.0
    adjust_tolerance: 0.002      # rad
    adjust_settle_time: 0.2      # s
    adjust_timeout: 8.0          # s
    adjust_contact_speed: 0.02   # m/s
    max_stand_tilt: 0.2          # rad
    max_rest_speed: 0.1          # m/s
    max_rest_tilt: 0.08          # rad
    sit_timeout: 10.0            # s
    watchdog_recovery_time: 1.0  # s of hw_sim ok with every hoof down before a watchdog trip ends (at rest)
    teleop_timeout: 0.5          # s without cmd_vel before teleoperation ends (stop, keep station)
    initial_mode: auto
    diagnostics_period: 1.0
