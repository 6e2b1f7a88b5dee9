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

        def defaults(spec):
            package, rel = spec.params_file
            path = os.path.join(get_package_share_directory(package), rel)
            return [path] if os.path.exists(path) else []

        for _process, hosted in graph.processes(specs):
            spec = hosted[0]
            if spec.host:
                # several nodes in one process: every node's defaults file (each keyed
                # by its node name) and its overrides addressed to it by name
                files = [f for s in hosted for f in defaults(s)]
                overrides = [arg for s in hosted for arg in graph.override_args(s, scoped=True)]
                package, executable, names = graph.host_command(hosted)
                actions.append(Node(package=package, executable=executable,
                                    arguments=names, parameters=files,
                                    ros_arguments=overrides, output="screen"))
                continue
            actions.append(Node(package=spec.package, executable=spec.executable,
                                name=spec.name, parameters=defaults(spec) + [spec.params],
                                remappings=list(spec.remaps.items()), output="screen"))
        if options["record"]:
            actions.append(ExecuteProcess(
                cmd=["python3", "-m", "ballbot_bringup.bag", "record", "-o", options["record"]],
                output="screen"))
        return actions

    arguments = [DeclareLaunchArgument(key, default_value=opt.default, description=opt.help)
                 for key, opt in graph.OPTIONS.items()]
    return LaunchDescription([*arguments, OpaqueFunction(function=nodes)])
