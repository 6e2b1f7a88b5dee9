"""Weight matrices W of the shape planner (thesis 4.2.2, 4.2.7) and per-phase schedules.

W (n_s x n_s, rows/columns in the model's ``shape_idx`` order) selects and weighs the
shape sets that produce the desired position acceleration: q_s = W K_qx q_x'' (4.28).
Valid W (4.2.7): (i) every entry non-negative; (ii) block form: only the n_x x n_x
diagonal blocks of the shape sets are non-zero; (iii) the blocks of all sets sum to the
n_x x n_x identity. ``validate`` raises ``WeightError`` naming the violated condition.

Shape-set names: the unactuated set is ``body``; an actuated set is named by the common
prefix of its coordinates (``arm_left``, ``arm_right`` for ``ballbot_3d_arms``).

Per-phase W (the lateral pure-arm motion of 4.2.7/4.3: one arm accelerates, the other
decelerates): ``PhaseSchedule`` holds phases W_0, W_1, ... with switch times t_1 < t_2 ...
(phase i applies from t_i on). With ``blend_time`` tau > 0 the weights blend smoothly
across each switch over [t_i - tau/2, t_i + tau/2] with the C^4 nonic smoothstep, so the
planned shape and its first two derivatives stay continuous (a convex blend of valid W
is valid). With tau = 0 W switches instantly; that is only graceful at a trim point
(zero desired acceleration), which the planner checks.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

__all__ = ["WeightError", "shape_set_names", "set_positions", "validate", "body_only",
           "from_diagonal", "from_sets", "PhaseSchedule", "smoothstep"]

TOL = 1e-9


class WeightError(ValueError):
    """An invalid weight matrix or weight schedule (message names the condition)."""


def set_positions(model) -> list[list[int]]:
    """For each shape set, its positions in ``shape_idx`` order."""
    cols = {int(i): k for k, i in enumerate(model.shape_idx)}
    return [[cols[int(i)] for i in s] for s in model.shape_sets]


def _is_unactuated(model, j: int) -> bool:
    return set(model.shape_sets[j].tolist()) <= set(model.unactuated_idx.tolist())


def shape_set_names(model) -> list[str]:
    names = []
    for j, s in enumerate(model.shape_sets):
        if _is_unactuated(model, j):
            names.append("body")
            continue
        prefix = os.path.commonprefix([model.q_names[int(i)] for i in s]).rstrip("_0123456789")
        names.append(prefix or f"set{j}")
    return names


def validate(model, W) -> np.ndarray:
    """W as a float (n_s, n_s) array after checking conditions (i)-(iii) of 4.2.7."""
    ns, nx = len(model.shape_idx), len(model.position_idx)
    W = np.asarray(W, dtype=float)
    if W.shape != (ns, ns):
        raise WeightError(f"weight matrix must be {ns}x{ns} (shape variables "
                          f"{[model.q_names[int(i)] for i in model.shape_idx]}), got shape {W.shape}")
    if not np.all(np.isfinite(W)):
        raise WeightError("weight matrix entries must be finite")
    if np.any(W < -TOL):
        raise WeightError(f"weight matrix entries must be non-negative (min {W.min():.3g})")
    mask = np.zeros((ns, ns), bool)
    total = np.zeros((nx, nx))
    for pos in set_positions(model):
        mask[np.ix_(pos, pos)] = True
        total += W[np.ix_(pos, pos)]
    if np.any(np.abs(W[~mask]) > TOL):
        raise WeightError("weight matrix must be block diagonal over the shape sets "
                          f"{shape_set_names(model)} (non-zero entry outside the set blocks)")
    if not np.allclose(total, np.eye(nx), atol=1e-6):
        raise WeightError(f"the shape sets' weight blocks must sum to the identity, got "
                          f"{np.round(total, 6).tolist()}")
    return W


def from_sets(model, weights: Mapping) -> np.ndarray:
    """W from {set name or index: scalar or (n_x, n_x) block}; missing sets are 0."""
    ns, nx = len(model.shape_idx), len(model.position_idx)
    names = shape_set_names(model)
    positions = set_positions(model)
    W = np.zeros((ns, ns))
    for key, w in weights.items():
        j = names.index(key) if isinstance(key, str) and key in names else key
        if not isinstance(j, (int, np.integer)) or not 0 <= j < len(positions):
            raise WeightError(f"unknown shape set {key!r}; sets: {names}")
        block = np.asarray(w, dtype=float)
        block = block * np.eye(nx) if block.ndim == 0 else block
        if block.shape != (nx, nx):
            raise WeightError(f"weight block of set {names[j]} must be {nx}x{nx}")
        W[np.ix_(positions[j], positions[j])] = block
    return validate(model, W)


def body_only(model) -> np.ndarray:
    """Pure body motion: identity on the unactuated set(s)."""
    return from_sets(model, {j: 1.0 for j in range(len(model.shape_sets)) if _is_unactuated(model, j)})


def from_diagonal(model, diagonal: Sequence[float]) -> np.ndarray:
    """W = diag(diagonal) (length n_s, shape_idx order), validated."""
    d = np.asarray(diagonal, dtype=float).ravel()
    ns = len(model.shape_idx)
    if d.size != ns:
        raise WeightError(f"weights must have {ns} entries (one per shape variable "
                          f"{[model.q_names[int(i)] for i in model.shape_idx]}), got {d.size}")
    return validate(model, np.diag(d))


def smoothstep(s, derivative: int = 0):
    """C^4 step 126 s^5 - 420 s^6 + 540 s^7 - 315 s^8 + 70 s^9 on [0, 1] (0 before, 1 after)."""
    s = np.asarray(s, dtype=float)
    c = {5: 126.0, 6: -420.0, 7: 540.0, 8: -315.0, 9: 70.0}
    inside = (s > 0) & (s < 1)
    out = np.zeros_like(s)
    sc = np.clip(s, 0, 1)
    for i, ci in c.items():
        if i >= derivative:
            out += ci * math.factorial(i) / math.factorial(i - derivative) * sc ** (i - derivative)
    if derivative == 0:
        return np.where(s >= 1, 1.0, np.where(s <= 0, 0.0, out))
    return np.where(inside, out, 0.0)


@dataclass
class PhaseSchedule:
    """Piecewise W(t): ``weights[0]`` until ``switch_times[0]``, then ``weights[1]``, ..."""

    weights: list
    switch_times: list = field(default_factory=list)
    blend_time: float = 0.0

    def __post_init__(self):
        self.weights = [np.asarray(w, dtype=float) for w in self.weights]
        self.switch_times = [float(t) for t in self.switch_times]
        if len(self.weights) == 0:
            raise WeightError("a weight schedule needs at least one weight matrix")
        if len(self.switch_times) != len(self.weights) - 1:
            raise WeightError(f"{len(self.weights)} phase weights need {len(self.weights) - 1} "
                              f"switch times, got {len(self.switch_times)}")
        if not all(math.isfinite(t) for t in self.switch_times) or \
                np.any(np.diff(self.switch_times) <= 0):
            raise WeightError("weight switch times must be finite and strictly increasing")
        if not (math.isfinite(self.blend_time) and self.blend_time >= 0):
            raise WeightError(f"blend time must be >= 0, got {self.blend_time}")
        if len(self.switch_times) > 1 and self.blend_time > np.min(np.diff(self.switch_times)):
            raise WeightError("blend time is longer than the time between two switches")

    @classmethod
    def constant(cls, W) -> "PhaseSchedule":
        return cls([W])

    def validate(self, model, duration: float | None = None) -> "PhaseSchedule":
        self.weights = [validate(model, W) for W in self.weights]
        if duration is not None and any(t <= 0 or t >= duration for t in self.switch_times):
            raise WeightError(f"weight switch times must lie inside (0, {duration:g}) s, "
                              f"got {self.switch_times}")
        return self

    @property
    def is_constant(self) -> bool:
        return len(self.weights) == 1

    def union(self) -> np.ndarray:
        """Entry-wise maximum over the phases (which entries are ever used)."""
        return np.max(np.stack(self.weights), axis=0)

    def evaluate(self, t):
        """(W, W', W'') at times t: each (len(t), n_s, n_s)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        W = np.broadcast_to(self.weights[0], (t.size,) + self.weights[0].shape).copy()
        Wd = np.zeros_like(W)
        Wdd = np.zeros_like(W)
        for ts, w_prev, w_next in zip(self.switch_times, self.weights[:-1], self.weights[1:]):
            dW = (w_next - w_prev)[None]
            if self.blend_time > 0:
                tau = self.blend_time
                s = (t - (ts - 0.5 * tau)) / tau
                W += smoothstep(s)[:, None, None] * dW
                Wd += (smoothstep(s, 1) / tau)[:, None, None] * dW
                Wdd += (smoothstep(s, 2) / tau ** 2)[:, None, None] * dW
            else:
                W += (t >= ts)[:, None, None] * dW
        return W, Wd, Wdd
