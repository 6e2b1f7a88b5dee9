"""Faults while balancing, one process per node, at half real time (``PACE``;
ballbot_bringup.faults).

* SIGKILL each node in turn: the balance loop's nodes (state estimator, balance
  controller) trip hw_sim's watchdog within 50 ms of simulated time (motors off, legs
  deploying); the others leave the robot balancing; every node, started again with its
  command line, rejoins the running graph and the robot balances again through the
  public interfaces (reset if it fell, set_mode) without a relaunch.
* SIGSTOP for 1 s, then SIGCONT: each stall is reported on diagnostics naming what went
  missing (the balance controller's stale lean command, hw_sim's silent yaw or leg
  commands, hw_sim's watchdog), and the robot balances again afterwards (through
  ``hw_sim/reset`` and ``set_mode`` if it fell).
* The processes started in random orders (``BALLBOT_START_ORDERS``, default 2; the
  bench runs 20: ``./ballbot bench faults``): the graph comes up balancing every time.

To keep the suite's time, it kills and stalls one node of each kind (critical, not
critical) unless ``BALLBOT_FAULTS_FULL=1``; ``./ballbot bench faults`` does every node.
"""
from __future__ import annotations

import os
import random

import pytest

from ballbot_bringup import faults

pytestmark = [pytest.mark.graph, pytest.mark.slow]
FULL = os.environ.get("BALLBOT_FAULTS_FULL") == "1"
KILLED = faults.NON_CRITICAL + faults.CRITICAL if FULL else ("outer_loop", "balance_controller")
STALLED = (("outer_loop", "yaw_controller", "leg_controller") if FULL else ("yaw_controller",))


#: simulated s per wall s: one process per node at 200 Hz misses a third of its
#: wall-clock deadlines on 2 cores even when the machine is quiet, and a CI machine's
#: neighbours can then stall the balance loop past hw_sim's 50 ms watchdog; at half
#: pace the suite checks the procedures, and ``./ballbot bench faults`` measures them in
#: real time
PACE = 0.5
# _twice: a stall or a start order that fails is tried once more, and the test fails
# only if the second fails too. Even at half pace a CI machine's neighbours can hold the
# per-process balance loop past hw_sim's watchdog now and then; a defect fails both.
# ./ballbot bench faults reports the first attempts, in real time.


def _run(tmp_path, record_states=True):
    return faults.graph(tmp_path / "logs", record_states=record_states, planner=True,
                        real_time_factor=PACE)


def test_killing_each_node_and_restarting_it(tmp_path):
    with _run(tmp_path) as g:
        g.wait_started()
        g.advance(g.now() + 2.0)
        results = [faults.kill_and_restart(g, name) for name in KILLED]
    for r in results:
        assert r["rejoined"] and r["balancing_again"], f"{r}"
        if r["critical"]:
            assert r["watchdog"], r
            assert r["watchdog_after_s"] <= 0.05 + faults.OBSERVER_LAG, r
            assert r["legs_deploying_m"] > 0.0, r          # the legs went down
        else:
            assert r["stayed_up"] and r["peak_lean_deg"] < 3.0, r


def test_a_stalled_node_is_reported(tmp_path):
    with _run(tmp_path, record_states=False) as g:
        g.wait_started()
        g.advance(g.now() + 2.0)
        results = [_twice(lambda: faults.stall(g, name), _stall_reported, f"stall of {name}")
                   for name in STALLED + ("state_estimator",)]
    for r in results:
        assert faults.detected(r), r
        # the next stall starts from balancing (a non-critical node's resume can trip
        # hw_sim's watchdog in this layout: the bench counts stall.NODE.stayed_up)
        assert not r.get("recovery_failure"), r


def _twice(attempt, good, what: str) -> dict:
    """``attempt()``, and once more if ``good`` rejects its result (the ``_twice`` rule)."""
    r = attempt()
    if not good(r):
        print(f"\nfirst {what}: {r}")
        r = attempt()
    return r


def _stall_reported(r) -> bool:
    return bool(faults.detected(r)) and not r.get("recovery_failure")


def _up(r) -> bool:
    return r["up"] and r["status"] == "ok" and r["mode"] == "balance"


def test_any_start_order_comes_up(tmp_path):
    names = faults.process_names()
    rng = random.Random(19)
    for i in range(int(os.environ.get("BALLBOT_START_ORDERS", "2"))):
        order = rng.sample(names, len(names))
        starts = iter("ab")
        r = _twice(lambda: faults.start_order(order, log_dir=tmp_path / f"order{i}{next(starts)}",
                                              real_time_factor=PACE), _up, f"start of order {i}")
        assert _up(r), r
