"""A synthetic stand-in palette for tests and benchmarks of the policy graph.

NOT the product's palette: its domains are simple shrinking hyper-ellipsoids chosen by
hand, never verified by simulation, and its shapes (body angles) are zero. It exists so
the library, graph, tree and replanning code can be exercised and timed with a palette
of the thesis's size (39 policies for d = 0.5 m) before, or besides, the verified
palette file. It has the same interface as that palette: ``policies`` (list of
``Policy``, each in its own frame, starting at the origin heading +x or at rest) and
``prepares`` (``(a, b, r)``: policy a gracefully prepares policy b placed at a's end
with heading a's heading + r quarter turns), computed here from the data: the end state
of a (position, velocity, acceleration) equals b's start state rotated by r, and the
goal set of a lies inside b's rotated start set (equal centres, ``P_G - T P_S T^T``
positive semi-definite).

Primitives are degree-9 position polynomials (``trajectories.Nonic``) between trim
conditions (rest, or 0.5 m/s or 1.0 m/s along a grid axis), designed heading +x and
mirrored: rest-to-rest steps, starts and stops, straights, 90-degree turns, S-curves and
U-turns, at two speeds. Every end displacement is a whole multiple of d.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .policy import Policy, rotation, state_rotation
from .trajectories import Nonic

__all__ = ["SyntheticPalette", "synthetic_palette", "compute_prepares", "make_policy"]

SLOW, FAST = 0.5, 1.0          # m/s, the two cruise speeds
SAMPLE_PERIOD = 0.05           # s

#: (name, kind, start velocity, end displacement, end velocity, duration s), heading +x;
#: names ending in _l are mirrored into _r.
_DESIGN = [
    ("rest", "rest", (0, 0), (0, 0), (0, 0), 1.0),
    ("step_x", "maneuver", (0, 0), (0.5, 0), (0, 0), 2.0),
    ("step_2x", "maneuver", (0, 0), (1.0, 0), (0, 0), 2.5),
    ("step_diag", "maneuver", (0, 0), (0.5, 0.5), (0, 0), 2.5),
    ("step_2diag", "maneuver", (0, 0), (1.0, 1.0), (0, 0), 3.0),
    ("knight_l", "maneuver", (0, 0), (1.0, 0.5), (0, 0), 2.5),
    ("cruise_slow", "cruise", (SLOW, 0), (0.5, 0), (SLOW, 0), 1.0),
    ("start_slow", "maneuver", (0, 0), (0.5, 0), (SLOW, 0), 2.0),
    ("stop_slow", "maneuver", (SLOW, 0), (0.5, 0), (0, 0), 2.0),
    ("start_slow_long", "maneuver", (0, 0), (1.0, 0), (SLOW, 0), 4.0),
    ("stop_slow_long", "maneuver", (SLOW, 0), (1.0, 0), (0, 0), 4.0),
    ("turn_slow_l", "maneuver", (SLOW, 0), (0.5, 0.5), (0, SLOW), 1.6),
    ("turn_slow_wide_l", "maneuver", (SLOW, 0), (1.0, 1.0), (0, SLOW), 3.2),
    ("s_slow_l", "maneuver", (SLOW, 0), (1.0, 0.5), (SLOW, 0), 2.2),
    ("s_slow_wide_l", "maneuver", (SLOW, 0), (1.5, 0.5), (SLOW, 0), 3.1),
    ("start_turn_l", "maneuver", (0, 0), (0.5, 0.5), (0, SLOW), 2.5),
    ("stop_turn_l", "maneuver", (SLOW, 0), (0.5, 0.5), (0, 0), 2.5),
    ("uturn_l", "maneuver", (SLOW, 0), (0.0, 1.0), (-SLOW, 0), 3.2),
    ("cruise_fast", "cruise", (FAST, 0), (1.0, 0), (FAST, 0), 1.0),
    ("start_fast", "maneuver", (0, 0), (1.0, 0), (FAST, 0), 2.0),
    ("stop_fast", "maneuver", (FAST, 0), (1.0, 0), (0, 0), 2.0),
    ("speed_up", "maneuver", (SLOW, 0), (1.5, 0), (FAST, 0), 2.0),
    ("slow_down", "maneuver", (FAST, 0), (1.5, 0), (SLOW, 0), 2.0),
    ("turn_fast_l", "maneuver", (FAST, 0), (1.0, 1.0), (0, FAST), 1.6),
    ("s_fast_l", "maneuver", (FAST, 0), (2.0, 0.5), (FAST, 0), 2.0),
    ("turn_fast_to_slow_l", "maneuver", (FAST, 0), (1.0, 1.0), (0, SLOW), 2.1),
    ("turn_slow_to_fast_l", "maneuver", (SLOW, 0), (1.0, 1.0), (0, FAST), 2.1),
]


@dataclass
class SyntheticPalette:
    """``policies`` and ``prepares`` as the palette file provides them (module doc)."""
    policies: list[Policy]
    prepares: list[tuple[int, int, int]]
    grid_step: float = 0.5              # m, d

    def index(self, name: str) -> int:
        return next(i for i, p in enumerate(self.policies) if p.name == name)


def _domains(n: int, position_sigma: float, speed_sigma: float, shrink: float,
             outer: float) -> tuple[np.ndarray, np.ndarray]:
    """D(t) shrinking linearly by ``shrink`` from S to G; D'(t) = D(t) scaled by ``outer``."""
    scale = 1.0 - (1.0 - shrink) * np.linspace(0.0, 1.0, n)
    sig = np.stack([position_sigma * scale] * 2 + [speed_sigma * scale] * 2, 1)
    P = np.zeros((n, 4, 4))
    idx = np.arange(4)
    P[:, idx, idx] = 1.0 / sig ** 2
    return P, P / outer ** 2


def make_policy(name: str, kind: str, v0, displacement, vT, duration: float,
                position_sigma: float = 0.1, speed_sigma: float = 0.2, shrink: float = 0.8,
                outer: float = 1.5) -> Policy:
    """One synthetic policy: a nonic from the origin at v0 to ``displacement`` at vT."""
    n = int(np.ceil(duration / SAMPLE_PERIOD - 1e-9)) + 1
    t = np.linspace(0.0, duration, n)
    traj = Nonic(duration, (0.0, 0.0), displacement, v0=v0, vT=vT)
    pos, vel, acc = (traj.evaluate(t, k) for k in range(3))
    pos[0], pos[-1] = 0.0, displacement
    if kind != "maneuver":       # trims: exact constant position or velocity
        vel[:] = v0
        acc[:] = 0.0
        pos = np.outer(t, v0) if kind == "cruise" else np.zeros((n, 2))
    zero = np.zeros((n, 2))
    P, P_outer = _domains(n, position_sigma, speed_sigma, shrink, outer)
    return Policy(name, kind, t, pos, vel, acc, zero, zero, zero, P, P_outer,
                  verification={"synthetic": True})


def _mirror(row):
    name, kind, v0, disp, vT, T = row
    return (name[:-2] + "_r", kind, (v0[0], -v0[1]), (disp[0], -disp[1]), (vT[0], -vT[1]), T)


def compute_prepares(policies: list[Policy], tol: float = 1e-6) -> list[tuple[int, int, int]]:
    """Every (a, b, r) whose end and start states match and whose G_a lies in S_b."""
    out = []
    for a, pa in enumerate(policies):
        end = np.concatenate([pa.velocity[-1], pa.acceleration[-1]])
        for b, pb in enumerate(policies):
            for r in range(4):
                R = rotation(r)
                start = np.concatenate([R @ pb.velocity[0], R @ pb.acceleration[0]])
                if np.max(np.abs(end - start)) > tol:
                    continue
                T = state_rotation(r)
                gap = pa.domain[-1] - T @ pb.domain[0] @ T.T
                if np.linalg.eigvalsh(0.5 * (gap + gap.T)).min() >= -1e-9:
                    out.append((a, b, r))
    return out


def synthetic_palette(names=None, **domain) -> SyntheticPalette:
    """The 39-policy synthetic palette (module doc), or only the policies ``names``;
    ``domain`` keywords go to ``make_policy`` (position_sigma m, speed_sigma m/s,
    shrink, outer)."""
    rows = []
    for row in _DESIGN:
        rows.append(row)
        if row[0].endswith("_l"):
            rows.append(_mirror(row))
    if names is not None:
        unknown = set(names) - {r[0] for r in rows}
        if unknown:
            raise ValueError(f"synthetic palette: no policies {sorted(unknown)}")
        rows = [r for r in rows if r[0] in names]
    policies = [make_policy(*row, **domain) for row in rows]
    return SyntheticPalette(policies=policies, prepares=compute_prepares(policies))
