"""The push campaign's core: seeded push cases in the closed loop, run in parallel,
and the survival statistics (``bench/push_campaign.py`` writes the figures).

A case is a push of |F| N for a duration (s) in a direction (deg, map frame) at a
height (m above the ball centre) while standing (station keeping in ``balance``) or
moving (``velocity`` mode at ``MOVE_SPEED`` in a random direction); it survives when
hw_sim never reports ``fallen`` within ``AFTER`` s after the push ends. Cases run on a
``concurrent.futures.ProcessPoolExecutor`` (this module is importable by the workers),
or with ``BALLBOT_DASK_SCHEDULER`` set on that ``dask.distributed`` cluster's executor.
"""
from __future__ import annotations

import concurrent.futures as cf
import math
import os
from pathlib import Path

import numpy as np

REFERENCE_IMPULSE = 310.0 * 0.2          # N s: the largest push the graph bench survived
SETTLE = 2.0                             # s balancing before anything happens
AFTER = 4.0                              # s after the push ends to count a fall
MOVE_SPEED = 0.5                         # m/s, the moving start
MOVE_LEAD = 3.0                          # s of motion before the push
SECTORS = 8
BIN = 10.0                               # N s


def cases(n: int, seed: int = 19) -> list[dict]:
    """``n`` seeded push cases (half standing, half moving)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        out.append({"case": i, "seed": int(rng.integers(0, 2**31 - 1)),
                    "force_N": float(rng.uniform(0.0, 400.0)),
                    "duration_s": float(rng.uniform(0.05, 0.5)),
                    "direction_deg": float(rng.uniform(0.0, 360.0)),
                    "height_m": float(rng.uniform(0.3, 1.3)),
                    "moving": bool(i % 2),
                    "move_direction_deg": float(rng.uniform(0.0, 360.0))})
    return out


def run_case(case: dict) -> dict:
    """One push in the closed loop; the case with ``survived``, ``impulse_Ns`` and the
    peak lean (deg)."""
    from ballbot_bringup.closed_loop import CmdVel, Mode, Push, simulate

    a = math.radians(case["direction_deg"])
    f, d = case["force_N"], case["duration_s"]
    events = []
    t_push = SETTLE
    if case["moving"]:
        m = math.radians(case["move_direction_deg"])
        events.append((SETTLE, Mode("velocity")))
        t_push = SETTLE + MOVE_LEAD
        t_end = t_push + d + AFTER
        for t in np.arange(SETTLE, t_end, 0.1):
            events.append((float(t), CmdVel(MOVE_SPEED * math.cos(m), MOVE_SPEED * math.sin(m))))
    else:
        t_end = t_push + d + AFTER
    events.append((t_push, Push(f * math.cos(a), f * math.sin(a), d, case["height_m"])))
    log = simulate(t_end, seed=case["seed"], events=events)
    pushed = [e for e in log.events if e[1] == "hw_sim" and e[2].startswith("pushing")]
    if not pushed:
        raise RuntimeError(f"case {case['case']}: push not applied: {log.events}")
    after = log.t >= t_push
    return {**case, "impulse_Ns": f * d, "survived": not log.fallen,
            "peak_lean_deg": float(np.degrees(log.lean()[after].max())) if after.any() else math.nan}


def _executor():
    address = os.environ.get("BALLBOT_DASK_SCHEDULER")
    if address:
        from dask.distributed import Client
        return Client(address).get_executor()
    return cf.ProcessPoolExecutor(max_workers=os.cpu_count() or 1)


def run_cases(todo: list[dict]) -> list[dict]:
    with _executor() as ex:
        return list(ex.map(run_case, todo, chunksize=4))


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of k successes in n trials."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, c - h), min(1.0, c + h)


def survival_curve(results: list[dict], top: float = 200.0) -> list[dict]:
    """Per BIN N s of impulse: cases, survived, probability and its Wilson interval."""
    curve = []
    for lo in np.arange(0.0, top, BIN):
        inside = [r for r in results if lo <= r["impulse_Ns"] < lo + BIN]
        k = sum(r["survived"] for r in inside)
        low, high = wilson(k, len(inside))
        curve.append({"impulse_low_Ns": float(lo), "impulse_high_Ns": float(lo + BIN),
                      "cases": len(inside), "survived": k,
                      "probability": k / len(inside) if inside else math.nan,
                      "ci95": [low, high]})
    return curve


def half_survival_impulse(curve: list[dict]) -> float:
    """Impulse (N s) where the binned survival first falls below 0.5 (interpolated)."""
    pts = [((c["impulse_low_Ns"] + c["impulse_high_Ns"]) / 2, c["probability"])
           for c in curve if c["cases"]]
    for (x0, p0), (x1, p1) in zip(pts, pts[1:]):
        if p0 >= 0.5 > p1:
            return x0 + (p0 - 0.5) / (p0 - p1) * (x1 - x0)
    return math.inf if pts and pts[-1][1] >= 0.5 else math.nan


def by_direction(results: list[dict]) -> list[dict]:
    """Per 45 deg sector: the largest impulse survived and the smallest that fell."""
    out = []
    width = 360.0 / SECTORS
    for s in range(SECTORS):
        lo = s * width - width / 2
        inside = [r for r in results if (r["direction_deg"] - lo) % 360.0 < width]
        ok = [r["impulse_Ns"] for r in inside if r["survived"]]
        bad = [r["impulse_Ns"] for r in inside if not r["survived"]]
        out.append({"direction_deg": s * width, "cases": len(inside),
                    "largest_survived_Ns": max(ok) if ok else math.nan,
                    "smallest_fallen_Ns": min(bad) if bad else math.nan})
    return out


def plot(panels: list[dict], path: Path) -> None:
    """Survival against impulse with Wilson 95 % bars: one panel per {name: curve}."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4), squeeze=False)
    for ax, curves in zip(axes[0], panels):
        for name, curve in curves.items():
            c = [b for b in curve if b["cases"]]
            x = [(b["impulse_low_Ns"] + b["impulse_high_Ns"]) / 2 for b in c]
            p = [b["probability"] for b in c]
            lo = [max(0.0, b["probability"] - b["ci95"][0]) for b in c]
            hi = [max(0.0, b["ci95"][1] - b["probability"]) for b in c]
            ax.errorbar(x, p, yerr=[lo, hi], marker="o", capsize=2, label=name)
        ax.axvline(REFERENCE_IMPULSE, color="k", ls="--", lw=1,
                   label="310 N x 0.2 s at the CoM survived on the graph")
        ax.set_xlabel("impulse |F| x duration (N s)")
        ax.set_ylabel("survival probability")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Push campaign: closed loop, ballbot_3d at 200 Hz")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
