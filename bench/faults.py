"""Faults on the real-time graph, one process per node (``./ballbot bench faults``).

``ballbot_bringup.faults`` (the same procedures as ``tests/test_faults.py``):

* ``kill.NODE.*``: SIGKILL of each node while balancing: for the balance loop's nodes
  the simulated time from the kill to hw_sim's watchdog (target <= 50 ms plus the
  observer's view lag), the legs deploying; for the others whether the robot stayed up
  and its peak lean; for all whether the restarted node rejoined (its own diagnostics
  again) and the robot balanced again without a relaunch;
* ``stall.NODE.detected``: SIGSTOP for 1 s, SIGCONT: reported on diagnostics;
  ``stall.NODE.stayed_up`` for the nodes the robot balances without: no fall over the
  stall and the resume;
* ``start_orders.up``: the processes started in 20 seeded random orders (``quick``: 3),
  0.3 s apart: how many came up balancing;
* ``join.watchdogs``, ``join.falls``: a participant from outside the stack (a bare rclpy
  node, as ``ros2 topic echo`` or RViz would be) joined the balancing graph and left, 20
  times (``quick``: 5): how often hw_sim's watchdog tripped or the robot fell.

Every process runs on the per-process layout's Fast DDS profile (``faults.graph``;
``FASTDDS_BUILTIN_TRANSPORTS=DEFAULT ./ballbot bench faults`` measures without it).
The estimator's IMU timeout is raised to 60 periods (its default, 4 periods = 20 ms, is
below what this loaded 2-core machine delays one delivery by); hw_sim's watchdog is its
default 50 ms.
"""
from __future__ import annotations

import math
import os
import random
import tempfile
from pathlib import Path

from ballbot_bringup import faults


def _graph(log_dir):
    return faults.graph(log_dir, planner=True)


def _recovery(k: dict) -> str:
    """How the robot came back after a kill and restart, in words."""
    if k["balancing_again"]:
        return "balancing again"
    if "lost_after_restart" in k:
        back = k["recovery_failure"] or "balancing after a reset"
        return f"not balancing 1 s after the restart ({k['lost_after_restart']}); {back}"
    return f"failed: {k['recovery_failure']}"


def run(quick: bool = False) -> list[dict]:
    if "ROS_DOMAIN_ID" not in os.environ:
        from ballbot_bringup.testing import reserve_domain_id
        os.environ["ROS_DOMAIN_ID"] = str(reserve_domain_id(101, 200))
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = []
    with tempfile.TemporaryDirectory(prefix="ballbot-faults-") as tmp:
        tmp = Path(tmp)
        with _graph(tmp / "kill") as g:
            g.wait_started()
            g.advance(g.now() + 2.0)
            kills = [faults.kill_and_restart(g, n) for n in faults.NON_CRITICAL + faults.CRITICAL]
        with _graph(tmp / "join") as g:
            g.wait_started()
            g.advance(g.now() + 2.0)
            joins = faults.participant_joins(g, count=5 if quick else 20)
        with _graph(tmp / "stall") as g:
            g.wait_started()
            g.advance(g.now() + 2.0)
            stalls = [faults.stall(g, n) for n in
                      ("outer_loop", "yaw_controller", "leg_controller", "state_estimator")]
        names = faults.process_names()
        rng = random.Random(19)
        orders = [faults.start_order(rng.sample(names, len(names)), log_dir=tmp / f"order{i}")
                  for i in range(3 if quick else 20)]
    for k in kills:
        tag = f"kill.{k['node']}"
        if k["critical"]:
            out.append({"metric": f"{tag}.watchdog_after_s", "value": k.get("watchdog_after_s", math.nan),
                        "unit": "s", "target": 0.05 + faults.OBSERVER_LAG, "better": "lower",
                        "note": f"legs at {k['legs_deploying_m']:.3f} m after 2 s, {k['hoofs_down']} hoofs "
                                f"down; status {k['status_after']}, mode {k['mode_after']}"})
        else:
            out.append({"metric": f"{tag}.stayed_up", "value": float(k["stayed_up"]), "unit": "1",
                        "target": 1.0, "better": "higher",
                        "note": f"peak lean {k['peak_lean_deg']:.2f} deg in 2 s after the kill"})
        out.append({"metric": f"{tag}.rejoined_and_balancing", "value":
                    float(k["rejoined"] and k["balancing_again"]), "unit": "1", "target": 1.0,
                    "better": "higher", "note": f"own diagnostics {k['rejoin_wall_s']:.1f} wall s "
                                                "after the restart; " + _recovery(k)})
    for s in stalls:
        found = faults.detected(s)
        out.append({"metric": f"stall.{s['node']}.detected", "value": float(found is not None),
                    "unit": "1", "target": 1.0, "better": "higher",
                    "note": (found or "not reported")[:200] + f"; status after {s['status_after']}"})
        if s["node"] in faults.CRITICAL:
            continue
        out.append({"metric": f"stall.{s['node']}.stayed_up", "value": float(s["stayed_up"]),
                    "unit": "1", "target": 1.0, "better": "higher",
                    "note": "no fall over the stall and its resume" + (
                        "" if s["stayed_up"] else
                        f"; back to balancing: {s.get('recovery_failure') or 'yes'}")})
    for what in ("watchdogs", "falls"):
        out.append({"metric": f"join.{what}", "value": float(joins[what]), "unit": "joins",
                    "target": 0.0, "better": "lower",
                    "note": f"of {joins['joins']} joins of a bare rclpy node for 2 wall s each"
                            + "".join(f"; recovery failed: {f}" for f in joins["recovery_failures"])})
    failed = [o for o in orders
              if not (o["up"] and o.get("status") == "ok" and o.get("mode") == "balance")]
    out.append({"metric": "start_orders.up", "value": float(len(orders) - len(failed)),
                "unit": "orders", "target": float(len(orders)), "better": "higher",
                "note": f"of {len(orders)} seeded random start orders, 0.3 s apart; slowest "
                        f"{max((o.get('up_wall_s', math.nan) for o in orders), default=math.nan):.1f} "
                        "wall s to the first simulated tick" + "".join(
                            f"; failed: {' '.join(o['order'])} -> status {o.get('status')}, "
                            f"mode {o.get('mode')}{', ' + o['error'] if 'error' in o else ''}"
                            for o in failed)})
    return out


if __name__ == "__main__":
    for rec in run(quick=True):
        print(rec)
