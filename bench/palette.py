"""Motion-policy palette benchmark (``./ballbot bench palette``).

* ``palette.verification.samples_per_s.processes_{1,2}``: closed-loop verification
  samples per wall second (``ballbot_bringup.closed_loop.simulate_policy``: the 3D
  model with the control stack, noise on, judged against the policy's domains) through
  the campaign's own task path (``verification.run_samples`` on a local process pool
  started with spawn), on 1 and 2 worker processes. The same fixed batch of 32 samples
  (policies of the shipped palette, starts in their S) for both; each pool is warmed up
  first (two tasks per worker: imports, model construction), so the figure is the
  steady-state rate a long build sees. ``...sim_s_per_s``: simulated seconds of
  policy per wall second. ``speedup_2_vs_1``: the ratio (at most 2 on 2 cores,
  lower when other jobs share them).
* ``palette.chain.*``: start_fast, cruise_fast and stop_fast chained in one closed-loop
  run (``closed_loop.simulate_policies``, from the start of the first, seed 0, noise
  on): the peak true speed (target: the thesis's 1.16 m/s or more), the peak body lean
  (target 7 deg or less; thesis 6.78 deg), and the reference's acceleration
  continuity: the largest jump at a switch (policy junction; 0 for gracefully
  composable policies) and the largest change between two consecutive reference
  samples anywhere in the chain (0.01 s apart: jerk x 0.01 s).
"""
from __future__ import annotations

import os
import time

import numpy as np


def _batch(palette, n: int):
    from ballbot_planner.verification import draw_starts

    names = ["cruise_slow", "start_medium", "turn_left_slow_tight", "stop_medium"]
    jobs = []
    for j in range(n):
        i = palette.index(names[j % len(names)])
        policy = palette.policies[i]
        offsets, seeds = draw_starts(policy, 1, 12345, (i, j), 0.5, axes_first=False)
        jobs.append((policy, i, offsets[0], seeds[0]))
    return jobs


def _throughput(jobs, workers: int) -> tuple[float, float]:
    from ballbot_bringup.closed_loop import simulate_policy
    from ballbot_planner.verification import open_executor, run_samples

    with open_executor(workers) as ex:
        # two tasks per worker: every worker has imported and built its models
        warm = [ex.submit(run_samples, simulate_policy, p, i, 0, [(0, o, s)], 0.2)
                for p, i, o, s in jobs[:2 * workers]]
        for f in warm:
            f.result()
        start = time.perf_counter()
        futures = [ex.submit(run_samples, simulate_policy, p, i, 0, [(k, o, s)], 0.2)
                   for k, (p, i, o, s) in enumerate(jobs)]
        for f in futures:
            f.result()
        wall = time.perf_counter() - start
    simulated = sum(p.duration for p, _, _, _ in jobs)
    return len(jobs) / wall, simulated / wall


def _chain(palette):
    from ballbot_bringup.closed_loop import simulate_policies

    placed, _ = palette.chain(("start_fast", "cruise_fast", "stop_fast"))
    run = simulate_policies(placed, np.zeros(4), 0, True)
    speed = float(np.max(np.linalg.norm(run.z[:, 2:], axis=1)))
    lean = float(np.degrees(np.max(run.lean)))
    jumps = [float(np.linalg.norm(a.acceleration[-1] - b.acceleration[0]))
             for a, b in zip(placed, placed[1:])]
    acc = np.concatenate([placed[0].acceleration] + [p.acceleration[1:] for p in placed[1:]])
    step = float(np.max(np.linalg.norm(np.diff(acc, axis=0), axis=1)))
    return speed, lean, max(jumps), step, run.fallen


def run(quick: bool = False) -> list[dict]:
    from ballbot_planner.palette import load_default_palette

    palette = load_default_palette()
    jobs = _batch(palette, 4 if quick else 32)
    records = []
    rates = {}
    for workers in (1, 2):
        per_s, sim_per_s = _throughput(jobs, workers)
        rates[workers] = per_s
        records += [
            {"metric": f"palette.verification.samples_per_s.processes_{workers}",
             "value": per_s, "unit": "1/s", "target": None, "better": "higher",
             "note": f"{len(jobs)} samples, {os.getloadavg()[0]:.1f} load average on "
                     f"{os.cpu_count()} cores"},
            {"metric": f"palette.verification.sim_s_per_s.processes_{workers}",
             "value": sim_per_s, "unit": "x", "target": None, "better": "higher"}]
    records.append({"metric": "palette.verification.speedup_2_vs_1",
                    "value": rates[2] / rates[1], "unit": "x", "target": None,
                    "better": "higher"})
    speed, lean, jump, step, fallen = _chain(palette)
    note = "fell" if fallen else "start_fast, cruise_fast, stop_fast; seed 0, noise on"
    records += [
        {"metric": "palette.chain.peak_speed", "value": speed, "unit": "m/s", "target": 1.16,
         "better": "higher", "note": note},
        {"metric": "palette.chain.peak_lean", "value": lean, "unit": "deg", "target": 7.0,
         "better": "lower", "note": "true body lean from vertical"},
        {"metric": "palette.chain.reference_acceleration_jump_at_switch", "value": jump,
         "unit": "m/s^2", "target": None, "better": "lower"},
        {"metric": "palette.chain.reference_acceleration_max_step", "value": step,
         "unit": "m/s^2", "target": None, "better": "lower",
         "note": "largest change between consecutive reference samples (0.01 s)"}]
    return records


if __name__ == "__main__":
    for r in run(quick="--quick" in os.sys.argv):
        print(f"{r['metric']:60s} {r['value']:10.4g} {r['unit']}  {r.get('note', '')}")
