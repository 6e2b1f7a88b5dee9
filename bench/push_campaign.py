"""The push campaign (``./ballbot bench push_campaign``): survival against impulse.

Seeded random pushes in the one-process closed loop (``closed_loop.simulate``, ballbot_3d
at 200 Hz, IMU noise and friction on; bitwise deterministic per case), run in parallel
by ``ballbot_bringup.push_campaign`` on a ``concurrent.futures.ProcessPoolExecutor`` (or,
with ``BALLBOT_DASK_SCHEDULER`` set to a ``dask.distributed`` scheduler address, on that
cluster's executor):

* magnitude U(0, 400) N, duration U(0.05, 0.5) s, direction U(0, 360) deg (map frame),
  height U(0.3, 1.3) m above the ball centre; half from standing (station keeping in
  ``balance``), half while moving (``velocity`` mode at 0.5 m/s in a random direction,
  cmd_vel repeated every 0.1 s, the push 3 s after the start of the motion);
* a case survives when hw_sim never reports ``fallen`` within 4 s after the push ends.

Impulse alone does not decide survival: the height matters most (a push near the ball
centre moves the robot, one high on the body tips it), so the curves are also split
below, at and above the body's CoM height.

Figures: the survival probability against impulse (|F| * duration, N s) per 10 N s bin
with Wilson 95 % intervals, standing and moving (``bench/results/push_campaign.png``,
``push_campaign_curve.json``); the impulse of 50 % survival (linear interpolation of the
binned curve); the largest impulse survived in each of 8 direction sectors, against the
reference figure: 310 N for 0.2 s (62 N s along +x at the CoM) survived on the node graph
(``bench/results/control_scenarios.json``, push@200Hz).

``quick``: 40 cases (a smoke test of the bench).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from ballbot_bringup.push_campaign import (REFERENCE_IMPULSE, by_direction, cases,
                                           half_survival_impulse, plot, run_cases,
                                           survival_curve, BIN)

from ballbot_dynamics.params import load_params

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
HEIGHT_BAND = 0.15           # m: "at the CoM" is within this of the body CoM height l


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    return x


def run(quick: bool = False) -> list[dict]:
    n = 40 if quick else 520
    results = run_cases(cases(n))
    standing = [r for r in results if not r["moving"]]
    moving = [r for r in results if r["moving"]]
    com = load_params("ballbot_3d")["l"]
    low = [r for r in results if r["height_m"] < com - HEIGHT_BAND]
    near = [r for r in results if abs(r["height_m"] - com) <= HEIGHT_BAND]
    high = [r for r in results if r["height_m"] > com + HEIGHT_BAND]
    curves = {"all": survival_curve(results), "standing": survival_curve(standing),
              "moving": survival_curve(moving),
              f"below the CoM (< {com - HEIGHT_BAND:.2f} m)": survival_curve(low),
              f"at the CoM ({com:.2f} +- {HEIGHT_BAND:g} m)": survival_curve(near),
              f"above the CoM (> {com + HEIGHT_BAND:.2f} m)": survival_curve(high)}
    sectors = by_direction(results)
    suffix = ".quick" if quick else ""
    names = list(curves)
    plot([{k: curves[k] for k in names[:3]}, {k: curves[k] for k in names[3:]}],
         RESULTS / f"push_campaign{suffix}.png")
    (RESULTS / f"push_campaign_curve{suffix}.json").write_text(json.dumps(_json_safe(
        {"cases": n, "bin_Ns": BIN, "reference_impulse_Ns": REFERENCE_IMPULSE,
         "curves": curves, "by_direction": sectors, "results": results}), indent=1) + "\n")
    like_reference = [r for r in standing if abs(r["impulse_Ns"] - REFERENCE_IMPULSE) <= 10.0
                      and abs(r["height_m"] - com) <= HEIGHT_BAND]
    out = [
        {"metric": "pushes", "value": float(n), "unit": "cases", "target": 500.0,
         "better": "higher", "note": f"{len(standing)} standing, {len(moving)} moving; "
                                     f"{sum(r['survived'] for r in results)} survived"},
    ]
    for name, group in (("all", results), ("standing", standing), ("moving", moving),
                        ("below_com", low), ("at_com", near), ("above_com", high)):
        key = {"below_com": 3, "at_com": 4, "above_com": 5}.get(name)
        curve = curves[list(curves)[key]] if key is not None else curves[name]
        out.append({"metric": f"{name}.half_survival_impulse_Ns",
                    "value": half_survival_impulse(curve), "unit": "N s", "target": None,
                    "better": "higher",
                    "note": "impulse where the binned survival probability falls below 0.5"})
        ok = [r["impulse_Ns"] for r in group if r["survived"]]
        out.append({"metric": f"{name}.largest_survived_impulse_Ns",
                    "value": max(ok) if ok else math.nan, "unit": "N s",
                    "target": REFERENCE_IMPULSE, "better": "higher",
                    "note": "target: the 62 N s (310 N, 0.2 s) the graph survived"})
    for s in sectors:
        out.append({"metric": f"direction_{int(s['direction_deg']):03d}deg.largest_survived_impulse_Ns",
                    "value": s["largest_survived_Ns"], "unit": "N s", "target": REFERENCE_IMPULSE,
                    "better": "higher",
                    "note": f"{s['cases']} cases within +-22.5 deg; smallest fallen "
                            f"{s['smallest_fallen_Ns']:.1f} N s"})
    out.append({"metric": "standing_at_com.survival_near_62Ns", "value":
                (sum(r["survived"] for r in like_reference) / len(like_reference))
                if like_reference else math.nan,
                "unit": "1", "target": None, "better": "higher",
                "note": f"{len(like_reference)} standing cases with impulse 52-72 N s within "
                        f"{HEIGHT_BAND:g} m of the CoM height (any direction and duration; the "
                        "graph's 310 N x 0.2 s was along +x at the CoM)"})
    return out


if __name__ == "__main__":
    for rec in run(quick=True):
        print(rec)
