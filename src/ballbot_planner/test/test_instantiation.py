"""Instantiation of a palette on a map (thesis 5.3.1): validity, the cell index, coverage."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from graph_fixtures import config, empty_room, find_node, full_palette, small_palette
from ballbot_planner.instantiation import (CONDITIONS, CoverageConfig, PaletteConventionError,
                                           covered, instantiate, instantiate_to_coverage,
                                           sample_states)
from ballbot_planner.procedural_maps import fill_box, lab_like_map, random_box_map
from ballbot_planner.synthetic_palette import SyntheticPalette, make_policy


def _with_obstacle_cells(grid, cells):
    occ = grid.occupied.copy()
    for x, y in cells:
        r, c = grid.cell_of((x, y))
        occ[r, c] = True
    return grid.with_occupied(occ)


def _region_points(placement, radius):
    """Dense points of a placed policy's swept D(t), D'(t) projections inflated by radius."""
    pts = []
    theta = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    disc = np.concatenate([[[0.0, 0.0]]] + [r * np.stack([np.cos(theta), np.sin(theta)], 1)
                                            for r in (0.5 * radius, 0.999 * radius)])
    for k in range(0, len(placement.policy.t), 2):
        for E in (placement.D(k), placement.D_outer(k)):
            S = np.linalg.inv(E.shape)[:2, :2]
            L = np.linalg.cholesky(S)
            boundary = E.center[:2] + 0.999 * np.stack([np.cos(theta), np.sin(theta)], 1) @ L.T
            ring = np.concatenate([boundary, E.center[None, :2]])
            pts.append((ring[:, None, :] + disc[None]).reshape(-1, 2))
    return np.concatenate(pts)


def test_templates_cover_every_cell_the_inflated_domains_touch_and_little_more():
    pal = full_palette()
    cfg = config()
    lib = instantiate(pal, empty_room(8.0, 8.0), cfg)
    rng = np.random.default_rng(0)
    res, radius = lib.grid.resolution, cfg.footprint_radius
    W = lib.grid.shape[1]
    for node in rng.choice(lib.size, 25, replace=False):
        pl = lib.placement(node)
        rc = lib.cells_of(node, ["domains"])
        cells = rc[:, 0] * W + rc[:, 1]
        pts = _region_points(pl, radius)
        touched = np.unique(lib.grid.cell_of(pts) @ [W, 1])
        missing = np.setdiff1d(touched, cells)
        assert missing.size == 0, (pal.policies[lib.policy[node]].name, missing.size)
        # tight: a listed cell's centre is at most half a cell diagonal (a cell touching the
        # region) plus 3 rasterization sub-cells from the region
        gap, _ = cKDTree(pts).query(lib.grid.cell_centers(rc[:, 0], rc[:, 1]))
        assert gap.max() < res / np.sqrt(2) + 3 * lib.templates.subcell


def test_each_validity_condition_alone_rejects_an_instance():
    pal = small_palette()
    room = empty_room(6.0, 6.0)
    lib = instantiate(pal, room, config())
    node = find_node(lib, "cruise_slow", (3.0, 3.0), 0)
    assert node >= 0
    sets = {c: {tuple(rc) for rc in lib.cells_of(node, [c])} for c in CONDITIONS}
    for cond in CONDITIONS:
        others = set().union(*(sets[c] for c in CONDITIONS if c != cond))
        only = sorted(sets[cond] - others)
        assert only, cond
        r, c = only[len(only) // 2]
        xy = lib.grid.cell_centers(r, c)
        if cond == "behind":
            assert xy[0] < 3.0 - 0.184           # behind the start, beyond the domains
        if cond == "ahead":
            assert xy[0] > 3.5 + 0.184           # past the end
        blocked = _with_obstacle_cells(lib.grid, [xy])
        strict = instantiate(pal, blocked, config())
        assert find_node(strict, "cruise_slow", (3.0, 3.0), 0) == -1, cond
        assert strict.rejected[cond] > lib.rejected[cond]
        relaxed = instantiate(pal, blocked, config(conditions=[c for c in CONDITIONS if c != cond]))
        assert find_node(relaxed, "cruise_slow", (3.0, 3.0), 0) >= 0, cond
    # a rest instance has no behind or ahead step
    rest = find_node(lib, "rest", (3.0, 3.0), 0)
    assert lib.cells_of(rest, ["behind"]).size == 0 and lib.cells_of(rest, ["ahead"]).size == 0


def test_validity_equals_brute_force_over_every_candidate():
    pal = small_palette()
    grid = random_box_map(3.5, 3.0, 3, seed=5, resolution=0.05)
    lib = instantiate(pal, grid, config())
    occ = lib.grid.occupied
    T = len(lib.templates)
    Ni, Nj = lib.lattice_shape
    for b, block in enumerate(lib.blocks):
        per = lib.templates.stencils(block.phase)
        for t in range(T):
            offs = np.concatenate([per[c][t].offsets() for c in lib.config.conditions])
            for gj in range(Nj):
                for gi in range(Ni):
                    x, y = block.shift + (lib.lattice_min + (gi, gj)) * lib.d
                    x0, x1, y0, y1 = grid.extent
                    if not (x0 <= x <= x1 and y0 <= y <= y1):
                        continue
                    rc = offs + block.base + lib.stride * np.array([gj, gi])
                    inside = ((rc >= 0) & (rc < occ.shape)).all(axis=1)
                    ok = inside.all() and not occ[rc[:, 0], rc[:, 1]].any()
                    assert (lib.node_of[b, t, gj, gi] >= 0) == ok, (t, gi, gj)


def test_cell_index_lists_exactly_the_nodes_whose_cells_hold_the_cell():
    pal = small_palette()
    lib = instantiate(pal, lab_like_map(), config())
    W = lib.grid.shape[1]
    expected = {}
    for n in range(lib.size):
        for r, c in lib.cells_of(n):
            expected.setdefault(r * W + c, set()).add(n)
    cells = np.arange(lib.grid.occupied.size)
    for cell in cells:
        assert set(lib.nodes_covering([cell]).tolist()) == expected.get(cell, set()), cell
    many = lib.nodes_covering(cells, unique=False)
    assert many.size == sum(len(v) for v in expected.values())


def test_start_and_goal_set_queries_equal_brute_force():
    pal = full_palette()
    lib = instantiate(pal, lab_like_map(), config())
    rng = np.random.default_rng(1)
    S = lib.templates.start_shape[lib.template]
    G = lib.templates.goal_shape[lib.template]
    for _ in range(60):
        node = rng.integers(lib.size)
        z = lib.start_state(node) + rng.normal(0, [0.06, 0.06, 0.1, 0.1])
        dz = z - lib.start_state(np.arange(lib.size))
        brute = np.flatnonzero(np.einsum("ni,nij,nj->n", dz, S, dz) <= 1.0)
        assert lib.nodes_containing(z, "start").tolist() == brute.tolist()
        dz = z - lib.goal_state(np.arange(lib.size))
        brute = np.flatnonzero(np.einsum("ni,nij,nj->n", dz, G, dz) <= 1.0)
        assert lib.nodes_containing(z, "goal").tolist() == brute.tolist()
    with pytest.raises(ValueError, match="finite"):
        lib.nodes_containing([1.0, np.nan, 0, 0])


def test_instances_are_placements_of_their_policies():
    pal = full_palette()
    lib = instantiate(pal, lab_like_map(), config())
    for node in range(0, lib.size, 37):
        pl = lib.placement(node)
        S = pl.D(0)
        np.testing.assert_allclose(S.center, lib.start_state(node), atol=1e-12)
        np.testing.assert_allclose(S.shape, lib.templates.start_shape[lib.template[node]], atol=1e-9)
        np.testing.assert_allclose(pl.position()[-1], lib.goal_state(node)[:2], atol=1e-9)
        np.testing.assert_allclose(np.round(lib.origin[node] / 0.5) * 0.5, lib.origin[node])


def test_symmetric_rest_is_one_instance_per_point():
    pal = small_palette()
    lib = instantiate(pal, empty_room(3.0, 3.0), config())
    rest = pal.index("rest")
    assert len(set(lib.templates.of[rest])) == 1
    assert len(set(lib.templates.of[pal.index("cruise_slow")])) == 4
    unmerged = instantiate(pal, empty_room(3.0, 3.0), config(merge_symmetric=False))
    n_rest = (lib.policy == rest).sum()
    assert (unmerged.policy == rest).sum() == 4 * n_rest
    assert unmerged.size - lib.size == 3 * n_rest


def test_coverage_rises_as_the_spacing_halves():
    pal = full_palette()
    cov = CoverageConfig(target=1.0, max_halvings=2, samples=6000, speed_bound=0.25, seed=3)
    lib, history = instantiate_to_coverage(pal, lab_like_map(), config(), cov)
    values = [h["coverage"] for h in history]
    assert [h["spacing_m"] for h in history] == [0.5, 0.25, 0.125]
    assert values[0] > 0 and values[0] < values[1] < values[2]
    assert [h["instances"] for h in history] == sorted(h["instances"] for h in history)
    assert lib.spacing == 0.125 and len(lib.blocks) == 16
    # a reachable target stops at the first spacing that meets it
    lib2, hist2 = instantiate_to_coverage(pal, lab_like_map(), config(),
                                          CoverageConfig(values[1] - 1e-9, 2, 6000, 0.25, 3))
    assert len(hist2) == 2 and lib2.spacing == 0.25


def test_coverage_samples_are_uniform_states_of_the_free_space():
    lib = instantiate(small_palette(), lab_like_map(), config())
    z = sample_states(lib.grid, 0.184, 4000, 0.25, seed=0)
    assert np.all(np.hypot(z[:, 2], z[:, 3]) <= 0.25)
    r, c = lib.grid.cell_of(z[:, :2]).T
    assert not lib.grid.occupied[r, c].any()
    assert lib.grid.clearance()[r, c].min() >= 0.184
    # a state is covered iff some node's start set holds it
    hit = covered(lib, z[:300])
    for zi, h in zip(z[:300], hit):
        assert h == (lib.nodes_containing(zi, "start").size > 0)


def test_palette_conventions_are_enforced():
    good = make_policy("cruise", "cruise", (0.5, 0), (0.5, 0), (0.5, 0), 1.0)
    off_grid = make_policy("odd", "maneuver", (0, 0), (0.3, 0), (0, 0), 1.0)
    diagonal = make_policy("diag", "cruise", (0.5, 0.5), (0.5, 0.5), (0.5, 0.5), 1.0)
    room = empty_room(3.0, 3.0)
    with pytest.raises(PaletteConventionError, match="multiple of d"):
        instantiate(SyntheticPalette([good, off_grid], []), room, config())
    with pytest.raises(PaletteConventionError, match="grid axis"):
        instantiate(SyntheticPalette([diagonal], []), room, config())
    with pytest.raises(PaletteConventionError, match="prepares entry"):
        instantiate(SyntheticPalette([good], [(0, 1, 0)]), room, config())
    with pytest.raises(ValueError, match="halved"):
        instantiate(SyntheticPalette([good], []), room, config(), spacing=0.3)
    with pytest.raises(ValueError, match="multiple of cell_size"):
        config(cell_size=0.3)
    with pytest.raises(PaletteConventionError, match="designed for d = 1.0"):
        instantiate(SyntheticPalette([good], [], grid_step=1.0), room, config())


def test_a_map_with_an_off_lattice_origin_and_resolution_is_handled():
    pal = small_palette()
    occ = np.zeros((45, 45), bool)
    grid = empty_room(3.0, 3.0).__class__(occ, 0.07, (0.013, -0.021))
    fill_box(occ, 0.07, (0.013, -0.021), 1.4, 1.4, 1.6, 1.6)
    lib = instantiate(pal, grid, config())
    assert lib.size > 0 and lib.grid.resolution == 0.1
    # nothing valid touches the obstacle or leaves the map
    for n in range(lib.size):
        rc = lib.cells_of(n)
        assert not lib.grid.occupied[rc[:, 0], rc[:, 1]].any()


def test_region_limits_the_start_points_not_the_domains():
    pal = small_palette()
    room = empty_room(6.0, 6.0)
    whole = instantiate(pal, room, config())
    part = instantiate(pal, room, config(), region=(2.0, 3.5, 2.0, 3.0))
    assert part.origin[:, 0].min() >= 2.0 and part.origin[:, 0].max() <= 3.5
    assert part.origin[:, 1].min() >= 2.0 and part.origin[:, 1].max() <= 3.0
    inside = np.all((whole.origin >= [2.0, 2.0]) & (whole.origin <= [3.5, 3.0]), axis=1)
    assert part.size == inside.sum()          # the same instances as on the whole map
    with pytest.raises(ValueError, match="region"):
        instantiate(pal, room, config(), region=(-5.0, 1.0, 0.0, 1.0))
