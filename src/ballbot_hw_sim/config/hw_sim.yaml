# hw_sim: simulated CMU ballbot hardware (thesis 3.2): drives, contacts, sensors' errors
# and the simulation's own settings. The model's numbers (masses, inertias, r, l,
# friction, K_t) come only from ballbot_dynamics.load_params and the robot's geometry
# (legs, sensor mounts) from ballbot_dynamics.load_robot. Numbers marked "assumed" are
# not given in the thesis. Angles in rad, lengths in m, times in s (simulated time
# unless said "wall").
hw_sim:
  ros__parameters:
    model: ballbot_3d            # ballbot_3d | ballbot_3d_arms
    map: lab                     # map name (ballbot_hw_sim/maps/<name>.yaml) or YAML path, for the laser
    seed: 0                      # noise seed; same seed + lockstep = same result
    physics_rate: 1000           # Hz, fixed-step RK4 rate
    control_rate: 200.0          # Hz, sensor publication and command period (a whole number dividing physics_rate)
    clock_rate: 100.0            # Hz (simulated), clock publication; 0 = every control period. Our nodes
                                 # time-stamp by message, so the clock only drives timers and diagnostics
    real_time_factor: 1.0        # real-time mode: simulated seconds per wall second
    lockstep: false              # advance tick k once the ball command answering tick k arrived
    lockstep_timeout: 2.0        # wall s to wait for that command, then go on with the last one (reported)
    lockstep_max_rate: 0.0       # lockstep: at most this x real time (0: no limit; a recording sets it)
    start_timeout: 5.0           # wall s time waits at tick 0: for a ball_motor_cmd publisher and the
                                 # start subscribers, then for the answer to tick 0
    start_subscribers: [joint_states]  # topics that need a subscriber before tick 0 (add ground_truth/state to evaluate from the first tick)
    start_settle: 0.5            # wall s tick 0 waits once connected: the DDS discovery of the last node to join settles before time runs
    friction: true               # ball friction D_c, D_v of the model (eq. 3.6)
    coulomb_smoothing: 0.01      # rad/s, tanh width of the Coulomb sign (numerical, 0 = exact sign)
    diagnostics_period: 1.0      # s between periodic diagnostics (events are published at once)
    floor:                       # an inclined floor (ramp), see floor.py; map frame
      incline: 0.0               # rad, up to 0.0873 (5 deg); 0: the map's (its YAML's incline), flat without
      incline_direction: 0.0     # rad, the direction in which the floor rises
    initial:                     # state at start-up (as hw_sim/reset); roll, pitch from the vertical
      x: 0.5
      y: 0.5
      yaw: 0.0
      roll: 0.0
      pitch: 0.0
      legs_down: true
    drive:                       # actuator limits: the robot's (ballbot_dynamics robot.yaml)
      body_reaction: true        # apply the drive's second-order reaction on the body rows
    yaw:
      viscous: 0.2               # N m s/rad, bearing friction (assumed)
      coulomb: 0.1               # N m (assumed)
      smoothing: 0.01            # rad/s, tanh width of the yaw Coulomb term
    legs:                        # the leg geometry is the robot's (ballbot_dynamics robot.yaml)
      stiffness: 200000.0        # N/m, hoof/floor contact spring
      damping: 4000.0            # N s/m, hoof/floor contact damper
      switch_travel: 0.001       # m, hoof switch closes within this of the floor
      deploy_speed: 0.1          # m/s, watchdog leg deployment speed
    arms:                        # joint limits and torque limit: the robot's (robot.yaml)
      limit_stiffness: 500.0     # N m/rad, joint-limit stop
      limit_damping: 20.0        # N m s/rad
    safety:
      watchdog_timeout: 0.05     # s without a ball command: motors off, legs down
      command_timeout: 0.1       # s without a yaw, leg or arm command: that actuator stops
      fall_angle: 0.5235987755982988  # rad (30 deg) body lean at which the robot has fallen
    disturbance:
      max_force: 1000.0          # N, largest accepted push
      max_duration: 10.0         # s
      max_height: 1.5            # m above the ball centre (body about 1.5 m tall)
    contacts:                    # the body and ball against the map's walls and the dynamic obstacles (contacts.py)
      enabled: true
      stiffness: 100000.0        # N/m, contact spring (2.3 cm at 1 m/s for the whole robot)
      damping: 1000.0            # N s/m, contact damper, only while penetrating (assumed)
      friction: 0.4              # Coulomb coefficient, body shell / ball coat on a wall (assumed)
      friction_smoothing: 0.01   # m/s, sliding speed at which friction reaches its Coulomb value
      margin: 0.05               # m, obstacles this far beyond touching are contact planes for the period
    imu:                         # mounted where the robot description says (robot.yaml)
      orientation_noise: 0.0002  # rad, std of the filtered roll/pitch/yaw
      orientation_bias: [0.0, 0.0, 0.0]   # rad, roll, pitch, yaw
      gyro_noise: 0.001          # rad/s, std
      gyro_bias: [0.0, 0.0, 0.0] # rad/s
      accel_noise: 0.02          # m/s^2, std
      accel_bias: [0.0, 0.0, 0.0]  # m/s^2
    encoders:
      ball_resolution: 0.0003834951969714103   # rad (16384 counts per ball revolution)
      yaw_resolution: 0.0003834951969714103    # rad, absolute yaw encoder
      leg_resolution: 0.00001    # m
      arm_resolution: 0.0003834951969714103    # rad
    laser:
      rate: 10.0                 # Hz
      angle_min: -1.5707963267948966   # rad (180 deg field of view)
      angle_max: 1.5707963267948966
      angle_increment: 0.006283185307179587  # rad (0.36 deg)
      range_min: 0.02            # m
      range_max: 5.6             # m (URG-04LX class)
      noise: 0.01                # m, std of range noise
