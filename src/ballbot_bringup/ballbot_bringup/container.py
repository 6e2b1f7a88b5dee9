"""``container NODE [NODE ...] [--ros-args ...]``: several ballbot nodes in one process.

The one host of composed nodes. They share one executor and hand each other their
messages in-process (``ballbot_common.node``), like nodes loaded into an rclcpp
component container with intra-process communication; each keeps its name, topics and
parameters (address a parameter to one node by name: ``-p hw_sim:control_rate:=500``,
or give a params file keyed by node name). The default launch layout
(``compose:=all``) runs hw_sim and the controllers this way: the ros2_control layout,
hardware interface and controllers in one real-time process.
"""
from __future__ import annotations

import importlib
import sys

from ballbot_common.node_main import run
from ballbot_common.node_params import ParameterError

#: node (= executable) name -> (module, class) of the nodes a container can host
COMPONENTS: dict[str, tuple[str, str]] = {
    "hw_sim": ("ballbot_hw_sim.nodes.hw_sim", "HwSimNode"),
    "map_server": ("ballbot_hw_sim.nodes.map_server", "MapServerNode"),
    "state_estimator": ("ballbot_control.nodes.state_estimator", "StateEstimatorNode"),
    "balance_controller": ("ballbot_control.nodes.balance_controller", "BalanceControllerNode"),
    "outer_loop": ("ballbot_control.nodes.outer_loop", "OuterLoopNode"),
    "yaw_controller": ("ballbot_control.nodes.yaw_controller", "YawControllerNode"),
    "leg_controller": ("ballbot_control.nodes.leg_controller", "LegControllerNode"),
    "arm_controller": ("ballbot_control.nodes.arm_controller", "ArmControllerNode"),
}


def node_names(argv: list[str]) -> list[str]:
    """The node names before ``--ros-args``; an unknown or repeated one is an error."""
    names = argv[:argv.index("--ros-args")] if "--ros-args" in argv else list(argv)
    unknown = [n for n in names if n not in COMPONENTS]
    if unknown or not names:
        raise ValueError(f"container: unknown node(s) {unknown}; it hosts {sorted(COMPONENTS)}"
                         if unknown else "container: name at least one node to host")
    if len(set(names)) != len(names):
        raise ValueError(f"container: a node named twice in {names}")
    return names


def factories(names: list[str]) -> list:
    return [getattr(importlib.import_module(COMPONENTS[n][0]), COMPONENTS[n][1]) for n in names]


def main(args=None) -> None:
    argv = sys.argv[1:] if args is None else list(args)
    try:
        names = node_names(argv)
    except ValueError as exc:
        print(exc, file=sys.stderr)
        sys.exit(2)
    from ballbot_hw_sim.maps import MapError
    run(factories(names), args=[sys.argv[0], *argv],
        user_errors=(ParameterError, MapError, ValueError))


if __name__ == "__main__":
    main()
