"""The grid's two-pass cell test: its first pass never drops a sphere the exact test enters,
and the hit list it feeds sums the same chords as testing every solid."""

import numpy as np
import pytest
from strategies import HI, LO

from uavpath_mission.core.arrays import N_TERMS
from uavpath_mission.core.cellscan import CHUNK, candidate_mask, sort_unique
from uavpath_mission.core.cost import path_terms_into
from uavpath_mission.core.geometry import sphere_interval
from uavpath_mission.world.broadphase import with_broad_phase
from uavpath_mission.world.obstacles import Box, Cylinder, Sphere
from uavpath_mission.world.world import World


def k_terms(path, arrays):
    out = np.empty(N_TERMS)
    path_terms_into(np.ascontiguousarray(path, dtype=np.float64), arrays, 1e3, out)
    return out


def no_grid(arrays):
    return arrays._replace(grid_n=np.zeros(3, dtype=np.int64))


def _mask_bits(soa, first, count, p0, p1):
    d = p1 - p0
    a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]  # as the exact test sums it (``d @ d`` may round otherwise)
    mask = int(candidate_mask(soa, first, count, p0[0], p0[1], p0[2], d[0], d[1], d[2], a))
    return np.array([(mask >> q) & 1 for q in range(CHUNK)], dtype=bool)


@pytest.mark.parametrize("count", [1, 5, 37, CHUNK])
def test_first_pass_keeps_every_sphere_the_exact_test_enters(count):
    rng = np.random.default_rng(count)
    entered = 0
    for _ in range(200):
        spheres = np.column_stack([rng.uniform(-10, 10, (count + 3, 3)), rng.uniform(0.5, 6, count + 3)])
        p0, p1 = rng.uniform(-12, 12, (2, 3))
        # Some segments graze a sphere: the closest approach a hair inside or outside its radius.
        s = 3 + rng.integers(count)
        d = (p1 - p0) / np.linalg.norm(p1 - p0)
        off = spheres[s, :3] - p0 - ((spheres[s, :3] - p0) @ d) * d
        spheres[s, 3] = np.linalg.norm(off) * (1 + rng.choice([-1e-15, 0.0, 1e-15]))
        soa = np.ascontiguousarray(spheres.T)
        bits = _mask_bits(soa, 3, count, p0, p1)
        assert not bits[count:].any()
        for q in range(count):
            t_in, t_out = sphere_interval(p0, p1, *spheres[3 + q])
            if t_out > t_in:
                entered += 1
                assert bits[q], (q, spheres[3 + q], p0, p1)
    assert entered > 20


def test_infinite_radius_always_passes():
    soa = np.zeros((4, 3))
    soa[3] = np.inf
    assert _mask_bits(soa, 0, 3, np.array([50.0, 1, 2]), np.array([51.0, 3, 2]))[:3].all()


def test_sort_unique_keeps_each_id_once_with_its_value():
    rng = np.random.default_rng(1)
    for n in range(40):
        ids = rng.integers(0, 12, n).astype(np.int64)
        values = ids * 0.5 + 1.0
        kept = sort_unique(ids, values, n)
        want = np.unique(ids[:n]) if n else np.zeros(0, dtype=np.int64)
        np.testing.assert_array_equal(ids[:kept], want)
        np.testing.assert_array_equal(values[:kept], want * 0.5 + 1.0)


def _world(rng, n_spheres, r_lo, r_hi):
    solids = [Sphere(tuple(rng.uniform(LO, HI)), rng.uniform(r_lo, r_hi)) for _ in range(n_spheres)]
    solids += [Cylinder(tuple(rng.uniform(-50, 50, 2)), rng.uniform(1, 8), 5.0, rng.uniform(20, 70)) for _ in range(3)]
    solids += [Box(tuple(c), tuple(c + rng.uniform(2, 15, 3))) for c in rng.uniform(-50, 40, (3, 3)) + [0, 0, 30]]
    return World(3, LO, HI, obstacles=tuple(solids)).compile(0.5)


@pytest.mark.parametrize("side_m", [60.0, 200.0])
def test_cells_of_more_than_one_chunk_cost_the_same(side_m):
    # Hundreds of solids per cell: several masks per cell, bit 63 included.
    rng = np.random.default_rng(int(side_m))
    arrays = with_broad_phase(_world(rng, 1000, 1.0, 4.0), 3, side_m=side_m)
    assert np.diff(arrays.grid_start).max() > 2 * CHUNK
    for _ in range(200):
        path = rng.uniform(LO, HI, (rng.integers(2, 7), 3))
        np.testing.assert_array_equal(k_terms(path, arrays), k_terms(path, no_grid(arrays)))


def test_a_solid_entered_from_many_cells_counts_once():
    # Few big solids and small cells: a leg appends the same solids from dozens of cells,
    # more hits than there are solids, so the list is made unique during the walk too.
    rng = np.random.default_rng(7)
    arrays = with_broad_phase(_world(rng, 4, 30.0, 40.0), 3, side_m=2.0)
    for _ in range(100):
        path = rng.uniform(LO, HI, (3, 3))
        terms = k_terms(path, arrays)
        np.testing.assert_array_equal(terms, k_terms(path, no_grid(arrays)))


def test_legs_too_short_for_the_discriminant_cost_the_same():
    rng = np.random.default_rng(8)
    arrays = with_broad_phase(_world(rng, 200, 2.0, 8.0), 3)
    for _ in range(100):
        p = rng.uniform(LO, HI, 3)
        path = np.array([p, p, p + 1e-13, p + rng.uniform(-5, 5, 3)])
        np.testing.assert_array_equal(k_terms(path, arrays), k_terms(path, no_grid(arrays)))
