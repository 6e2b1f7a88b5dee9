"""Verification of motion-policy domains by closed-loop simulation (thesis 5.2.2). ROS-free.

The simulator is injected: ``simulate(policy, start_offset, seed)`` runs the full model
with the control stack tracking ``policy``'s reference from t = 0 for its duration,
starting balancing upright at ``sigma(0) + start_offset`` (offset (dx, dy, dvx, dvy),
policy frame, m and m/s), with noise seeded by ``seed``, and returns a run with ``t``
(M,) s, ``z`` (M, 4) the true (x, y, x', y') in the policy frame, ``lean`` (M,) body lean
from vertical (rad) and ``fallen``. (ballbot_planner may not import the simulator;
``ballbot_bringup.closed_loop.simulate_policy`` is the real one.) It must be picklable
(a module-level function or a ``functools.partial`` of one) for process pools and Dask.

A sample passes when the run never leaves D'(t), ends in G and keeps the lean under
``lean_limit`` (the balancing controller's region) without falling. Its *margin* is the
smallest of ``1 - sqrt(max level in D')``, ``1 - sqrt(level in G)`` and
``1 - max lean / lean_limit``: the fraction of the domain's radius (or of the lean
limit) left at the tightest point; negative when it fails.

Verification asks more of a sample than passing: its margin must be at least
``accept_margin``. A finite sample of S cannot see every start, and the starts it
misses fail near the samples that only just passed; keeping a margin on every sample
keeps the unseen starts inside as well. The held-out check judges plain passing.

The campaign (:func:`verify_policies`) runs in rounds: every policy not yet decided
gets ``samples`` fresh start states in its S (the 8 principal-axis ends first, then a
``boundary_fraction`` on the boundary and the rest inside) at its current start scale;
a policy whose samples all pass with ``accept_margin`` to spare is accepted; otherwise
its start scale shrinks by ``shrink`` (never below the goal scale) and it is tried
again, up to ``max_attempts``, after which it is rejected. Every sample's start and
noise seed derive from (seed, policy index, attempt, sample index) and each round is
decided only when all its samples are in, so the outcome does not depend on the
executor, the number of workers or the completion order: a local process pool and a
Dask cluster give identical results. :func:`heldout_check` draws fresh uniform starts
in the accepted start sets with another seed.

Executors: any ``concurrent.futures.Executor``; :func:`open_executor` gives a local
process pool (default), an in-process thread (``workers=0``) or the executor of a
``dask.distributed`` client for a scheduler address.
"""
from __future__ import annotations

import contextlib
import math
import time
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .domains import DomainDesign, make_policy, sample_offsets
from .policy import Policy

__all__ = ["VerificationSettings", "SampleResult", "evaluate_run", "sample_seed",
           "draw_starts", "run_samples", "verify_policies", "heldout_check", "HeldOut",
           "open_executor", "CampaignError"]

CHECKS = ("outer", "goal", "lean")


class CampaignError(RuntimeError):
    """A simulation failed with an exception (the text names the policy and sample)."""


@dataclass(frozen=True)
class VerificationSettings:
    """``palette.yaml`` ``verification`` (see there for units and meanings)."""
    samples: int = 30
    seed: int = 0
    boundary_fraction: float = 0.5
    shrink: float = 0.85
    max_attempts: int = 6
    lean_limit: float = 0.2
    accept_margin: float = 0.0     # fraction of the radius every accepted sample keeps
    heldout_samples: int = 1000
    heldout_seed: int = 1
    chunk: int = 4                 # samples per executor task

    def __post_init__(self):
        if self.samples < 1 or self.max_attempts < 1 or self.chunk < 1:
            raise ValueError("samples, max_attempts and chunk must be >= 1")
        if not 0.0 < self.shrink < 1.0:
            raise ValueError(f"shrink must be in (0, 1), got {self.shrink}")
        if not self.lean_limit > 0:
            raise ValueError(f"lean_limit must be positive, got {self.lean_limit}")
        if not 0.0 <= self.accept_margin < 1.0:
            raise ValueError(f"accept_margin must be in [0, 1), got {self.accept_margin}")
        if self.heldout_samples < 0:
            raise ValueError("heldout_samples must be >= 0")
        if self.seed == self.heldout_seed:
            raise ValueError("the held-out check needs a seed other than the verification's")

    @classmethod
    def from_config(cls, cfg: dict, **overrides) -> "VerificationSettings":
        names = cls.__dataclass_fields__
        unknown = set(cfg) - set(names)
        if unknown:
            raise ValueError(f"unknown verification settings {sorted(unknown)}")
        values = {k: cfg[k] for k in cfg}
        values.update({k: v for k, v in overrides.items() if v is not None})
        types = {"samples": int, "seed": int, "max_attempts": int, "heldout_samples": int,
                 "heldout_seed": int, "chunk": int}
        return cls(**{k: types.get(k, float)(v) for k, v in values.items()})


@dataclass(frozen=True)
class SampleResult:
    """The outcome of one closed-loop run from one start state."""
    policy: int
    attempt: int            # -1: held-out
    index: int
    offset: tuple           # (dx, dy, dvx, dvy) m, m/s
    seed: int
    outer_level: float      # max over the run of the level in D'(t) (inside: <= 1)
    goal_level: float       # level of the final state in G
    max_lean: float         # rad
    fallen: bool
    margin: float           # module doc
    worst_check: str        # which of CHECKS set the margin

    @property
    def in_outer(self) -> bool:
        return self.outer_level <= 1.0 and not self.fallen

    @property
    def reached_goal(self) -> bool:
        return self.goal_level <= 1.0 and not self.fallen

    @property
    def passed(self) -> bool:
        return self.in_outer and self.reached_goal and self.margin >= 0.0


def _interp_rows(t_query: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation of (N, ...) ``values`` at ``t_query`` (clamped)."""
    k = np.clip(np.searchsorted(t, t_query, side="right") - 1, 0, len(t) - 2)
    w = np.clip((t_query - t[k]) / (t[k + 1] - t[k]), 0.0, 1.0)
    shape = (-1,) + (1,) * (values.ndim - 1)
    return values[k] * (1.0 - w).reshape(shape) + values[k + 1] * w.reshape(shape)


def evaluate_run(policy: Policy, run, lean_limit: float) -> dict:
    """The levels, lean and margin of one run (module doc); ValueError for a run that
    does not cover the policy's duration or has the wrong shapes."""
    t = np.asarray(run.t, dtype=float)
    z = np.asarray(run.z, dtype=float)
    lean = np.asarray(run.lean, dtype=float)
    if t.ndim != 1 or z.shape != (t.size, 4) or lean.shape != t.shape or t.size < 2:
        raise ValueError(f"run of {policy.name}: need t (M,), z (M, 4), lean (M,); got "
                         f"{t.shape}, {z.shape}, {lean.shape}")
    period = float(np.median(np.diff(t)))
    if abs(t[0]) > 0.5 * period or abs(t[-1] - policy.duration) > 1.5 * period:
        raise ValueError(f"run of {policy.name} covers [{t[0]:.3f}, {t[-1]:.3f}] s, the "
                         f"policy lasts {policy.duration:.3f} s")
    fallen = bool(run.fallen) or not (np.all(np.isfinite(z)) and np.all(np.isfinite(lean)))
    if fallen:
        return {"outer_level": math.inf, "goal_level": math.inf, "max_lean": math.inf,
                "fallen": True, "margin": -math.inf, "worst_check": "lean"}
    sigma = np.hstack([policy.position, policy.velocity])
    e = z - _interp_rows(t, policy.t, sigma)
    P_outer = _interp_rows(t, policy.t, policy.outer_domain)
    outer = float(np.max(np.einsum("ni,nij,nj->n", e, P_outer, e)))
    goal = float(policy.goal_set.level(z[-1]))
    max_lean = float(np.max(np.abs(lean)))
    margins = {"outer": 1.0 - math.sqrt(outer), "goal": 1.0 - math.sqrt(goal),
               "lean": 1.0 - max_lean / lean_limit}
    worst = min(margins, key=margins.get)
    return {"outer_level": outer, "goal_level": goal, "max_lean": max_lean, "fallen": False,
            "margin": float(margins[worst]), "worst_check": worst}


def sample_seed(*key: int) -> int:
    """A 63-bit seed from integer key parts (the same key, the same seed, anywhere)."""
    return int(np.random.SeedSequence([int(k) for k in key]).generate_state(2, np.uint64)[0] >> 1)


def draw_starts(policy: Policy, n: int, seed: int, key: Sequence[int], boundary_fraction: float,
                axes_first: bool) -> tuple[np.ndarray, list[int]]:
    """(offsets (n, 4), noise seeds) for ``n`` starts in ``policy``'s S, from ``key``."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), *map(int, key)]))
    offsets = sample_offsets(policy.domain[0], n, rng, boundary_fraction, axes_first)
    seeds = [sample_seed(seed, *key, i) for i in range(n)]
    return offsets, seeds


def run_samples(simulate: Callable, policy: Policy, policy_index: int, attempt: int,
                jobs: Sequence[tuple[int, np.ndarray, int]], lean_limit: float) -> list[SampleResult]:
    """Simulate and judge the (index, offset, seed) ``jobs`` of one policy (one executor
    task)."""
    out = []
    for index, offset, seed in jobs:
        try:
            run = simulate(policy, np.asarray(offset, dtype=float), int(seed))
            judged = evaluate_run(policy, run, lean_limit)
        except Exception as exc:  # name the sample: the traceback of a worker is remote
            raise CampaignError(f"policy {policy.name} (#{policy_index}), attempt {attempt}, "
                                f"sample {index} (offset {np.round(offset, 4).tolist()}, "
                                f"seed {seed}): {type(exc).__name__}: {exc}") from exc
        out.append(SampleResult(policy_index, attempt, int(index),
                                tuple(float(x) for x in offset), int(seed), **judged))
    return out


def _run_all(executor: Executor, simulate, tasks: list[tuple[Policy, int, int, list]],
             lean_limit: float, chunk: int) -> dict[tuple[int, int], list[SampleResult]]:
    """Submit every (policy, index, attempt, jobs) in chunks; results by (index, attempt),
    in sample order whatever the completion order."""
    futures = []
    for policy, index, attempt, jobs in tasks:
        for lo in range(0, len(jobs), chunk):
            futures.append(executor.submit(run_samples, simulate, policy, index, attempt,
                                           jobs[lo:lo + chunk], lean_limit))
    results: dict[tuple[int, int], list[SampleResult]] = {}
    try:
        for f in futures:
            for r in f.result():
                results.setdefault((r.policy, r.attempt), []).append(r)
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    for v in results.values():
        v.sort(key=lambda r: r.index)
    return results


def _summary(results: list[SampleResult], scale: float, accept_margin: float) -> dict:
    """One attempt's record; ``passed`` counts the samples that passed with
    ``accept_margin`` to spare."""
    worst = min(results, key=lambda r: r.margin)
    return {"start_scale": float(scale), "samples": len(results),
            "passed": int(sum(r.passed and r.margin >= accept_margin for r in results)),
            "worst_margin": float(worst.margin), "worst_check": worst.worst_check,
            "worst_sample": worst.index,
            "max_outer_level": float(max(r.outer_level for r in results)),
            "max_goal_level": float(max(r.goal_level for r in results)),
            "max_lean": float(max(r.max_lean for r in results))}


def verify_policies(primitives: Sequence, design: DomainDesign, simulate: Callable,
                    settings: VerificationSettings, executor: Executor,
                    log: Callable[[str], None] | None = None) -> list[Policy]:
    """Verify every primitive's policy (module doc); returns the policies in order with
    their final domains and ``verification`` = {accepted, start_scale, samples (of the
    accepted attempt), samples_total, worst_margin, worst_check, attempts: [...]}."""
    n = len(primitives)
    scales = [design.start_scale] * n
    attempts: list[list[dict]] = [[] for _ in range(n)]
    status = ["pending"] * n
    for attempt in range(settings.max_attempts):
        pending = [i for i in range(n) if status[i] == "pending"]
        if not pending:
            break
        started = time.perf_counter()
        tasks = []
        for i in pending:
            policy = make_policy(primitives[i], design, scales[i])
            offsets, seeds = draw_starts(policy, settings.samples, settings.seed, (i, attempt),
                                         settings.boundary_fraction, axes_first=True)
            tasks.append((policy, i, attempt, list(zip(range(len(seeds)), offsets, seeds))))
        results = _run_all(executor, simulate, tasks, settings.lean_limit, settings.chunk)
        for i in pending:
            summary = _summary(results[(i, attempt)], scales[i], settings.accept_margin)
            attempts[i].append(summary)
            if summary["passed"] == summary["samples"]:
                status[i] = "accepted"
            elif scales[i] <= design.goal_scale * (1 + 1e-12) or attempt + 1 >= settings.max_attempts:
                status[i] = "rejected"
            else:
                scales[i] = max(scales[i] * settings.shrink, design.goal_scale)
        if log:
            done = sum(s != "pending" for s in status)
            log(f"round {attempt + 1}: {len(pending)} policies x {settings.samples} samples "
                f"in {time.perf_counter() - started:.1f} s; decided {done}/{n} "
                f"({status.count('accepted')} accepted, {status.count('rejected')} rejected)")
    out = []
    for i, prim in enumerate(primitives):
        last = attempts[i][-1]
        verification = {"accepted": status[i] == "accepted", "start_scale": scales[i],
                        "samples": last["samples"],
                        "samples_total": int(sum(a["samples"] for a in attempts[i])),
                        "worst_margin": last["worst_margin"], "worst_check": last["worst_check"],
                        "accept_margin": settings.accept_margin,
                        "seed": settings.seed, "attempts": attempts[i]}
        final_scale = last["start_scale"]
        out.append(make_policy(prim, design, final_scale, verification))
    return out


@dataclass
class HeldOut:
    """The held-out check: fresh uniform starts in every accepted S, another seed."""
    samples: int
    reached: int            # reached G without leaving D'(t) (and did not fall)
    lean_ok: int            # kept the lean under the limit as well
    seed: int
    per_policy: dict = field(default_factory=dict)   # name -> [samples, reached]
    worst_margin: float = math.nan

    @property
    def fraction(self) -> float:
        return self.reached / self.samples if self.samples else math.nan

    def as_dict(self) -> dict:
        return {"samples": self.samples, "reached": self.reached, "fraction": self.fraction,
                "lean_ok": self.lean_ok, "seed": self.seed, "worst_margin": self.worst_margin,
                "per_policy": self.per_policy}


def heldout_check(policies: Sequence[Policy], simulate: Callable, settings: VerificationSettings,
                  executor: Executor, samples: int | None = None) -> HeldOut:
    """``samples`` (default ``settings.heldout_samples``) uniform starts in the start sets
    of ``policies``, spread evenly (the first ones get one more when it does not divide),
    seeded by ``settings.heldout_seed``."""
    total = settings.heldout_samples if samples is None else int(samples)
    m = len(policies)
    if m == 0 or total == 0:
        return HeldOut(0, 0, 0, settings.heldout_seed)
    tasks = []
    for i, policy in enumerate(policies):
        k = total // m + (1 if i < total % m else 0)
        if k == 0:
            continue
        offsets, seeds = draw_starts(policy, k, settings.heldout_seed, (i, 1_000_003), 0.0,
                                     axes_first=False)
        tasks.append((policy, i, -1, list(zip(range(k), offsets, seeds))))
    results = _run_all(executor, simulate, tasks, settings.lean_limit, settings.chunk)
    flat = [r for v in results.values() for r in v]
    per = {}
    for i, policy in enumerate(policies):
        rs = results.get((i, -1), [])
        per[policy.name] = [len(rs), int(sum(r.in_outer and r.reached_goal for r in rs))]
    reached = [r for r in flat if r.in_outer and r.reached_goal]
    return HeldOut(len(flat), len(reached), int(sum(r.passed for r in flat)),
                   settings.heldout_seed, per, float(min(r.margin for r in flat)))


@contextlib.contextmanager
def open_executor(workers: int | None = None, scheduler: str | None = None):
    """A ``concurrent.futures`` executor for the campaign.

    ``scheduler``: the address of a ``dask.distributed`` scheduler (e.g.
    ``tcp://10.0.0.5:8786``): the client's executor, so every task runs on the
    cluster's workers. Otherwise local processes: ``workers`` of them (default: every
    CPU), started with ``spawn`` (no inherited threads or locks); ``workers=0`` runs
    the tasks in one thread of this process.
    """
    if scheduler:
        from distributed import Client

        client = Client(scheduler)
        try:
            yield client.get_executor(pure=False)
        finally:
            client.close()
        return
    if workers == 0:
        with ThreadPoolExecutor(max_workers=1) as ex:
            yield ex
        return
    import multiprocessing
    import os

    n = workers or os.cpu_count() or 1
    with ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn")) as ex:
        yield ex

