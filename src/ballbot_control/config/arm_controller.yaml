arm_controller:
  ros__parameters:
    control_rate: 200.0
    model: ballbot_3d_arms
    kp: 200.0                    # N m/rad
    ki: 50.0                     # N m/(rad s)
    kd: 20.0                     # N m s/rad
    max_torque: 20.0             # N m (hw_sim joint limit)
    integral_limit: 3.0          # N m
    feedforward: true
    diagnostics_period: 1.0
