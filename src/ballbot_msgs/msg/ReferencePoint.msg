# One sample of a planned motion: ball position state and the planned shape.
builtin_interfaces/Duration time_from_start
float64[2] position              # m, ball centre x, y in the trajectory's frame
float64[2] velocity              # m/s
float64[2] acceleration          # m/s^2
float64[2] body_angles           # rad, planned body lean [roll phi_x, pitch phi_y]
float64[2] body_rates            # rad/s
float64[2] body_accels           # rad/s^2
float64[4] arm_angles            # rad, planned arm shape [left_1, left_2, right_1, right_2] (0 without arms)
float64[4] arm_rates             # rad/s
