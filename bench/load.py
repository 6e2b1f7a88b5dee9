"""The control loop under CPU load (``./ballbot bench load``).

The default real-time layout (``compose:=all``: hw_sim and the controllers in one
process, 200 Hz) balancing in place while 0, 1 and 2 CPU-hog processes run beside it
(``bench/control.py``'s ``Hog``: a busy loop each; the machine has 2 cores, so two hogs
take one core each away from everything else). For each load, over ``WALL`` wall seconds:

* ``hogsN.missed_fraction``: periods hw_sim integrated without the ball command that
  answers their sensors (``ball_cmd_late``) or ran more than a period after their
  wall-clock deadline (``deadline_misses``), over ``ball_cmd_periods`` (hw_sim's own
  counters, diagnostics "hw_sim: timing");
* ``hogsN.peak_lean_deg`` and ``hogsN.ball_distance_mm``: the balance quality in that
  window from the ground truth;
* ``hogsN.stayed_up``: 1 when hw_sim reported neither ``fallen`` nor ``watchdog``;
* the p99 round trip sensors -> ball command and hw_sim's achieved real-time factor in
  the notes.

``quick``: 5 wall s per load.
"""
from __future__ import annotations

from control import _realtime

WALL = 60.0


def run(quick: bool = False) -> list[dict]:
    wall = 5.0 if quick else WALL
    out = []
    for hogs in (0, 1, 2):
        m = _realtime("all", 200.0, wall, hogs, record_states=True)
        tag = f"hogs{hogs}"
        note = (f"{m['periods']:.0f} periods in {wall:g} wall s ({m['sim_s']:.1f} simulated s), "
                f"{hogs} CPU hog process(es): {m['late']:.0f} without their ball command, "
                f"{m['deadline']:.0f} past their deadline; p99 round trip "
                f"{m['latency_p99_ms']:.2f} ms; hw_sim at {m['rtf']:.3f}x real time")
        up = not (m["fallen"] or m["watchdog"])
        out += [
            {"metric": f"{tag}.missed_fraction", "value": m["missed"], "unit": "1",
             "target": 0.01, "better": "lower", "note": note},
            {"metric": f"{tag}.peak_lean_deg", "value": m["peak_lean_deg"], "unit": "deg",
             "target": 0.1 if hogs == 0 else None, "better": "lower",
             "note": f"{m['samples']} ground-truth samples"},
            {"metric": f"{tag}.ball_distance_mm", "value": m["ball_mm"], "unit": "mm",
             "target": 15.0 if hogs == 0 else None, "better": "lower",
             "note": "largest distance from the first sample of the window"},
            {"metric": f"{tag}.stayed_up", "value": float(up), "unit": "1", "target": 1.0,
             "better": "higher", "note": "no fallen, no watchdog from hw_sim"},
        ]
    return out


if __name__ == "__main__":
    for rec in run(quick=True):
        print(rec)
