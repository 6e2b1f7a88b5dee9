"""launch_ros form of the descriptions in ballbot_bringup.graph (``ros2 launch``).

Imported only by the files in launch/ under ``ros2 launch``; the launch and launch_ros
packages are not on PyPI, so ``./ballbot launch`` uses its own launcher
(``ballbot_bringup.launcher``). Both start the same processes with the same parameters:
each node's package defaults file, then its overrides from the launch arguments. For a
process hosting several nodes, the overrides go in one more params file keyed by node
name, after the defaults files (launch_ros passes ``ros_arguments`` before the
``--params-file`` arguments, where the defaults would win).
"""

from __future__ import annotations

import os
import tempfile

import yaml

from . import graph


def overrides_file(specs: list[graph.NodeSpec], folder: str) -> str:
    """A params file ``{node: {ros__parameters: overrides}}`` for ``specs``."""
    tree = {s.name: {"ros__parameters": dict(s.params)} for s in specs if s.params}
    fd, path = tempfile.mkstemp(prefix="ballbot_overrides_", suffix=".yaml", dir=folder)
    with os.fdopen(fd, "w") as stream:
        yaml.safe_dump(tree, stream)
    return path


def generate_for(name: str):
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def defaults(spec):
        package, rel = spec.params_file
        path = os.path.join(get_package_share_directory(package), rel)
        return [path] if os.path.exists(path) else []

    def nodes(context):
        pairs = {key: LaunchConfiguration(key).perform(context) for key in graph.OPTIONS}
        specs, options = graph.describe(name, pairs)
        folder = tempfile.mkdtemp(prefix="ballbot_launch_")
        actions = []
        for _process, hosted in graph.processes(specs):
            spec = hosted[0]
            if spec.host:
                files = [f for s in hosted for f in defaults(s)]
                package, executable, names = graph.host_command(hosted)
                remaps = [arg for s in hosted for arg in graph.override_args(
                    graph.NodeSpec(s.package, s.executable, {}, s.remaps), scoped=True)]
                actions.append(Node(package=package, executable=executable, arguments=names,
                                    parameters=files + [overrides_file(hosted, folder)],
                                    ros_arguments=remaps, output="screen"))
                continue
            actions.append(Node(package=spec.package, executable=spec.executable,
                                name=spec.name, parameters=defaults(spec) + [spec.params],
                                remappings=list(spec.remaps.items()), output="screen"))
        if options["record"]:
            actions.append(ExecuteProcess(
                cmd=["python3", "-m", "ballbot_bringup.bag", "record", "-o", options["record"]],
                name="recorder", output="screen"))
        return actions

    arguments = [DeclareLaunchArgument(key, default_value=opt.default, description=opt.help)
                 for key, opt in graph.OPTIONS.items()]
    return LaunchDescription([*arguments, OpaqueFunction(function=nodes)])
