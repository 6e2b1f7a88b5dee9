# Torque for the yaw drive motor (yaw_controller -> hw_sim).
std_msgs/Header header
float64 torque           # N m, body about its vertical axis relative to the drive unit
