# Desired body lean for the balancing controller (outer loop -> balance_controller).
std_msgs/Header header   # frame_id: "odom"
float64 roll             # rad, body roll phi_x about the odom x axis
float64 pitch            # rad, body pitch phi_y about the odom y axis (positive leans to +x)
float64 roll_rate        # rad/s, feedforward (0 if unknown)
float64 pitch_rate       # rad/s
float64 roll_accel       # rad/s^2, feedforward (0 if unknown)
float64 pitch_accel      # rad/s^2
