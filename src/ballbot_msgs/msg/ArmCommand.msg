# Joint torques for the two 2-DOF arms (arm_controller -> hw_sim).
std_msgs/Header header
string[] joint_names     # subset of arm_left_1, arm_left_2, arm_right_1, arm_right_2
float64[] effort         # N m, one per name
