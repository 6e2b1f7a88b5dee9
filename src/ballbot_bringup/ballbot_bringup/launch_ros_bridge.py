"""launch_ros form of the descriptions in ballbot_bringup.graph (apt-installed ROS 2).

Imported only by the files in launch/ under ``ros2 launch``; the launch and
launch_ros packages are not on PyPI, so ``./ballbot launch`` uses its own launcher.
"""

from __future__ import annotations

import os

from . import graph


def generate_for(name: str):
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def nodes(context):
        pairs = {key: LaunchConfiguration(key).perform(context) for key in graph.OPTIONS}
        specs, options = graph.describe(name, pairs)
        actions = []
        for spec in specs:
            package, rel = spec.params_file
            params_file = os.path.join(get_package_share_directory(package), rel)
            parameters = ([params_file] if os.path.exists(params_file) else []) + [spec.params]
            actions.append(Node(package=spec.package, executable=spec.executable,
                                name=spec.name, parameters=parameters,
                                remappings=list(spec.remaps.items()), output="screen"))
        if options["record"]:
            actions.append(ExecuteProcess(
                cmd=["python3", "-m", "ballbot_bringup.bag", "record", "-o", options["record"]],
                output="screen"))
        return actions

    arguments = [DeclareLaunchArgument(key, default_value=opt.default, description=opt.help)
                 for key, opt in graph.OPTIONS.items()]
    return LaunchDescription([*arguments, OpaqueFunction(function=nodes)])
