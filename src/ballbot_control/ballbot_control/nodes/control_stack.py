"""control_stack: the five balancing nodes in one process (one executor), an option for
slow machines: the same nodes, names, topics and parameters as the separate
executables (per-node overrides: ``-p leg_controller:adjust_enabled:=false``), but no
inter-process scheduling between them. Not a CONTRACT executable; the separate
executables remain the reference graph.
"""
from __future__ import annotations

import rclpy

from .balance_controller import BalanceControllerNode
from .common import make_executor, print_publication_counts
from .leg_controller import LegControllerNode
from .outer_loop import OuterLoopNode
from .state_estimator import StateEstimatorNode
from .yaw_controller import YawControllerNode

NODES = (StateEstimatorNode, BalanceControllerNode, OuterLoopNode, YawControllerNode,
         LegControllerNode)


def main(args=None):
    rclpy.init(args=args)
    nodes = []
    try:
        nodes = [cls() for cls in NODES]
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)
        executor.spin()
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        for n in nodes:
            print_publication_counts(n)
            n.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
