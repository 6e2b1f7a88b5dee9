"""A node's clean stop on SIGINT/SIGTERM, and its bounded wait for delivery (no rclpy import).

rclpy's own signal handler shuts the context down the moment SIGINT arrives, so what a
publisher wrote last may never be delivered (DDS is torn down before the reliable
protocol has resent or the subscriber acknowledged it). ``ballbot_common.node_main``
therefore initializes rclpy without its signal handlers and uses :class:`GracefulStop`:

* the first SIGINT or SIGTERM calls the ``request_stop`` callback (the executor's
  ``request_stop``: it wakes the executor's wait, ``spin()`` returns after the callback
  running at the time), from a watcher thread -- the executor's wait blocks in C with
  the GIL released, where a Python-level signal handler would not run until something
  else woke it. The signal reaches the thread through ``signal.set_wakeup_fd``, written
  by CPython's C-level handler the moment the signal arrives;
* a second signal (e.g. ``ProcessGroup.stop``'s SIGTERM after its SIGINT went
  unanswered) ends the process at once (``os._exit(128 + signum)``).

After ``spin()`` returns, :func:`wait_all_acked` waits, within one overall budget,
until every publisher's messages are acknowledged by their subscribers; then the node
prints its publication counts and is destroyed.
"""
from __future__ import annotations

import os
import signal
import socket
import sys
import threading
import time
from typing import Callable, Iterable

__all__ = ["GracefulStop", "wait_all_acked", "STOP_SIGNALS"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class GracefulStop:
    """First stop signal -> ``request_stop()``; a second one -> immediate exit.

    ``deliver(signum)`` is the whole policy (testable without signals); ``install()``
    routes real SIGINT/SIGTERM to it (main thread only; returns False elsewhere, and
    the process keeps the handlers it has). ``on_stop(callback)`` sets what a stop
    calls -- at once if a stop was already requested (a signal during start-up).
    """

    def __init__(self, request_stop: Callable[[], None] | None = None, *,
                 signals: Iterable[int] = STOP_SIGNALS,
                 force_exit: Callable[[int], None] = os._exit, name: str = "",
                 stderr=None):
        self.signals = tuple(int(s) for s in signals)
        self.name = name
        self.received: list[int] = []
        self._callback = request_stop
        self._force_exit = force_exit
        self._stderr = stderr
        self._lock = threading.Lock()
        self._requested = threading.Event()
        self._installed = False
        self._old_handlers: dict[int, object] = {}
        self._old_wakeup_fd = -1
        self._socks: tuple[socket.socket, socket.socket] | None = None
        self._thread: threading.Thread | None = None

    # ----------------------------------------------------------------- policy
    @property
    def requested(self) -> bool:
        return self._requested.is_set()

    def on_stop(self, callback: Callable[[], None]) -> None:
        with self._lock:
            self._callback = callback
            call = self._requested.is_set()
        if call:
            callback()

    def deliver(self, signum: int) -> None:
        """One stop signal: the first requests the stop, any later one exits now."""
        with self._lock:
            self.received.append(int(signum))
            first = len(self.received) == 1
            callback = self._callback
            if first:
                self._requested.set()
        if first:
            if callback is not None:
                callback()
            return
        self._say(f"{_sig_name(signum)} again while stopping: exiting now")
        self._force_exit(128 + int(signum))

    def _say(self, text: str) -> None:
        prefix = f"{self.name}: " if self.name else ""
        stream = self._stderr or sys.stderr
        try:
            stream.write(prefix + text + "\n")
            stream.flush()
        except (OSError, ValueError):
            pass

    # ---------------------------------------------------------- real signals
    def install(self) -> bool:
        """Route SIGINT/SIGTERM here (until ``uninstall``); False off the main thread."""
        if self._installed:
            return True
        if threading.current_thread() is not threading.main_thread():
            return False
        reader, writer = socket.socketpair()
        reader.setblocking(True)
        writer.setblocking(False)
        try:
            self._old_wakeup_fd = signal.set_wakeup_fd(writer.fileno(),
                                                       warn_on_full_buffer=False)
            for sig in self.signals:
                # A Python-level handler is needed for the C handler to write the
                # wakeup fd; the policy itself runs in the watcher thread.
                self._old_handlers[sig] = signal.signal(sig, _noop_handler)
        except (ValueError, OSError):
            self._restore()
            reader.close()
            writer.close()
            return False
        self._socks = (reader, writer)
        self._thread = threading.Thread(target=self._watch, args=(reader,),
                                        name="graceful-stop", daemon=True)
        self._thread.start()
        self._installed = True
        return True

    def _watch(self, reader: socket.socket) -> None:
        while True:
            try:
                data = reader.recv(64)
            except OSError:
                return
            if not data:
                return
            for signum in data:
                if signum in self.signals:
                    self.deliver(signum)

    def _restore(self) -> None:
        for sig, handler in self._old_handlers.items():
            try:
                signal.signal(sig, handler)
            except (ValueError, OSError, TypeError):
                pass
        self._old_handlers = {}
        try:
            signal.set_wakeup_fd(self._old_wakeup_fd)
        except (ValueError, OSError):
            pass

    def uninstall(self) -> None:
        """Restore the previous handlers and wakeup fd; stop the watcher."""
        if not self._installed:
            return
        self._installed = False
        self._restore()
        reader, writer = self._socks
        self._socks = None
        try:
            writer.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        writer.close()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        reader.close()

    def __enter__(self) -> "GracefulStop":
        self.install()
        return self

    def __exit__(self, *exc) -> None:
        self.uninstall()


def _noop_handler(signum, frame) -> None:
    """The Python-level handler: nothing (GracefulStop's watcher thread acts)."""


def _sig_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def wait_all_acked(waiters: Iterable[Callable[[float], bool]], timeout: float = 1.0,
                   clock: Callable[[], float] = time.monotonic) -> bool:
    """Call each ``wait(seconds) -> acknowledged`` with what is left of one overall
    ``timeout``; True if all were acknowledged in time. Once the budget is spent the
    remaining ones are only polled (``wait(0.0)``), so the total stays bounded."""
    deadline = clock() + max(0.0, timeout)
    ok = True
    for wait in waiters:
        left = max(0.0, deadline - clock())
        try:
            ok = bool(wait(left)) and ok
        except Exception:
            ok = False
    return ok
