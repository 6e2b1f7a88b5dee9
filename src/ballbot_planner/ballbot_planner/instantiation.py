"""Automatic instantiation of a motion-policy palette on a map (thesis 5.3.1). ROS-free.

Every palette policy is placed at the points of a lattice of step d (``spacing``, m) in x
and y of the map frame, at four headings (quarter turns), as an *instance* (policy, point,
quarter turns). An instance is valid, and becomes a node of the library, iff

* ``domains``: its domains D and D' (the union over t of their (x, y) projections),
  inflated by the body's footprint radius, touch no occupied cell;
* ``behind``: if it starts at a moving trim, the footprint swept over the grid step
  behind its start (from ``start - d u`` to ``start``, u the start direction) is free, so
  some policy can lead into it;
* ``ahead``: if it ends at a moving trim, the footprint swept over the grid step ahead
  of its end is free, so it can hand over without colliding.

How it stays fast on large maps: a policy's footprint on the collision grid depends only
on its heading and on where the lattice point falls inside a cell, never on the point
itself. Each (policy, heading) is rasterized once into a *template*: the set of cells
(offsets from the point's cell) each condition needs free. Rasterization is done on a
sub-cell grid (``raster_cell``): every sub-cell whose centre lies in a slightly grown
domain ellipse is marked, then a Euclidean distance transform grows the marks by the
footprint radius plus the sub-cell diagonal, so the result covers the exact inflated
swept set (never less; at most about 1.5 sub-cells more). Validity is then checked for
all lattice points of a template at once with row prefix sums of the occupancy (one
vectorized gather per run of cells), and the cell-to-policy index is the inverse of the
templates: a cell holds the policies whose template covers it, found by arithmetic on
the lattice, so it takes memory in proportion to the palette, not to the map.

Templates whose four headings are the same motion and domains (the rest trim) are merged
into one instance per point (``merge_symmetric``).

Coverage (5.3.1) is the fraction of uniformly sampled bounded position states (positions
in the footprint-free part of the map, velocities in the disc of ``speed_bound``) that
lie in the start set of some instance. ``instantiate_to_coverage`` halves the spacing
until a target coverage is reached or the halvings run out; a library of spacing d/2^k is
the union of 4^k copies of the d-lattice shifted by multiples of d/2^k (every palette
displacement is a multiple of d, so the copies do not connect to each other).

Units: m, m/s, map frame (REP-103); cells are indexed (row, col) = (y, x) as
nav_msgs/OccupancyGrid, flat id ``row * cols + col`` on ``library.grid``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .occupancy import GridMap, as_grid_map
from .policy import KINDS, Placement, Policy, rotation, state_rotation

__all__ = ["LibraryConfig", "CoverageConfig", "PaletteConventionError", "PolicyLibrary", "Templates",
           "build_templates", "instantiate", "covered", "sample_states",
           "instantiate_to_coverage", "coverage", "planner_config", "CONDITIONS"]

CONDITIONS = ("domains", "behind", "ahead")
_TOL = 1e-6


class PaletteConventionError(ValueError):
    """The palette breaks a convention the library relies on (the text says which)."""


def planner_config() -> dict:
    """The navigator's parameter defaults (``config/navigator.yaml``), flattened."""
    from ballbot_common.node_params import node_defaults
    return node_defaults("ballbot_planner", "navigator")


@dataclass(frozen=True)
class LibraryConfig:
    """Instantiation parameters (``library.*`` of navigator.yaml, module doc)."""
    spacing: float
    cell_size: float
    raster_cell: float
    footprint_radius: float
    unknown_is_occupied: bool = True
    conditions: tuple[str, ...] = CONDITIONS
    merge_symmetric: bool = True

    def __post_init__(self):
        for name in ("spacing", "cell_size", "raster_cell"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"library config: {name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.footprint_radius) and self.footprint_radius >= 0):
            raise ValueError(f"library config: footprint_radius must be >= 0, got {self.footprint_radius!r}")
        if not _is_multiple(self.spacing, self.cell_size):
            raise ValueError(f"library config: spacing {self.spacing} must be a whole multiple "
                             f"of cell_size {self.cell_size}")
        bad = set(self.conditions) - set(CONDITIONS)
        if bad:
            raise ValueError(f"library config: unknown validity conditions {sorted(bad)}; "
                             f"known: {list(CONDITIONS)}")
        object.__setattr__(self, "conditions", tuple(c for c in CONDITIONS if c in self.conditions))

    @classmethod
    def from_config(cls, params: dict | None = None, **overrides) -> "LibraryConfig":
        """Defaults from navigator.yaml (or ``params``, its flattened content) and the
        robot description, then ``overrides``."""
        from ballbot_dynamics.robot import load_robot
        p = params if params is not None else planner_config()
        base = dict(spacing=float(p["library.spacing"]), cell_size=float(p["library.cell_size"]),
                    raster_cell=float(p["library.raster_cell"]),
                    footprint_radius=load_robot().body_radius,
                    unknown_is_occupied=bool(p["library.unknown_is_occupied"]),
                    conditions=tuple(p["library.validity_conditions"]),
                    merge_symmetric=bool(p["library.merge_symmetric"]))
        base.update(overrides)
        return cls(**base)


@dataclass(frozen=True)
class CoverageConfig:
    """Coverage sampling and the halving rule (``coverage.*`` of navigator.yaml)."""
    target: float
    max_halvings: int
    samples: int
    speed_bound: float
    seed: int = 0

    @classmethod
    def from_config(cls, **overrides) -> "CoverageConfig":
        p = planner_config()
        base = dict(target=float(p["coverage.target"]), max_halvings=int(p["coverage.max_halvings"]),
                    samples=int(p["coverage.samples"]), speed_bound=float(p["coverage.speed_bound"]),
                    seed=int(p["coverage.seed"]))
        base.update(overrides)
        return cls(**base)


def _is_power_of_two(n: int) -> bool:
    return n >= 1 and n & (n - 1) == 0


def _is_multiple(value: float, unit: float) -> bool:
    q = value / unit
    return abs(q - round(q)) < 1e-6 and round(q) >= 1


# ----------------------------------------------------------------------------------------
# templates: (policy, heading) shapes relative to the lattice point


def _ellipse_projections(P: np.ndarray) -> np.ndarray:
    """(K, 2, 2) covariance-like matrices S_xy of the (x, y) projections of ellipsoids P:
    the projection is {p : p^T S_xy^-1 p <= 1}."""
    return np.linalg.inv(P)[:, :2, :2]


@dataclass(frozen=True)
class Raster:
    """A set of sub-cells: ``mask[a, b]`` is sub-cell (ix, iy) = ``lo + (a, b)``, the
    square ``[ix f, (ix + 1) f) x [iy f, (iy + 1) f)`` of the policy frame."""
    lo: np.ndarray                      # (2,) int
    mask: np.ndarray                    # (nx, ny) bool

    @staticmethod
    def empty() -> "Raster":
        return Raster(np.zeros(2, np.int64), np.zeros((0, 0), bool))

    @property
    def is_empty(self) -> bool:
        return not self.mask.any()

    @staticmethod
    def of_cells(ix: np.ndarray, iy: np.ndarray) -> "Raster":
        lo = np.array([ix.min(), iy.min()], np.int64)
        mask = np.zeros((ix.max() - lo[0] + 1, iy.max() - lo[1] + 1), bool)
        mask[ix - lo[0], iy - lo[1]] = True
        return Raster(lo, mask)

    def rotated(self, quarter_turns: int) -> "Raster":
        """Rotated by quarter turns about the sub-grid corner at the origin (exact):
        sub-cell [i, i+1) x [j, j+1) -> [-j-1, -j) x [i, i+1)."""
        r = self
        for _ in range(quarter_turns % 4):
            r = Raster(np.array([-r.lo[1] - r.mask.shape[1], r.lo[0]]), np.rot90(r.mask))
        return r

    def grown(self, radius: float, f: float) -> "Raster":
        """Sub-cells within ``radius`` (m, centre to centre) of a sub-cell of the set."""
        from scipy.ndimage import distance_transform_edt
        pad = int(math.ceil(radius / f)) + 1
        nx, ny = self.mask.shape
        outside = np.ones((nx + 2 * pad, ny + 2 * pad), bool)
        outside[pad:pad + nx, pad:pad + ny] = ~self.mask
        return Raster(self.lo - pad, distance_transform_edt(outside) * f <= radius)

    def cells(self, phase, k: int) -> "Stencil":
        """The cells (k sub-cells a side) it touches, for a lattice point ``phase`` =
        (px, py) sub-cells into its cell, as offsets from that cell."""
        if self.is_empty:
            return Stencil(np.zeros(2, np.int64), np.zeros((0, 0), bool))
        rel = self.lo + np.asarray(phase)
        clo = np.floor_divide(rel, k)
        front = rel - clo * k
        n = -(-(front + np.array(self.mask.shape)) // k)
        full = np.zeros(n * k, bool)
        full[front[0]:front[0] + self.mask.shape[0], front[1]:front[1] + self.mask.shape[1]] = self.mask
        coarse = full.reshape(n[0], k, n[1], k).any(axis=(1, 3))
        return Stencil(np.array([clo[1], clo[0]]), np.ascontiguousarray(coarse.T))


@dataclass(frozen=True)
class Stencil:
    """Cells as offsets (drow, dcol) = ``lo + (a, b)`` for ``mask[a, b]`` from the cell
    holding a lattice point."""
    lo: np.ndarray                      # (2,) int (row, col)
    mask: np.ndarray                    # (nrows, ncols) bool

    def offsets(self) -> np.ndarray:
        """(n, 2) (drow, dcol), row-major order."""
        return np.argwhere(self.mask) + self.lo

    def runs(self) -> np.ndarray:
        """Maximal horizontal runs (drow, c0, c1), inclusive columns."""
        if self.mask.size == 0:
            return np.zeros((0, 3), np.int64)
        rows, cols = self.mask.shape
        m = np.zeros((rows, cols + 2), np.int8)      # a free column either side of each row
        m[:, 1:-1] = self.mask
        step = np.diff(m.ravel())
        starts, ends = np.flatnonzero(step == 1) + 1, np.flatnonzero(step == -1)
        row = starts // (cols + 2)
        return np.stack([row + self.lo[0], starts - row * (cols + 2) - 1 + self.lo[1],
                         ends - row * (cols + 2) - 1 + self.lo[1]], 1)

    def reach(self) -> int:
        """Largest Chebyshev distance (cells) of a cell from the lattice point's cell."""
        off = self.offsets()
        return int(np.abs(off).max()) if off.size else -1


def _mark_ellipses(centers: np.ndarray, S: np.ndarray, f: float) -> Raster:
    """Sub-cells whose centre lies in an ellipse (centre, S) grown so that every point of
    the ellipse lies in a marked sub-cell: scaled by 1 + (f/sqrt2) / b_min."""
    A = np.linalg.inv(S)
    b_min = np.sqrt(np.linalg.eigvalsh(S)[:, 0])
    grow = 1.0 + (f / math.sqrt(2.0)) / np.maximum(b_min, 1e-9)
    half = np.sqrt(np.stack([S[:, 0, 0], S[:, 1, 1]], 1)) * grow[:, None]
    lo = np.floor((centers - half) / f).astype(np.int64)
    hi = np.floor((centers + half) / f).astype(np.int64)
    w = (hi - lo).max(0) + 1
    ox, oy = np.meshgrid(np.arange(w[0]), np.arange(w[1]), indexing="ij")
    ix = lo[:, 0, None, None] + ox[None]
    iy = lo[:, 1, None, None] + oy[None]
    qx = (ix + 0.5) * f - centers[:, 0, None, None]
    qy = (iy + 0.5) * f - centers[:, 1, None, None]
    level = (A[:, 0, 0, None, None] * qx * qx + 2 * A[:, 0, 1, None, None] * qx * qy
             + A[:, 1, 1, None, None] * qy * qy)
    inside = level <= (grow ** 2)[:, None, None]
    return Raster.of_cells(ix[inside], iy[inside])


def _mark_segment(a, b, f: float) -> tuple[Raster, float]:
    """Sub-cells holding points of segment a-b sampled every f/2; the sampling gap / 2."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / (0.5 * f))) + 1)
    pts = np.floor((a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)) / f).astype(np.int64)
    return Raster.of_cells(pts[:, 0], pts[:, 1]), 0.5 * float(np.linalg.norm(b - a)) / (n - 1)


def _policy_rasters(policy: Policy, radius: float, f: float, d: float) -> dict[str, Raster]:
    """Sub-cells, policy frame, each validity condition needs free (module doc). Every
    point of the exact region lies within ``radius`` of a point in a marked sub-cell, whose
    centre is at most f/sqrt2 from it; growing by ``radius + f sqrt2`` (plus half the
    largest sampling step) therefore covers every sub-cell the region touches."""
    slack = f * math.sqrt(2.0)
    centers = policy.position
    # D(t) inside D'(t) (the data model's promise, checked): marking D' alone suffices
    inner = np.linalg.eigvalsh(policy.domain - policy.outer_domain).min() >= -1e-9
    P = policy.outer_domain if inner else np.concatenate([policy.domain, policy.outer_domain])
    marks = _mark_ellipses(np.tile(centers, (len(P) // len(centers), 1)), _ellipse_projections(P), f)
    step = np.linalg.norm(np.diff(centers, axis=0), axis=1).max(initial=0.0)
    out = {"domains": marks.grown(radius + slack + 0.5 * step, f)}
    for name, point, v in (("behind", policy.position[0], policy.velocity[0]),
                           ("ahead", policy.position[-1], policy.velocity[-1])):
        speed = float(np.hypot(*v))
        if speed < _TOL:
            out[name] = Raster.empty()
            continue
        u = np.asarray(v) / speed
        other = point - d * u if name == "behind" else point + d * u
        marks, gap = _mark_segment(other, point, f)
        out[name] = marks.grown(radius + slack + gap, f)
    return out


@dataclass
class Templates:
    """One row per distinct (policy, heading): what a placement looks like from its
    lattice point (offsets in m and m/s, map-frame axes)."""
    policy: np.ndarray                  # (T,) palette index
    quarter_turns: np.ndarray           # (T,)
    kind: np.ndarray                    # (T,) index into KINDS
    step: np.ndarray                    # (T, 2) end displacement in lattice steps (x, y)
    start_center: np.ndarray            # (T, 4) S centre relative to the lattice point
    start_shape: np.ndarray             # (T, 4, 4)
    goal_center: np.ndarray             # (T, 4)
    goal_shape: np.ndarray              # (T, 4, 4)
    of: np.ndarray                      # (policies, 4) template of (policy, quarter turns)
    rasters: dict[str, list[Raster]]    # condition -> per template, sub-cells needed free
    subcell: float                      # m, sub-cell size f
    k: int                              # sub-cells per cell side
    _stencils: dict = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return len(self.policy)

    def stencils(self, phase: tuple[int, int]) -> dict[str, list[Stencil]]:
        """Per condition and template, the cells needed free by a lattice point ``phase``
        sub-cells into its cell (cached per phase)."""
        if phase not in self._stencils:
            self._stencils[phase] = {c: [r.cells(phase, self.k) for r in self.rasters[c]]
                                     for c in CONDITIONS}
        return self._stencils[phase]

    @staticmethod
    def half_extents(shape: np.ndarray) -> np.ndarray:
        """(T, 4) half-widths of ellipsoids along each state axis."""
        return np.sqrt(np.diagonal(np.linalg.inv(shape), axis1=1, axis2=2))


def _same_placement(p: Policy, r1: int, r2: int) -> bool:
    R1, R2 = rotation(r1), rotation(r2)
    for a in (p.position, p.velocity, p.acceleration):
        if not np.allclose(a @ R1.T, a @ R2.T, atol=1e-9):
            return False
    T1, T2 = state_rotation(r1), state_rotation(r2)
    for P in (p.domain, p.outer_domain):
        if not np.allclose(T1 @ P @ T1.T, T2 @ P @ T2.T, rtol=1e-9, atol=1e-9):
            return False
    return True


def check_palette(policies: list[Policy], prepares, d: float) -> None:
    """Raise PaletteConventionError unless the palette follows the library's conventions."""
    if not policies:
        raise PaletteConventionError("the palette has no policies")
    for i, p in enumerate(policies):
        if not isinstance(p, Policy):
            raise PaletteConventionError(f"policy {i} is a {type(p).__name__}, not a Policy")
        if np.abs(p.position[0]).max() > _TOL:
            raise PaletteConventionError(f"policy {p.name}: must start at the origin of its frame, "
                               f"starts at {p.position[0].tolist()}")
        steps = p.displacement / d
        if np.abs(steps - np.round(steps)).max() > _TOL:
            raise PaletteConventionError(f"policy {p.name}: end displacement {p.displacement.tolist()} m is "
                               f"not a whole multiple of d = {d} m")
        for where, v in (("start", p.velocity[0]), ("end", p.velocity[-1])):
            if min(abs(v[0]), abs(v[1])) > _TOL:
                raise PaletteConventionError(f"policy {p.name}: {where} velocity {v.tolist()} is not along a grid axis")
    n = len(policies)
    for rel in prepares:
        if (len(rel) != 3 or not all(isinstance(x, (int, np.integer)) for x in rel)
                or not (0 <= rel[0] < n and 0 <= rel[1] < n and 0 <= rel[2] < 4)):
            raise PaletteConventionError(f"prepares entry {rel!r}: expected (a, b, r) with a, b policy "
                               f"indices < {n} and r in 0..3")


def _subcell_size(cell: float, spacing: float, target: float) -> tuple[float, int]:
    """The sub-cell f = cell / k (k the smallest with f <= target) that also divides the
    lattice spacing, so lattice points and cell corners fall on sub-cell corners."""
    k0 = max(1, int(math.ceil(cell / target - 1e-9)))
    for k in range(k0, 64 * k0 + 1):
        if _is_multiple(spacing, cell / k):
            return cell / k, k
    raise ValueError(f"no sub-cell divides both cell {cell} m and spacing {spacing} m")


def build_templates(policies: list[Policy], config: LibraryConfig,
                    spacing: float | None = None) -> Templates:
    """The templates of a palette for ``config`` (independent of any map, so one set
    serves every map with the same configuration and lattice spacing)."""
    d = config.spacing
    f, k = _subcell_size(config.cell_size, spacing or d, config.raster_cell)
    rows, of = [], np.full((len(policies), 4), -1, dtype=np.int64)
    for i, p in enumerate(policies):
        for r in range(4):
            same = next((r0 for r0 in range(r) if config.merge_symmetric and _same_placement(p, r0, r)),
                        None)
            of[i, r] = of[i, same] if same is not None else len(rows)
            if same is None:
                rows.append((i, r))
    fine = [_policy_rasters(p, config.footprint_radius, f, d) for p in policies]
    T = len(rows)
    start_c, goal_c = np.zeros((T, 4)), np.zeros((T, 4))
    start_P, goal_P = np.zeros((T, 4, 4)), np.zeros((T, 4, 4))
    step = np.zeros((T, 2), np.int64)
    rasters = {c: [] for c in CONDITIONS}
    for t, (i, r) in enumerate(rows):
        p, Tr, R = policies[i], state_rotation(r), rotation(r)
        start_c[t] = Tr @ p.state(0)
        goal_c[t] = Tr @ p.state(len(p.t) - 1)
        start_P[t] = Tr @ p.domain[0] @ Tr.T
        goal_P[t] = Tr @ p.domain[-1] @ Tr.T
        step[t] = np.round(R @ p.displacement / d).astype(np.int64)
        for c in CONDITIONS:
            rasters[c].append(fine[i][c].rotated(r))
    pol = np.array([i for i, _ in rows], np.int64)
    kind = np.array([KINDS.index(policies[i].kind) for i in pol], np.int64)
    return Templates(pol, np.array([r for _, r in rows], np.int64), kind, step, start_c, start_P,
                     goal_c, goal_P, of, rasters, f, k)


# ----------------------------------------------------------------------------------------
# the library


@dataclass
class Block:
    """One copy of the d-lattice, shifted by ``shift`` (m): lattice index (gi, gj) is the
    point ``shift + (lattice_min + (gi, gj)) * d``, in cell ``base + (gj, gi) * stride``."""
    shift: np.ndarray                   # (2,) m, x y
    phase: tuple[int, int]              # sub-cells from that cell's corner to the point (x, y)
    base: np.ndarray                    # (2,) (row, col) of lattice index (0, 0)


@dataclass
class PolicyLibrary:
    """The valid instances of a palette on a map: the nodes of the gracefully-prepares
    graph (module doc).

    Node arrays (N,): ``policy`` (palette index), ``quarter_turns``, ``template``,
    ``block``, ``lattice`` (N, 2) (gi, gj) and ``origin`` (N, 2) m: the instance's start
    point in the map frame. ``node_of[block, template, gj, gi]`` is the node or -1.
    """
    palette: object
    config: LibraryConfig
    grid: GridMap                        # the collision grid: cells the index speaks of
    spacing: float                       # lattice spacing used (d / 2^halvings)
    templates: Templates
    blocks: list[Block]
    lattice_min: np.ndarray              # (2,) lattice index (x, y) of gi = gj = 0
    lattice_shape: tuple[int, int]       # (Ni, Nj)
    node_of: np.ndarray                  # (B, T, Nj, Ni) int32
    policy: np.ndarray
    quarter_turns: np.ndarray
    template: np.ndarray
    block: np.ndarray
    lattice: np.ndarray
    origin: np.ndarray
    candidates: int                      # instances tried (lattice points on the map)
    rejected: dict[str, int]             # candidates failing each condition (may overlap)
    pad: int                             # lattice steps of -1 around node_of in padded_nodes
    padded_nodes: np.ndarray             # flat (B, T, Nj + 2 pad, Ni + 2 pad) node ids
    reverse: dict = field(repr=False, default_factory=dict)   # phase -> cell index tables
    timings: dict = field(default_factory=dict)                # s, build stages

    # -- basic queries -------------------------------------------------------------------
    @property
    def size(self) -> int:
        return len(self.policy)

    @property
    def d(self) -> float:
        return self.config.spacing

    @property
    def stride(self) -> int:
        """Cells per lattice step d."""
        return int(round(self.config.spacing / self.grid.resolution))

    def placement(self, node: int) -> Placement:
        """The instance as a ``Placement`` (its trajectory and domains in the map frame)."""
        return Placement(self.palette.policies[int(self.policy[node])],
                         (float(self.origin[node, 0]), float(self.origin[node, 1])),
                         int(self.quarter_turns[node]))

    def kind(self, nodes=None) -> np.ndarray:
        """Kind names of nodes (all by default)."""
        t = self.template if nodes is None else self.template[nodes]
        return np.asarray(KINDS, dtype=object)[self.templates.kind[t]]

    def start_state(self, nodes) -> np.ndarray:
        """Centre (x, y, x', y') of the nodes' start sets, map frame."""
        nodes = np.asarray(nodes)
        c = self.templates.start_center[self.template[nodes]].copy()
        c[..., :2] += self.origin[nodes]
        return c

    def goal_state(self, nodes) -> np.ndarray:
        """Centre (x, y, x', y') of the nodes' goal sets, map frame."""
        nodes = np.asarray(nodes)
        c = self.templates.goal_center[self.template[nodes]].copy()
        c[..., :2] += self.origin[nodes]
        return c

    def nodes_at(self, templates, lattice_xy, block: int = 0) -> np.ndarray:
        """Node ids of templates at lattice indices (gi, gj) of ``block``, -1 if none."""
        t = np.asarray(templates)
        g = np.asarray(lattice_xy)
        Ni, Nj = self.lattice_shape
        ok = (g[..., 0] >= 0) & (g[..., 0] < Ni) & (g[..., 1] >= 0) & (g[..., 1] < Nj)
        gi, gj = np.where(ok, g[..., 0], 0), np.where(ok, g[..., 1], 0)
        return np.where(ok, self.node_of[block, t, gj, gi], -1)

    # -- the cell-to-policy index (5.3.4.1) ----------------------------------------------
    def nodes_covering(self, cells, unique: bool = True) -> np.ndarray:
        """Node ids whose validity cells (D, D' inflated, and the behind/ahead steps, as
        enabled) include any of the flat cell ids ``cells`` of ``grid``: sorted and
        unique, or (``unique=False``) once per (cell, node) pair, for counting."""
        cells = np.asarray(cells, dtype=np.int64).ravel()
        if cells.size == 0:
            return np.zeros(0, np.int64)
        rows, cols = np.divmod(cells, self.grid.shape[1])
        s, P = self.stride, self.pad
        Ni, Nj = self.lattice_shape
        plane = (Nj + 2 * P) * (Ni + 2 * P)
        found = []
        for b, block in enumerate(self.blocks):
            indptr, entry_offset = self.reverse[block.phase]
            rr, cc = rows - block.base[0], cols - block.base[1]
            key = np.mod(rr, s) * s + np.mod(cc, s)
            count = indptr[key + 1] - indptr[key]
            here = ((np.floor_divide(rr, s) + P) * (Ni + 2 * P) + np.floor_divide(cc, s) + P
                    + b * len(self.templates) * plane)
            nodes = self.padded_nodes[np.repeat(here, count) + entry_offset[_expand_ranges(indptr[key], count)]]
            found.append(nodes[nodes >= 0])
        found = np.concatenate(found).astype(np.int64)
        return np.unique(found) if unique else found

    def cells_of(self, node: int, conditions=None) -> np.ndarray:
        """(row, col) cells node ``node`` needs free for ``conditions`` (default: the
        enabled ones, i.e. its entries in the cell index)."""
        block = self.blocks[int(self.block[node])]
        per = self.templates.stencils(block.phase)
        t = int(self.template[node])
        parts = [per[c][t].offsets() for c in (conditions or self.config.conditions)]
        offs = np.unique(np.concatenate(parts), axis=0)
        gi, gj = self.lattice[node]
        return offs + block.base + self.stride * np.array([gj, gi])

    # -- start and goal sets ---------------------------------------------------------------
    def nodes_containing(self, state, which: str = "start", kinds=None, valid=None) -> np.ndarray:
        """Sorted node ids whose start set S (``which="start"``) or goal set G
        (``"goal"``) holds the position state ``state`` (x, y, x', y'), restricted to
        ``kinds`` (names) and, when ``valid`` (N,) bool is given, to valid nodes."""
        z = np.asarray(state, dtype=float)
        if z.shape != (4,) or not np.all(np.isfinite(z)):
            raise ValueError(f"state must be 4 finite numbers (x, y, vx, vy), got {state!r}")
        if which not in ("start", "goal"):
            raise ValueError(f"which must be 'start' or 'goal', got {which!r}")
        tm = self.templates
        center = tm.start_center if which == "start" else tm.goal_center
        shape = tm.start_shape if which == "start" else tm.goal_shape
        sel = np.arange(len(tm))
        if kinds is not None:
            sel = sel[np.isin(tm.kind, [KINDS.index(k) for k in kinds])]
        half = Templates.half_extents(shape[sel])
        near_v = np.all(np.abs(z[2:] - center[sel, 2:]) <= half[:, 2:] + 1e-12, axis=1)
        sel, half = sel[near_v], half[near_v]
        out = [np.zeros(0, np.int64)]
        for b, block in enumerate(self.blocks):
            t_idx, g = _lattice_candidates(
                z[:2], block.shift + self.lattice_min * self.spacing_d + center[sel, :2],
                half[:, :2], self.spacing_d)
            nodes = self.nodes_at(sel[t_idx], g, b)
            keep = nodes >= 0
            if valid is not None:
                keep &= np.asarray(valid)[np.maximum(nodes, 0)]
            nodes, t = nodes[keep], sel[t_idx[keep]]
            dz = z - center[t]
            dz[:, :2] -= self.origin[nodes]
            level = np.einsum("ni,nij,nj->n", dz, shape[t], dz)
            out.append(nodes[level <= 1.0 + 1e-12])
        return np.unique(np.concatenate(out))

    @property
    def spacing_d(self) -> float:
        """The lattice step within one block: d (blocks are shifted copies)."""
        return self.config.spacing

    def summary(self) -> dict:
        return {"instances": int(self.size), "candidates": int(self.candidates),
                "templates": len(self.templates), "spacing_m": self.spacing,
                "blocks": len(self.blocks), "rejected": dict(self.rejected),
                "timings_s": dict(self.timings)}


def _lattice_candidates(point, base_xy: np.ndarray, half: np.ndarray, d: float):
    """(template index, lattice (gi, gj)) pairs whose box ``base_xy + g d +- half`` holds
    ``point``: the only lattice points a set of that extent can contain it from."""
    lo = np.ceil((point - half - base_xy) / d - 1e-12).astype(np.int64)
    hi = np.floor((point + half - base_xy) / d + 1e-12).astype(np.int64)
    n = np.maximum(hi - lo + 1, 0)
    if n.size == 0 or not n.any():
        return np.zeros(0, np.int64), np.zeros((0, 2), np.int64)
    mx = n.max(0)
    ox, oy = (a.ravel() for a in np.meshgrid(np.arange(mx[0]), np.arange(mx[1]), indexing="ij"))
    ok = (ox[None] < n[:, 0, None]) & (oy[None] < n[:, 1, None])
    t_idx = np.nonzero(ok)[0]
    g = np.stack([(lo[:, 0, None] + ox[None])[ok], (lo[:, 1, None] + oy[None])[ok]], 1)
    return t_idx, g


def _expand_ranges(start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """concatenate(arange(s, s + c) for s, c in zip(start, count)), vectorized."""
    total = int(count.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    offs = np.repeat(np.cumsum(count) - count, count)
    return np.repeat(start, count) + (np.arange(total) - offs)


def _reverse_index(stencils: list[Stencil], stride: int, pad: int, shape: tuple[int, int]):
    """The cell index of one phase: a CSR over residues (drow mod s, dcol mod s) of the
    entries (template t, offset o), each stored as its offset in the padded flat node
    array, so cell c of a block holds t at lattice point g iff c - base - s g = o."""
    Ni, Nj = shape
    parts = [(np.full(len(o), t), o) for t, o in enumerate(st.offsets() for st in stencils) if len(o)]
    if not parts:
        return np.zeros(stride * stride + 1, np.int64), np.zeros(0, np.int64)
    tmpl = np.concatenate([p[0] for p in parts])
    cells = np.concatenate([p[1] for p in parts])
    key = np.mod(cells[:, 0], stride) * stride + np.mod(cells[:, 1], stride)
    order = np.argsort(key, kind="stable")
    indptr = np.zeros(stride * stride + 1, np.int64)
    np.add.at(indptr, key + 1, 1)
    q = np.floor_divide(cells[order], stride)
    assert np.abs(q).max() + 2 <= pad, "pad too small for the cell index"
    width = Ni + 2 * pad
    offset = tmpl[order] * (Nj + 2 * pad) * width - q[:, 0] * width - q[:, 1]
    return np.cumsum(indptr), offset


def _union_stencils(per: dict[str, list[Stencil]], conditions) -> list[Stencil]:
    """Per template, the union of the conditions' stencils."""
    out = []
    for t in range(len(per[CONDITIONS[0]])):
        offs = [per[c][t].offsets() for c in conditions]
        offs = np.concatenate([o for o in offs if len(o)] or [np.zeros((0, 2), np.int64)])
        if len(offs) == 0:
            out.append(Stencil(np.zeros(2, np.int64), np.zeros((0, 0), bool)))
            continue
        lo = offs.min(0)
        mask = np.zeros(offs.max(0) - lo + 1, bool)
        mask[offs[:, 0] - lo[0], offs[:, 1] - lo[1]] = True
        out.append(Stencil(lo, mask))
    return out


class _OccupancyQueries:
    """Look-ups on a padded occupancy grid: ``next_occupied[r, c]`` is the first occupied
    column at or after c in row r (a run [c0, c1] is free iff it is > c1), ``integral``
    the 2-D prefix sums (a box is free iff its sum is 0)."""

    def __init__(self, occupied: np.ndarray, pad: int):
        occ = np.pad(occupied, pad, constant_values=True)
        width = occ.shape[1]
        col = np.where(occ, np.arange(width, dtype=np.int32)[None, :], np.int32(width))
        self.next_occupied = np.minimum.accumulate(col[:, ::-1], axis=1)[:, ::-1]
        self.integral = np.zeros((occ.shape[0] + 1, width + 1), np.int32)
        np.cumsum(np.cumsum(occ, 0, dtype=np.int32), 1, out=self.integral[1:, 1:])
        self.pad = pad

    def box_occupied(self, rows, cols, r0, c0, r1, c1) -> np.ndarray:
        """(Nj, Ni) whether cells [rows + r0, rows + r1] x [cols + c0, cols + c1] hold an
        obstacle, for every (rows[j], cols[i])."""
        S = self.integral
        R0, R1 = (rows + r0)[:, None], (rows + r1 + 1)[:, None]
        C0, C1 = (cols + c0)[None, :], (cols + c1 + 1)[None, :]
        return (S[R1, C1] - S[R0, C1] - S[R1, C0] + S[R0, C0]) > 0


def _blocked(q: _OccupancyQueries, stencils: list[Stencil], rows: np.ndarray, cols: np.ndarray,
             candidate: np.ndarray) -> np.ndarray:
    """(T, Nj, Ni) whether template t at the lattice point in padded cell (rows[j],
    cols[i]) has an occupied cell, for ``candidate`` (Nj, Ni) points. Points whose
    template bounding box is free are free; only the others look at the template's runs
    of cells (one ``next_occupied`` look-up per run)."""
    bad = np.zeros((len(stencils),) + candidate.shape, bool)
    for t, st in enumerate(stencils):
        if not st.mask.any():
            continue
        (r0, c0), (r1, c1) = st.lo, st.lo + np.array(st.mask.shape) - 1
        gj, gi = np.nonzero(candidate & q.box_occupied(rows, cols, r0, c0, r1, c1))
        if gj.size == 0:
            continue
        runs = st.runs()
        r = rows[gj][:, None] + runs[None, :, 0]
        c = cols[gi][:, None]
        hit = q.next_occupied[r, c + runs[None, :, 1]] <= c + runs[None, :, 2]
        bad[t, gj, gi] = hit.any(axis=1)
    return bad


def instantiate(palette, grid, config: LibraryConfig | None = None,
                spacing: float | None = None, templates: Templates | None = None,
                region: tuple[float, float, float, float] | None = None) -> PolicyLibrary:
    """The valid instances of ``palette`` (``policies``, ``prepares``) on ``grid`` (any
    form ``as_grid_map`` accepts) at lattice spacing ``spacing`` (default d; d halved a
    whole number of times). ``templates`` from ``build_templates`` for the same palette,
    configuration and spacing skip the rasterization (they do not depend on the map).
    ``region`` (x0, x1, y0, y1), m: start points only there (default: the whole map)."""
    import time
    t0 = time.perf_counter()
    config = config or LibraryConfig.from_config()
    d = config.spacing
    h = d if spacing is None else float(spacing)
    if not (_is_multiple(d, h) and _is_power_of_two(round(d / h))):
        raise ValueError(f"spacing {h} m must be d = {d} m halved a whole number of times")
    policies = list(palette.policies)
    step = getattr(palette, "grid_step", None)
    if step is not None and abs(float(step) - d) > 1e-9:
        raise PaletteConventionError(f"the palette is designed for d = {step} m, the library is "
                                     f"configured for d = {d} m (library.spacing)")
    check_palette(policies, palette.prepares, d)
    source = as_grid_map(grid, config.unknown_is_occupied)
    cgrid = source.resampled(config.cell_size)
    if templates is None:
        templates = build_templates(policies, config, h)
    t1 = time.perf_counter()

    f, k = templates.subcell, templates.k
    s = int(round(d / config.cell_size))
    x_min, x_max, y_min, y_max = source.extent
    if region is not None:
        x0, x1, y0, y1 = (float(v) for v in region)
        if not (x_min <= x0 <= x1 <= x_max and y_min <= y0 <= y1 <= y_max):
            raise ValueError(f"region {region} must lie on the map {source.extent}")
        x_min, x_max, y_min, y_max = x0, x1, y0, y1
    gmin = np.array([math.floor(x_min / d), math.floor(y_min / d)], np.int64)
    Ni, Nj = (np.array([math.ceil(x_max / d), math.ceil(y_max / d)]) - gmin + 1).tolist()
    X0 = np.round(np.array(cgrid.origin) / f).astype(np.int64)
    m = int(round(d / h))
    blocks = []
    for sy in range(m):
        for sx in range(m):
            shift = np.array([sx * h, sy * h])
            pf = np.round((shift + gmin * d) / f).astype(np.int64) - X0   # sub-cells from the grid origin
            blocks.append(Block(shift, (int(pf[0] % k), int(pf[1] % k)),
                                np.array([pf[1] // k, pf[0] // k], np.int64)))

    conditions = config.conditions
    reach = max(st.reach() for blk in blocks for per in [templates.stencils(blk.phase)]
                for c in CONDITIONS for st in per[c])
    # lattice points lie at most two steps d off the grid (the lattice range is rounded
    # out, the blocks shifted by less than d): pad so that all their cells are on the array
    queries = _OccupancyQueries(cgrid.occupied, pad=max(reach, 0) + 2 * s + 2)
    T = len(templates)
    valid = np.zeros((len(blocks), T, Nj, Ni), bool)
    on_map = np.zeros((len(blocks), Nj, Ni), bool)
    rejected = {cond: 0 for cond in CONDITIONS}
    for b, blk in enumerate(blocks):
        xs = blk.shift[0] + (gmin[0] + np.arange(Ni)) * d
        ys = blk.shift[1] + (gmin[1] + np.arange(Nj)) * d
        on_map[b] = (((ys >= y_min) & (ys <= y_max))[:, None]
                     & ((xs >= x_min) & (xs <= x_max))[None, :])
        rows = queries.pad + blk.base[0] + s * np.arange(Nj)
        cols = queries.pad + blk.base[1] + s * np.arange(Ni)
        ok = np.broadcast_to(on_map[b], (T, Nj, Ni)).copy()
        per = templates.stencils(blk.phase)
        for cond in CONDITIONS:
            bad = _blocked(queries, per[cond], rows, cols, on_map[b])
            rejected[cond] += int(bad.sum())
            if cond in conditions:
                ok &= ~bad
        valid[b] = ok
    t2 = time.perf_counter()

    bi, ti, gj, gi = np.nonzero(valid)
    node_of = np.full(valid.shape, -1, np.int32)
    node_of[bi, ti, gj, gi] = np.arange(bi.size, dtype=np.int32)
    lattice = np.stack([gi, gj], 1).astype(np.int64)
    shifts = np.array([blk.shift for blk in blocks])
    # the padded node array: every lattice index a look-up can form (a cell's candidates,
    # a successor's end point) stays inside it, so look-ups need no bounds checks
    P = max(reach, int(np.abs(templates.step).max(initial=0)) * s) // s + 3
    padded = np.pad(node_of, ((0, 0), (0, 0), (P, P), (P, P)), constant_values=-1).ravel()
    reverse = {phase: _reverse_index(_union_stencils(templates.stencils(phase), conditions), s, P,
                                     (Ni, Nj))
               for phase in {blk.phase for blk in blocks}}
    t3 = time.perf_counter()
    return PolicyLibrary(
        palette=palette, config=config, grid=cgrid, spacing=h, templates=templates,
        blocks=blocks, lattice_min=gmin, lattice_shape=(Ni, Nj), node_of=node_of,
        policy=templates.policy[ti], quarter_turns=templates.quarter_turns[ti],
        template=ti.astype(np.int64), block=bi.astype(np.int64), lattice=lattice,
        origin=shifts[bi] + (gmin + lattice) * d, candidates=int(on_map.sum()) * T,
        rejected=rejected, pad=P, padded_nodes=padded, reverse=reverse,
        timings={"templates": t1 - t0, "validity": t2 - t1, "index": t3 - t2})


# ----------------------------------------------------------------------------------------
# coverage (5.3.1)


def sample_states(grid: GridMap, footprint_radius: float, samples: int, speed_bound: float,
                  seed: int = 0) -> np.ndarray:
    """(samples, 4) states uniform over the bounded position state space: positions in
    the cells whose centre is at least ``footprint_radius`` from an obstacle cell's
    centre, velocities uniform in the disc of radius ``speed_bound`` (m/s)."""
    if samples < 1 or not (math.isfinite(speed_bound) and speed_bound >= 0):
        raise ValueError(f"coverage: need samples >= 1 and speed_bound >= 0, got {samples}, {speed_bound}")
    rng = np.random.default_rng(seed)
    free = np.flatnonzero((~grid.occupied & (grid.clearance() >= footprint_radius)).ravel())
    if free.size == 0:
        raise ValueError("coverage: the map has no footprint-free cell")
    cell = free[rng.integers(0, free.size, samples)]
    rows, cols = np.divmod(cell, grid.shape[1])
    xy = grid.cell_centers(rows, cols) + (rng.random((samples, 2)) - 0.5) * grid.resolution
    speed = speed_bound * np.sqrt(rng.random(samples))
    heading = 2.0 * math.pi * rng.random(samples)
    return np.column_stack([xy, speed * np.cos(heading), speed * np.sin(heading)])


def covered(library: PolicyLibrary, states: np.ndarray) -> np.ndarray:
    """(M,) whether each state lies in the start set of some instance of ``library``.

    Templates with the same start set are checked together; per template group only the
    few lattice points whose set's bounding box holds a sample are tried.
    """
    states = np.asarray(states, dtype=float)
    tm = library.templates
    key = np.round(np.concatenate([tm.start_center, tm.start_shape.reshape(len(tm), -1)], 1), 9)
    _, group = np.unique(key, axis=0, return_inverse=True)
    group = group.ravel()
    hit = np.zeros(len(states), bool)
    d = library.spacing_d
    for g in range(group.max() + 1):
        members = np.flatnonzero(group == g)
        t0 = members[0]
        center, P = tm.start_center[t0], tm.start_shape[t0]
        half = Templates.half_extents(P[None])[0]
        for b, block in enumerate(library.blocks):
            here = (library.node_of[b, members] >= 0).any(axis=0)      # (Nj, Ni)
            todo = np.flatnonzero(~hit & np.all(np.abs(states[:, 2:] - center[2:]) <= half[2:], 1))
            if todo.size == 0 or not here.any():
                continue
            z = states[todo]
            base = block.shift + library.lattice_min * d + center[:2]
            lo = np.ceil((z[:, :2] - half[:2] - base) / d - 1e-12).astype(np.int64)
            hi = np.floor((z[:, :2] + half[:2] - base) / d + 1e-12).astype(np.int64)
            Ni, Nj = library.lattice_shape
            for ox in range(int((hi - lo)[:, 0].max(initial=-1)) + 1):
                for oy in range(int((hi - lo)[:, 1].max(initial=-1)) + 1):
                    gi, gj = lo[:, 0] + ox, lo[:, 1] + oy
                    ok = (gi <= hi[:, 0]) & (gj <= hi[:, 1]) & (gi >= 0) & (gi < Ni) & (gj >= 0) & (gj < Nj)
                    ok[ok] = here[gj[ok], gi[ok]]
                    dz = z[ok] - center
                    dz[:, :2] -= base - center[:2] + np.stack([gi[ok], gj[ok]], 1) * d
                    inside = np.einsum("ni,ij,nj->n", dz, P, dz) <= 1.0 + 1e-12
                    hit[todo[np.flatnonzero(ok)[inside]]] = True
    return hit


def coverage(library: PolicyLibrary, config: CoverageConfig | None = None) -> float:
    """Fraction of uniformly sampled bounded position states in some start set."""
    config = config or CoverageConfig.from_config()
    states = sample_states(library.grid, library.config.footprint_radius, config.samples,
                           config.speed_bound, config.seed)
    return float(covered(library, states).mean())


def instantiate_to_coverage(palette, grid, config: LibraryConfig | None = None,
                            coverage_config: CoverageConfig | None = None):
    """Instantiate at spacing d, then d/2, d/4, ... until the coverage reaches the target
    or ``max_halvings`` is used up. Returns (library, history): history lists per spacing
    ``spacing_m``, ``coverage``, ``instances`` and ``seconds``."""
    import time
    config = config or LibraryConfig.from_config()
    cov = coverage_config or CoverageConfig.from_config()
    history = []
    for halvings in range(cov.max_halvings + 1):
        t0 = time.perf_counter()
        lib = instantiate(palette, grid, config, spacing=config.spacing / 2 ** halvings)
        value = coverage(lib, cov)
        history.append({"spacing_m": lib.spacing, "coverage": value, "instances": lib.size,
                        "seconds": time.perf_counter() - t0})
        if value >= cov.target:
            break
    return lib, history
