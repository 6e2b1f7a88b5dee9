# Motion-policy palette design (thesis 5.2), read by ballbot_planner.palette.
# The primitive set Sigma(d) is designed in the first quadrant in each primitive's own
# frame (start at the origin, start trim heading +x or rest); `mirror: NAME` adds the
# image under y -> -y. Quarter-turn rotations are left to instantiation.
# `./ballbot palette build` builds and verifies the palette from this file.
model: ballbot_3d
grid_step: 0.5            # m, d: every displacement is a whole multiple of it in x and y
sample_period: 0.01       # s, reference sampling (the shape planner's grid)
min_duration: 1.0         # s, no policy is shorter (thesis 5.4)
shape_map: second_order   # q_s = K a + w(t) K2 a'' (primitives module doc); thesis: q_s = K a
shape_end_blend: 0.2      # s, w(t) rises from 0 to 1 over this at each end (zero shape at trims)
speeds:                   # m/s, the cruise trims
  slow: 0.5
  medium: 1.0
  fast: 1.25

# kind rest: duration (s, nominal). kind cruise: speed, steps (grid steps per nominal
# duration). Maneuvers: from / to (speed name or 0 for rest), heading of the end trim
# (+x, +y, -x, -y), steps [kx, ky] of the displacement, duration (s).
primitives:
  # trims
  - {name: rest, kind: rest, duration: 2.0}
  - {name: cruise_slow, kind: cruise, speed: slow, steps: 2}
  - {name: cruise_medium, kind: cruise, speed: medium, steps: 4}
  - {name: cruise_fast, kind: cruise, speed: fast, steps: 5}
  # start and stop (natural duration 2 x distance / speed)
  - {name: start_slow, from: 0, to: slow, steps: [1, 0], duration: 2.5}
  - {name: stop_slow, from: slow, to: 0, steps: [1, 0], duration: 2.0}
  - {name: start_medium, from: 0, to: medium, steps: [3, 0], duration: 3.0}
  - {name: stop_medium, from: medium, to: 0, steps: [3, 0], duration: 3.0}
  - {name: start_fast, from: 0, to: fast, steps: [5, 0], duration: 4.0}
  - {name: stop_fast, from: fast, to: 0, steps: [5, 0], duration: 4.0}
  # speed changes on the straight
  - {name: speedup_slow_medium, from: slow, to: medium, steps: [3, 0], duration: 2.0}
  - {name: slowdown_medium_slow, from: medium, to: slow, steps: [3, 0], duration: 2.0}
  - {name: speedup_medium_fast, from: medium, to: fast, steps: [4, 0], duration: 1.78}
  - {name: slowdown_fast_medium, from: fast, to: medium, steps: [4, 0], duration: 1.78}
  - {name: speedup_slow_fast, from: slow, to: fast, steps: [5, 0], duration: 2.86}
  - {name: slowdown_fast_slow, from: fast, to: slow, steps: [5, 0], duration: 2.86}
  # rest to rest repositioning
  - {name: step_one, from: 0, to: 0, steps: [1, 0], duration: 3.0}
  - {name: step_two, from: 0, to: 0, steps: [2, 0], duration: 4.0}
  - {name: step_diagonal, from: 0, to: 0, steps: [1, 1], duration: 3.5}
  - {name: step_knight_left, from: 0, to: 0, steps: [2, 1], duration: 3.8, mirror: step_knight_right}
  # quarter turns and a U-turn (durations: peak acceleration about 0.8 m/s^2)
  - {name: turn_left_slow_tight, from: slow, to: slow, heading: +y, steps: [1, 1], duration: 2.4, mirror: turn_right_slow_tight}
  - {name: turn_left_slow_wide, from: slow, to: slow, heading: +y, steps: [2, 2], duration: 2.8, mirror: turn_right_slow_wide}
  - {name: turn_left_medium, from: medium, to: medium, heading: +y, steps: [5, 5], duration: 4.0, mirror: turn_right_medium}
  - {name: turn_left_fast, from: fast, to: fast, heading: +y, steps: [6, 6], duration: 4.9, mirror: turn_right_fast}
  - {name: uturn_left_slow, from: slow, to: slow, heading: -x, steps: [0, 2], duration: 4.2, mirror: uturn_right_slow}
  # S-curves (one or two grid steps to the side)
  - {name: scurve_left_slow, from: slow, to: slow, steps: [3, 1], duration: 3.4, mirror: scurve_right_slow}
  - {name: scurve_left_medium, from: medium, to: medium, steps: [6, 1], duration: 3.0, mirror: scurve_right_medium}
  - {name: scurve_left_fast, from: fast, to: fast, steps: [7, 1], duration: 2.8, mirror: scurve_right_fast}
  - {name: scurve2_left_slow, from: slow, to: slow, steps: [4, 2], duration: 4.0, mirror: scurve2_right_slow}
  - {name: scurve2_left_medium, from: medium, to: medium, steps: [8, 2], duration: 4.0, mirror: scurve2_right_medium}
  # curved start and stop
  - {name: start_left_slow, from: 0, to: slow, heading: +y, steps: [1, 1], duration: 3.2, mirror: start_right_slow}
  - {name: stop_left_slow, from: slow, to: 0, steps: [1, 1], duration: 3.4, mirror: stop_right_slow}

# Domains (5.2.2): hyper-ellipsoids in (x, y, x', y') about the reference,
# D(t) = {e : e^T U e <= rho(t)^2} with the unit shape U (isotropic in the plane, so a
# quarter turn leaves it unchanged) and rho falling geometrically from the start scale
# s (S = D(0)) to goal_scale (G = D(t_f)); D'(t) = {e : e^T U' e <= rho(t)^2}, U' = U
# stretched by the outer factors (domains module doc).
domains:
  position_radius: 0.16   # m, half-width of U in x and y (D' = 1.6 x this = 0.256 m, plus the 0.184 m footprint: 0.44 m, so D' fits between the lab map's walls and obstacles, 0.5 m from its lattice points)
  velocity_radius: 0.25   # m/s, half-width of U in x' and y'
  correlation: 0.0        # position-velocity correlation of U per axis, in (-1, 1)
  start_scale: 1.0        # s before any shrinking
  goal_scale: 0.7         # every G; a start scale never shrinks below it, so G_a inside S_b
  outer_position_factor: 1.6    # D' half-widths over D's in x, y
  outer_velocity_factor: 2.5    # and in x', y'

# Verification by closed-loop simulation (5.2.2): samples in S, each run with noise on.
verification:
  samples: 30             # start states per policy and attempt
  seed: 0
  boundary_fraction: 0.5  # share of the random samples on the boundary of S (the rest inside)
  shrink: 0.9             # start scale factor after a failed attempt
  max_attempts: 6
  lean_limit: 0.2         # rad, the balancing controller's region (body lean from vertical)
  accept_margin: 0.05     # an accepted attempt's every sample keeps this fraction of D', G and the lean limit unused, so that starts between the samples pass too
  heldout_samples: 1000   # fresh random starts in S over all policies, after acceptance
  heldout_seed: 1
