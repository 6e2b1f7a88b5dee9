# The robot's contacts with obstacles (hw_sim/contacts): every control period while
# touching, and one empty message when the last contact ends.
std_msgs/Header header           # frame_id: "map"
Contact[] contacts
