"""The verification driver: judging runs, sampling start sets, the accept / shrink / retry
campaign, determinism across executors (local processes, a Dask LocalCluster) and the
held-out check.

The simulator here is a fake whose outcome the test sets: the error to the reference
decays from the start offset, except from starts whose position offset exceeds
``tolerated`` metres, where it grows (the run leaves D'). It is no physics model; the
real closed-loop simulator is tested in ballbot_bringup.
"""
import functools
import math
from dataclasses import dataclass

import numpy as np
import pytest

from ballbot_planner.domains import DomainDesign, make_policy, sample_offsets, unit_shape
from ballbot_planner.primitives import cruise_trim, rest_trim
from ballbot_planner.verification import (CampaignError, VerificationSettings, evaluate_run,
                                          heldout_check, open_executor, verify_policies)

DESIGN = DomainDesign(unit_shape(0.25, 0.25), 1.0, 0.5, unit_shape(0.4, 0.4))
PERIOD = 0.005


@dataclass
class FakeRun:
    t: np.ndarray
    z: np.ndarray
    lean: np.ndarray
    fallen: bool
    body_angles: np.ndarray


def fake_simulate(policy, start_offset, seed, noise=True, tolerated=0.2, rate=2.0,
                  lean=0.02, explode_on=None):
    """z(t) = sigma(t) + e(t): e decays at ``rate`` (1/s) from the offset, or grows
    linearly when |offset position| > ``tolerated``; 1 mm noise from ``seed``."""
    if explode_on is not None and policy.name == explode_on:
        raise RuntimeError("simulator crashed")
    n = int(round(policy.duration / PERIOD))
    t = np.linspace(0.0, policy.duration, n + 1)
    sigma = np.hstack([policy.position, policy.velocity])
    ref = np.column_stack([np.interp(t, policy.t, c) for c in sigma.T])
    e0 = np.asarray(start_offset, dtype=float)
    if np.linalg.norm(e0[:2]) > tolerated:
        e = e0[None] * (1.0 + 2.0 * t)[:, None]
    else:
        e = e0[None] * np.exp(-rate * t)[:, None]
    if noise:
        e = e + np.random.default_rng(seed).normal(scale=1e-3, size=e.shape)
    return FakeRun(t, ref + e, np.full(t.size, lean), False, np.zeros((t.size, 2)))


def _prims():
    return [rest_trim("rest", 2.0), cruise_trim("cruise_slow", 0.5, 1, 0.5),
            cruise_trim("cruise_fast", 1.25, 3, 0.5)]


SETTINGS = VerificationSettings(samples=10, seed=7, heldout_samples=30, heldout_seed=8)


def _record(policies):
    return [(p.name, p.verification) for p in policies]


# ------------------------------------------------------------------ judging one run
def _run(policy, error_fn, lean=0.02, fallen=False, duration=None):
    duration = policy.duration if duration is None else duration
    t = np.linspace(0.0, duration, int(round(duration / PERIOD)) + 1)
    sigma = np.column_stack([np.interp(t, policy.t, c)
                             for c in np.hstack([policy.position, policy.velocity]).T])
    return FakeRun(t, sigma + error_fn(t), np.full(t.size, lean), fallen, np.zeros((t.size, 2)))


def test_a_run_is_judged_against_d_prime_g_and_the_lean():
    policy = make_policy(cruise_trim("c", 0.5, 2, 0.5), DESIGN)
    # start on the S boundary in x, decay into G
    good = evaluate_run(policy, _run(policy, lambda t: np.outer(np.exp(-2 * t), [0.25, 0, 0, 0])), 0.2)
    assert good["outer_level"] == pytest.approx(1 / 1.6 ** 2, rel=1e-3)
    assert good["goal_level"] == pytest.approx((0.25 * math.exp(-4) / 0.125) ** 2, rel=1e-3)
    assert good["margin"] > 0
    # a bump mid-run beyond D' (0.4 m at t = 1 s, where D' has shrunk to 0.283 m)
    bump = evaluate_run(policy, _run(policy, lambda t: np.outer(
        0.4 * np.exp(-((t - 1.0) / 0.1) ** 2), [1, 0, 0, 0])), 0.2)
    assert bump["outer_level"] > 1 and bump["worst_check"] == "outer"
    # no decay: inside D' all along but not in G at the end
    stuck = evaluate_run(policy, _run(policy, lambda t: np.outer(np.ones_like(t), [0.2, 0, 0, 0])), 0.2)
    assert stuck["outer_level"] < 1 < stuck["goal_level"] and stuck["worst_check"] == "goal"
    leaning = evaluate_run(policy, _run(policy, lambda t: np.zeros((t.size, 4)), lean=0.25), 0.2)
    assert leaning["margin"] == pytest.approx(1 - 0.25 / 0.2) and leaning["worst_check"] == "lean"
    fallen = evaluate_run(policy, _run(policy, lambda t: np.zeros((t.size, 4)), fallen=True), 0.2)
    assert fallen["fallen"] and fallen["margin"] == -math.inf
    with pytest.raises(ValueError, match="covers"):
        evaluate_run(policy, _run(policy, lambda t: np.zeros((t.size, 4)), duration=1.0), 0.2)


def test_start_samples_fill_the_ellipsoid():
    U = unit_shape(0.25, 0.4, -0.3)
    rng = np.random.default_rng(0)
    e = sample_offsets(U, 4008, rng, boundary_fraction=0.5, axes_first=True)
    level = np.einsum("ni,ij,nj->n", e, U, e)
    assert np.all(level <= 1 + 1e-12)
    assert np.allclose(level[:8], 1.0)                         # the axis ends
    assert np.allclose(level[8:2008], 1.0)                     # half of the rest on the boundary
    # uniform in 4D volume: the radius^4 = level^2 is uniform on [0, 1]
    assert np.mean(level[2008:] ** 2) == pytest.approx(0.5, abs=0.03)
    assert np.abs(e[2008:].mean(axis=0)).max() < 0.02


# ------------------------------------------------------------------ the campaign
def test_failing_starts_shrink_the_start_set_until_every_sample_passes():
    with open_executor(workers=0) as ex:
        policies = verify_policies(_prims(), DESIGN, fake_simulate, SETTINGS, ex)
    for p in policies:
        v = p.verification
        # axis ends at 0.25 m and 0.2125 m exceed the tolerated 0.2 m; 0.18 m passes
        assert v["accepted"] and v["start_scale"] == pytest.approx(0.85 ** 2)
        assert [a["passed"] == a["samples"] for a in v["attempts"]] == [False, False, True]
        assert v["samples"] == 10 and v["samples_total"] == 30 and v["worst_margin"] > 0
        assert p.start_set.half_axes_xy() == pytest.approx([0.25 * 0.85 ** 2] * 2)
        assert p.goal_set.half_axes_xy() == pytest.approx([0.125] * 2)


def test_an_accept_margin_shrinks_start_sets_that_only_just_pass():
    # slow decay: the final error is what G's margin measures, and it scales with S
    slow = functools.partial(fake_simulate, rate=0.5, tolerated=1.0)
    plain = VerificationSettings(samples=10, seed=3, heldout_seed=4)
    strict = VerificationSettings(samples=10, seed=3, heldout_seed=4, accept_margin=0.3)
    with open_executor(workers=0) as ex:
        loose = verify_policies(_prims(), DESIGN, slow, plain, ex)
        tight = verify_policies(_prims(), DESIGN, slow, strict, ex)
    assert any(p.verification["accepted"] and p.verification["worst_margin"] < 0.3 for p in loose)
    for a, b in zip(loose, tight):
        assert b.verification["start_scale"] <= a.verification["start_scale"], a.name
        if b.verification["accepted"]:
            assert b.verification["worst_margin"] >= 0.3, b.name
    assert any(b.verification["start_scale"] < a.verification["start_scale"]
               for a, b in zip(loose, tight))
    with pytest.raises(ValueError, match="accept_margin"):
        VerificationSettings(accept_margin=1.0)


def test_a_policy_that_never_passes_is_rejected_at_the_goal_scale():
    never = functools.partial(fake_simulate, tolerated=0.0)
    with open_executor(workers=0) as ex:
        policies = verify_policies(_prims()[:1], DESIGN, never, SETTINGS, ex)
    v = policies[0].verification
    assert not v["accepted"]
    scales = [a["start_scale"] for a in v["attempts"]]
    assert scales[-1] == pytest.approx(DESIGN.goal_scale) or len(scales) == SETTINGS.max_attempts
    assert all(b < a for a, b in zip(scales, scales[1:]))


def test_too_slow_convergence_fails_on_the_goal_set():
    slow = functools.partial(fake_simulate, rate=0.1, tolerated=1.0)
    settings = VerificationSettings(samples=10, seed=1, max_attempts=2, heldout_seed=2)
    with open_executor(workers=0) as ex:
        v = verify_policies(_prims()[1:2], DESIGN, slow, settings, ex)[0].verification
    assert not v["accepted"] and v["worst_check"] == "goal"


def test_a_crashing_simulator_names_the_sample():
    crash = functools.partial(fake_simulate, explode_on="cruise_slow")
    with open_executor(workers=0) as ex, pytest.raises(CampaignError, match="cruise_slow.*sample 0"):
        verify_policies(_prims(), DESIGN, crash, SETTINGS, ex)


def test_process_pool_and_workers_give_identical_results():
    with open_executor(workers=0) as ex:
        serial = verify_policies(_prims(), DESIGN, fake_simulate, SETTINGS, ex)
    with open_executor(workers=2) as ex:
        pooled = verify_policies(_prims(), DESIGN, fake_simulate, SETTINGS, ex)
    assert _record(serial) == _record(pooled)
    another = VerificationSettings(samples=10, seed=8, heldout_seed=9)
    with open_executor(workers=0) as ex:
        reseeded = verify_policies(_prims(), DESIGN, fake_simulate, another, ex)
    assert _record(reseeded) != _record(serial)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_local_result():
    distributed = pytest.importorskip("distributed")
    with open_executor(workers=0) as ex:
        local = verify_policies(_prims(), DESIGN, fake_simulate, SETTINGS, ex)
        held_local = heldout_check(local, fake_simulate, SETTINGS, ex)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with open_executor(scheduler=cluster.scheduler_address) as ex:
            remote = verify_policies(_prims(), DESIGN, fake_simulate, SETTINGS, ex)
            held_remote = heldout_check(remote, fake_simulate, SETTINGS, ex)
    assert _record(local) == _record(remote)
    assert held_local.as_dict() == held_remote.as_dict()


def test_heldout_check_counts_fresh_starts():
    with open_executor(workers=0) as ex:
        policies = verify_policies(_prims(), DESIGN, fake_simulate, SETTINGS, ex)
        held = heldout_check(policies, fake_simulate, SETTINGS, ex)
        assert held.samples == 30 and held.fraction == 1.0
        assert sorted(v[0] for v in held.per_policy.values()) == [10, 10, 10]
        # with a simulator that tolerates less than the accepted start sets, some fail
        picky = functools.partial(fake_simulate, tolerated=0.12)
        worse = heldout_check(policies, picky, SETTINGS, ex, samples=200)
    assert 0.0 < worse.fraction < 1.0 and worse.samples == 200


def test_settings_are_validated():
    with pytest.raises(ValueError, match="seed"):
        VerificationSettings(seed=3, heldout_seed=3)
    with pytest.raises(ValueError, match="shrink"):
        VerificationSettings(shrink=1.2)
    with pytest.raises(ValueError, match="unknown"):
        VerificationSettings.from_config({"sampels": 3})
