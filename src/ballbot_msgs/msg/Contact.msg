# One contact between the robot and an obstacle, as the simulator applies it: a
# spring-damper normal force on the penetration plus Coulomb friction (hw_sim/contacts).
string part                      # "ball" or "body"
string obstacle                  # "map" (a wall of the map) or the id of a dynamic obstacle
geometry_msgs/Point point        # m, map frame: the contact point on the robot's surface
geometry_msgs/Vector3 normal     # unit vector, map frame, from the obstacle towards the robot
float64 penetration              # m
geometry_msgs/Vector3 force      # N, map frame: the force on the robot (normal + friction)
