"""control_stack: the five balancing nodes in one process (one executor), an option for
slow machines: the same nodes, names, topics and parameters as the separate
executables (per-node overrides: ``-p leg_controller:adjust_enabled:=false``), but no
inter-process scheduling between them. Not a CONTRACT executable; the separate
executables remain the reference graph.
"""
from __future__ import annotations

from .balance_controller import BalanceControllerNode
from .common import run
from .leg_controller import LegControllerNode
from .outer_loop import OuterLoopNode
from .state_estimator import StateEstimatorNode
from .yaw_controller import YawControllerNode

NODES = (StateEstimatorNode, BalanceControllerNode, OuterLoopNode, YawControllerNode,
         LegControllerNode)


def main(args=None):
    run(NODES, args)


if __name__ == "__main__":
    main()
