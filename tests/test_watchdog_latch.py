"""A watchdog trip latches a clear mode: the balance controller's process stopped.

One process per node, real time. While the user's ``velocity`` mode runs, the balance
controller's process is stopped (SIGSTOP, as a hung process): hw_sim's watchdog cuts
the motors and deploys the legs, and the mode goes to ``watchdog`` once and stays there
-- no flapping between rest and balancing, no hard-push reaction, the user's mode not
replaced by another balancing mode -- while requests to balance are refused with the
reason. (With the motors off the body tips over before the legs are down: the latched
mode may then become ``fallen``, the simulator's own latched state.) (It once flipped BALANCING -> REST -> BALANCING every 5-15 ms, 70 mode
messages in a run, and replaced ``velocity`` with ``balance``.)
"""
import os
import signal
import time

import pytest

from ballbot_bringup.graph_run import GraphRun

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_stopping_the_balance_controller_latches_watchdog_without_flapping(tmp_path):
    # timeouts well above what a loaded 2-core machine stalls one process for, so only
    # the stopped process trips them
    with GraphRun(rate=200.0, lockstep=False, legs_down=False, compose="false",
                  hw_params={"safety.watchdog_timeout": 0.3},
                  node_params={"state_estimator": {"imu_timeout_periods": 60}},
                  log_dir=tmp_path / "logs") as g:
        g.wait_started()
        g.advance(g.now() + 1.0)
        deadline = time.monotonic() + 20.0     # the start-up is over: balancing, motors on
        while (g.latest_status, g.latest_mode) != ("ok", "balance") and time.monotonic() < deadline:
            time.sleep(0.05)
        ok, msg = g.set_mode("velocity")
        assert ok, msg
        g.advance(g.now() + 0.5)
        before = len(g.rec.modes)
        assert g.latest_mode == "velocity"
        victim = next(c for c in g.group.children if c.name == "balance_controller")
        os.kill(victim.popen.pid, signal.SIGSTOP)
        try:
            deadline = time.monotonic() + 20.0
            while g.latest_status != "watchdog" and time.monotonic() < deadline:
                time.sleep(0.05)
            assert g.latest_status == "watchdog"
            time.sleep(3.0)                     # the legs deploy; the mode must stay put
            ok, msg = g.set_mode("balance")
            assert not ok and ("watchdog" in msg or "fallen" in msg), msg
            time.sleep(1.0)
            after = [m for _, m in g.rec.modes[before:]]
        finally:
            os.kill(victim.popen.pid, signal.SIGCONT)
    # motors off while balancing: the body tips over before the legs are down, so the
    # latched watchdog may be followed by 'fallen' -- and by nothing else
    assert after in (["watchdog"], ["watchdog", "fallen"]), after
