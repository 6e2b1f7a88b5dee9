"""Exact ellipsoid containment and the gracefully-prepares relation (thesis 5.2.3)."""
from dataclasses import replace

import numpy as np
import pytest

from ballbot_planner.domains import DomainDesign, make_policy, unit_shape
from ballbot_planner.policy import Ellipsoid, containment
from ballbot_planner.prepares import (gracefully_prepares, place_after, policy_graph_cycle,
                                      prepares_relation)
from ballbot_planner.primitives import Primitive, cruise_trim, rest_trim
from ballbot_planner.trajectories import Nonic

DESIGN = DomainDesign(unit_shape(0.25, 0.25), 1.0, 0.5, unit_shape(0.4, 0.4))


def _boundary_max(inner: Ellipsoid, outer: Ellipsoid, n: int, rng) -> float:
    u = rng.standard_normal((n, 4))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w, V = np.linalg.eigh(inner.shape)
    return float(outer.level(inner.center + u @ (V / np.sqrt(w)).T).max())


def _random_spd(rng, scale):
    A = rng.standard_normal((4, 4))
    return scale * (A @ A.T + 0.3 * np.eye(4))


def test_containment_is_the_exact_maximum_for_any_centres():
    rng = np.random.default_rng(3)
    for trial in range(60):
        inner = Ellipsoid(rng.normal(size=4) * 0.3, _random_spd(rng, 1.0))
        centre = inner.center if trial % 4 == 0 else rng.normal(size=4) * 0.3
        outer = Ellipsoid(centre, _random_spd(rng, 0.3))
        c = containment(inner, outer)
        sampled = _boundary_max(inner, outer, 20000, rng)
        # no boundary point exceeds it, and it is attained at its witness on the boundary
        assert sampled <= c.level * (1 + 1e-9)
        assert inner.level(c.witness) == pytest.approx(1.0, abs=1e-8)
        assert outer.level(c.witness) == pytest.approx(c.level, rel=1e-9)


def test_s_lemma_certificate_holds_exactly_when_contained():
    rng = np.random.default_rng(5)
    seen = {True: 0, False: 0}
    for _ in range(200):
        inner = Ellipsoid(rng.normal(size=4) * 0.2, _random_spd(rng, 4.0))
        outer = Ellipsoid(rng.normal(size=4) * 0.2, _random_spd(rng, 0.2))
        c = containment(inner, outer)
        L = np.linalg.inv(np.linalg.cholesky(inner.shape)).T
        d = inner.center - outer.center
        M, g, k = L.T @ outer.shape @ L, L.T @ outer.shape @ d, d @ outer.shape @ d
        cert = np.block([[c.multiplier * np.eye(4) - M, -g[:, None]],
                         [-g[None, :], np.array([[1.0 - k - c.multiplier]])]])
        psd = np.linalg.eigvalsh(cert).min() >= -1e-9 * max(1.0, c.multiplier)
        assert psd == (c.level <= 1.0 + 1e-9)
        seen[psd] += 1
    assert seen[True] > 10 and seen[False] > 10


def test_a_thin_sliver_sticking_out_is_found_where_sampling_misses_it():
    outer = Ellipsoid(np.zeros(4), np.eye(4))
    # a needle along a skew direction, long enough to leave the unit ball by 0.1 %
    direction = np.array([1.0, 2.0, -1.0, 0.5]) / np.linalg.norm([1.0, 2.0, -1.0, 0.5])
    half = 1.001
    P = np.eye(4) / 1e-6 - np.outer(direction, direction) * (1 / 1e-6 - 1 / half ** 2)
    inner = Ellipsoid(np.zeros(4), P)
    sampled = _boundary_max(inner, outer, 2000, np.random.default_rng(0))
    assert sampled < 1.0                       # 2000 boundary samples all look inside
    exact = containment(inner, outer)
    assert exact.level == pytest.approx(half ** 2, rel=1e-9)
    assert not outer.contains_ellipsoid(inner)


def test_concentric_scaled_sets():
    U = unit_shape(0.25, 0.3, -0.4)
    small, big = Ellipsoid(np.ones(4), U / 0.5 ** 2), Ellipsoid(np.ones(4), U)
    assert containment(small, big).level == pytest.approx(0.25)
    assert containment(big, small).level == pytest.approx(4.0)


# ------------------------------------------------------------------ gracefully prepares
def _cruise(speed=0.5):
    return make_policy(cruise_trim("cruise", speed, 1, 0.5), DESIGN)


def _start(speed=0.5, duration=2.0):
    """rest -> speed along +x over one 0.5 m step, zero shape (the relation's logic does
    not need a planned shape)."""
    t = np.linspace(0.0, duration, int(round(duration / 0.01)) + 1)
    n = Nonic(duration, [0.0, 0.0], [0.5, 0.0], vT=[speed, 0.0])
    z = np.zeros((t.size, 2))
    prim = Primitive("start", "maneuver", t, n.evaluate(t, 0), n.evaluate(t, 1),
                     n.evaluate(t, 2), z, z.copy(), z.copy())
    prim.position[-1], prim.velocity[-1], prim.acceleration[-1] = [0.5, 0.0], [speed, 0.0], 0.0
    return make_policy(prim, DESIGN)


def test_trims_prepare_themselves_and_starts_prepare_cruise():
    cruise, rest, start = _cruise(), make_policy(rest_trim("rest", 2.0), DESIGN), _start()
    assert gracefully_prepares(*place_after(cruise, cruise, 0))
    assert not gracefully_prepares(*place_after(cruise, cruise, 1))   # turned 90 deg at speed
    assert all(gracefully_prepares(*place_after(rest, rest, r)) for r in range(4))
    assert gracefully_prepares(*place_after(rest, start, 3))
    assert gracefully_prepares(*place_after(start, cruise, 0))
    assert not gracefully_prepares(*place_after(cruise, start, 0))    # start needs rest


def test_goal_not_inside_start_fails_alone():
    big_goal = DomainDesign(DESIGN.unit, 1.0, 0.9, DESIGN.outer_unit)
    a = make_policy(cruise_trim("a", 0.5, 1, 0.5), big_goal)
    b = make_policy(cruise_trim("b", 0.5, 1, 0.5), DESIGN, start_scale=0.7)
    check = gracefully_prepares(*place_after(a, b, 0))
    assert check.failed == ["goal_in_start"]
    assert check.containment_level == pytest.approx((0.9 / 0.7) ** 2)


def test_acceleration_jump_fails_composability_alone():
    b = _cruise()
    acc = b.acceleration.copy()
    acc[0] = [0.05, 0.0]              # not a law input: only sigma' differs
    check = gracefully_prepares(*place_after(_cruise(), replace(b, acceleration=acc), 0))
    assert check.failed == ["composable"]
    assert check.mismatch["acceleration"] == pytest.approx(0.05)


@pytest.mark.parametrize("field", ["body_angles", "body_rates", "body_accels"])
def test_planned_shape_jump_fails_the_law_condition_alone(field):
    b = _cruise()
    shape = getattr(b, field).copy()
    shape[0] = [0.0, 0.01]
    check = gracefully_prepares(*place_after(_cruise(), replace(b, **{field: shape}), 0))
    assert check.failed == ["laws_agree"]


def test_a_position_gap_fails_composability_and_the_law():
    a, b = _cruise(), _cruise()
    first, second = place_after(a, b, 0)
    second = replace(second, origin=(second.origin[0] + 0.01, second.origin[1]))
    check = gracefully_prepares(first, second)
    assert not check.composable and not check.laws_agree and check.goal_in_start


def test_relation_and_cruise_cycle():
    rest = make_policy(rest_trim("rest", 2.0), DESIGN)
    policies = [rest, _start(), _cruise()]
    rel = prepares_relation(policies)
    assert set(rel) == {(0, 0, r) for r in range(4)} | {(0, 1, r) for r in range(4)} | \
        {(1, 2, 0), (2, 2, 0)}
    assert policy_graph_cycle(rel, {2}, min_length=1) == [(2, 0)]
    assert policy_graph_cycle(rel, {2}, min_length=2) is None    # cruise cannot come back
    # with a rest-to-rest step back, the heading graph has longer cycles through rest
    assert policy_graph_cycle(rel, {0}, min_length=2) is not None
