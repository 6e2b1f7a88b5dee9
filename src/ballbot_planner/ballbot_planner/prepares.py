"""The gracefully-prepares relation between motion policies (thesis 5.2.3). ROS-free.

Phi_1 gracefully prepares Phi_2 (Phi_1 >-_g Phi_2) iff

1. G_1 lies inside S_2, decided exactly (``policy.containment``, any centres);
2. the primitives are gracefully composable: position, velocity and acceleration of the
   reference equal at the junction (``primitives.composable``);
3. the feedback laws agree at the junction, phi_1(t_f) = phi_2(0). Every policy uses
   the same law, the control stack's outer-loop tracking law
   ``lean = planned shape + sat(kp (p_ref - p) + kd (v_ref - v))``, handed the planned
   shape rate and acceleration as feed-forward for the balancing controller; two laws
   of that family are the same function of the state exactly when what they read of
   the reference is: ``LAW_INPUTS``. So (3) compares those at the junction.

:func:`gracefully_prepares` works on two placements (map frame), so the policy graph
can ask it about instances; :func:`prepares_relation` gives the palette's relation as
(a, b, r): policy b placed at a's end with heading a's heading + r quarter turns.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .policy import Placement, containment
from .primitives import REFERENCE_FIELDS, junction_mismatch

__all__ = ["PreparesCheck", "gracefully_prepares", "prepares_relation", "LAW_INPUTS",
           "policy_graph_cycle", "policies_without_successor", "place_after"]

#: what the outer-loop tracking law reads of a reference (ballbot_control.outer_loop
#: trajectory mode): equal inputs, equal law
LAW_INPUTS = ("position", "velocity", "body_angles", "body_rates", "body_accels")


@dataclass(frozen=True)
class PreparesCheck:
    """The three conditions of 5.2.3, each with its evidence."""
    goal_in_start: bool         # (i) G_1 inside S_2
    containment_level: float    # max of S_2's form over G_1 (inside iff <= 1)
    composable: bool            # (ii) sigma, sigma' equal at the junction
    laws_agree: bool            # (iii) phi_1(t_f) = phi_2(0)
    mismatch: dict = field(default_factory=dict)   # field -> |difference| at the junction

    def __bool__(self) -> bool:
        return self.goal_in_start and self.composable and self.laws_agree

    @property
    def failed(self) -> list[str]:
        names = ("goal_in_start", "composable", "laws_agree")
        return [n for n in names if not getattr(self, n)]


def gracefully_prepares(first: Placement, second: Placement, tol: float = 1e-6,
                        containment_tol: float = 1e-9) -> PreparesCheck:
    """Whether placement ``first`` gracefully prepares placement ``second``.

    ``tol``: largest junction difference in SI units (m, m/s, m/s^2, rad, rad/s,
    rad/s^2) counted as equal; ``containment_tol`` on the containment level."""
    goal = first.D(len(first.policy.t) - 1)
    start = second.D(0)
    level = containment(goal, start).level
    fields = tuple(dict.fromkeys(REFERENCE_FIELDS + LAW_INPUTS))
    mismatch = junction_mismatch(first, second, fields)
    return PreparesCheck(goal_in_start=level <= 1.0 + containment_tol,
                         containment_level=level,
                         composable=max(mismatch[f] for f in REFERENCE_FIELDS) <= tol,
                         laws_agree=max(mismatch[f] for f in LAW_INPUTS) <= tol,
                         mismatch=mismatch)


def place_after(first, second, quarter_turns: int) -> tuple[Placement, Placement]:
    """``first`` at the origin heading 0 and ``second`` at its end heading
    ``quarter_turns`` x 90 deg."""
    return (Placement(first, (0.0, 0.0), 0),
            Placement(second, tuple(float(x) for x in first.position[-1]), int(quarter_turns)))


def prepares_relation(policies, tol: float = 1e-6) -> list[tuple[int, int, int]]:
    """Every (a, b, r) with policies[a] gracefully preparing policies[b] placed at a's
    end, heading r quarter turns from a's (sorted)."""
    out = []
    for ia, a in enumerate(policies):
        for ib, b in enumerate(policies):
            for r in range(4):
                v_end = a.velocity[-1]
                v_start = Placement(b, (0.0, 0.0), r).velocity()[0]
                if np.linalg.norm(v_end - v_start) > tol:    # cheap necessary condition
                    continue
                if gracefully_prepares(*place_after(a, b, r), tol=tol):
                    out.append((ia, ib, r))
    return out


def policies_without_successor(n: int, prepares) -> list[int]:
    have = {a for a, _, _ in prepares}
    return [i for i in range(n) if i not in have]


def policy_graph_cycle(prepares, through: set[int], min_length: int = 2):
    """A cycle of the palette's heading graph through the policies in ``through``.

    Nodes are (policy, heading in quarter turns); (a, h) -> (b, h + r) for every
    (a, b, r) of ``prepares``. Returns the shortest cycle of at least ``min_length``
    nodes passing through one of the ``through`` policies, as a list of (policy,
    heading) starting there, or None. A policy that prepares itself is a cycle of
    length 1 (found with ``min_length=1``).
    """
    from collections import deque

    succ: dict[int, list[tuple[int, int]]] = {}
    for a, b, r in prepares:
        succ.setdefault(a, []).append((b, r))
    best = None
    for start in sorted(through):
        origin = (start, 0)
        parent = {origin: None}
        queue = deque([origin])
        while queue:
            node = queue.popleft()
            for b, r in succ.get(node[0], []):
                nxt = (b, (node[1] + r) % 4)
                if nxt == origin:
                    path = [node]
                    while parent[path[-1]] is not None:
                        path.append(parent[path[-1]])
                    cycle = path[::-1]
                    if len(cycle) >= min_length and (best is None or len(cycle) < len(best)):
                        best = cycle
                    continue
                if nxt not in parent:
                    parent[nxt] = node
                    queue.append(nxt)
    return best
