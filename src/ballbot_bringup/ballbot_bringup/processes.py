"""A group of child processes started, watched and stopped together (ROS-free).

Used by ``./ballbot launch`` and by the test harness. Each child runs in its own
session (process group) so that a stop reaches everything it spawned; its output is
prefixed with its name, line by line, and optionally copied to a log file. ``stop()``
sends SIGINT (rclpy shuts down cleanly, recorders close their files), then SIGTERM,
then SIGKILL, so no process is ever left behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Callable


@dataclass
class Child:
    name: str
    argv: list[str]
    popen: subprocess.Popen
    log_path: Path | None = None
    lines: list[str] = field(default_factory=list)
    reader: threading.Thread | None = None

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()


class ChildDied(RuntimeError):
    """A child exited while the group was meant to be running."""

    def __init__(self, child: Child):
        self.child = child
        tail = "".join(child.lines[-15:])
        super().__init__(f"process '{child.name}' exited with code {child.returncode}"
                         + (f"; last output:\n{tail}" if tail else ""))


class ProcessGroup:
    """Start named processes, stream their prefixed output, stop them all."""

    def __init__(self, env: dict[str, str] | None = None, log_dir: Path | None = None,
                 echo: IO[str] | None = sys.stdout, keep_lines: int = 400):
        self.env = dict(os.environ if env is None else env)
        self.log_dir = Path(log_dir) if log_dir else None
        self.echo = echo
        self.keep_lines = keep_lines
        self.children: list[Child] = []
        self._echo_lock = threading.Lock()

    # -------------------------------------------------------------------- start
    def start(self, name: str, argv: list[str], env: dict[str, str] | None = None) -> Child:
        child_env = dict(self.env)
        child_env.update(env or {})
        child_env.setdefault("PYTHONUNBUFFERED", "1")
        popen = subprocess.Popen(
            [str(a) for a in argv], env=child_env, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True,
            text=True, errors="replace", bufsize=1)
        log_path = (self.log_dir / f"{name}.log") if self.log_dir else None
        child = Child(name, [str(a) for a in argv], popen, log_path)
        child.reader = threading.Thread(target=self._pump, args=(child,), daemon=True)
        child.reader.start()
        self.children.append(child)
        return child

    def _pump(self, child: Child) -> None:
        log_file = None
        if child.log_path:
            child.log_path.parent.mkdir(parents=True, exist_ok=True)
            log_file = open(child.log_path, "w")
        try:
            assert child.popen.stdout is not None
            for line in child.popen.stdout:
                child.lines.append(line)
                if len(child.lines) > self.keep_lines:
                    del child.lines[: len(child.lines) - self.keep_lines]
                if log_file:
                    log_file.write(line)
                    log_file.flush()
                if self.echo is not None:
                    with self._echo_lock:
                        self.echo.write(f"[{child.name}] {line}")
                        self.echo.flush()
        finally:
            if log_file:
                log_file.close()

    # ------------------------------------------------------------------- watch
    def dead(self) -> list[Child]:
        return [c for c in self.children if c.returncode is not None]

    def check_alive(self) -> None:
        """Raise ChildDied for the first child that has exited."""
        for child in self.children:
            if child.returncode is not None:
                if child.reader:
                    child.reader.join(timeout=1.0)
                raise ChildDied(child)

    def wait_until(self, predicate: Callable[[], bool], timeout: float,
                   what: str = "condition", poll: float = 0.05) -> None:
        """Wait for predicate() while every child stays alive; TimeoutError after timeout."""
        deadline = time.monotonic() + timeout
        while True:
            self.check_alive()
            if predicate():
                return
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.1f} s waiting for {what}")
            time.sleep(poll)

    def wait_any_exit(self, poll: float = 0.1, stop_event: threading.Event | None = None
                      ) -> Child | None:
        """Block until a child exits (returned) or stop_event is set (None)."""
        while stop_event is None or not stop_event.is_set():
            for child in self.children:
                if child.returncode is not None:
                    return child
            time.sleep(poll)
        return None

    # -------------------------------------------------------------------- stop
    def stop(self, timeout: float = 5.0) -> dict[str, int]:
        """Stop every child: SIGINT, then SIGTERM, then SIGKILL; returns exit codes."""
        stages = [(signal.SIGINT, timeout), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)]
        for sig, wait_s in stages:
            running = [c for c in self.children if c.returncode is None]
            if not running:
                break
            for child in running:
                _signal_group(child.popen.pid, sig)
            deadline = time.monotonic() + wait_s
            while time.monotonic() < deadline and any(c.returncode is None for c in running):
                time.sleep(0.02)
        # A child's own children may outlive it: clear each process group.
        for child in self.children:
            _signal_group(child.popen.pid, signal.SIGKILL)
        for child in self.children:
            try:
                child.popen.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                pass
            if child.reader:
                child.reader.join(timeout=2.0)
        return {c.name: c.returncode for c in self.children}

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
