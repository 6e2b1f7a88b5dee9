# Full estimated state of the robot and the current operating mode.
std_msgs/Header header           # frame_id: "odom"
# Ball centre, odom frame (REP-103: x forward, y left, z up)
float64 x                        # m
float64 y                        # m
float64 vx                       # m/s
float64 vy                       # m/s
# Body lean relative to gravity, expressed in the drive-unit frame
float64 roll                     # rad, phi_x
float64 pitch                    # rad, phi_y (positive leans the body towards +x)
float64 roll_rate                # rad/s
float64 pitch_rate               # rad/s
# Heading of the body in the odom frame and its rate
float64 yaw                      # rad
float64 yaw_rate                 # rad/s
# Ball angles relative to the body (thesis theta_x, theta_y) and rates
float64 theta_x                  # rad
float64 theta_y                  # rad
float64 theta_x_rate             # rad/s
float64 theta_y_rate             # rad/s
# Legs and arms
float64[3] leg_position          # m, 0 = retracted
bool[3] hoof_contact
float64[4] arm_position          # rad: arm_left_1, arm_left_2, arm_right_1, arm_right_2
float64[4] arm_velocity          # rad/s
# The tick odom was last re-anchored at by hw_sim/reset (0: never). When it changes,
# controllers forget what they hold in odom (station point, heading, integrators).
builtin_interfaces/Time odom_reset_stamp
# Mode: one of MODE_*; the leg controller owns transitions
string mode
string MODE_REST = "rest"
string MODE_STANDING_UP = "standing_up"
string MODE_BALANCE = "balance"
string MODE_STATION_KEEP = "station_keep"
string MODE_VELOCITY = "velocity"
string MODE_NAVIGATE = "navigate"
string MODE_LEARN = "learn"
string MODE_REPEAT = "repeat"
string MODE_TELEOP = "teleop"
string MODE_SITTING_DOWN = "sitting_down"
string MODE_FALLEN = "fallen"
string MODE_WATCHDOG = "watchdog"
