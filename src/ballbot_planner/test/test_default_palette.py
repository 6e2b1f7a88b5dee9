"""The palette shipped with the package (palettes/default.npz): what the navigator loads.

These check the built file against the issue's conditions: at least 39 policies on the
grid conventions, every one verified (all samples of its accepted attempt passed),
every primitive with a gracefully composable successor (checked by the function on
the stored references), every policy with a gracefully-prepared successor, a cycle
through the constant-velocity trims, the held-out fraction, and the fast straight.
"""
import numpy as np
import pytest

from ballbot_planner.palette import load_default_palette
from ballbot_planner.prepares import gracefully_prepares, place_after
from ballbot_planner.primitives import check_on_grid, orphans


@pytest.fixture(scope="module")
def palette():
    return load_default_palette()


def test_enough_policies_on_the_grid(palette):
    assert len(palette.policies) >= 39
    kinds = {p.kind for p in palette.policies}
    assert kinds == {"rest", "cruise", "maneuver"}
    cruise_speeds = {round(float(p.velocity[0, 0]), 3) for p in palette.policies
                     if p.kind == "cruise"}
    assert len(cruise_speeds) >= 2
    for p in palette.policies:
        check_on_grid(p, palette.grid_step)
        assert p.duration >= 1.0 - 1e-9


def test_every_policy_passed_all_its_samples(palette):
    for p in palette.policies:
        v = p.verification
        assert v["accepted"], p.name
        last = v["attempts"][-1]
        assert last["passed"] == last["samples"] == v["samples"] > 0, p.name
        assert v["worst_margin"] >= v["accept_margin"] >= 0.0, p.name
        assert v["samples_total"] == sum(a["samples"] for a in v["attempts"])
    build = palette.info["build"]
    assert build["samples_total"] >= sum(p.verification["samples_total"] for p in palette.policies)
    assert build["heldout_seed"] != build["seed"]


def test_composable_and_prepared_successors(palette):
    assert orphans(palette.policies) == []
    assert palette.without_successor() == []
    for a, b, r in palette.prepares[:: max(1, len(palette.prepares) // 60)]:
        assert gracefully_prepares(*place_after(palette.policies[a], palette.policies[b], r))
    cycle = palette.cruise_cycle()
    assert cycle is not None and len(cycle) >= 2
    assert any(palette.policies[i].kind == "cruise" for i, _ in cycle)


def test_heldout_is_drawn_apart_from_the_verification(palette):
    held = palette.info["heldout"]
    assert held["samples"] >= 1000
    assert held["seed"] == palette.info["build"]["heldout_seed"]
    assert sum(r for _, r in held["per_policy"].values()) == round(held["fraction"] * held["samples"])


def test_heldout_fraction_meets_the_target(palette):
    assert palette.info["heldout"]["fraction"] >= 0.99


def test_fast_straight_reference(palette):
    fast = palette.policies[palette.index("cruise_fast")]
    assert np.linalg.norm(fast.velocity[0]) >= 1.16
    names = {p.name for p in palette.policies}
    assert {"start_fast", "cruise_fast", "stop_fast"} <= names
    i, j, k = (palette.index(n) for n in ("start_fast", "cruise_fast", "stop_fast"))
    assert (i, j, 0) in palette.prepares and (j, k, 0) in palette.prepares
