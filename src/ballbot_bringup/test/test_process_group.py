"""The process group behind ./ballbot launch and the graph fixture."""

import os
import sys
import time

import pytest

from ballbot_bringup.processes import ChildDied, ProcessGroup


def _alive(pid: int) -> bool:
    """Running (a zombie waiting for its new parent to reap it does not count)."""
    try:
        status = open(f"/proc/{pid}/status").read()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status


def test_stop_reaches_grandchildren(tmp_path):
    # A child that spawns its own child and ignores SIGINT: stop() must still clear both.
    script = ("import signal, subprocess, sys, time\n"
              "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
              "p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
              "print(p.pid, flush=True)\n"
              "time.sleep(60)\n")
    group = ProcessGroup(log_dir=tmp_path, echo=None)
    child = group.start("stubborn", [sys.executable, "-c", script])
    group.wait_until(lambda: bool(child.lines), timeout=10, what="grandchild pid")
    grandchild = int(child.lines[0])
    assert _alive(grandchild)
    group.stop(timeout=0.5)
    time.sleep(0.1)
    assert child.returncode is not None
    assert not _alive(grandchild)
    assert (tmp_path / "stubborn.log").read_text().strip() == str(grandchild)


def test_dead_child_is_named():
    group = ProcessGroup(echo=None)
    group.start("sleeper", [sys.executable, "-c", "import time; time.sleep(30)"])
    group.start("crasher", [sys.executable, "-c", "print('boom'); raise SystemExit(3)"])
    with pytest.raises(ChildDied) as info:
        group.wait_until(lambda: False, timeout=10, what="never")
    assert info.value.child.name == "crasher"
    assert "code 3" in str(info.value) and "boom" in str(info.value)
    codes = group.stop(timeout=1.0)
    assert codes["crasher"] == 3 and codes["sleeper"] is not None


def test_output_prefixed_with_name(capsys):
    import io
    buf = io.StringIO()
    group = ProcessGroup(echo=buf)
    child = group.start("talker", [sys.executable, "-c", "print('hello'); print('world')"])
    child.popen.wait(timeout=10)
    child.reader.join(timeout=5)
    group.stop()
    assert buf.getvalue().splitlines() == ["[talker] hello", "[talker] world"]
