# shape_planner parameters (thesis 4.2); --params-file form. The one source of the
# planner's defaults: the shape_planner node declares these, and the library
# (ShapePlanner, PlanningService) reads them through ballbot_planner.shape_planner.planner_config.
shape_planner:
  ros__parameters:
    default_sample_period: 0.01     # s, planning grid when a request gives 0
    min_sample_period: 0.001        # s, smallest accepted request sample_period
    max_samples: 20000              # samples per plan (duration / sample_period + 1)
    sse_period: 0.1                 # s, spacing of the SSE evaluation instants (Table 4.1: 10 Hz)
    sse_tolerance: 1.0e-3           # m^2, SSE stopping criterion (Table 4.1)
    function_tolerance: 1.0e-6      # LM convergence: a step lowers the SSE by less than this x (1 + SSE)
    max_iterations: 100             # LM iterations
    acceleration_bound_body: 2.0    # m/s^2, peak ball acceleration produced by the body (4.2.6)
    acceleration_bound_arm: 0.082   # m/s^2, peak ball acceleration produced by each arm (4.2.6)
    switch_acceleration_tolerance: 0.005  # m/s^2, max desired acceleration at an instantaneous W switch
    weight_blend_time: 0.5          # s, smooth W blend across each phase switch (0: instantaneous)
    shape_map: "second_order"       # second_order: q_s = W (K a + K2 a''); thesis: q_s = W K a (4.33)
    integration_intervals: 100      # minimum integration intervals of the predicted motion (4th order)
    default_frame: "odom"           # frame of the published reference when the request gives none
    preload_models: ["ballbot_3d"]  # models whose planners are built at start-up
    learn:                          # learn and repeat (thesis 3.6.4)
      record_spacing: 0.02          # m, the learned path takes a point each time the ball moved this far
    repeat:
      model: "ballbot_3d"           # ballbot_dynamics model the repeat is planned for
      speed: 0.3                    # m/s, cruise speed of the repeat
      accel: 0.3                    # m/s^2, acceleration of its trapezoidal timing
      waypoint_spacing: 0.2         # m between the spline's waypoints
      corner_angle: 0.7853981633974483  # rad (45 deg): a sharper turn is a corner, where the repeat stops
      simplify_tolerance: 0.03      # m, path simplification used to find the corners
      min_leg: 0.1                  # m, shorter legs between corners are dropped
      start_tolerance: 0.1          # m: farther than this from the path's start, go back along the path first
