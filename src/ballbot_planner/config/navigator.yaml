# navigator defaults: the policy library, graph, trees and laser replanning (thesis 5.3);
# --params-file form. The core (ballbot_planner.instantiation / policy_graph / occupancy)
# reads the same values through planner_config(), so nothing here is repeated in Python.
# The footprint radius comes from the robot description (ballbot_dynamics config/robot.yaml, body.radius).
navigator:
  ros__parameters:
    library:
      spacing: 0.5                 # m, d: lattice step of the instantiation points (every palette displacement is a whole multiple)
      cell_size: 0.1               # m, collision and laser occupancy cells (a divisor of spacing)
      raster_cell: 0.02            # m, largest sub-cell used to rasterize domains (conservative by at most 1.5x this)
      unknown_is_occupied: true    # map cells of unknown occupancy (-1) count as obstacles
      validity_conditions: ["domains", "behind", "ahead"]  # domains: D and D' free; behind/ahead: the grid step before a moving start / after a moving end free
      merge_symmetric: true        # one instance for the rotations of a policy that look the same (the rest trim)
    coverage:
      target: 0.9                  # fraction of bounded position states inside some start set
      max_halvings: 2              # times the spacing may be halved to reach the target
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
