"""``./ballbot launch NAME [key:=value ...]``: a launch description as separate processes.

Every node of :func:`ballbot_bringup.graph.describe` runs as its own process (its
installed executable, its package's params file, the option overrides), its log lines
prefixed with its name. The launcher waits until each node is in the ROS graph, then
watches them: Ctrl-C or SIGTERM stops all cleanly (exit 0); a node that dies stops the
rest and the launcher exits non-zero naming it.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from . import graph
from .ament import NotFoundError, find_executable, package_share
from .processes import ChildDied, ProcessGroup

WAIT_FOR_SUBSCRIBER_ENV = "BALLBOT_WAIT_FOR_SUBSCRIBER"  # ballbot_common.node.WAIT_ENV
COUNTS_ENV = "BALLBOT_COUNTS_DIR"                        # ballbot_common.node_main.COUNTS_ENV


def node_argv(spec: graph.NodeSpec) -> list[str]:
    """The command line of one node: executable, params file, overrides, remaps."""
    argv = [str(find_executable(spec.package, spec.executable)), "--ros-args",
            "-r", f"__node:={spec.name}"]
    params_file = _params_file(spec)
    if params_file is not None:
        argv += ["--params-file", str(params_file)]
    return argv + graph.override_args(spec)


def composed_argv(specs: list[graph.NodeSpec]) -> list[str]:
    """The command line of the ``container`` hosting several nodes: each node's params
    file, overrides and remaps addressed to it by name (``-p node:key:=value``, after
    the params files: they win), so every node gets what ``node_argv`` gives it."""
    package, executable, names = graph.host_command(specs)
    argv = [str(find_executable(package, executable)), *names, "--ros-args"]
    for spec in specs:
        params_file = _params_file(spec)
        if params_file is not None:
            argv += ["--params-file", str(params_file)]
        argv += graph.override_args(spec, scoped=True)
    return argv


def process_argvs(nodes: list[graph.NodeSpec]) -> list[tuple[str, list[str]]]:
    """(process name, command line) of each process of a description (graph.processes:
    hosted nodes share their host's process)."""
    out = []
    for name, specs in graph.processes(nodes):
        if specs[0].host:
            out.append((name, composed_argv(specs)))
        else:
            out.append((name, node_argv(specs[0])))
    return out


def _params_file(spec: graph.NodeSpec) -> Path | None:
    package, rel = spec.params_file
    path = package_share(package) / rel
    return path if path.exists() else None




RECORDER_NODE = "ballbot_recorder"
#: wall s the recorder gets after SIGINT to write its backlog and close the bag
RECORDER_STOP_TIMEOUT = 120.0
#: The node that makes time and the sensor stream (everything else answers it). With
#: ``record:=`` it stops before the others (see Launch.stop).
SOURCE_NODE = "hw_sim"


def recorder_argv(out_dir: str) -> list[str]:
    """The rosbag recorder process that ``record:=DIR`` adds."""
    from .bag import recorder_command
    return recorder_command(out_dir)


class Launch:
    """A running launch description (also used by the demo and the tests)."""

    def __init__(self, name: str, pairs: dict[str, str] | None = None,
                 log_dir: Path | None = None, echo=sys.stdout, counts_dir: Path | None = None):
        self.name = name
        self.counts_dir = counts_dir      # each node writes its publication counts here
        self.nodes, self.options = graph.describe(name, pairs)
        self.group = ProcessGroup(log_dir=log_dir, echo=echo)
        # The recorder has a group of its own: it starts first (DDS drops what is
        # published before a subscription matches) and stops last (so it sees the
        # nodes' final messages). While recording, DDS discovery must not lose the
        # nodes' first messages either: each publisher's first publish() waits until
        # the recorder's subscription is discovered (ballbot_common.
        # ballbot_common.node); and the source (hw_sim) stops first, so the others
        # are idle, their last answers delivered, when they are stopped. Each node's
        # stop is graceful (ballbot_common.node_main): it waits until its messages
        # are acknowledged before it leaves the graph.
        self.recorder = ProcessGroup(log_dir=log_dir, echo=echo)
        self._probe = None
        self._context = None

    def start(self, timeout: float = 60.0) -> None:
        argvs = process_argvs(self.nodes)  # fail before starting
        self._start_probe()
        env = {COUNTS_ENV: str(self.counts_dir)} if self.counts_dir is not None else {}
        if self.options.get("record"):
            self.recorder.start("recorder", recorder_argv(self.options["record"]))
            self.wait_until_up([RECORDER_NODE], timeout, self.recorder)
            # each publisher's first message waits until the recorder subscribes
            env[WAIT_FOR_SUBSCRIBER_ENV] = RECORDER_NODE
        for name, argv in argvs:
            self.group.start(name, argv, env=env)
        self.wait_until_up([spec.name for spec in self.nodes], timeout)

    def _start_probe(self) -> None:
        import rclpy
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._probe = rclpy.create_node("ballbot_launcher", context=self._context,
                                        start_parameter_services=False)

    def wait_until_up(self, names: list[str], timeout: float,
                      group: ProcessGroup | None = None) -> None:
        group = group or self.group

        def up() -> bool:
            present = {n for n, _ in self._probe.get_node_names_and_namespaces()}
            return set(names) <= present

        try:
            group.wait_until(up, timeout, what="nodes " + ", ".join(names), poll=0.1)
        except TimeoutError:
            present = {n for n, _ in self._probe.get_node_names_and_namespaces()}
            missing = sorted(set(names) - present)
            raise TimeoutError(f"nodes not up after {timeout:.0f} s: {', '.join(missing)}")

    def wait_any_exit(self, stop: threading.Event):
        """The first process (node or recorder) that exits, or None once stop is set."""
        while not stop.is_set():
            for child in self.group.children + self.recorder.children:
                if child.returncode is not None:
                    return child
            stop.wait(0.1)
        return None

    def check_alive(self) -> None:
        self.group.check_alive()
        self.recorder.check_alive()

    def stop(self) -> dict[str, int]:
        if self.options.get("record"):
            self._stop_source()
        codes = self.group.stop()
        # the recorder may still be writing what it received (a lockstep graph can
        # outrun it): killing it then would lose the bag, so give it time
        codes.update(self.recorder.stop(timeout=RECORDER_STOP_TIMEOUT))
        if self._probe is not None:
            self._probe.destroy_node()
            self._context.try_shutdown()
            self._probe = None
        return codes

    def _stop_source(self, timeout: float = 5.0, settle: float = 0.5) -> None:
        """SIGINT the source's process alone and wait: the other nodes answer what it
        published last, go idle, and their answers reach the recorder before they are
        stopped. (In the composed layout the controllers share the source's process and
        have answered each tick before the next one starts.)"""
        source = next(name for name, specs in graph.processes(self.nodes)
                      if any(s.name == SOURCE_NODE for s in specs))
        for child in self.group.children:
            if child.name == source and child.returncode is None:
                try:
                    os.killpg(child.popen.pid, signal.SIGINT)
                    child.popen.wait(timeout=timeout)
                except (ProcessLookupError, PermissionError, subprocess.TimeoutExpired):
                    pass  # group.stop() escalates
                time.sleep(settle)


def parse_pairs(items: list[str]) -> dict[str, str]:
    pairs = {}
    for item in items:
        key, sep, value = item.partition(":=")
        if not sep or not key:
            raise ValueError(f"launch arguments are key:=value, got {item!r}")
        pairs[key] = value
    return pairs


def build_parser() -> argparse.ArgumentParser:
    lines = [f"  {name:10s} {help_}" for name, (help_, _) in graph.DESCRIPTIONS.items()]
    opts = [f"  {k}:={o.default or '(none)'}  {o.help}" for k, o in graph.OPTIONS.items()]
    parser = argparse.ArgumentParser(
        prog="ballbot launch", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Start a launch description as separate processes; Ctrl-C or "
                    "SIGTERM stops them all.\n\ndescriptions:\n" + "\n".join(lines) +
                    "\n\noptions (key:=value):\n" + "\n".join(opts))
    parser.add_argument("name", help="launch description")
    parser.add_argument("args", nargs="*", metavar="key:=value")
    parser.add_argument("--log-dir", type=Path, help="also write each node's log here")
    parser.add_argument("--timeout", type=float, default=60.0,
                        help="s to wait for every node to come up (default 60)")
    return parser


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    try:
        launch = Launch(args.name, parse_pairs(args.args), log_dir=args.log_dir)
    except (KeyError, ValueError) as exc:
        print(f"ballbot launch: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        launch.start(timeout=args.timeout)
        print(f"[launch] {args.name}: {len(launch.nodes)} nodes up "
              f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}); Ctrl-C to stop",
              flush=True)
        dead = launch.wait_any_exit(stop)
    except NotFoundError as exc:
        print(f"ballbot launch: {exc}", file=sys.stderr)
        launch.stop()
        return 1
    except (ChildDied, TimeoutError) as exc:
        print(f"ballbot launch: {exc}", file=sys.stderr)
        launch.stop()
        return 1
    if dead is not None:
        print(f"ballbot launch: node '{dead.name}' exited with code {dead.returncode}; "
              "stopping the others", file=sys.stderr)
        launch.stop()
        return 1
    print("[launch] stopping", flush=True)
    codes = launch.stop()
    print("[launch] stopped: " + ", ".join(f"{n}={c}" for n, c in codes.items()), flush=True)
    return 0
