# Hoof switch states at the three leg tips (hw_sim -> leg_controller).
std_msgs/Header header
bool[3] contact          # true: the leg's hoof touches the floor; legs 1..3
