"""The policy data model: exact quarter-turn placement of states and domains."""
import numpy as np
import pytest

from ballbot_planner.policy import Ellipsoid, Placement, Policy, rotation, state_rotation


def _line(n=11, v=0.5):
    t = np.linspace(0.0, 1.0, n)
    pos = np.stack([v * t, np.zeros(n)], 1)
    vel = np.tile([v, 0.0], (n, 1))
    z = np.zeros((n, 2))
    P = np.tile(np.diag([100.0, 25.0, 4.0, 1.0]), (n, 1, 1))
    return Policy("cruise", "cruise", t, pos, vel, z, z, z, z, P, 0.5 * P)


def test_quarter_turns_are_exact():
    assert np.array_equal(rotation(1) @ [1.0, 0.0], [0.0, 1.0])
    assert np.array_equal(rotation(4), np.eye(2))
    T = state_rotation(3)
    assert np.array_equal(T @ T.T, np.eye(4))


def test_placement_rotates_motion_and_domain_together():
    p = Placement(_line(), (2.0, 1.0), 1)
    assert np.allclose(p.position()[-1], [2.0, 1.5])
    assert np.allclose(p.velocity()[0], [0.0, 0.5])
    G = p.D(len(p.policy.t) - 1)
    # the narrow axis (x, P=100) of the policy frame is the y axis after a quarter turn
    assert np.allclose(G.half_axes_xy(), [0.2, 0.1])
    z_in = G.center + [0.15, 0.0, 0.0, 0.0]
    z_out = G.center + [0.0, 0.15, 0.0, 0.0]
    assert G.contains(z_in) and not G.contains(z_out)


def test_lean_rotates_with_the_motion():
    pol = _line()
    pol.body_angles[:] = [0.0, 0.1]         # pitch: leaning toward +x
    ang = Placement(pol, (0.0, 0.0), 1).body_angles()
    assert np.allclose(ang[0], [-0.1, 0.0])  # toward +y is a negative roll


def test_bad_policies_are_refused():
    good = _line()
    with pytest.raises(ValueError, match="kind"):
        Policy("x", "teleport", good.t, good.position, good.velocity, good.acceleration,
               good.body_angles, good.body_rates, good.body_accels, good.domain, good.outer_domain)
    bad = good.position.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="position"):
        Policy("x", "cruise", good.t, bad, good.velocity, good.acceleration,
               good.body_angles, good.body_rates, good.body_accels, good.domain, good.outer_domain)


def test_ellipsoid_levels_vectorized():
    E = Ellipsoid(np.zeros(4), np.eye(4))
    z = np.array([[0.5, 0, 0, 0], [2.0, 0, 0, 0]])
    assert list(E.contains(z)) == [True, False]


def test_placed_policy_is_the_placement_in_the_map_frame():
    pol = _line()
    pol.body_rates[:] = [0.0, 0.2]
    place = Placement(pol, (2.0, 1.0), 1)
    moved = place.placed()
    assert np.allclose(moved.position, place.position())
    assert np.allclose(moved.body_rates, place.body_rates())
    k = len(pol.t) - 1
    assert np.allclose(moved.D(k).shape, place.D(k).shape)
    assert np.allclose(moved.D(k).center, place.D(k).center)
