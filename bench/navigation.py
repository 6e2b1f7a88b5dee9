"""Policy library, gracefully-prepares graph, policy trees and replanning (thesis 5.3, 5.4).

Maps: ``lab`` (the simulator's lab map: 3.5 m x 3.5 m with two obstacles, the thesis's
setup), ``office20`` and ``office50`` (procedural office floors of 20 m x 20 m and
50 m x 50 m, ``procedural_maps.office_map`` seed 0). Lattice d = 0.5 m, 0.1 m collision
and laser cells, the footprint radius of the robot description, every policy of the
palette. Per map:

* ``instances``: valid instantiated policies (the thesis: 4521 for its 39 policies);
* ``library_graph_s``: palette + map -> library (rasterized templates, validity, cell
  index) -> graph (CSR), median of ``runs`` (configuration files read beforehand);
  target 0.25 s on the lab (thesis 2.5 s);
* ``tree_s``: one policy tree (Dijkstra from the goal over the whole graph), median;
  target 5 ms on the lab (thesis 0.05 s);
* ``update_s``: one replanning update after a new obstacle: a 0.3 m box dropped on the
  current route from a random start, its cells -> invalid nodes by the cell index ->
  affected set U (Alg. 5.3) -> repaired tree (Alg. 5.4); median over ``trials``; target
  2 ms on the lab (thesis 0.01-0.05 s). The box is removed (untimed) before the next;
* ``scratch_tree_s``: a tree from scratch for the same obstacles in the same run, and
  ``update_speedup`` = scratch / update (medians);
* ``scan_s``: integrating one 501-beam, 180-degree scan into the laser grid;
* ``repair_thesis_s`` (Alg. 5.3 + 5.4 as written) and ``repair_tight_s`` (only the nodes
  whose cost rises), for the same obstacles; ``affected_nodes`` (|U|) and
  ``affected_nodes_tight``, medians.

``growth.<figure>.exponent`` is the slope of log(figure) against log(free area) from
office20 to office50 (lab to office20 with --quick): 1 means linear in the area.
``lab_area.instances`` counts the instances the thesis's way: start points in a
3.5 m x 3.5 m area with the lab's two obstacles, on a larger free floor. ``lab.coverage_*`` are the coverage at
spacing d, d/2 and d/4 (uniform states, speeds up to 0.25 m/s).

Palette: the stand-in ``synthetic_palette`` (39 policies, unverified domains) until the
verified palette file is available; the palette used is named in each record's note.
Timings are wall time on the machine named in the results file.
"""
from __future__ import annotations

import gc
import math
import statistics
import time

import numpy as np

from ballbot_hw_sim.maps import load_map
from ballbot_planner.instantiation import CoverageConfig, coverage, instantiate
from ballbot_planner.occupancy import as_grid_map
from ballbot_planner.policy_graph import GoalError, Replanner, build_tree
from ballbot_planner.policy_planner import PolicyPlanner
from ballbot_planner.procedural_maps import fill_box, office_map
from ballbot_planner.synthetic_palette import synthetic_palette

TARGETS = {"library_graph_s": 0.25, "tree_s": 0.005, "update_s": 0.002}
THESIS = {"instances": 4521, "library_graph_s": 2.5, "tree_s": 0.05, "update_s": "0.01-0.05"}
BOX = 0.3        # m, side of the new obstacle of an update


def load_palette():
    """(palette, description): the shipped verified palette when the package has one,
    else the synthetic stand-in."""
    try:
        from ballbot_planner.palette import default_palette_path, load_default_palette
    except ImportError:
        return synthetic_palette(), "synthetic stand-in palette (39 policies; no palette module)"
    path = default_palette_path()
    if not path.is_file():
        return synthetic_palette(), "synthetic stand-in palette (39 policies; no palette file)"
    palette = load_default_palette()
    return palette, f"verified palette {path.name} ({len(palette.policies)} policies)"


def maps(quick: bool):
    out = [("lab", as_grid_map(load_map("lab")), (2.0, 2.0))]
    out.append(("office20", office_map(20.0, 20.0, seed=0), (10.0, 10.0)))
    if not quick:
        out.append(("office50", office_map(50.0, 50.0, seed=0), (25.0, 25.0)))
    return out


def _median_time(fn, runs: int):
    times, value = [], None
    for _ in range(runs):
        gc.collect()
        t0 = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), value


def _goal(planner: PolicyPlanner, wanted):
    """The rest lattice node nearest to ``wanted`` that accepts a goal there."""
    lib = planner.library
    rest = np.flatnonzero(lib.kind() == "rest")
    for n in rest[np.argsort(np.linalg.norm(lib.origin[rest] - wanted, axis=1))]:
        try:
            planner.set_goal(lib.origin[n])
            return tuple(lib.origin[n])
        except GoalError:
            continue
    raise RuntimeError("no goal can be set on this map")


def _box_cells(grid, center):
    occ = np.zeros(grid.shape, bool)
    h = BOX / 2
    fill_box(occ, grid.resolution, grid.origin, center[0] - h, center[1] - h, center[0] + h, center[1] + h)
    return occ & ~grid.occupied


def _update_trials(planner: PolicyPlanner, trials: int, rng):
    """Per trial of a box dropped on the route: (update s, scratch s, repair s of the
    configured method, repair s of the other, re-solved nodes of each)."""
    lib, tree = planner.library, planner.tree
    other = Replanner(planner.graph, planner.replanners[0].base,
                      method=next(m for m in Replanner.METHODS if m != planner.repair))
    starts = np.flatnonzero(np.isfinite(tree.cost_to_goal) & (lib.kind() == "rest"))
    starts = starts[starts != tree.goal]
    out = []
    while len(out) < trials:
        path = tree.path(int(rng.choice(starts)))
        if len(path) < 3:
            continue
        node = path[int(rng.integers(1, len(path) - 1))]
        pos = lib.placement(node).position()
        occ = _box_cells(lib.grid, pos[len(pos) // 2])
        gc.collect()
        t0 = time.perf_counter()
        report = planner.set_dynamic_obstacles(occ)
        update = time.perf_counter() - t0
        if not planner.valid[tree.goal]:        # the box covers the goal itself: another one
            planner.set_dynamic_obstacles(np.zeros(lib.grid.shape, bool))
            continue
        t0 = time.perf_counter()
        build_tree(planner.graph, tree.goal, planner.valid, planner.cost)
        scratch = time.perf_counter() - t0
        t0 = time.perf_counter()
        U = other.update(planner.valid).affected
        repair_other = time.perf_counter() - t0
        out.append((update, scratch, report.repairs[0].seconds, repair_other,
                    report.repairs[0].affected.size, U.size))
        planner.set_dynamic_obstacles(np.zeros(lib.grid.shape, bool))
        other.update(planner.valid)
    return out


def _scan_time(planner: PolicyPlanner, goal, runs: int):
    angles = np.linspace(-math.pi / 2, math.pi / 2, 501)
    ranges = np.full(angles.size, 4.0)
    pose = (goal[0], goal[1], 0.0)
    t, _ = _median_time(lambda: planner.laser.integrate(ranges, angles[0], angles[1] - angles[0],
                                                        0.02, 5.6, pose), runs)
    planner.set_dynamic_obstacles(np.zeros(planner.library.grid.shape, bool))
    return t


def bench_map(name, grid, wanted, palette, palette_note, quick):
    runs = 3 if quick or name == "office50" else 7
    trials = 10 if quick else 30
    rng = np.random.default_rng(0)
    settings = PolicyPlanner.configuration()
    cfg = settings["library_config"]
    build_s, planner = _median_time(lambda: PolicyPlanner(palette, grid, **settings), runs)
    lib, graph = planner.library, planner.graph
    goal = _goal(planner, np.asarray(wanted))
    tree_s, tree = _median_time(lambda: build_tree(graph, planner.tree.goal, cost=planner.cost),
                                runs if name == "office50" else 50)
    trials_out = _update_trials(planner, trials, rng)
    update, scratch, repair_own, repair_other, affected_own, affected_other = (
        statistics.median(t[k] for t in trials_out) for k in range(6))
    other = next(m for m in ("thesis", "tight") if m != planner.repair)
    repair = {planner.repair: (repair_own, affected_own), other: (repair_other, affected_other)}
    scan = _scan_time(planner, goal, 20)
    free_area = float((~lib.grid.occupied).sum()) * lib.grid.resolution ** 2
    reached = int(np.isfinite(tree.cost_to_goal).sum())
    note = f"{palette_note}; goal {goal}"
    rec = lambda metric, value, unit, better="lower", target=None, extra="": {
        "metric": f"{name}.{metric}", "value": value, "unit": unit, "target": target,
        "better": better, "note": (note + ("; " + extra if extra else ""))}
    lab = name == "lab"
    records = [
        rec("instances", lib.size, "count", "higher", None,
            f"{lib.candidates} candidates; thesis: {THESIS['instances']} for 39 policies"),
        rec("edges", graph.edges, "count", "higher"),
        rec("free_area_m2", free_area, "m^2", "higher"),
        rec("library_graph_s", build_s, "s", "lower", TARGETS["library_graph_s"] if lab else None,
            f"templates {lib.timings['templates']:.4f} s, validity {lib.timings['validity']:.4f} s, "
            f"index {lib.timings['index']:.4f} s, graph {graph.seconds:.4f} s (last run); thesis 2.5 s"),
        rec("tree_s", tree_s, "s", "lower", TARGETS["tree_s"] if lab else None,
            f"{reached} of {lib.size} nodes reach the goal; thesis 0.05 s"),
        rec("update_s", update, "s", "lower", TARGETS["update_s"] if lab else None,
            f"median of {trials} boxes of {BOX} m on the route: cell look-up, node validity, "
            f"{planner.repair} repair; thesis 0.01-0.05 s"),
        rec("scratch_tree_s", scratch, "s", "lower"),
        rec("update_speedup", scratch / update, "x", "higher", None,
            "from-scratch tree / repair, medians of the same trials"),
        rec("repair_thesis_s", repair["thesis"][0], "s", "lower", None,
            "Alg. 5.3 + 5.4 as written (U = base subtrees of the invalid nodes), same trials"),
        rec("repair_tight_s", repair["tight"][0], "s", "lower", None,
            "only the nodes whose cost rises re-solved, same trials"),
        rec("affected_nodes", repair["thesis"][1], "count", "lower", None, "|U| of Alg. 5.3"),
        rec("affected_nodes_tight", repair["tight"][1], "count", "lower", None,
            "nodes whose cost rises"),
        rec("scan_s", scan, "s", "lower", None, "501 beams, 4 m returns, 0.1 m cells"),
    ]
    if lab:
        cov = CoverageConfig.from_config()
        for halvings in range(3):
            spaced = instantiate(palette, grid, cfg, spacing=cfg.spacing / 2 ** halvings)
            records.append(rec(f"coverage_spacing_{spaced.spacing:g}", coverage(spaced, cov), "fraction",
                               "higher", None, f"{cov.samples} states, |v| <= {cov.speed_bound} m/s, "
                               f"{spaced.size} instances"))
    return records


def growth(records):
    """Exponent of each figure against the free area between the two office floors
    (one generator, so the same structure at two sizes)."""
    by = {r["metric"]: r["value"] for r in records}
    small, large = ("office20", "office50") if "office50.free_area_m2" in by else ("lab", "office20")
    ratio = by[f"{large}.free_area_m2"] / by[f"{small}.free_area_m2"]
    out = []
    for figure in ("instances", "edges", "library_graph_s", "tree_s", "update_s", "scratch_tree_s",
                   "affected_nodes"):
        a, b = by[f"{small}.{figure}"], by[f"{large}.{figure}"]
        out.append({"metric": f"growth.{figure}.exponent", "value": math.log(b / a) / math.log(ratio),
                    "unit": "1", "target": None, "better": "lower",
                    "note": f"log({large}/{small}) / log(free area ratio {ratio:.2f}); 1 = linear in area"})
    return out


def thesis_area_count(palette, note):
    """The thesis's count setup: start points in a 3.5 m x 3.5 m area holding the lab's two
    obstacles, on a larger free floor that domains may reach into."""
    from ballbot_planner.procedural_maps import random_box_map
    floor = random_box_map(7.5, 7.5, 0, 0, resolution=0.05)
    for x0, y0 in ((1.0 + 2.0, 2.0 + 2.0), (2.0 + 2.0, 1.0 + 2.0)):
        fill_box(floor.occupied, floor.resolution, floor.origin, x0, y0, x0 + 0.5, y0 + 0.5)
    lib = instantiate(palette, floor, PolicyPlanner.configuration()["library_config"],
                      region=(2.0, 5.5, 2.0, 5.5))
    return [{"metric": "lab_area.instances", "value": lib.size, "unit": "count", "target": None,
             "better": "higher", "note": f"{note}; start points in the 3.5 m x 3.5 m area with the "
             f"lab's obstacles, floor around it free; {lib.candidates} candidates; thesis 4521 "
             "for 39 policies"}]


def run(quick: bool = False) -> list[dict]:
    palette, note = load_palette()
    records = []
    for name, grid, wanted in maps(quick):
        records += bench_map(name, grid, wanted, palette, note, quick)
    return records + thesis_area_count(palette, note) + growth(records)
