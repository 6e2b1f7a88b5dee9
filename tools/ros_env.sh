# Source this file to get the project's ROS 2 environment in an interactive shell:
#   source tools/ros_env.sh
# (./ballbot needs nothing sourced; this is for developers' shells.)
eval "$(python3.11 "$(dirname "${BASH_SOURCE[0]}")/workspace.py" --print-env)"
