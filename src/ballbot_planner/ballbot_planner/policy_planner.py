"""The online planning API for the navigator: one palette on one map (thesis 5.3). ROS-free.

``PolicyPlanner`` owns the library (``instantiation``), the gracefully-prepares graph
and the trees (``policy_graph``) and the laser occupancy grid (``occupancy``), and keeps
them consistent:

>>> planner = PolicyPlanner.from_config(palette, grid)          # library + graph
>>> tree = planner.set_goal((2.0, 2.0))                          # goal node + tree
>>> node = planner.best_start(state)                             # S holds the state
>>> nxt = planner.next_to_goal(node)                             # after node's t_f
>>> report = planner.integrate_scan(ranges, a0, da, rmin, rmax, laser_pose)
>>> report.tree is planner.tree                                  # repaired in place

A node's validity is "no dynamic obstacle cell among the cells it needs free"; the
planner counts those cells per node, so an obstacle that appears and disappears again
restores exactly the nodes it removed. Every tree is repaired from the base tree (static
map) by Alg. 5.3/5.4, so it always equals a tree built from scratch for the current
obstacles. ``GoalError.reason`` tells a caller why a goal was refused.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .instantiation import (CoverageConfig, LibraryConfig, PolicyLibrary, instantiate,
                            instantiate_to_coverage, planner_config)
from .occupancy import CellChange, LaserHysteresis, ScanOccupancy
from .policy_graph import (GoalError, PolicyGraph, PolicyTree, RepairResult, Replanner,
                           SurveillancePlan, build_graph, build_tree, check_goal_state,
                           goal_node)

__all__ = ["PolicyPlanner", "ScanReport", "GoalError"]


@dataclass
class ScanReport:
    """What one map update changed: cells, nodes, and the repaired tree(s)."""
    change: CellChange
    newly_invalid: np.ndarray
    newly_valid: np.ndarray
    repairs: list[RepairResult]
    scan_seconds: float              # ray tracing and the hysteresis update
    update_seconds: float            # cells -> nodes -> repaired trees

    @property
    def tree(self) -> PolicyTree | None:
        return self.repairs[0].tree if self.repairs else None


class PolicyPlanner:
    """Library, graph, trees and laser grid for one palette on one map (module doc)."""

    def __init__(self, palette, grid, library_config: LibraryConfig, hysteresis: LaserHysteresis,
                 cost: str = "time", spacing: float | None = None, repair: str = "thesis",
                 static_margin: float = 0.0, library: PolicyLibrary | None = None):
        t0 = time.perf_counter()
        self.library: PolicyLibrary = library if library is not None else \
            instantiate(palette, grid, library_config, spacing)
        self.coverage_history: list[dict] = []
        self.graph: PolicyGraph = build_graph(self.library)
        self.build_seconds = time.perf_counter() - t0
        self.laser = ScanOccupancy(self.library.grid, hysteresis, static_margin)
        self.cost = cost
        if repair not in Replanner.METHODS:
            raise ValueError(f"repair must be one of {Replanner.METHODS}, got {repair!r}")
        self.repair = repair
        self.blocked = np.zeros(self.library.size, np.int32)
        self.replanners: list[Replanner] = []
        self.surveillance: SurveillancePlan | None = None
        self.trees_built = 0                 # base trees built for goals so far

    @staticmethod
    def configuration(**library_overrides) -> dict:
        """Constructor keywords from navigator.yaml and the robot: ``library_config``,
        ``hysteresis``, ``static_margin``, ``cost`` and ``repair``."""
        p = planner_config()
        rule = LaserHysteresis(**{k: int(p[f"laser_grid.{k}"]) for k in (
            "hit_weight", "miss_weight", "occupied_level", "free_level", "max_level")})
        return {"library_config": LibraryConfig.from_config(p, **library_overrides),
                "hysteresis": rule, "static_margin": float(p["laser_grid.static_margin"]),
                "cost": str(p["tree.cost"]), "repair": str(p["tree.repair"])}

    @classmethod
    def from_config(cls, palette, grid, **library_overrides) -> "PolicyPlanner":
        """With the defaults of navigator.yaml (and the robot's footprint radius)."""
        return cls(palette, grid, **cls.configuration(**library_overrides))

    @classmethod
    def to_coverage(cls, palette, grid, coverage_config: CoverageConfig | None = None,
                    **library_overrides) -> "PolicyPlanner":
        """As ``from_config``, at the spacing the coverage rule of 5.3.1 picks
        (``instantiate_to_coverage``: d halved until the coverage reaches
        ``coverage.target`` or ``coverage.max_halvings`` are used); the spacings tried
        are in ``coverage_history``."""
        kw = cls.configuration(**library_overrides)
        t0 = time.perf_counter()
        library, history = instantiate_to_coverage(palette, grid, kw["library_config"], coverage_config)
        planner = cls(palette, grid, library=library, **kw)
        planner.coverage_history = history
        planner.build_seconds = time.perf_counter() - t0      # the libraries tried and the graph
        return planner

    # -- validity ----------------------------------------------------------------------
    @property
    def valid(self) -> np.ndarray:
        """(N,) bool: no dynamic obstacle among the node's cells."""
        return self.blocked == 0

    def apply_cells(self, change: CellChange, scan_seconds: float = 0.0) -> ScanReport:
        """Update node validity and repair the trees for cells that changed state."""
        t0 = time.perf_counter()
        before = self.valid
        n = self.library.size
        if change.occupied.size:
            self.blocked += np.bincount(self.library.nodes_covering(change.occupied, unique=False),
                                        minlength=n).astype(np.int32)
        if change.freed.size:
            self.blocked -= np.bincount(self.library.nodes_covering(change.freed, unique=False),
                                        minlength=n).astype(np.int32)
        after = self.valid
        repairs = [r.update(after) for r in self.replanners] if change else []
        return ScanReport(change, np.flatnonzero(before & ~after), np.flatnonzero(~before & after),
                          repairs, scan_seconds, time.perf_counter() - t0)

    def integrate_scan(self, ranges, angle_min: float, angle_increment: float,
                       range_min: float, range_max: float, sensor_pose) -> ScanReport:
        """One laser scan from ``sensor_pose`` (x, y, yaw) in the map frame (m, rad)."""
        t0 = time.perf_counter()
        change = self.laser.integrate(ranges, angle_min, angle_increment, range_min, range_max,
                                      sensor_pose)
        return self.apply_cells(change, time.perf_counter() - t0)

    def set_dynamic_obstacles(self, occupied: np.ndarray) -> ScanReport:
        """Replace the dynamic obstacles by a (rows, cols) bool grid of ``library.grid``."""
        return self.apply_cells(self.laser.set_dynamic(occupied))

    # -- goals and trees ---------------------------------------------------------------
    def set_goal(self, goal) -> PolicyTree:
        """Point-to-point goal (x, y) at rest, or a moving trim state (x, y, vx, vy):
        its goal node (a valid trim node, nearest), the base tree on the static map and
        the tree for the current obstacles. GoalError says why a goal is refused."""
        return self.set_goal_node(goal_node(self.library, goal, valid=self.valid))

    def set_goal_node(self, node, root_cost=None) -> PolicyTree:
        """The trees for goal node(s) ``node`` (chosen by the caller, e.g. the navigator's
        nearest valid rest node in each copy of the lattice, entered at ``root_cost``):
        the base tree and the tree for the current obstacles."""
        nodes = np.atleast_1d(np.asarray(node, np.int64))
        if not self.valid[nodes].any():
            raise GoalError("goal_invalid", f"goal node {int(nodes[0])} is invalid (an obstacle covers it)")
        costs = np.zeros(nodes.size) if root_cost is None else np.asarray(root_cost, float)
        if self.surveillance is None and len(self.replanners) == 1:
            base = self.replanners[0].base          # the same goal again: the same trees
            if np.array_equal(base.roots, nodes) and np.array_equal(base.root_cost, costs):
                return self.replanners[0].tree
        base = build_tree(self.graph, nodes, cost=self.cost, root_cost=costs)
        self.trees_built += 1
        replanner = Replanner(self.graph, base, self.repair)
        replanner.update(self.valid)
        self.replanners = [replanner]
        self.surveillance = None
        return replanner.tree

    def set_surveillance(self, goals) -> SurveillancePlan:
        """Cyclic goals (K, 4) through constant-velocity trims; one repaired tree each."""
        plan = SurveillancePlan.build(self.graph, goals, valid=self.valid, cost=self.cost)
        self.trees_built += len(plan.goal_nodes)
        self.replanners = []
        for k, node in enumerate(plan.goal_nodes):
            replanner = Replanner(self.graph, build_tree(self.graph, node, cost=self.cost), self.repair)
            replanner.update(self.valid)
            self.replanners.append(replanner)
            plan.trees[k] = replanner.tree
        self.surveillance = plan
        return plan

    @property
    def tree(self) -> PolicyTree | None:
        """The current tree (of the first goal in surveillance)."""
        return self.replanners[0].tree if self.replanners else None

    def tree_for(self, leg: int) -> PolicyTree:
        return self.replanners[leg].tree

    def next_to_goal(self, node: int, leg: int = 0) -> int:
        """The node to switch to when ``node`` ends (-1 at the goal or with no path)."""
        return int(self.replanners[leg].tree.next_to_goal[node])

    def covering_nodes(self, state) -> np.ndarray:
        """Valid nodes whose start set holds the position state (x, y, x', y')."""
        return self.library.nodes_containing(state, "start", valid=self.valid)

    def best_start(self, state, leg: int = 0) -> int | None:
        """The valid node whose start set holds ``state`` with the least cost to the goal
        (None if no start set holds it or none reaches the goal)."""
        nodes = self.covering_nodes(state)
        if nodes.size == 0 or not self.replanners:
            return None
        cost = self.replanners[leg].tree.cost_to_goal[nodes]
        if not np.isfinite(cost).any():
            return None
        return int(nodes[np.argmin(cost)])

    def start_node(self, state, leg: int = 0) -> int:
        """``best_start``, or GoalError: ``start_not_covered`` (no valid start set holds
        the state: the backup controller's case) or ``unreachable`` (no path to the goal)."""
        nodes = self.covering_nodes(state)
        if nodes.size == 0:
            raise GoalError("start_not_covered", f"no valid policy's start set holds the state "
                                                 f"{np.round(np.asarray(state, float), 3).tolist()}")
        node = self.best_start(state, leg)
        if node is None:
            raise GoalError("unreachable", f"none of the {nodes.size} policies that can start at "
                                           f"{np.round(np.asarray(state, float)[:2], 3).tolist()} "
                                           "reaches the goal")
        return node

    def check_goal(self, goal) -> np.ndarray:
        """The goal state if it could be planned to (finite, on the map, clear)."""
        return check_goal_state(self.library, goal)

