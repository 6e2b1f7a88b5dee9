"""The motion-policy palette Pi(Sigma(d)) (thesis 5.2): building it and its file. ROS-free.

A :class:`Palette` holds the verified policies (``policies``, each in its own frame:
start at the origin, start trim along +x or rest) and the gracefully-prepares relation
``prepares``: (a, b, r) means policies[a] gracefully prepares policies[b] when b is
placed at a's end with heading a's heading + r quarter turns. The policy graph builds
its instance edges from exactly this list.

:func:`build_palette` designs Sigma(d) from ``config/palette.yaml`` (shape planner),
checks that every primitive has a gracefully composable successor, verifies every
policy's domains by closed-loop simulation (``verification``), keeps the accepted ones,
computes the relation, and runs the held-out check. The ``./ballbot palette build``
command passes it the real simulator.

File format (``.npz``, read without pickle), format name
``ballbot-motion-policy-palette``, version 1:

* ``header``: a 0-d string array holding JSON: ``format``, ``version``, ``grid_step``
  (m), ``model``, ``shape_map``, ``created`` (ISO 8601 UTC), ``build`` (settings, seed,
  samples, seconds, command), ``heldout`` (samples, reached, fraction, seed,
  per_policy), ``rejected`` (policies that failed verification: name and record),
  ``prepares`` ([[a, b, r], ...]) and ``policies``: one object per policy, in order,
  with ``name``, ``kind``, ``spec`` (its design entry and the planner's fit) and
  ``verification`` (accepted, start_scale, samples, samples_total, worst_margin,
  worst_check, attempts).
* per policy i (``p{i}/...``): ``t`` (N,) s; ``reference`` (N, 12): position (m),
  velocity (m/s), acceleration (m/s^2), body angles [roll, pitch] (rad), rates (rad/s),
  accelerations (rad/s^2), two columns each in that order; ``unit`` (4, 4) U,
  ``outer_unit`` (4, 4) U' and ``scale`` (N,) rho, with D(t_k) given by
  ``U / rho_k^2`` and D'(t_k) by ``U' / rho_k^2`` (domains module).

The palette shipped with the package, ``palettes/default.npz`` (``default_palette_path``),
is rebuilt by ``./ballbot palette build -o src/ballbot_planner/palettes/default.npz``.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import pathlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .domains import DomainDesign, domain_scales, scaled_shapes
from .policy import Ellipsoid, Placement, Policy, containment
from .prepares import policies_without_successor, policy_graph_cycle, prepares_relation
from .primitives import build_primitive_set, orphans
from .verification import VerificationSettings, heldout_check, verify_policies

__all__ = ["Palette", "PaletteError", "FORMAT", "VERSION", "save_palette", "load_palette",
           "default_palette_path", "load_default_palette", "load_design", "build_palette",
           "design_primitives"]

FORMAT = "ballbot-motion-policy-palette"
VERSION = 1
_REFERENCE = ("position", "velocity", "acceleration", "body_angles", "body_rates", "body_accels")


class PaletteError(ValueError):
    """A palette file or design that cannot be used (the text says why)."""


@dataclass
class Palette:
    policies: list[Policy]
    prepares: list[tuple[int, int, int]]
    grid_step: float
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.policies)
        self.prepares = [tuple(int(x) for x in e) for e in self.prepares]
        for a, b, r in self.prepares:
            if not (0 <= a < n and 0 <= b < n and 0 <= r < 4):
                raise PaletteError(f"prepares entry {(a, b, r)} out of range ({n} policies)")
        names = [p.name for p in self.policies]
        if len(set(names)) != n:
            raise PaletteError("policy names must be unique")

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.policies]

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no policy {name!r} in the palette") from None

    def chain(self, names, origin=(0.0, 0.0)) -> tuple[list[Policy], np.ndarray]:
        """Policies ``names`` placed end to end at heading +x from ``origin`` (m, map
        frame): the placed policies and the chain's end point."""
        placed, at = [], np.asarray(origin, float)
        for name in names:
            p = self.policies[self.index(name)]
            placed.append(Placement(p, tuple(at), 0).placed())
            at = at + p.displacement
        return placed, at

    def successors(self, i: int) -> list[tuple[int, int]]:
        """(b, r) for every policy b that policy i gracefully prepares at heading +r."""
        return [(b, r) for a, b, r in self.prepares if a == i]

    def without_successor(self) -> list[str]:
        return [self.policies[i].name for i in policies_without_successor(len(self.policies),
                                                                         self.prepares)]

    def cruise_cycle(self) -> list[tuple[int, int]] | None:
        """The shortest cycle (of two or more policies) through a constant-velocity trim
        in the (policy, heading) graph, or None."""
        cruise = {i for i, p in enumerate(self.policies) if p.kind == "cruise"}
        return policy_graph_cycle(self.prepares, cruise, min_length=2)


# ------------------------------------------------------------------------ file
def save_palette(palette: Palette, path) -> pathlib.Path:
    path = pathlib.Path(path)
    if path.suffix != ".npz":
        raise PaletteError(f"a palette file ends in .npz, got {path.name!r}")
    header = {"format": FORMAT, "version": VERSION, "grid_step": palette.grid_step,
              **{k: v for k, v in palette.info.items() if k not in ("format", "version")},
              "prepares": [list(e) for e in palette.prepares], "policies": []}
    arrays = {}
    for i, p in enumerate(palette.policies):
        U, U_outer, rho = domain_scales(p)
        header["policies"].append({"name": p.name, "kind": p.kind, "spec": p.spec,
                                   "verification": p.verification})
        arrays[f"p{i}/t"] = p.t
        arrays[f"p{i}/reference"] = np.hstack([getattr(p, f) for f in _REFERENCE])
        arrays[f"p{i}/unit"] = U
        arrays[f"p{i}/outer_unit"] = U_outer
        arrays[f"p{i}/scale"] = rho
    text = json.dumps(header, default=_json_default, sort_keys=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, header=np.array(text), **arrays)
    tmp.replace(path)
    return path


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def load_palette(path) -> Palette:
    """Read a palette file (module doc); PaletteError names what is wrong."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise PaletteError(f"no palette file at {path}")
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise PaletteError(f"{path}: not a palette file ({exc})") from exc
    with data:
        if "header" not in data.files:
            raise PaletteError(f"{path}: no header (not a {FORMAT} file)")
        try:
            header = json.loads(str(data["header"]))
        except json.JSONDecodeError as exc:
            raise PaletteError(f"{path}: header is not JSON ({exc})") from exc
        if header.get("format") != FORMAT:
            raise PaletteError(f"{path}: format {header.get('format')!r}, expected {FORMAT!r}")
        if header.get("version") != VERSION:
            raise PaletteError(f"{path}: format version {header.get('version')!r}; this "
                               f"build reads version {VERSION}")
        policies = [_policy_from(data, i, entry, path)
                    for i, entry in enumerate(header.get("policies", []))]
    info = {k: v for k, v in header.items()
            if k not in ("format", "version", "grid_step", "prepares", "policies")}
    return Palette(policies, [tuple(e) for e in header.get("prepares", [])],
                   float(header["grid_step"]), info)


def _policy_from(data, i: int, entry: dict, path) -> Policy:
    keys = [f"p{i}/{k}" for k in ("t", "reference", "unit", "outer_unit", "scale")]
    missing = [k for k in keys if k not in data.files]
    if missing:
        raise PaletteError(f"{path}: policy {entry.get('name', i)!r} lacks arrays {missing}")
    t, ref, U, U_outer, rho = (np.asarray(data[k], dtype=float) for k in keys)
    n = t.size
    if ref.shape != (n, 12) or U.shape != (4, 4) or U_outer.shape != (4, 4) or rho.shape != (n,):
        raise PaletteError(f"{path}: policy {entry.get('name', i)!r}: array shapes do not agree")
    if np.any(rho <= 0) or containment(Ellipsoid(np.zeros(4), U),
                                       Ellipsoid(np.zeros(4), U_outer)).level > 1 + 1e-9:
        raise PaletteError(f"{path}: policy {entry.get('name', i)!r}: domain scales must be "
                           "positive with D inside D'")
    cols = {f: ref[:, 2 * j:2 * j + 2] for j, f in enumerate(_REFERENCE)}
    try:
        return Policy(entry["name"], entry["kind"], t, domain=scaled_shapes(U, rho),
                      outer_domain=scaled_shapes(U_outer, rho),
                      verification=entry.get("verification", {}), spec=entry.get("spec", {}),
                      **cols)
    except (KeyError, ValueError) as exc:
        raise PaletteError(f"{path}: policy {i}: {exc}") from exc


def default_palette_path() -> pathlib.Path:
    """``palettes/default.npz`` of the package: next to the source (a symlink install
    or PYTHONPATH), else in the installed share directory."""
    here = pathlib.Path(__file__).resolve().parent.parent / "palettes" / "default.npz"
    if here.is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        share = pathlib.Path(get_package_share_directory("ballbot_planner"))
        candidate = share / "palettes" / "default.npz"
        if candidate.is_file():
            return candidate
    except Exception:  # ament index absent or package not installed there
        pass
    return here


def load_default_palette() -> Palette:
    return load_palette(default_palette_path())


# ------------------------------------------------------------------------ building
def load_design() -> dict:
    from ballbot_dynamics.config import load_yaml

    return load_yaml("ballbot_planner", "palette.yaml")


def design_primitives(design: dict | None = None, planner=None, only: set | None = None):
    """Sigma(d) of the design (default ``palette.yaml``), planned; PaletteError when a
    primitive has no gracefully composable successor."""
    design = load_design() if design is None else design
    if planner is None:
        from ballbot_dynamics import load_model

        from .shape_planner import ShapePlanner

        planner = ShapePlanner(load_model(design["model"]),
                               sample_period=float(design["sample_period"]))
    prims = build_primitive_set(design, planner, only)
    lonely = orphans(prims)
    if lonely and only is None:
        raise PaletteError(f"primitives without a gracefully composable successor: {lonely}")
    return prims


def build_palette(simulate: Callable, executor, settings: VerificationSettings | None = None,
                  design: dict | None = None, primitives=None, only: set | None = None,
                  log: Callable[[str], None] | None = None) -> Palette:
    """Design, verify and relate the palette (module doc). ``simulate`` is the
    closed-loop simulator (``verification`` module doc), ``executor`` a
    ``concurrent.futures`` executor; ``primitives`` skips the design step, ``only``
    builds a partial palette of the design entries with these names."""
    design = load_design() if design is None else design
    settings = settings or VerificationSettings.from_config(design["verification"])
    say = log or (lambda _m: None)
    if primitives is None:
        primitives = design_primitives(design, only=only)
        say(f"designed {len(primitives)} primitives")
    domain = DomainDesign.from_config(design["domains"])
    verified = verify_policies(primitives, domain, simulate, settings, executor, log)
    accepted = [p for p in verified if p.verification["accepted"]]
    rejected = [{"name": p.name, "verification": p.verification} for p in verified
                if not p.verification["accepted"]]
    prepares = prepares_relation(accepted)
    say(f"{len(accepted)} policies accepted, {len(rejected)} rejected; "
        f"{len(prepares)} gracefully-prepares pairs")
    held = heldout_check(accepted, simulate, settings, executor)
    say(f"held-out check: {held.reached}/{held.samples} reached G inside D' "
        f"({100 * held.fraction:.2f} %)")
    total = int(sum(p.verification["samples_total"] for p in verified))
    info = {"model": design["model"], "shape_map": design.get("shape_map", "thesis"),
            "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "build": {"seed": settings.seed, "partial": sorted(only) if only else None, "samples_per_attempt": settings.samples,
                      "samples_total": total, "heldout_seed": settings.heldout_seed,
                      "settings": dataclasses.asdict(settings), "domains": design["domains"]},
            "heldout": held.as_dict(), "rejected": rejected}
    return Palette(accepted, prepares, float(design["grid_step"]), info)

