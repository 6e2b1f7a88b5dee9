"""Motion primitives and the primitive set Sigma(d) (thesis 5.2.1). ROS-free.

A motion primitive is a feasible reference: ball position, velocity and acceleration
(m, m/s, m/s^2) and the planned body shape ([roll, pitch] angles, rates, accelerations;
rad, rad/s, rad/s^2), sampled at times ``t`` (s, from 0), in its own frame: it starts
at the origin and its start trim heads along +x (or is rest).

* Trim primitives: rest (constant position) or cruise (constant velocity along +x),
  zero acceleration and zero shape. They can be cut to any duration; each is stored
  with a nominal one (a cruise trim: a whole number of grid steps).
* Maneuvers: a nonic (degree-9) desired position between two trim conditions (zero
  acceleration, jerk and snap at both ends, end velocity along a grid axis), run
  through the shape planner. The reference is the desired position and its
  derivatives (so the ends are exactly at grid points and trim velocities) with the
  planned shape, which must vanish with its rate and acceleration at both ends, or
  the junction with a trim would step the balancing controller's references:
  - the thesis's map q_s = K a (a = P_x^-1 p'') does so by itself (the nonic's a, a'
    and a'' vanish at the ends), but its feed-forward lags: in closed loop a start
    to 0.5 m/s ends 0.24 m/s behind;
  - the planner's second-order map q_s = K a + K2 a'' tracks far better (it inverts
    the non-minimum-phase zero dynamics) but its rate starts at K2 a''', which the
    nonic does not zero. So the palette (``palette.yaml`` ``shape_map:
    second_order``) takes the planner's optimised K and K2 and fades the K2 term in
    and out over ``shape_end_blend`` seconds at each end, q_s = K a + w(t) K2 a''
    with w a quintic smoothstep (w, w', w'' zero at the ends), so shape, rate and
    acceleration are exactly zero there; the price is part of the second-order
    term's benefit near the ends (a start to 0.5 m/s ends about 0.07 m/s behind
    instead of 0.01).

The set Sigma(d) is designed in the first quadrant (``palette.yaml`` ``primitives``):
every displacement is a whole multiple of d in x and y; a design entry with
``mirror: NAME`` also gives its image under y -> -y (a right turn from a left one).
Rotations by quarter turns are left to instantiation. :func:`composable` checks the
junction of two primitives (position, velocity and acceleration equal) and
:func:`orphans` lists the primitives without a gracefully composable successor.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .policy import Placement, Reference, rotation
from .trajectories import Nonic

__all__ = ["Primitive", "rest_trim", "cruise_trim", "maneuver", "build_primitive_set",
           "composable", "successors", "orphans", "junction_mismatch", "REFERENCE_FIELDS",
           "DESIGN_KINDS", "DesignError"]

#: sigma and sigma': what gracefully composable compares at a junction
REFERENCE_FIELDS = ("position", "velocity", "acceleration")
DESIGN_KINDS = ("rest", "cruise", "maneuver")
_AXES = {"+x": (1.0, 0.0), "+y": (0.0, 1.0), "-x": (-1.0, 0.0), "-y": (0.0, -1.0)}


class DesignError(ValueError):
    """A primitive design entry that cannot be built (the text names the entry)."""


@dataclass
class Primitive(Reference):
    """A feasible reference in its own frame (module doc). Arrays over N samples."""
    name: str
    kind: str                       # "rest", "cruise" or "maneuver"
    t: np.ndarray                   # (N,) s
    position: np.ndarray            # (N, 2) m
    velocity: np.ndarray            # (N, 2) m/s
    acceleration: np.ndarray        # (N, 2) m/s^2
    body_angles: np.ndarray         # (N, 2) rad [roll, pitch]
    body_rates: np.ndarray          # (N, 2) rad/s
    body_accels: np.ndarray         # (N, 2) rad/s^2
    spec: dict = field(default_factory=dict)

    @property
    def peak_speed(self) -> float:
        return float(np.max(np.linalg.norm(self.velocity, axis=1)))

    @property
    def peak_acceleration(self) -> float:
        return float(np.max(np.linalg.norm(self.acceleration, axis=1)))

    @property
    def peak_lean(self) -> float:
        """Largest planned body lean from vertical (rad, small-angle norm of roll, pitch)."""
        return float(np.max(np.linalg.norm(self.body_angles, axis=1)))

    def mirrored(self, name: str) -> "Primitive":
        """The image under y -> -y: y, y', y'' change sign, and so does the roll (the
        lean toward +y is -roll), the pitch does not."""
        flip = np.array([1.0, -1.0])
        shape_flip = np.array([-1.0, 1.0])
        spec = dict(self.spec, name=name, mirror_of=self.name)
        spec.pop("mirror", None)
        return replace(self, name=name, position=self.position * flip,
                       velocity=self.velocity * flip, acceleration=self.acceleration * flip,
                       body_angles=self.body_angles * shape_flip,
                       body_rates=self.body_rates * shape_flip,
                       body_accels=self.body_accels * shape_flip, spec=spec)


def _grid(duration: float, dt: float) -> np.ndarray:
    n = max(1, int(round(duration / dt)))
    return np.linspace(0.0, float(duration), n + 1)


def _trim(name: str, kind: str, t: np.ndarray, velocity: np.ndarray, spec: dict) -> Primitive:
    n = len(t)
    zero = np.zeros((n, 2))
    v = np.tile(np.asarray(velocity, dtype=float), (n, 1))
    return Primitive(name, kind, t, t[:, None] * v, v, zero, zero.copy(), zero.copy(),
                     zero.copy(), spec)


def rest_trim(name: str, duration: float, dt: float = 0.01, spec: dict | None = None) -> Primitive:
    """Constant position at the origin for the nominal ``duration`` (s)."""
    if not duration > 0:
        raise DesignError(f"{name}: a rest trim needs a positive duration, got {duration!r}")
    return _trim(name, "rest", _grid(duration, dt), np.zeros(2), dict(spec or {}))


def cruise_trim(name: str, speed: float, steps: int, d: float, dt: float = 0.01,
                spec: dict | None = None) -> Primitive:
    """Constant velocity ``speed`` (m/s) along +x over ``steps`` grid steps of ``d`` (m)."""
    if not (speed > 0 and int(steps) == steps and steps >= 1):
        raise DesignError(f"{name}: a cruise trim needs speed > 0 and a whole number of "
                          f"steps >= 1, got speed {speed!r}, steps {steps!r}")
    duration = steps * d / speed
    return _trim(name, "cruise", _grid(duration, dt), np.array([speed, 0.0]), dict(spec or {}))


def end_blend(t: np.ndarray, duration: float, tau: float):
    """(w, w', w''): 0 at both ends rising to 1 over ``tau`` s by a quintic smoothstep
    (value, first and second derivative zero at the ends)."""
    def step(x):
        x = np.clip(x, 0.0, 1.0)
        return (x ** 3 * (10 - 15 * x + 6 * x * x), 30 * x ** 2 * (1 - x) ** 2,
                60 * x * (1 - x) * (1 - 2 * x))
    a, ad, add = step(t / tau)
    b, bd, bdd = step((duration - t) / tau)
    return (a * b, (ad * b - a * bd) / tau,
            (add * b - 2.0 * ad * bd + a * bdd) / tau ** 2)


def maneuver(name: str, planner, duration: float, displacement, start_speed: float,
             end_velocity, shape_map: str = "second_order", blend: float = 0.2,
             spec: dict | None = None) -> Primitive:
    """A nonic from the trim (origin, ``start_speed`` along +x) to the trim
    (``displacement``, ``end_velocity``), with the shape ``planner`` plans for it.

    ``planner`` is a ``ShapePlanner`` of the 3D model (body-only shape [roll, pitch]);
    the reference keeps the desired motion and takes the planned shape: the thesis map
    as planned, or the second-order map with its K2 term faded over ``blend`` s at the
    ends (module doc). The planner's fit (SSE, largest predicted-vs-desired error)
    goes into ``spec``.
    """
    disp = np.asarray(displacement, dtype=float)
    v_end = np.asarray(end_velocity, dtype=float)
    desired = Nonic(float(duration), np.zeros(2), disp, v0=[float(start_speed), 0.0], vT=v_end)
    plan = planner.plan(desired, shape_map=shape_map)
    if tuple(plan.shape_names) != ("phi_x", "phi_y"):
        raise DesignError(f"{name}: the planner's shape is {plan.shape_names}, expected "
                          "the body's [phi_x, phi_y] (roll, pitch)")
    t = np.asarray(plan.t, dtype=float)
    qs, qsd, qsdd = (np.asarray(a, dtype=float) for a in (plan.qs, plan.qsd, plan.qsdd))
    if plan.shape_map == "second_order":
        if not 0.0 < blend <= 0.5 * duration:
            raise DesignError(f"{name}: shape_end_blend must be in (0, duration / 2], got {blend}")
        # the K2 term K2 a'' and its derivatives (a = P_x^-1 p''), faded by w
        B = [desired.evaluate(t, k) @ planner.P_x_inv.T @ np.asarray(plan.K2, float).T
             for k in (4, 5, 6)]
        w, wd, wdd = (x[:, None] for x in end_blend(t, duration, blend))
        qs = qs - (1.0 - w) * B[0]
        qsd = qsd - (1.0 - w) * B[1] + wd * B[0]
        qsdd = qsdd - (1.0 - w) * B[2] + 2.0 * wd * B[1] + wdd * B[0]
    d = [desired.evaluate(t, k) for k in range(3)]
    # the boundary conditions hold to rounding (1e-15); make the trim ends exact
    d[0][0], d[0][-1] = 0.0, disp
    d[1][0], d[1][-1] = [float(start_speed), 0.0], v_end
    d[2][0], d[2][-1] = 0.0, 0.0
    fit = {"shape_map": plan.shape_map, "planner_sse": float(plan.sse),
           "planner_max_error": float(plan.max_error)}
    if plan.shape_map == "second_order":
        fit["shape_end_blend"] = float(blend)
    return Primitive(name, "maneuver", t, d[0], d[1], d[2], qs, qsd, qsdd,
                     dict(spec or {}, **fit))


# ------------------------------------------------------------------------ the set Sigma(d)
def _speed(value, speeds: dict, where: str) -> float:
    if value in (0, 0.0, "rest", None):
        return 0.0
    if isinstance(value, str):
        if value not in speeds:
            raise DesignError(f"{where}: unknown speed {value!r} (speeds: {sorted(speeds)})")
        return float(speeds[value])
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise DesignError(f"{where}: speed must be a positive number or a speed name, got {value!r}")
    return v


def _entry_primitive(entry: dict, design: dict, planner) -> Primitive:
    name = entry.get("name")
    if not name:
        raise DesignError(f"primitive entry without a name: {entry}")
    kind = entry.get("kind", "maneuver")
    if kind not in DESIGN_KINDS:
        raise DesignError(f"{name}: kind must be one of {DESIGN_KINDS}, got {kind!r}")
    d, dt, speeds = float(design["grid_step"]), float(design["sample_period"]), design["speeds"]
    spec = {k: v for k, v in entry.items()}
    if kind == "rest":
        return rest_trim(name, float(entry["duration"]), dt, spec)
    if kind == "cruise":
        return cruise_trim(name, _speed(entry["speed"], speeds, name), entry["steps"], d, dt, spec)
    steps = entry.get("steps")
    if not (isinstance(steps, (list, tuple)) and len(steps) == 2
            and all(int(s) == s for s in steps)):
        raise DesignError(f"{name}: steps must be two whole numbers [kx, ky], got {steps!r}")
    if steps[0] < 0 or steps[1] < 0:
        raise DesignError(f"{name}: designed in the first quadrant: steps must be >= 0, "
                          f"got {steps}")
    v0 = _speed(entry.get("from", 0), speeds, name)
    v1 = _speed(entry.get("to", 0), speeds, name)
    heading = entry.get("heading", "+x")
    if heading not in _AXES:
        raise DesignError(f"{name}: heading must be one of {list(_AXES)}, got {heading!r}")
    v_end = v1 * np.asarray(_AXES[heading])
    duration = float(entry["duration"])
    if not (math.isfinite(duration) and duration > 0):
        raise DesignError(f"{name}: duration must be positive, got {entry['duration']!r}")
    return maneuver(name, planner, duration, d * np.asarray(steps, float), v0, v_end,
                    design.get("shape_map", "second_order"),
                    float(design.get("shape_end_blend", 0.2)), spec)


def build_primitive_set(design: dict, planner, only: set | None = None) -> list[Primitive]:
    """Sigma(d) from the ``palette.yaml`` design: every entry, then its mirror image
    after it (``mirror: NAME``). Checks the grid and the minimum duration.

    ``only``: build just the entries with these names (and their mirrors), for tests.
    """
    out: list[Primitive] = []
    names: set[str] = set()
    min_duration = float(design.get("min_duration", 1.0))
    for entry in design["primitives"]:
        if only is not None and entry.get("name") not in only:
            continue
        prim = _entry_primitive(entry, design, planner)
        group = [prim]
        if entry.get("mirror"):
            group.append(prim.mirrored(str(entry["mirror"])))
        for p in group:
            if p.name in names:
                raise DesignError(f"primitive name {p.name!r} used twice")
            names.add(p.name)
            check_on_grid(p, float(design["grid_step"]))
            if p.duration < min_duration - 1e-9:
                raise DesignError(f"{p.name}: lasts {p.duration:.3f} s, under the minimum "
                                  f"{min_duration} s")
            out.append(p)
    return out


def check_on_grid(p: Primitive, d: float, tol: float = 1e-9) -> None:
    """The instantiation conventions: start at the origin heading +x (or at rest), end at
    a whole multiple of ``d`` in x and y, end velocity along a grid axis."""
    if np.max(np.abs(p.position[0])) > tol:
        raise DesignError(f"{p.name}: does not start at the origin ({p.position[0]})")
    v0 = p.velocity[0]
    if abs(v0[1]) > tol or v0[0] < -tol:
        raise DesignError(f"{p.name}: the start trim must head along +x or be rest, "
                          f"got velocity {v0}")
    steps = p.displacement / d
    if np.max(np.abs(steps - np.round(steps))) > 1e-6:
        raise DesignError(f"{p.name}: displacement {p.displacement} m is not a whole "
                          f"multiple of d = {d} m")
    v1 = p.velocity[-1]
    if min(abs(v1[0]), abs(v1[1])) > tol:
        raise DesignError(f"{p.name}: the end velocity {v1} is not along a grid axis")
    for name in ("acceleration", "body_angles", "body_rates", "body_accels"):
        ends = getattr(p, name)[[0, -1]]
        if np.max(np.abs(ends)) > 1e-6:
            raise DesignError(f"{p.name}: {name} is not zero at the trim ends ({ends.tolist()})")


# ------------------------------------------------------------------------ composition
def junction_mismatch(first: Placement, second: Placement, fields=REFERENCE_FIELDS) -> dict:
    """|difference| of each reference ``field`` between the end of ``first`` and the start
    of ``second`` (map frame; m, m/s, m/s^2, rad ...): both placements of a policy or a
    primitive."""
    out = {}
    for name in fields:
        a = getattr(first, name)()[-1]
        b = getattr(second, name)()[0]
        out[name] = float(np.linalg.norm(a - b))
    return out


def composable(first, second, quarter_turns: int, tol: float = 1e-6) -> bool:
    """Whether ``second``, placed at the end of ``first`` (at the origin, heading 0) with
    heading ``quarter_turns`` x 90 deg, is gracefully composable with it:
    sigma_1(t_f) = sigma_2(0) and sigma_1'(t_f) = sigma_2'(0), i.e. position, velocity
    and acceleration equal at the junction (to ``tol`` in SI units)."""
    a = Placement(first, (0.0, 0.0), 0)
    b = Placement(second, tuple(first.position[-1]), int(quarter_turns))
    return max(junction_mismatch(a, b).values()) <= tol


def successors(items, tol: float = 1e-6) -> list[tuple[int, int, int]]:
    """Every (a, b, r) with ``items[b]`` at heading r gracefully composable after
    ``items[a]`` (primitives or policies)."""
    out = []
    for ia, a in enumerate(items):
        for ib, b in enumerate(items):
            for r in range(4):
                if _velocity_match(a, b, r, tol) and composable(a, b, r, tol):
                    out.append((ia, ib, r))
    return out


def _velocity_match(a, b, r: int, tol: float) -> bool:
    return float(np.linalg.norm(a.velocity[-1] - rotation(r) @ b.velocity[0])) <= tol


def orphans(items, tol: float = 1e-6) -> list[str]:
    """Names of the items that no other item can follow gracefully (must be empty for a
    good palette, 5.2.3 (i)); a trim following itself does not count."""
    has = {a for a, b, _ in successors(items, tol) if a != b}
    return [p.name for i, p in enumerate(items) if i not in has]
