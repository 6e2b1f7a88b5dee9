"""Pictures of a policy library and its tree over the map (PNG, matplotlib Agg). ROS-free.

``plot_policy_tree(path, library, tree)`` draws, in the map frame (m):

* the collision grid (obstacles black);
* the (x, y) projections of the valid instances' start sets S (each distinct set once,
  light blue), i.e. where a policy can be started;
* the control vector field of the tree at rest: at every lattice point where a robot at
  rest can start a policy that reaches the goal, the first policy of its optimal plan,
  drawn as its path with an arrow head, coloured by the cost to the goal;
* the whole plan from each of ``starts`` (thick lines) and the goal.

``plot_map_policy_tree(palette, grid, path, goal)`` builds the library, graph and tree
for a palette and a map first (what ``./ballbot palette plot --map NAME`` calls).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .instantiation import PolicyLibrary
from .policy_graph import PolicyTree

__all__ = ["plot_policy_tree", "plot_map_policy_tree"]


def _ellipses(library: PolicyLibrary, nodes: np.ndarray):
    """(centres, widths, heights, angles deg) of the (x, y) projections of the nodes'
    distinct start sets."""
    tm = library.templates
    key = np.concatenate([library.origin[nodes], tm.start_center[library.template[nodes]],
                          tm.start_shape[library.template[nodes]].reshape(nodes.size, -1)], 1)
    _, first = np.unique(np.round(key, 9), axis=0, return_index=True)
    nodes = nodes[np.sort(first)]
    S = np.linalg.inv(tm.start_shape[library.template[nodes]])[:, :2, :2]
    lam, vec = np.linalg.eigh(S)
    centres = library.start_state(nodes)[:, :2]
    angles = np.degrees(np.arctan2(vec[:, 1, 1], vec[:, 0, 1]))
    return centres, 2 * np.sqrt(lam[:, 1]), 2 * np.sqrt(lam[:, 0]), angles


def _rest_field(library: PolicyLibrary, tree: PolicyTree) -> list[int]:
    """Per lattice point, the reachable node with the least cost whose start set holds
    the robot at rest there."""
    first = []
    points = np.unique(np.round(library.origin, 9), axis=0)
    for xy in points:
        nodes = library.nodes_containing([xy[0], xy[1], 0.0, 0.0], "start", valid=tree.valid)
        if nodes.size == 0:
            continue
        cost = tree.cost_to_goal[nodes]
        if np.isfinite(cost).any() and nodes[np.argmin(cost)] != tree.goal:
            first.append(int(nodes[np.argmin(cost)]))
    return first


def plot_policy_tree(path, library: PolicyLibrary, tree: PolicyTree | None = None, *,
                     starts=(), title: str | None = None, dpi: int = 130) -> Path:
    """Draw the library (and the tree's vector field) over the map; write a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection, LineCollection

    grid = library.grid
    x0, x1, y0, y1 = grid.extent
    size = max(x1 - x0, y1 - y0)
    fig, ax = plt.subplots(figsize=(8.5, 8.0 * (y1 - y0) / max(x1 - x0, 1e-9) + 0.5))
    ax.imshow(grid.occupied, origin="lower", extent=(x0, x1, y0, y1), cmap="gray_r",
              vmin=0, vmax=1.4, interpolation="nearest")
    valid = np.arange(library.size) if tree is None else np.flatnonzero(tree.valid)
    c, w, h, a = _ellipses(library, valid)
    ax.add_collection(EllipseCollection(w, h, a, units="xy", offsets=c, offset_transform=ax.transData,
                                        facecolors=(0.35, 0.6, 0.95, 0.10),
                                        edgecolors=(0.2, 0.45, 0.85, 0.35), linewidths=0.4))
    lines = [f"{library.size} instances, {len(c)} distinct start sets"]
    if tree is not None:
        first = _rest_field(library, tree)
        if first:
            paths = [library.placement(n).position() for n in first]
            cost = tree.cost_to_goal[first]
            norm = matplotlib.colors.Normalize(vmin=0.0, vmax=float(cost.max()))
            cmap = matplotlib.colormaps["viridis"]
            ax.add_collection(LineCollection(paths, colors=cmap(norm(cost)), linewidths=1.2))
            head = 0.012 * size
            for p, k in zip(paths, cost):
                d = p[-1] - p[max(len(p) - 4, 0)]
                if np.hypot(*d) > 1e-9:
                    ax.annotate("", xy=p[-1], xytext=p[-1] - d / np.hypot(*d) * 2 * head,
                                arrowprops=dict(arrowstyle="-|>", color=cmap(norm(k)), lw=1.0,
                                                mutation_scale=8))
            fig.colorbar(matplotlib.cm.ScalarMappable(norm, cmap), ax=ax, shrink=0.8,
                         label=f"cost to goal ({'s' if tree.cost == 'time' else 'm'})")
        for xy in starts:
            nodes = library.nodes_containing([xy[0], xy[1], 0.0, 0.0], "start", valid=tree.valid)
            reach = nodes[np.isfinite(tree.cost_to_goal[nodes])] if nodes.size else nodes
            if reach.size == 0:
                continue
            plan = tree.path(int(reach[np.argmin(tree.cost_to_goal[reach])]))
            xy_plan = np.concatenate([library.placement(n).position() for n in plan])
            ax.plot(xy_plan[:, 0], xy_plan[:, 1], color="tab:red", lw=2.2)
            ax.plot(*xy, "o", color="tab:red", ms=6)
        goal = library.goal_state(tree.goal)
        ax.plot(goal[0], goal[1], "*", color="gold", mec="k", ms=16, zorder=5)
        lines.append(f"goal ({goal[0]:.2f}, {goal[1]:.2f}) m, "
                     f"{int(np.isfinite(tree.cost_to_goal).sum())} nodes reach it")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, map)")
    ax.set_ylabel("y (m, map)")
    ax.set_title((title + "\n" if title else "") + "; ".join(lines), fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_map_policy_tree(palette, grid, path, goal=(2.0, 2.0), starts=None,
                         title: str | None = None, **library_overrides) -> Path:
    """Build library, graph and tree for ``palette`` on ``grid`` (any map form the
    planner accepts) with ``goal`` (x, y) at rest, then ``plot_policy_tree``. ``starts``
    default: four points near the map's corners that some start set covers."""
    from .policy_planner import PolicyPlanner
    planner = PolicyPlanner.from_config(palette, grid, **library_overrides)
    tree = planner.set_goal(goal)
    if starts is None:
        lib = planner.library
        x0, x1, y0, y1 = lib.grid.extent
        rest = np.flatnonzero(np.isfinite(tree.cost_to_goal) & (lib.kind() == "rest"))
        starts = []
        for corner in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
            if rest.size:
                starts.append(tuple(lib.origin[rest[np.argmin(np.linalg.norm(lib.origin[rest] - corner, axis=1))]]))
    return plot_policy_tree(path, planner.library, tree, starts=starts, title=title)

