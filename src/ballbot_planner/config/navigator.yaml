# navigator defaults: the policy library, graph, trees and laser replanning (thesis 5.3);
# --params-file form. The core (ballbot_planner.instantiation / policy_graph / occupancy)
# reads the same values through planner_config(), so nothing here is repeated in Python.
# The footprint radius comes from the robot description (ballbot_dynamics config/robot.yaml, body.radius).
navigator:
  ros__parameters:
    palette: "default"             # the verified palette shipped with ballbot_planner (palettes/default.npz), or a path to a palette .npz
    global_frame: "map"            # frame of goals, the plan, markers and the library
    odom_frame: "odom"             # frame of ballbot_state and of the references sent to outer_loop
    state_source: "localization"   # localization: ballbot_state (odom) moved by map -> odom from /tf; ground_truth: ground_truth/state (tests)
    transform_timeout: 1.0         # s (simulated): newest map -> odom older than this is stale (no goal accepted, no check)
    status_rate: 4.0               # Hz (wall clock), navigator/status and the action feedback
    markers_rate: 1.0              # Hz (wall clock), policy_markers
    markers_radius: 1.0            # m: the tree's start sets within this of the robot are drawn
    diagnostics_period: 1.0        # s (wall clock) between diagnostics messages
    library:
      spacing: 0.5                 # m, d: lattice step of the instantiation points (every palette displacement is a whole multiple)
      cell_size: 0.1               # m, collision and laser occupancy cells (a divisor of spacing)
      raster_cell: 0.02            # m, largest sub-cell used to rasterize domains (conservative by at most 1.5x this)
      unknown_is_occupied: true    # map cells of unknown occupancy (-1) count as obstacles
      validity_conditions: ["domains", "behind", "ahead"]  # domains: D and D' free; behind/ahead: the grid step before a moving start / after a moving end free
      merge_symmetric: true        # one instance for the rotations of a policy that look the same (the rest trim)
    coverage:
      target: 0.9                  # fraction of bounded position states inside some start set
      max_halvings: 1              # times the spacing may be halved to reach the target (each halving builds 4x the lattice copies: the navigator builds every spacing it tries at start-up)
      samples: 20000               # uniform samples of the bounded position state space
      speed_bound: 0.25            # m/s, velocities sampled uniformly in the disc of this radius
      seed: 0                      # sampling seed
    tree:
      cost: "time"                 # time: sum of policy durations (s); length: sum of path lengths (m)
      repair: "thesis"             # thesis: re-solve U of Alg. 5.3; tight: only the nodes whose cost rises (same result)
    laser_grid:
      hit_weight: 2                # score added to the cell where a beam ends
      miss_weight: 1               # score removed from each cell a beam crosses
      occupied_level: 4            # score at which a cell becomes a dynamic obstacle
      free_level: 1                # score at or below which an obstacle cell is free again
      max_level: 6                 # score ceiling (how long an obstacle is remembered)
      static_margin: 0.15          # m: returns in cells this close (centre to centre) to the static map are the map itself (range noise, localization error)
    supervisor:
      rate: 50.0                   # Hz (simulated), domain checks and switches (on ballbot_state)
      check_start_sets: true       # start a policy only when the state lies in its start set (5.3.3)
      rest_speed: 0.05             # m/s: slower counts as at rest (a connecting motion may start)
      mode_timeout: 30.0           # s (simulated) to reach a requested mode (standing up included)
      retry_period: 0.5            # s (simulated) between connecting-motion attempts in the backup controller
      recovery_timeout: 30.0       # s (simulated) in the backup controller with no way to resume: the goal fails
    reference:
      horizon: 8.0                 # s of reference sent ahead of now (through the coming policies)
      resend_margin: 3.0           # s: the reference is extended when less than this remains
    connect:
      max_speed: 0.5               # m/s, peak speed of a connecting motion
      max_accel: 0.5               # m/s^2, peak acceleration of a connecting motion
      min_duration: 1.0            # s, shortest connecting motion
      tube_position: 0.2           # m, its domain: position error allowed about its reference (grown footprint for the collision check)
      tube_end: 0.05               # m, the position tube's radius at the motion's two ends (it widens with the distance from them): the robot stands at its start
      tube_velocity: 0.5           # m/s, velocity error allowed about its reference
      max_distance: 1.0            # m, farthest start set a connecting motion goes to
      candidates: 8                # start sets (nearest or cheapest first) tried per connecting motion
      sample_period: 0.01          # s, sampling of connecting motions (the shape planner's grid)
    goal:
      tolerance: 0.1               # m: arrived when the ball centre is this close to the goal
      speed_tolerance: 0.05        # m/s: and slower than this
      settle_timeout: 5.0          # s (simulated) after the plan ends to get within tolerance
      align_heading: true          # turn the body to the goal's yaw once there (the body does not yaw while moving)
      yaw_tolerance: 0.05          # rad
      align_timeout: 15.0          # s (simulated)
      connect_radius: 0.36         # m: a goal is reached from the nearest valid rest policy within this (a connecting motion from its lattice point)
      exact_tolerance: 0.005       # m: a goal this close to a rest policy's lattice point needs no connecting motion
    surveillance:
      speed: 0.5                   # m/s, speed through the surveillance goals (a cruise trim's), along the grid axis nearest to each goal's heading that a cruise policy passes it along
