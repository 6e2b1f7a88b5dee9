# CMU ballbot body geometry beyond the dynamic model's parameters (thesis 3.1). SI units.
# Read by load_geometry(); planners and collision checks take the footprint from here.
body_radius: 0.184     # m, half the body's 0.368 m diameter: the robot's footprint radius
                       # about the ball centre, inflated around every collision check
