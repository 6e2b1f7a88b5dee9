"""The stack as a ROS user drives it: the real ``ros2`` CLI (launch, param, topic, service).

The jazzy ``ros2`` CLI, ``launch`` and ``launch_ros`` are not on PyPI: where the
workplace's copy is beside the repository (``../shared/tools/ros2-jazzy-cli``, as in
CI) it is installed into the venv once, for these tests only; in a clone without it
they skip. Each test starts ``ros2 launch ballbot_bringup sim.launch.py`` with
non-default arguments and checks what the nodes really run with.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
INSTALLER = ROOT.parent / "shared" / "tools" / "ros2-jazzy-cli" / "install"
ROS2 = ROOT / ".venv" / "bin" / "ros2"
pytestmark = [pytest.mark.graph, pytest.mark.slow]


@pytest.fixture(scope="module")
def ros2():
    if not INSTALLER.exists():
        pytest.skip(f"the real ros2 CLI is not on PyPI and {INSTALLER} is absent")
    if not ROS2.exists():
        subprocess.run([str(INSTALLER), str(ROOT / ".venv")], check=True, timeout=600,
                       capture_output=True)
    cli = Ros2()
    yield cli
    cli.run("daemon", "stop")           # the CLI's graph cache daemon of this domain


class Ros2:
    """``ros2 ...`` commands in this test run's ROS domain."""

    def run(self, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
        return subprocess.run([str(ROS2), *args], capture_output=True, text=True,
                              timeout=timeout, env=os.environ)

    def launch(self, *args: str) -> subprocess.Popen:
        return subprocess.Popen([str(ROS2), "launch", "ballbot_bringup", "sim.launch.py", *args],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True, env=os.environ)

    def retried(self, *args: str, until=lambda r: r.returncode == 0, timeout: float = 90.0):
        """A command retried while the graph comes up (a node not discovered yet)."""
        deadline = time.monotonic() + timeout
        while True:
            r = self.run(*args, timeout=30)
            if until(r) or time.monotonic() > deadline:
                return r
            time.sleep(1.0)

    def param(self, node: str, name: str) -> str:
        r = self.retried("param", "get", node, name, until=lambda r: "value is" in r.stdout)
        assert "value is" in r.stdout, f"ros2 param get {node} {name}: {r.stdout}{r.stderr}"
        return r.stdout.split("value is:", 1)[1].strip()

    def set_param(self, node: str, name: str, value: str) -> str:
        r = self.retried("param", "set", node, name, value,
                         until=lambda r: "not found" not in (r.stdout + r.stderr).lower())
        return r.stdout + r.stderr


def _stop(proc: subprocess.Popen) -> str:
    """Ctrl-C the launch as a user would; its output."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.stdout.read()


@pytest.mark.parametrize("compose", ["all", "true", "false"])
def test_launch_arguments_reach_the_nodes_in_every_layout(ros2, compose):
    """rate, lockstep and map given to ros2 launch are what hw_sim, the controllers and
    map_server run with (the composed layouts once ignored them: the package defaults
    came after the overrides)."""
    proc = ros2.launch(f"compose:={compose}", "rate:=500", "lockstep:=true", "map:=empty")
    try:
        assert ros2.param("/hw_sim", "control_rate") == "500.0"
        assert ros2.param("/hw_sim", "lockstep") == "True"
        assert ros2.param("/hw_sim", "map") == "empty"
        assert ros2.param("/map_server", "map") == "empty"
        for node in ("/balance_controller", "/outer_loop", "/state_estimator"):
            assert ros2.param(node, "control_rate") == "500.0", node
    finally:
        out = _stop(proc)
    assert proc.returncode == 0, out[-3000:]


def test_parameters_are_read_only_or_ranged_and_sensor_streams_best_effort(ros2):
    proc = ros2.launch()
    try:
        assert ros2.param("/hw_sim", "control_rate") == "200.0"
        text = ros2.set_param("/hw_sim", "control_rate", "100.0")
        assert "read-only" in text, text
        assert ros2.param("/hw_sim", "control_rate") == "200.0"
        text = ros2.set_param("/outer_loop", "max_velocity", "50.0")
        assert "failed" in text.lower() and "3" in text, text        # refused, with the range
        text = ros2.set_param("/outer_loop", "max_velocity", "0.8")
        assert "successful" in text.lower(), text
        assert ros2.param("/outer_loop", "max_velocity") == "0.8"
        for topic in ("/imu/data", "/joint_states", "/scan"):
            info = ros2.retried("topic", "info", "-v", topic).stdout
            assert "Reliability: BEST_EFFORT" in info, (topic, info)
        info = ros2.retried("topic", "info", "-v", "/mode").stdout
        assert "Reliability: RELIABLE" in info and "Durability: TRANSIENT_LOCAL" in info, info
    finally:
        out = _stop(proc)
    assert proc.returncode == 0, out[-3000:]
