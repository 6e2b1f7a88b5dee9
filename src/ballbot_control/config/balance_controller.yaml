balance_controller:
  ros__parameters:
    control_rate: 200.0          # Hz (also verified at 500 Hz)
    model: ballbot_3d            # ballbot_3d_arms with the arms
    design_file: design.yaml     # LQR weights shared with outer_loop
    integral_limit: 10.0         # N m per plane
    friction_viscous: 1.0        # fraction of D_v compensated
    friction_coulomb: 1.0        # fraction of D_c compensated
    friction_smoothing: 0.05     # rad/s, ball-rate width of the Coulomb compensation sign
    friction_torque_smoothing: 1.0  # N m, feedback-torque width of the sign when the ball sticks
    use_feedforward: true
    max_lean_command: 0.3        # rad, safety clamp of incoming desired lean
    stale_periods: 4             # a body_angle_cmd older than due by this many periods: balance upright
    sync_timeout: 0.02           # wall s to wait for the body_angle_cmd due for a tick (between processes)
    outer_loop_lag: auto         # on: track the body_angle_cmd of tick k-1 (the outer loop runs beside the
                                 # balance loop, not on its critical path); off: of tick k; auto: on when
                                 # the cascade is stable with that delay at this rate (ballbot_3d), else off
                                 # (ballbot_3d_arms at 200 Hz)
    diagnostics_period: 1.0
