"""The broad phase changes no cost: grid on == every solid tested, bit for bit.

The grid only decides which exact tests run, so the strongest check is equality of the cost
terms with and without it, on random worlds and on segments chosen to be hard for a grid walk:
along cell faces, through cell corners, ending on boundaries, leaving the grid.
"""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from strategies import HI, LO, SETTINGS, obstacles, paths, peaks

from uavpath_mission.core.arrays import N_TERMS
from uavpath_mission.core.broadphase import segment_cells
from uavpath_mission.core.cost import path_terms_into
from uavpath_mission.world.broadphase import (
    MIN_SOLIDS,
    broad_phase_pays,
    cell_side_m,
    with_broad_phase,
)
from uavpath_mission.world.obstacles import Box, Circle, Cylinder, Sphere
from uavpath_mission.world.terrain import Peak, Terrain
from uavpath_mission.world.world import KERNEL_EXTRA_MARGIN_M, World


def k_terms(path, arrays, op_range_m):
    out = np.empty(N_TERMS)
    path_terms_into(np.ascontiguousarray(path, dtype=np.float64), arrays, float(op_range_m), out)
    return out


def no_grid(arrays):
    return arrays._replace(grid_n=np.zeros(3, dtype=np.int64))


@st.composite
def gridded_worlds(draw, dimensions=3):
    world = World(dimensions, LO, HI, obstacles=tuple(draw(st.lists(obstacles, max_size=12))),
                  terrain=Terrain(tuple(draw(st.lists(peaks, max_size=3)))), altitude_m=10.0)
    arrays = world.compile(draw(st.floats(0.0, 3.0)), draw(st.floats(0.0, 5.0)),
                           draw(st.one_of(st.just(math.inf), st.floats(20.0, 80.0))))
    return with_broad_phase(arrays, dimensions, level=draw(st.integers(1, 5)))


def snap(path, arrays, draw):
    """Move some coordinates onto cell boundaries (faces, edges, corners of the lattice)."""
    out = path.copy()
    for q in range(out.shape[0]):
        for axis in range(3):
            if draw(st.booleans()):
                n = int(arrays.grid_n[axis])
                i = draw(st.integers(0, n))
                v = arrays.grid_lo[axis] + i * arrays.grid_cell_m[axis]
                out[q, axis] = min(max(v, LO[axis]), HI[axis])
    return out


@SETTINGS
@given(arrays=gridded_worlds(), path=paths(), data=st.data())
def test_terms_equal_with_and_without_grid(arrays, path, data):
    if data.draw(st.booleans()):
        path = snap(path, arrays, data.draw)
    np.testing.assert_array_equal(k_terms(path, arrays, 100.0), k_terms(path, no_grid(arrays), 100.0))


@SETTINGS
@given(arrays=gridded_worlds(dimensions=2), path=paths(), data=st.data())
def test_terms_equal_with_and_without_grid_2d(arrays, path, data):
    path = path.copy()
    path[:, 2] = 10.0
    if data.draw(st.booleans()):
        path = snap(path, arrays, data.draw)
        path[:, 2] = 10.0
    np.testing.assert_array_equal(k_terms(path, arrays, 100.0), k_terms(path, no_grid(arrays), 100.0))


def lattice_of_boxes(level):
    """One small box in the middle of every cell: a segment's candidates are the cells it visits."""
    base = World(3, LO, HI).compile(0.0)
    probe = with_broad_phase(base, 3, level=level)
    n, lo, side = probe.grid_n, probe.grid_lo, probe.grid_cell_m
    boxes = []
    for k in range(n[2]):
        for j in range(n[1]):
            for i in range(n[0]):
                c = lo + (np.array([i, j, k]) + 0.5) * side
                boxes.append(Box(tuple(c - 0.25 * side), tuple(c + 0.25 * side)))
    return with_broad_phase(World(3, LO, HI, obstacles=tuple(boxes)).compile(0.0), 3, level=level)


def visited_cells(arrays, p0, p1):
    out = np.empty(int(arrays.grid_n.sum()), dtype=np.int64)
    count = segment_cells(np.asarray(p0, float), np.asarray(p1, float), arrays.grid_lo, arrays.grid_cell_m,
                          arrays.grid_n, out)
    return set(out[:count].tolist()) if count >= 0 else None


def crossed_cells(arrays, p0, p1, slack_m):
    """Brute force: cells whose box, grown by ``slack_m`` (shrunk if negative), the segment meets."""
    n, lo, side = arrays.grid_n, arrays.grid_lo, arrays.grid_cell_m
    k, j, i = np.meshgrid(np.arange(n[2]), np.arange(n[1]), np.arange(n[0]), indexing="ij")
    idx = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1)
    a = lo + idx * side - slack_m
    b = a + side + 2 * slack_m
    p0 = np.asarray(p0, float)
    d = np.asarray(p1, float) - p0
    t0 = np.zeros(len(idx))
    t1 = np.ones(len(idx))
    for ax in range(3):
        if d[ax] == 0.0:
            outside = (p0[ax] < a[:, ax]) | (p0[ax] > b[:, ax])
            t1[outside] = -1.0
            continue
        u, v = (a[:, ax] - p0[ax]) / d[ax], (b[:, ax] - p0[ax]) / d[ax]
        t0 = np.maximum(t0, np.minimum(u, v))
        t1 = np.minimum(t1, np.maximum(u, v))
    hit = idx[t0 <= t1]
    return set((hit[:, 0] + n[0] * (hit[:, 1] + n[1] * hit[:, 2])).tolist())


@pytest.mark.parametrize("level", [1, 2])
def test_walk_visits_every_cell_the_segment_crosses(level):
    arrays = lattice_of_boxes(level)
    rng = np.random.default_rng(level)
    n, lo, side = arrays.grid_n, arrays.grid_lo, arrays.grid_cell_m
    corners = 0
    for trial in range(300):
        p0, p1 = rng.uniform(LO, HI), rng.uniform(LO, HI)
        if trial % 3 == 0:  # through lattice corners: the walk's hardest case
            p0 = np.clip(lo + rng.integers(0, n + 1) * side, LO, HI)
            p1 = np.clip(lo + rng.integers(0, n + 1) * side, LO, HI)
        elif trial % 3 == 1:  # in a face plane
            p0[0] = p1[0] = min(max(lo[0] + rng.integers(0, n[0] + 1) * side[0], LO[0]), HI[0])
        visited = visited_cells(arrays, p0, p1)
        assert visited is not None
        # Every cell the segment truly passes through is visited; contacts with a face, edge or
        # corner may resolve to either side, but the walk never strays farther than that.
        inner = crossed_cells(arrays, p0, p1, -1e-7)
        outer = crossed_cells(arrays, p0, p1, 1e-7)
        assert inner <= visited <= outer, (p0, p1)
        corners += len(outer) > len(inner)
    assert corners > 50  # the boundary cases really were exercised


def test_segment_off_the_grid_falls_back_to_every_solid():
    world = World(3, LO, HI, obstacles=(Sphere((0.0, 0.0, 40.0), 5.0),))
    arrays = with_broad_phase(world.compile(0.0), 3, level=2)
    assert visited_cells(arrays, (0.0, 0.0, 40.0), (0.0, 0.0, 500.0)) is None
    path = np.array([[0.0, 0.0, 500.0], [0.0, 0.0, 40.0]])
    terms = k_terms(path, arrays, 1e3)
    assert terms[1] == pytest.approx(5.0 + KERNEL_EXTRA_MARGIN_M)
    np.testing.assert_array_equal(terms, k_terms(path, no_grid(arrays), 1e3))


@SETTINGS
@given(arrays=gridded_worlds(), data=st.data())
def test_clear_cells_are_inside_the_padded_band(arrays, data):
    """Points of cells whose ground flag is 0 are inside the band the kernel tests (truly)."""
    clear = np.flatnonzero(arrays.grid_ground == 0)
    if not clear.size or arrays.terrain_on == 0.0:
        return
    n, lo, side = arrays.grid_n, arrays.grid_lo, arrays.grid_cell_m
    terrain = Terrain(tuple(Peak(h, (a, b), sp) for h, a, b, sp in arrays.peaks))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    cells = rng.choice(clear, size=min(40, clear.size), replace=False)
    i, j, k = cells % n[0], (cells // n[0]) % n[1], cells // (n[0] * n[1])
    corner = lo + np.stack([i, j, k], axis=1) * side
    for u in (rng.uniform(0.0, 1.0, (cells.size, 3)), rng.integers(0, 2, (cells.size, 3)).astype(float)):
        p = corner + u * side
        agl = p[:, 2] - terrain.height_at(p[:, 0], p[:, 1])
        assert np.all(agl >= arrays.agl_lo_m + arrays.terrain_pad_m)
        assert np.all(agl <= arrays.agl_hi_m - arrays.terrain_pad_m)


def spheres_world(n, radius_m, dimensions=3):
    rng = np.random.default_rng(n)
    solids = tuple(Sphere(tuple(rng.uniform(-50, 50, 2)) + (rng.uniform(10, 70),), radius_m) for _ in range(n))
    return World(dimensions, LO, HI, obstacles=solids).compile(0.0)


def test_cells_are_four_sphere_sizes_unless_that_leaves_them_nearly_empty():
    # 1000 spheres of 2 m diameter in 120 x 120 x 80 m: a cell holding 16 spheres' share of the
    # volume is (16 * 1.152e6 / 1000) ** (1/3) = 26.4 m, more than 4 x 2 m.
    assert cell_side_m(spheres_world(1000, 1.0), 3) == pytest.approx((16 * 120 * 120 * 80 / 1000) ** (1 / 3), rel=1e-4)
    # Big spheres: the size wins (4 x the diameter of the kernel's grown 6 m spheres).
    assert cell_side_m(spheres_world(1000, 6.0), 3) == pytest.approx(8 * (6.0 + KERNEL_EXTRA_MARGIN_M), rel=1e-6)
    # Mixed sizes: the median, so one huge box does not coarsen the grid.
    arrays = World(3, LO, HI, obstacles=(Sphere((0, 0, 40), 3.0),) * 5 + (Box((-50, -50, 0), (50, 50, 70)),)).compile(0.0)
    assert cell_side_m(arrays._replace(spheres=np.repeat(arrays.spheres, 600, axis=0)), 3) == pytest.approx(8 * (3.0 + KERNEL_EXTRA_MARGIN_M), rel=1e-6)


def test_cells_are_two_solid_sizes_when_most_solids_are_not_spheres():
    # Cylinders and boxes get their exact test wherever they are listed: cells stay small.
    rng = np.random.default_rng(2)
    solids = tuple(Cylinder(tuple(rng.uniform(-50, 50, 2)), 1.0, 0.0, 20.0) for _ in range(300))
    arrays = World(3, LO, HI, obstacles=solids + (Sphere((0, 0, 40), 1.0),) * 10).compile(0.0)
    sizes = np.concatenate([2 * arrays.cylinders[:, 2], 2 * arrays.spheres[:, 3]])
    sizes = np.maximum(sizes, np.concatenate([arrays.cylinders[:, 4] - arrays.cylinders[:, 3], sizes[300:]]))
    share = (2 * 120.002 * 120.002 * 80.002 / 310) ** (1 / 3)
    assert cell_side_m(arrays, 3) == pytest.approx(max(2 * float(np.median(sizes)), share), rel=1e-6)


def test_cells_over_hills_stay_fine_enough_for_the_ground_flags():
    arrays = World(3, LO, HI, obstacles=(Sphere((0.0, 0.0, 40.0), 5.0),),
                   terrain=Terrain((Peak(20.0, (0.0, 0.0)),))).compile(0.0)
    assert cell_side_m(arrays, 3) == pytest.approx(120.002 / 16, rel=1e-6)
    assert cell_side_m(arrays._replace(peaks=np.zeros((0, 4))), 3) == pytest.approx(120.002)  # one cell


def test_2d_cells_follow_the_area():
    world = World(2, LO, HI, obstacles=tuple(Circle((x, 0.0), 0.5) for x in np.linspace(-50, 50, 400)), altitude_m=10.0)
    arrays = world.compile(0.0)
    assert cell_side_m(arrays, 2) == pytest.approx((2 * 120.002 ** 2 / 400) ** 0.5, rel=1e-6)
    grid = with_broad_phase(arrays, 2)
    assert grid.grid_n[2] == 1 and grid.grid_n[0] == grid.grid_n[1] == math.ceil(120.002 / cell_side_m(arrays, 2))


def test_grid_is_used_only_where_it_pays():
    few = spheres_world(MIN_SOLIDS - 1, 2.0)
    many = spheres_world(MIN_SOLIDS, 2.0)
    hilly = World(3, LO, HI, terrain=Terrain((Peak(20.0, (0.0, 0.0)),))).compile(0.0)
    assert not broad_phase_pays(few)
    assert broad_phase_pays(many)
    assert broad_phase_pays(hilly)


def _grazing_segment(rng, centre, radius):
    """A segment whose closest approach to ``centre`` lies in (0.9 r, r): a short chord."""
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    off = rng.normal(size=3)
    off -= (off @ d) * d
    off *= rng.uniform(0.9, 1.0) * radius / np.linalg.norm(off)
    half = rng.uniform(0.2, 3.0) * radius
    mid = centre + off + rng.uniform(-0.5, 0.5) * radius * d
    return np.clip(np.array([mid - half * d, mid + half * d]), LO, HI)


@pytest.mark.parametrize("level", [1, 3, 5])
def test_grazing_chords_are_never_culled(level):
    rng = np.random.default_rng(level)
    solids = [Sphere(tuple(rng.uniform(-40, 40, 2)) + (rng.uniform(10, 60),), rng.uniform(1, 12)) for _ in range(6)]
    solids += [Cylinder(tuple(rng.uniform(-40, 40, 2)), rng.uniform(1, 10), 5.0, rng.uniform(20, 70)) for _ in range(4)]
    corners = rng.uniform(-40, 30, (4, 3)) + [0, 0, 40]
    solids += [Box(tuple(c), tuple(c + rng.uniform(2, 15, 3))) for c in corners]
    arrays = with_broad_phase(World(3, LO, HI, obstacles=tuple(solids)).compile(0.5), 3, level=level)
    hits = 0
    for trial in range(1500):
        s = solids[trial % len(solids)]
        if isinstance(s, Sphere):
            path = _grazing_segment(rng, np.array(s.center), s.radius_m + 0.5)
        elif isinstance(s, Cylinder):
            path = _grazing_segment(rng, np.array([*s.center, rng.uniform(s.z_min_m, s.z_max_m)]), s.radius_m + 0.5)
        else:  # aim past a corner or an edge of the box
            lo, hi = np.array(s.min) - 0.5, np.array(s.max) + 0.5
            corner = np.where(rng.integers(0, 2, 3) == 1, hi, lo)
            corner[trial % 3] = rng.uniform(lo[trial % 3], hi[trial % 3])
            path = _grazing_segment(rng, corner, 0.3)
        terms = k_terms(path, arrays, 1e3)
        hits += terms[2] > 0
        np.testing.assert_array_equal(terms, k_terms(path, no_grid(arrays), 1e3))
    assert hits > 300


def _crowded_world(rng, n_spheres):
    """Many small spheres plus a few cylinders and boxes, so most cells list several solids."""
    solids = [Sphere(tuple(rng.uniform(LO, HI)), rng.uniform(1.0, 6.0)) for _ in range(n_spheres)]
    solids += [Cylinder(tuple(rng.uniform(-50, 50, 2)), rng.uniform(1, 8), 5.0, rng.uniform(20, 70)) for _ in range(5)]
    solids += [Box(tuple(c), tuple(c + rng.uniform(2, 15, 3))) for c in rng.uniform(-50, 40, (5, 3)) + [0, 0, 30]]
    return World(3, LO, HI, obstacles=tuple(solids)).compile(0.5)


@pytest.mark.parametrize("n_spheres", [40, 300])
def test_crowded_worlds_cost_the_same_with_and_without_grid(n_spheres):
    # Solids listed in many visited cells are tested once per cell; each must still count once.
    rng = np.random.default_rng(n_spheres)
    arrays = with_broad_phase(_crowded_world(rng, n_spheres), 3)
    for _ in range(300):
        path = np.ascontiguousarray(rng.uniform(LO, HI, (rng.integers(2, 8), 3)))
        np.testing.assert_array_equal(k_terms(path, arrays, 1e3), k_terms(path, no_grid(arrays), 1e3))


def test_sphere_rows_follow_the_cell_lists():
    arrays = with_broad_phase(_crowded_world(np.random.default_rng(3), 60), 3)
    soa, ids = arrays.grid_sphere_soa, arrays.grid_solids
    is_sphere = ids < arrays.spheres.shape[0]
    assert soa.shape == (4, ids.shape[0]) and is_sphere.any() and not is_sphere.all()
    np.testing.assert_array_equal(soa.T[is_sphere], arrays.spheres[ids[is_sphere]])
    assert np.all(np.isinf(soa[3, ~is_sphere]))  # other kinds always reach their own exact test


def test_grid_without_matching_sphere_rows_is_ignored():
    # A grid assembled by hand without its rows must not be read past its end: every solid is tested.
    arrays = with_broad_phase(_crowded_world(np.random.default_rng(4), 60), 3)
    stale = arrays._replace(grid_sphere_soa=np.zeros((4, 0)))
    rng = np.random.default_rng(5)
    for _ in range(50):
        path = np.ascontiguousarray(rng.uniform(LO, HI, (4, 3)))
        np.testing.assert_array_equal(k_terms(path, stale, 1e3), k_terms(path, no_grid(arrays), 1e3))
