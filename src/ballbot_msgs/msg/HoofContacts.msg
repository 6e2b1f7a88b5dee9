# Per control period from the hardware driver (hw_sim -> state_estimator, leg_controller):
# the hoof switch states at the three leg tips, and the driver's reset marker.
std_msgs/Header header
bool[3] contact          # true: the leg's hoof touches the floor; legs 1..3
# Stamp of the first control period integrated from the state set by the latest
# hw_sim/reset (0: none since start). It travels with every period's sensors, so the
# state estimator re-anchors odom at exactly that tick whatever the arrival order.
builtin_interfaces/Time reset_stamp
