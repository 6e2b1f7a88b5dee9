"""The palette object and its file: exact round trip, clear refusals of bad files."""
import json

import numpy as np
import pytest

from ballbot_planner.domains import DomainDesign, make_policy, unit_shape
from ballbot_planner.palette import (FORMAT, Palette, PaletteError, load_palette,
                                     save_palette)
from ballbot_planner.prepares import prepares_relation
from ballbot_planner.primitives import cruise_trim, rest_trim

DESIGN = DomainDesign(unit_shape(0.25, 0.3, -0.2), 1.0, 0.5, unit_shape(0.4, 0.48, -0.2))


def _palette():
    record = {"accepted": True, "start_scale": 0.85, "samples": 10, "samples_total": 20,
              "worst_margin": 0.2, "worst_check": "goal", "attempts": []}
    policies = [make_policy(rest_trim("rest", 2.0), DESIGN, 0.85, record),
                make_policy(cruise_trim("cruise", 0.5, 1, 0.5), DESIGN, 0.7, record)]
    return Palette(policies, prepares_relation(policies), 0.5,
                   {"model": "ballbot_3d", "build": {"seed": 3}, "heldout": {"fraction": 1.0}})


def test_round_trip_is_exact(tmp_path):
    original = _palette()
    path = save_palette(original, tmp_path / "p.npz")
    loaded = load_palette(path)
    assert loaded.prepares == original.prepares and loaded.grid_step == 0.5
    assert loaded.info["build"] == {"seed": 3}
    for a, b in zip(original.policies, loaded.policies):
        assert (a.name, a.kind, a.verification) == (b.name, b.kind, b.verification)
        for field in ("t", "position", "velocity", "acceleration", "body_angles", "body_rates",
                      "body_accels", "domain", "outer_domain"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert loaded.successors(loaded.index("cruise")) == [(1, 0)]
    assert sorted(loaded.successors(0)) == [(0, r) for r in range(4)]


def _rewrite(path, out, header_edit=None, drop=None):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != drop}
    header = json.loads(str(arrays["header"]))
    if header_edit:
        header_edit(header)
    arrays["header"] = np.array(json.dumps(header))
    np.savez(out, **arrays)
    return out


@pytest.mark.parametrize("edit, drop, message", [
    (lambda h: h.update(format="something-else"), None, "format"),
    (lambda h: h.update(version=99), None, "version 99"),
    (None, "p1/scale", "lacks arrays"),
    (lambda h: h["policies"][0].update(kind="teleport"), None, "kind"),
    (lambda h: h.update(prepares=[[0, 5, 0]]), None, "out of range"),
])
def test_bad_files_are_refused_with_the_reason(tmp_path, edit, drop, message):
    good = save_palette(_palette(), tmp_path / "good.npz")
    bad = _rewrite(good, tmp_path / "bad.npz", edit, drop)
    with pytest.raises(PaletteError, match=message):
        load_palette(bad)


def test_not_a_palette(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(PaletteError, match="not a palette"):
        load_palette(junk)
    with pytest.raises(PaletteError, match="no palette file"):
        load_palette(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(PaletteError, match=f"not a {FORMAT}"):
        load_palette(tmp_path / "other.npz")
