# Currents for the four roller motors of the inverse mouse-ball drive.
# Order: [x_pos, x_neg, y_pos, y_neg] rollers; the x pair rolls the ball about the
# drive unit's y axis (moves it along x), the y pair about its x axis.
std_msgs/Header header   # stamp: control period the command is for; frame_id: "drive_unit"
float64[4] currents      # A, positive drives the ball towards +x / +y of the drive unit
