# A moving obstacle for simulation scenarios: seen by the laser, and the robot's body and
# ball collide with it (a prism as tall as the robot).
string id
uint8 CIRCLE = 0
uint8 BOX = 1
uint8 shape
float64 x                # m, map frame, centre at the time of the request
float64 y                # m
float64 yaw              # rad (boxes)
float64 radius           # m (circles)
float64 size_x           # m (boxes)
float64 size_y           # m
float64 vx               # m/s, constant velocity in the map frame
float64 vy               # m/s
