"""The ``./ballbot`` command line (README, "The ./ballbot command").

``./ballbot setup`` is handled before this module runs (tools/workspace.py, system
Python); every other subcommand runs here, inside the project's ROS environment.
Subcommands whose machinery lives elsewhere import it lazily so that ``--help`` and
the light commands start fast.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
from pathlib import Path


def repo_root() -> Path:
    """The repository root: set by ./ballbot, else found from this (symlinked) source."""
    env = os.environ.get("BALLBOT_ROOT")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3]


class NotImplementedYet(SystemExit):
    def __init__(self, what: str):
        print(f"ballbot: not implemented yet: {what}", file=sys.stderr)
        super().__init__(2)


# ------------------------------------------------------------------------ commands
def cmd_run(args: argparse.Namespace) -> int:
    from .ament import NotFoundError, find_executable
    try:
        exe = find_executable(args.package, args.executable)
    except NotFoundError as exc:
        print(f"ballbot run: {exc}", file=sys.stderr)
        return 1
    os.execv(str(exe), [str(exe), *args.args])
    return 0  # not reached


def cmd_exec(args: argparse.Namespace) -> int:
    command = list(args.command)
    if command[:1] == ["--"]:
        command = command[1:]
    if not command:
        print("ballbot exec: no command given (usage: ./ballbot exec -- CMD ...)", file=sys.stderr)
        return 2
    try:
        os.execvp(command[0], command)
    except FileNotFoundError:
        print(f"ballbot exec: command not found: {command[0]}", file=sys.stderr)
        return 127
    return 0


def run_tests(pytest_args: list[str]) -> int:
    """pytest over src/*/test and tests/, or over the paths given; options pass through."""
    import pytest
    root = repo_root()
    args, any_path = [], False
    for arg in pytest_args:
        path = Path(arg.split("::")[0])
        if not arg.startswith("-") and path.exists():
            # pytest runs from the repository root: keep the user's relative paths valid
            arg, any_path = str(path.resolve()) + arg[len(arg.split("::")[0]):], True
        args.append(arg)
    targets = [] if any_path else [str(p) for p in sorted(root.glob("src/*/test"))] + [
        str(root / "tests")]
    os.chdir(root)
    return int(pytest.main(["-c", str(root / "pytest.ini"), *args, *targets]))


def cmd_test(args: argparse.Namespace) -> int:
    return run_tests(list(args.pytest_args))


def cmd_bench(args: argparse.Namespace) -> int:
    from . import bench
    return bench.main(repo_root(), args.names, quick=args.quick, minutes=args.minutes)


def cmd_goal(args: argparse.Namespace) -> int:
    from . import client
    values = [args.x, args.y, args.yaw]
    if not all(math.isfinite(v) for v in values):
        print(f"ballbot goal: goal must be finite, got x={args.x} y={args.y} yaw={args.yaw}",
              file=sys.stderr)
        return 2
    return client.publish_goal(args.x, args.y, args.yaw, wait=args.wait, timeout=args.timeout)


def cmd_patrol(args: argparse.Namespace) -> int:
    from . import client
    values = list(args.coordinates)
    if len(values) < 4 or len(values) % 2:
        print("ballbot patrol: give at least two goals as X1 Y1 X2 Y2 ...", file=sys.stderr)
        return 2
    if not all(math.isfinite(v) for v in values) or args.loops < 0:
        print("ballbot patrol: coordinates must be finite and --loops >= 0", file=sys.stderr)
        return 2
    points = [(values[i], values[i + 1]) for i in range(0, len(values), 2)]
    return client.patrol(points, loops=args.loops, wait=args.wait)


def cmd_push(args: argparse.Namespace) -> int:
    from . import client
    values = [args.fx, args.fy, args.duration, args.height]
    if not all(math.isfinite(v) for v in values) or args.duration <= 0:
        print("ballbot push: forces and height must be finite, duration > 0 s", file=sys.stderr)
        return 2
    return client.push(args.fx, args.fy, args.duration, args.height, timeout=args.timeout)


#: Subcommands implemented by ``ballbot_bringup.<module>.main(argv)``, which parse
#: their own arguments: name -> (module, one-line help, what is missing until it exists).
DELEGATED = {
    "demo": ("demo", "full graph headless on the lab map: stand up, move, get pushed, "
             "sit down; bag, plots and summary in out/demo/", "demo (issue 7)"),
    "launch": ("launcher", "start a launch description (sim, sim_arms, ...) as separate "
               "processes: ./ballbot launch NAME [key:=value ...]", "launch (issue 4)"),
    "bag": ("bag", "rosbag2 (MCAP) record | play | info", "bag record/play/info (issue 7)"),
    "plot": ("plots", "PNG figures from a bag: ./ballbot plot BAG -o DIR", "plot (issue 7)"),
    "teleop": ("teleop", "keyboard teleoperation on cmd_vel (in a terminal; "
               "teleop_twist_keyboard's keys)", "teleop (issue 18)"),
    "palette": ("palette_cli", "motion-policy palette: build (verify by closed-loop "
                "simulation) | info | plot", "palette (issue 14)"),
}


def run_delegated(name: str, argv: list[str]) -> int:
    module, help_text, what = DELEGATED[name]
    try:
        mod = importlib.import_module(f"ballbot_bringup.{module}")
    except ModuleNotFoundError as exc:
        if exc.name != f"ballbot_bringup.{module}":
            raise
        if any(a in ("-h", "--help") for a in argv):
            print(f"usage: ballbot {name} ...\n\n{help_text}\n\n(not implemented yet: {what})")
            return 0
        raise NotImplementedYet(what)
    return int(mod.main(argv) or 0)


# -------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ballbot",
        description="The ballbot ROS 2 stack: simulated CMU ballbot, balancing control, "
                    "shape trajectory planning and motion-policy navigation.",
        epilog="Run `./ballbot COMMAND --help` for a command's options. "
               "ROS_DOMAIN_ID is honoured; discovery stays on localhost unless "
               "ROS_AUTOMATIC_DISCOVERY_RANGE is set.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    sub.add_parser("setup", help="idempotent install and build (safe to rerun)",
                   description="Create .venv, install the pinned requirements and colcon "
                               "build the workspace. Handled by tools/workspace.py.")

    sub.add_parser("demo", help=DELEGATED["demo"][1], add_help=False)

    p = sub.add_parser("test", help="the whole test suite (what .ci/run calls)",
                       description="Runs pytest over src/*/test and tests/. Extra arguments "
                                   "go to pytest (e.g. -k NAME, -x, a path).")
    p.add_argument("pytest_args", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_test)

    sub.add_parser("launch", help=DELEGATED["launch"][1], add_help=False)

    p = sub.add_parser("run", help="run an installed executable, like `ros2 run`",
                       description="Run lib/PKG/EXE from the install prefix with the "
                                   "remaining arguments (e.g. --ros-args -p rate:=500).")
    p.add_argument("package")
    p.add_argument("executable")
    p.add_argument("args", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("exec", help="run any command inside the project's ROS environment",
                       description="Example: ./ballbot exec -- python -c 'import rclpy'")
    p.add_argument("command", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_exec)

    p = sub.add_parser("goal", help="send the navigator a goal (goal_pose, frame map) and "
                                    "follow it to its end",
                       description="Publish a geometry_msgs/PoseStamped on goal_pose, print "
                                   "navigator/status until the goal succeeds (exit 0) or fails "
                                   "or is rejected (exit 1, with the reason).")
    p.add_argument("x", type=float, help="m, map frame")
    p.add_argument("y", type=float, help="m, map frame")
    p.add_argument("--yaw", type=float, default=0.0, help="rad, heading at the goal (default 0)")
    p.add_argument("--wait", type=float, default=5.0,
                   help="s to wait for a subscriber (the navigator) before failing")
    p.add_argument("--timeout", type=float, default=600.0,
                   help="wall s to wait for the result (default 600)")
    p.set_defaults(func=cmd_goal)

    p = sub.add_parser("patrol", help="surveillance: cyclic goals on surveillance_goals, "
                                      "print each goal reached",
                       description="Publish the goals X1 Y1 X2 Y2 ... (m, frame map; each "
                                   "passed heading toward the next, at the navigator's "
                                   "surveillance speed) on surveillance_goals and print the "
                                   "goals reached. Ctrl-C (or --loops) cancels the patrol.")
    p.add_argument("coordinates", type=float, nargs="+", metavar="X Y",
                   help="goal coordinates, m, frame map: X1 Y1 X2 Y2 ...")
    p.add_argument("--loops", type=int, default=0,
                   help="stop after this many loops (exit 0); 0 = until Ctrl-C")
    p.add_argument("--wait", type=float, default=5.0,
                   help="s to wait for a subscriber (the navigator) before failing")
    p.set_defaults(func=cmd_patrol)

    p = sub.add_parser("push", help="push the simulated robot (hw_sim/apply_disturbance)",
                       description="Apply a horizontal force (map frame) to the body (a "
                                   "shove, e.g. --height 1.3 at the shoulder) or to the ball "
                                   "(a kick: a negative height, down to minus the ball radius, "
                                   "e.g. --height -0.05).")
    p.add_argument("fx", type=float, help="N")
    p.add_argument("fy", type=float, help="N")
    p.add_argument("--duration", type=float, default=0.2, help="s (default 0.2)")
    p.add_argument("--height", type=float, default=0.0,
                   help="m above the ball centre on the body axis; 0 = the body's centre of "
                        "mass; below 0: a kick at the ball, that far below its centre")
    p.add_argument("--timeout", type=float, default=5.0, help="s to wait for the service")
    p.set_defaults(func=cmd_push)

    sub.add_parser("teleop", help=DELEGATED["teleop"][1], add_help=False)

    sub.add_parser("bag", help=DELEGATED["bag"][1], add_help=False)

    sub.add_parser("plot", help=DELEGATED["plot"][1], add_help=False)

    sub.add_parser("palette", help=DELEGATED["palette"][1], add_help=False)

    p = sub.add_parser("bench", help="benchmarks; JSON results under bench/results/",
                       description="Run bench/NAME.py (all when no NAME is given) and "
                                   "write bench/results/NAME.json.")
    p.add_argument("names", nargs="*", metavar="NAME")
    p.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    p.add_argument("--minutes", type=float, default=None,
                   help="duration of a timed benchmark (those whose run() takes minutes=)")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in DELEGATED:
        return run_delegated(argv[0], argv[1:])
    if argv[:1] == ["test"] and not {"-h", "--help"} & set(argv[1:]):
        return run_tests(argv[1:])  # every other argument is pytest's
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "setup":
        print("ballbot: run `./ballbot setup` from the repository root", file=sys.stderr)
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
