"""ros2 launch ballbot_bringup sim_arms.launch.py [map:=lab rate:=200 ...]

The full simulated graph with the two 2-DOF arms (ballbot_3d_arms model), built from
ballbot_bringup.graph."""

from ballbot_bringup.launch_ros_bridge import generate_for

def generate_launch_description():
    return generate_for("sim_arms")
