# Speed commands for the three leg screw motors (leg_controller -> hw_sim).
std_msgs/Header header
float64[3] velocity      # m/s, leg extension rate; positive extends (down), legs 1..3
