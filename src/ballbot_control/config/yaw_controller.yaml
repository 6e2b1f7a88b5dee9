yaw_controller:
  ros__parameters:
    control_rate: 200.0
    model: ballbot_3d
    extra_inertia: 0.0           # kg m^2
    rate_bandwidth: 20.0         # rad/s
    angle_bandwidth: 2.0         # rad/s
    kd_angle: 0.1
    max_rate: 1.0                # rad/s
    max_yaw_accel: 2.0           # rad/s^2, teleop: the yaw-rate reference reaches cmd_vel.angular.z at this
    max_torque: 10.0             # N m (hw_sim yaw motor limit)
    active_at_rest: false
    diagnostics_period: 1.0
