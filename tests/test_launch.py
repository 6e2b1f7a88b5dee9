"""./ballbot launch: the whole graph as processes, stopped cleanly, failures named."""

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from ballbot_bringup import graph

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.graph


def our_node_processes() -> dict[int, str]:
    """pid -> executable of processes running our nodes on this test run's domain."""
    domain = f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}".encode()
    found = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes().split(b"\0")
            environ = (proc / "environ").read_bytes().split(b"\0")
            state = (proc / "status").read_text()
        except OSError:
            continue
        if "\nState:\tZ" in state or domain not in environ:
            continue
        for arg in cmdline[:2]:
            if b"/lib/ballbot_" in arg:
                found[int(proc.name)] = Path(arg.decode()).name
    return found


def start_launch(*args: str) -> subprocess.Popen:
    return subprocess.Popen([str(ROOT / "ballbot"), "launch", "sim", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_line(proc: subprocess.Popen, needle: str, timeout: float) -> list[str]:
    lines = []
    deadline = time.monotonic() + timeout
    os.set_blocking(proc.stdout.fileno(), False)
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line:
            lines.append(line)
            if needle in line:
                return lines
        elif proc.poll() is not None:
            break
        else:
            time.sleep(0.05)
    raise AssertionError(f"no '{needle}' from the launcher; stderr:\n"
                         f"{proc.stderr.read() if proc.poll() is not None else ''}"
                         f"\nstdout:\n{''.join(lines[-30:])}")


def _assert_launch_stops_cleanly(args: list[str], processes: list[str]) -> None:
    """The launch comes up with exactly ``processes`` (executables) running our nodes
    (the launcher has seen every node on the ROS graph), and SIGTERM stops them all."""
    proc = start_launch(*args)
    try:
        wait_for_line(proc, "nodes up", timeout=90)
        assert sorted(our_node_processes().values()) == sorted(processes)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
        time.sleep(0.2)
        assert our_node_processes() == {}
    finally:
        if proc.poll() is None:
            proc.kill()


def _processes(specs) -> list[str]:
    return [name for name, _ in graph.processes(specs)]


@pytest.mark.parametrize("compose", ["all", "true", "false"])
def test_each_layout_comes_up_and_sigterm_stops_everything(compose):
    """The default (compose:=all: hw_sim and the controllers in one container), the
    controllers composed, and one process per node."""
    specs = graph.describe("sim", {"compose": compose})[0]
    _assert_launch_stops_cleanly([f"compose:={compose}", "lockstep:=true", "legs_down:=false"],
                                 _processes(specs))


def test_dead_node_is_named_and_fails_the_launch():
    proc = start_launch("compose:=false")
    try:
        wait_for_line(proc, "nodes up", timeout=90)
        victim = next(pid for pid, exe in our_node_processes().items()
                      if exe == "yaw_controller")
        os.kill(victim, signal.SIGKILL)
        code = proc.wait(timeout=30)
        err = proc.stderr.read()
        assert code != 0
        assert "yaw_controller" in err
        time.sleep(0.2)
        assert our_node_processes() == {}
    finally:
        if proc.poll() is None:
            proc.kill()


def test_bad_option_is_refused_before_anything_starts():
    proc = start_launch("rate:=abc")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "rate:=abc" in err
    assert our_node_processes() == {}


def test_descriptions_share_one_source():
    sim, _ = graph.describe("sim", {"map": "corridor", "rate": "500"})
    arms, _ = graph.describe("sim_arms")
    by_name = {s.executable: s for s in sim}
    assert by_name["hw_sim"].params["map"] == "corridor"
    assert by_name["map_server"].params["map"] == "corridor"
    assert {s.params.get("control_rate") for s in sim if "control_rate" in s.params} == {500.0}
    assert all(s.params["use_sim_time"] is True for s in sim + arms)
    assert "arm_controller" in {s.executable for s in arms} - set(by_name)
    assert {s.params["model"] for s in arms if "model" in s.params} == {"ballbot_3d_arms"}
    with pytest.raises(ValueError, match="unknown launch option"):
        graph.describe("sim", {"mapp": "lab"})
    with pytest.raises(KeyError):
        graph.describe("nope")
