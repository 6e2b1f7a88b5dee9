"""ros2 launch ballbot_bringup sim.launch.py [map:=lab rate:=200 lockstep:=false ...]

The full simulated graph, built from ballbot_bringup.graph (the one source of truth
shared with ./ballbot launch sim)."""

from ballbot_bringup.launch_ros_bridge import generate_for

def generate_launch_description():
    return generate_for("sim")
