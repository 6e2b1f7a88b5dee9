"""pytest plugin of the project: ROS isolation and fixtures at the node and graph levels.

Loaded by the repository's ``conftest.py``. It gives every test run its own
``ROS_DOMAIN_ID`` (reserved with a lock file, so two runs on one machine never see
each other) and keeps DDS discovery on localhost. Fixtures:

* ``ros`` -- an rclpy context with an executor spinning in a background thread; add the
  node under test with ``ros.add(node)``, make helper nodes with ``ros.node(name)``,
  wait with ``ros.wait_for(pred, timeout)``. Torn down even when the test fails.
* ``graph`` -- starts installed executables as separate processes (the same process
  group machinery as ``./ballbot launch``); every process is stopped at teardown, also
  on failure or timeout, and at interpreter exit as a last resort.
"""

from __future__ import annotations

import atexit
import os
import threading
import time
from pathlib import Path
from typing import Callable

import pytest

from .graph import param_text
from .processes import ProcessGroup
from .ros_domain import TEST_DOMAIN_ENV, isolate, reserve_domain_id  # noqa: F401 (re-exported)

_LIVE_GROUPS: list[ProcessGroup] = []


def pytest_configure(config) -> None:
    if TEST_DOMAIN_ENV not in os.environ:
        os.environ[TEST_DOMAIN_ENV] = str(reserve_domain_id())
    isolate()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_report_header(config) -> str:
    return f"ballbot: ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} (reserved for this run)"


@atexit.register
def _stop_leftover_groups() -> None:
    for group in list(_LIVE_GROUPS):
        group.stop(timeout=1.0)


def wait_for(predicate: Callable[[], bool], timeout: float, what: str = "condition",
             poll: float = 0.01) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.1f} s waiting for {what}")
        time.sleep(poll)


class RosHarness:
    """An rclpy context, its executor thread, and the nodes added to it."""

    def __init__(self):
        import rclpy
        from rclpy.executors import MultiThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.nodes = []
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        # spin_once with one fixed timeout keeps rclpy's ready-callback generator (and so
        # its wait set) between calls, as spin() does; unlike spin(), the loop can be
        # left (close) before the executor is shut down: shutting it down under a
        # spinning thread races with its wait (a guard condition gone mid-wait)
        from rclpy.executors import ExternalShutdownException
        try:
            while not self._stopping.is_set():
                self.executor.spin_once(timeout_sec=0.2)
        except (ExternalShutdownException, RuntimeError):
            pass

    def node(self, name: str, **kwargs):
        import rclpy
        node = rclpy.create_node(name, context=self.context, **kwargs)
        return self.add(node)

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def wait_for(self, predicate: Callable[[], bool], timeout: float = 10.0,
                 what: str = "condition") -> None:
        wait_for(predicate, timeout, what)

    def wait_for_nodes(self, names: list[str], timeout: float = 20.0) -> None:
        probe = self.nodes[0] if self.nodes else self.node("ballbot_test_probe")
        wait_for(lambda: set(names) <= set(probe.get_node_names()), timeout,
                 f"nodes {names}")

    def close(self) -> None:
        self._stopping.set()
        self.executor.wake()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=2.0)
        for node in self.nodes:
            try:
                node.destroy_node()
            except Exception:  # teardown must go on
                pass
        self.context.try_shutdown()


@pytest.fixture
def ros():
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()


class GraphHarness:
    """Installed executables started as separate processes for one test."""

    def __init__(self, log_dir: Path):
        self.group = ProcessGroup(log_dir=log_dir, echo=None)
        _LIVE_GROUPS.append(self.group)

    def start(self, package: str, executable: str, name: str | None = None,
              params: dict | None = None, remaps: dict | None = None,
              args: list[str] | None = None, env: dict | None = None):
        """Start ``ros2 run package executable`` with parameters, remaps and extra
        environment variables."""
        from .ament import find_executable
        argv = [str(find_executable(package, executable)), *(args or [])]
        ros_args = []
        for key, value in (params or {}).items():
            ros_args += ["-p", f"{key}:={param_text(value)}"]
        for src, dst in (remaps or {}).items():
            ros_args += ["-r", f"{src}:={dst}"]
        if ros_args:
            argv += ["--ros-args", *ros_args]
        return self.group.start(name or executable, argv, env=env)

    def start_command(self, name: str, argv: list[str]):
        return self.group.start(name, argv)

    def check_alive(self) -> None:
        self.group.check_alive()

    def output(self, name: str) -> str:
        for child in self.group.children:
            if child.name == name:
                return "".join(child.lines)
        raise KeyError(name)

    def stop(self) -> dict[str, int]:
        codes = self.group.stop()
        if self.group in _LIVE_GROUPS:
            _LIVE_GROUPS.remove(self.group)
        return codes


@pytest.fixture
def graph(tmp_path):
    harness = GraphHarness(tmp_path / "logs")
    try:
        yield harness
    finally:
        harness.stop()
