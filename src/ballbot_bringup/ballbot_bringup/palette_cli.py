"""``./ballbot palette build|info|plot``: the motion-policy palette (thesis 5.2).

* ``build [--samples N] [--seed S] [--scheduler ADDR] [--workers N] [--heldout N]
  [--only NAMES] [-o FILE]``: designs Sigma(d) from ballbot_planner's ``config/palette.yaml``,
  verifies every policy by closed-loop simulation (``closed_loop.simulate_policy``: the
  3D model with the control stack, noise on) on local processes or, with
  ``--scheduler``, on a dask.distributed cluster, runs the held-out check and writes
  the palette file (default ``out/palette/palette.npz``; the palette shipped with the
  package and loaded by the navigator is rebuilt with
  ``-o src/ballbot_planner/palettes/default.npz``). Deterministic for a seed.
* ``info [FILE]``: the policies, their domains, the verification counts, the held-out
  check and the gracefully-prepares relation (default: the shipped palette).
* ``plot [FILE] [-o DIR] [--map MAP --goal X Y]``: PNGs of the primitives and their
  D(t) / D'(t) projections in the plane (default ``out/palette/plots``); with ``--map``
  also the palette instantiated on that map (a name such as ``lab``, or a Nav2 map
  YAML): the start sets and the policy tree's vector field to the goal, m in the map
  frame.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from ballbot_planner.palette import (Palette, PaletteError, build_palette,
                                     default_palette_path, load_design, load_palette,
                                     save_palette)
from ballbot_planner.verification import VerificationSettings, open_executor

DEFAULT_OUT = Path("out/palette/palette.npz")
DEFAULT_PLOTS = Path("out/palette/plots")


def _simulator():
    try:
        from ballbot_bringup.closed_loop import simulate_policy
    except ImportError as exc:
        raise SystemExit(f"ballbot palette build: the closed-loop simulation is not "
                         f"available ({exc})") from exc
    return simulate_policy


def cmd_build(args) -> int:
    design = load_design()
    settings = VerificationSettings.from_config(
        design["verification"], samples=args.samples, seed=args.seed,
        heldout_samples=args.heldout, heldout_seed=args.heldout_seed)
    simulate = _simulator()
    only = set(args.only.split(",")) if args.only else None
    if only:
        unknown = only - {e.get("name") for e in design["primitives"]}
        if unknown:
            raise PaletteError(f"--only: no design entries named {sorted(unknown)}")
    started = time.perf_counter()
    where = args.scheduler or f"{args.workers or 'all'} local processes"
    print(f"palette build: seed {settings.seed}, {settings.samples} samples per policy "
          f"and attempt, held-out {settings.heldout_samples} (seed {settings.heldout_seed}), "
          f"on {where}", flush=True)
    with open_executor(args.workers, args.scheduler) as executor:
        palette = build_palette(simulate, executor, settings, design, only=only,
                                log=lambda m: print(f"  {m}", flush=True))
    seconds = time.perf_counter() - started
    palette.info["build"].update({"seconds": round(seconds, 1), "executor": where,
                                  "command": "./ballbot palette build " + " ".join(args.argv)})
    path = save_palette(palette, args.output)
    b = palette.info["build"]
    print(f"wrote {path}: {len(palette.policies)} policies, {len(palette.prepares)} "
          f"prepares pairs, {b['samples_total']} verification samples, held-out "
          f"{100 * palette.info['heldout']['fraction']:.2f} %, built in {seconds:.0f} s")
    return 0


# ------------------------------------------------------------------ info
def _fmt_v(v) -> str:
    speed = float(np.hypot(*v))
    if speed < 1e-9:
        return "rest"
    axis = {(1, 0): "+x", (0, 1): "+y", (-1, 0): "-x", (0, -1): "-y"}
    key = tuple(int(round(c / speed)) for c in v)
    return f"{speed:.2f}{axis.get(key, '?')}"


def describe(palette: Palette, path) -> str:
    info = palette.info
    b = info.get("build", {})
    h = info.get("heldout", {})
    lines = [f"palette {path}",
             f"  created {info.get('created', '?')}, model {info.get('model', '?')}, "
             f"d = {palette.grid_step} m, shape map {info.get('shape_map', '?')}",
             f"  verification: seed {b.get('seed')}, {b.get('samples_per_attempt')} samples "
             f"per policy and attempt, each passing with a margin of at least "
             f"{b.get('settings', {}).get('accept_margin', 0.0):.2f}, "
             f"{b.get('samples_total')} samples in all, built in "
             f"{b.get('seconds', '?')} s on {b.get('executor', '?')}",
             f"  held-out check: {h.get('reached')}/{h.get('samples')} fresh starts (seed "
             f"{h.get('seed')}) reached G without leaving D' "
             f"({100 * h.get('fraction', math.nan):.2f} %)",
             "", f"  {len(palette.policies)} policies (S, G: half-widths in x and x'; "
                 "margin: of the worst sample)",
             f"  {'#':>3} {'name':24} {'kind':8} {'t_f':>5} {'dx,dy':>10} {'trims':>14} "
             f"{'vmax':>5} {'lean':>5} {'S m':>6} {'S m/s':>6} {'G m':>6} {'samples':>9} "
             f"{'margin':>7} {'next':>4}"]
    for i, p in enumerate(palette.policies):
        v = p.verification
        S, G = p.start_set, p.goal_set
        s_cov, g_cov = np.linalg.inv(S.shape), np.linalg.inv(G.shape)
        disp = ",".join(f"{x:g}" for x in np.round(p.displacement, 3))
        lines.append(
            f"  {i:>3} {p.name:24} {p.kind:8} {p.duration:5.2f} {disp:>10} "
            f"{_fmt_v(p.start_velocity) + '>' + _fmt_v(p.end_velocity):>14} "
            f"{np.max(np.linalg.norm(p.velocity, axis=1)):5.2f} "
            f"{np.degrees(np.max(np.linalg.norm(p.body_angles, axis=1))):5.1f} "
            f"{math.sqrt(s_cov[0, 0]):6.3f} {math.sqrt(s_cov[2, 2]):6.3f} "
            f"{math.sqrt(g_cov[0, 0]):6.3f} {v.get('samples', 0):>4}/{v.get('samples_total', 0):<4} "
            f"{v.get('worst_margin', math.nan):7.3f} {len(palette.successors(i)):>4}")
    for r in info.get("rejected", []):
        v = r["verification"]
        lines.append(f"  rejected: {r['name']} after {len(v['attempts'])} attempts "
                     f"(worst margin {v['worst_margin']:.3f}, {v['worst_check']})")
    lines += ["", f"  gracefully prepares ({len(palette.prepares)} pairs; name@r: placed at "
                  "the end, turned r quarter turns):"]
    for i, p in enumerate(palette.policies):
        turns: dict[int, list[int]] = {}
        for b, r in palette.successors(i):
            turns.setdefault(b, []).append(r)
        nxt = ", ".join(f"{palette.policies[b].name}@{''.join(map(str, rs))}"
                        for b, rs in turns.items())
        lines.append(f"    {p.name} -> {nxt or '(none)'}")
    lonely = palette.without_successor()
    cycle = palette.cruise_cycle()
    lines += ["", f"  policies without a successor: {lonely or 'none'}",
              "  shortest cycle through a constant-velocity trim: " +
              (" -> ".join(f"{palette.policies[a].name}@{h}" for a, h in cycle) if cycle else "none")]
    return "\n".join(lines)


def cmd_info(args) -> int:
    path = Path(args.file) if args.file else default_palette_path()
    print(describe(load_palette(path), path))
    return 0


def cmd_plot(args) -> int:
    from .palette_plots import plot_palette

    path = Path(args.file) if args.file else default_palette_path()
    only = set(args.only.split(",")) if args.only else None
    palette = load_palette(path)
    try:
        written = plot_palette(palette, Path(args.output), only)
    except KeyError as exc:
        raise PaletteError(exc.args[0]) from None
    if args.map:
        written.append(_plot_on_map(palette, args.map, args.goal, Path(args.output)))
    print(f"wrote {len(written)} figures to {args.output}")
    return 0


def _plot_on_map(palette: Palette, map_name: str, goal, out: Path) -> Path:
    """The palette's policy tree to ``goal`` (x, y in m, map frame) on ``map_name``."""
    from ballbot_hw_sim.maps import load_map
    from ballbot_planner.graph_plot import plot_map_policy_tree
    from ballbot_planner.policy_planner import GoalError

    grid = load_map(map_name)
    path = out / f"tree_{Path(map_name).stem}.png"
    try:
        return plot_map_policy_tree(palette, grid, path, goal=tuple(goal),
                                    title=f"{map_name}: policy tree to ({goal[0]:g}, {goal[1]:g})")
    except GoalError as exc:
        raise PaletteError(f"--goal {goal[0]:g} {goal[1]:g} on {map_name}: {exc}") from None


# ------------------------------------------------------------------ parser
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ballbot palette", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    p = sub.add_parser("build", help="design, verify by closed-loop simulation, write the file")
    p.add_argument("--samples", type=int, help="start states per policy and attempt "
                                               "(default: palette.yaml)")
    p.add_argument("--seed", type=int, help="verification seed (default: palette.yaml)")
    p.add_argument("--heldout", type=int, help="held-out starts over all policies (default: "
                                               "palette.yaml; 0: skip)")
    p.add_argument("--heldout-seed", type=int, help="held-out seed (default: palette.yaml)")
    p.add_argument("--scheduler", help="dask.distributed scheduler address: run the "
                                       "simulations on that cluster")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: every CPU; 0: in this process)")
    p.add_argument("--only", help="comma-separated design entries: a partial palette "
                                  "(with their mirrors), e.g. to check a new primitive")
    p.add_argument("-o", "--output", default=str(DEFAULT_OUT),
                   help=f"palette file to write (default {DEFAULT_OUT})")
    p.set_defaults(func=cmd_build)
    p = sub.add_parser("info", help="print the policies, domains, verification and relation")
    p.add_argument("file", nargs="?", help="palette file (default: the shipped palette)")
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("plot", help="PNGs of the primitives and their D(t), D'(t) projections")
    p.add_argument("file", nargs="?", help="palette file (default: the shipped palette)")
    p.add_argument("-o", "--output", default=str(DEFAULT_PLOTS),
                   help=f"output directory (default {DEFAULT_PLOTS})")
    p.add_argument("--only", help="comma-separated policy names: draw just those")
    p.add_argument("--map", help="also draw the policy tree on this map (name or Nav2 map YAML)")
    p.add_argument("--goal", type=float, nargs=2, default=(2.5, 2.5), metavar=("X", "Y"),
                   help="goal at rest for --map, m in the map frame (default 2.5 2.5, "
                        "free on the lab map)")
    p.set_defaults(func=cmd_plot)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv[1:]
    try:
        return int(args.func(args) or 0)
    except PaletteError as exc:
        print(f"ballbot palette: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
