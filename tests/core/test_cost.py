"""The cost and encoding kernels against their NumPy twins (tests/reference.py)."""

import math

import numpy as np
import pytest
import reference as ref
from hypothesis import assume, given
from hypothesis import strategies as st
from strategies import HI, LO, SETTINGS, obstacles, paths, peaks, xy, zs

from uavpath_mission.core.arrays import (
    N_TERMS,
    TERM_LENGTH,
    TERM_OP_EXCESS,
    TERM_SOLID_COUNT,
    TERM_SOLID_LENGTH,
    TERM_TERRAIN_LENGTH,
    CostParams,
    WorldArrays,
)
from uavpath_mission.core.cost import (
    batch_cost,
    batch_terms,
    fitness,
    path_cost,
    path_terms_into,
)
from uavpath_mission.core.encoding import decode_batch, decode_into, line_points
from uavpath_mission.world.obstacles import Box, Cylinder, Sphere
from uavpath_mission.world.terrain import Peak, Terrain
from uavpath_mission.world.world import KERNEL_EXTRA_MARGIN_M, KERNEL_TERRAIN_PAD_M, World

RTOL = 1e-9
ATOL = 1e-9

# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------


def k_terms(path, world, op_range_m):
    out = np.empty(N_TERMS)
    path_terms_into(np.ascontiguousarray(path, dtype=np.float64), world, float(op_range_m), out)
    return out


def k_batch_terms(paths, world, params):
    out = np.full((paths.shape[0], N_TERMS), np.nan)
    batch_terms(np.ascontiguousarray(paths, dtype=np.float64), world, params, out)
    return out


def k_batch_cost(paths, world, params):
    out = np.full(paths.shape[0], np.nan)
    batch_cost(np.ascontiguousarray(paths, dtype=np.float64), world, params, out)
    return out


def _near_touch(f, d, r, rel):
    """True when the line f + t d nearly touches the ball of radius r, or an end is on it."""
    ff = float(f @ f)
    scale = r * r + ff
    for end in (f, f + d):
        if abs(float(end @ end) - r * r) <= rel * scale:
            return True
    dd = float(d @ d)
    if dd == 0.0:
        return False
    closest = f - (f @ d) / dd * d
    return abs(r * r - float(closest @ closest)) <= rel * scale


def well_conditioned(path, world, rel=1e-6):
    """No leg of ``path`` nearly tangent to a sphere or cylinder, nor ending on one.

    There the chord is ill-conditioned (~sqrt(eps) r) and "collides" a rounding coin toss
    (see tests/core/test_geometry.py), so kernel and twin are only compared away from it.
    """
    path = np.asarray(path, float)
    for p0, p1 in zip(path[:-1], path[1:]):
        d = p1 - p0
        for s in world.spheres:
            if _near_touch(p0 - s[:3], d, s[3], rel):
                return False
        for c in world.cylinders:
            if _near_touch(p0[:2] - c[:2], d[:2], c[2], rel):
                return False
    return True


# ---------------------------------------------------------------------------------------------
# Strategies
# ---------------------------------------------------------------------------------------------

@st.composite
def worlds(draw, dimensions=3):
    """A compiled world: obstacles of every kind, Gaussian peaks, a height band."""
    world = World(
        dimensions=dimensions, bounds_lo=LO, bounds_hi=HI,
        obstacles=tuple(draw(st.lists(obstacles, max_size=5))),
        terrain=Terrain(tuple(draw(st.lists(peaks, max_size=3)))),
        altitude_m=10.0,
    )
    margin = draw(st.floats(0.0, 3.0))
    min_agl = draw(st.floats(0.0, 5.0))
    max_agl = draw(st.one_of(st.just(math.inf), st.floats(20.0, 80.0)))
    return world.compile(margin, min_agl, max_agl)


cost_params = st.builds(CostParams, st.floats(0.0, 10.0), st.floats(0.0, 10.0), st.floats(0.0, 600.0))


def flat_world(agl_lo=5.0, agl_hi=math.inf, dimensions=3, obstacles=()) -> WorldArrays:
    return World(dimensions, LO, HI, obstacles=obstacles).compile(0.0, agl_lo, agl_hi)


# ---------------------------------------------------------------------------------------------
# Terms: kernel == twin
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(world=worlds(), path=paths(), op=st.floats(0.0, 600.0))
def test_path_terms_match_twin(world, path, op):
    assume(well_conditioned(path, world))
    np.testing.assert_allclose(k_terms(path, world, op), ref.path_terms(path, world, op),
                               rtol=RTOL, atol=ATOL)


@SETTINGS
@given(world=worlds(), data=st.data(), params=cost_params, n_paths=st.integers(1, 6),
       k=st.integers(2, 6))
def test_batch_terms_and_batch_cost_match_twin_row_by_row(world, data, params, n_paths, k):
    batch = np.array([data.draw(paths(n_points=k)) for _ in range(n_paths)])
    assume(all(well_conditioned(p, world) for p in batch))
    terms = k_batch_terms(batch, world, params)
    costs = k_batch_cost(batch, world, params)
    for row, path in enumerate(batch):
        twin = ref.path_terms(path, world, params.op_range_m)
        np.testing.assert_allclose(terms[row], twin, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(terms[row], k_terms(path, world, params.op_range_m), rtol=0, atol=0)
        np.testing.assert_allclose(costs[row], path_cost(path, world, params), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(costs[row], ref.fitness(twin, params), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(costs[row], fitness(terms[row], params), rtol=RTOL, atol=ATOL)


@SETTINGS
@given(terms=st.lists(st.floats(0.0, 1e4), min_size=N_TERMS, max_size=N_TERMS), params=cost_params)
def test_fitness_is_eq21(terms, params):
    t = np.array(terms)
    expected = (t[TERM_LENGTH] + params.w1 * (t[TERM_SOLID_LENGTH] + t[TERM_SOLID_COUNT] + t[TERM_TERRAIN_LENGTH])
                + params.w2 * t[TERM_OP_EXCESS])
    np.testing.assert_allclose(fitness(t, params), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fitness(t, params), ref.fitness(t, params), rtol=1e-12, atol=1e-12)


def test_fitness_weights_each_term():
    params = CostParams(w1=3.0, w2=2.0, op_range_m=100.0)
    base = np.array([10.0, 0.0, 0.0, 0.0, 0.0])
    assert fitness(base, params) == pytest.approx(10.0)
    for index, weight in ((TERM_SOLID_LENGTH, 3.0), (TERM_SOLID_COUNT, 3.0), (TERM_TERRAIN_LENGTH, 3.0),
                          (TERM_OP_EXCESS, 2.0)):
        t = base.copy()
        t[index] = 1.5
        assert fitness(t, params) == pytest.approx(10.0 + weight * 1.5)


@SETTINGS
@given(world=worlds(), path=paths(), op=st.floats(0.0, 600.0))
def test_op_excess_is_length_beyond_the_range(world, path, op):
    terms = k_terms(path, world, op)
    length = sum(ref.segment_length(a, b) for a, b in zip(path[:-1], path[1:]))
    np.testing.assert_allclose(terms[TERM_LENGTH], length, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(terms[TERM_OP_EXCESS], max(0.0, length - op), rtol=RTOL, atol=ATOL)


def test_op_excess_of_a_straight_100m_path():
    world = flat_world(agl_lo=0.0)
    path = np.array([[0.0, 0.0, 20.0], [60.0, 0.0, 20.0], [60.0, 40.0, 20.0]])
    assert k_terms(path, world, 60.0)[TERM_OP_EXCESS] == pytest.approx(40.0)
    assert k_terms(path, world, 100.0)[TERM_OP_EXCESS] == 0.0
    assert k_terms(path, world, 150.0)[TERM_OP_EXCESS] == 0.0
    params = CostParams(3.0, 2.0, 60.0)
    assert path_cost(path, world, params) == pytest.approx(100.0 + 2.0 * 40.0)


def test_solid_terms_count_each_entered_solid_once_per_leg():
    """Two legs through one box and one sphere: 4 collisions, chords summed."""
    world = World(3, LO, HI, obstacles=(Box((10, -5, 0), (20, 5, 40)), Sphere((40.0, 0.0, 20.0), 5.0))).compile(0.0)
    path = np.array([[0.0, 0.0, 20.0], [50.0, 0.0, 20.0], [0.0, 0.0, 20.0]])
    t = k_terms(path, world, 1e3)
    assert t[TERM_SOLID_COUNT] == 4.0
    # per leg: 10 m of box, 10 m of sphere, each chord longer by twice the kernel's extra margin
    assert t[TERM_SOLID_LENGTH] == pytest.approx(2 * (10.0 + 10.0) + 8 * KERNEL_EXTRA_MARGIN_M, abs=1e-9)
    assert t[TERM_TERRAIN_LENGTH] == 0.0


def test_path_of_one_point_has_zero_terms():
    world = flat_world()
    assert np.array_equal(k_terms(np.array([[0.0, 0.0, -5.0]]), world, 10.0), np.zeros(N_TERMS))


# ---------------------------------------------------------------------------------------------
# Terrain term: take-off and landing legs, 2-D worlds
# ---------------------------------------------------------------------------------------------

CRUISE = 20.0
BAND_LO = 5.0 + KERNEL_TERRAIN_PAD_M  # agl_lo 5 plus the pad the kernel adds


def test_vertical_take_off_and_landing_legs_are_exempt():
    world = flat_world(agl_lo=5.0)
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, CRUISE], [40.0, 0.0, CRUISE], [40.0, 0.0, 0.0]])
    t = k_terms(path, world, 1e3)
    assert t[TERM_TERRAIN_LENGTH] == 0.0
    assert ref.path_terms(path, world, 1e3)[TERM_TERRAIN_LENGTH] == 0.0


def test_vertical_leg_in_the_middle_is_not_exempt():
    """Down to the ground and back up mid-path: both vertical legs violate by the band height."""
    world = flat_world(agl_lo=5.0)
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, CRUISE], [20.0, 0.0, CRUISE], [20.0, 0.0, 0.0],
                     [20.0, 0.0, CRUISE], [40.0, 0.0, CRUISE], [40.0, 0.0, 0.0]])
    t = k_terms(path, world, 1e3)
    assert t[TERM_TERRAIN_LENGTH] == pytest.approx(2.0 * BAND_LO, abs=1e-9)
    np.testing.assert_allclose(t, ref.path_terms(path, world, 1e3), rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("path,expected", [
    # first leg going down is a descent, not a take-off
    ([[0, 0, CRUISE], [0, 0, 0], [40, 0, CRUISE]], None),
    # last leg going up is a climb, not a landing
    ([[0, 0, CRUISE], [40, 0, CRUISE], [40, 0, 0], [40, 0, CRUISE]], None),
    # a slanted first leg from the ground is not vertical
    ([[0, 0, 0], [1, 0, CRUISE], [40, 0, CRUISE]], None),
    # a single vertical leg is both first and last: exempt either way
    ([[0, 0, 0], [0, 0, CRUISE]], 0.0),
    ([[0, 0, CRUISE], [0, 0, 0]], 0.0),
])
def test_only_true_take_off_and_landing_legs_are_exempt(path, expected):
    world = flat_world(agl_lo=5.0)
    path = np.array(path, float)
    t = k_terms(path, world, 1e3)
    twin = ref.path_terms(path, world, 1e3)
    np.testing.assert_allclose(t, twin, rtol=RTOL, atol=ATOL)
    if expected is None:
        assert t[TERM_TERRAIN_LENGTH] > 1.0
    else:
        assert t[TERM_TERRAIN_LENGTH] == expected


def test_take_off_exemption_does_not_extend_to_solids():
    world = flat_world(agl_lo=5.0, obstacles=(Cylinder((0.0, 0.0), 2.0, 0.0, 10.0),))
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, CRUISE], [40.0, 0.0, CRUISE]])
    t = k_terms(path, world, 1e3)
    assert t[TERM_TERRAIN_LENGTH] == 0.0
    assert t[TERM_SOLID_COUNT] == 1.0
    assert t[TERM_SOLID_LENGTH] == pytest.approx(10.0 + KERNEL_EXTRA_MARGIN_M, abs=1e-9)


@SETTINGS
@given(world=worlds(), path=paths())
def test_adding_a_take_off_or_landing_leg_leaves_the_terrain_term_unchanged(world, path):
    """Prepending a vertical climb from the ground (appending a vertical descent to it) adds
    a leg that is exempt and turns no exempt leg of ``path`` into a checked one."""
    assume(path.shape[0] >= 3)
    base = k_terms(path, world, 1e3)[TERM_TERRAIN_LENGTH]
    if path[0][2] > 0.0 and not ref.ground_leg_exempt(path, 0):
        climbed = np.vstack([path[0] * np.array([1.0, 1.0, 0.0]), path])
        assert k_terms(climbed, world, 1e3)[TERM_TERRAIN_LENGTH] == base
    last = path.shape[0] - 2
    if path[-1][2] > 0.0 and not ref.ground_leg_exempt(path, last):
        landed = np.vstack([path, path[-1] * np.array([1.0, 1.0, 0.0])])
        assert k_terms(landed, world, 1e3)[TERM_TERRAIN_LENGTH] == base


@SETTINGS
@given(world=worlds(dimensions=2), path=paths(), op=st.floats(0.0, 600.0))
def test_2d_worlds_never_get_a_terrain_term(world, path, op):
    assert world.terrain_on == 0.0
    terms = k_terms(path, world, op)
    assert terms[TERM_TERRAIN_LENGTH] == 0.0
    assert ref.path_terms(path, world, op)[TERM_TERRAIN_LENGTH] == 0.0


def test_2d_world_ignores_the_ground_that_a_3d_world_checks():
    """The same low path: terrain length in 3-D, none in 2-D."""
    obstacles = ()
    terrain = Terrain((Peak(30.0, (0.0, 0.0)),))
    path = np.array([[-40.0, 0.0, 2.0], [40.0, 0.0, 2.0]])
    w3 = World(3, LO, HI, obstacles, terrain).compile(1.0, 3.0)
    w2 = World(2, LO, HI, obstacles, terrain, altitude_m=2.0).compile(1.0, 3.0)
    assert k_terms(path, w3, 1e3)[TERM_TERRAIN_LENGTH] == pytest.approx(80.0, abs=1e-9)
    assert k_terms(path, w2, 1e3)[TERM_TERRAIN_LENGTH] == 0.0
    assert k_terms(path, w3._replace(terrain_on=0.0), 1e3)[TERM_TERRAIN_LENGTH] == 0.0


# ---------------------------------------------------------------------------------------------
# Encoding
# ---------------------------------------------------------------------------------------------

ends = st.tuples(xy, xy, zs).map(np.array)


@SETTINGS
@given(departure=ends, arrival=ends, k=st.integers(1, 12))
def test_line_points_match_twin(departure, arrival, k):
    line = line_points(departure, arrival, k)
    assert line.shape == (k, 3)
    np.testing.assert_allclose(line, ref.line_points(departure, arrival, k), rtol=1e-12, atol=1e-12)
    # evenly spaced, strictly between the ends
    full = np.vstack([departure, line, arrival])
    steps = np.diff(full, axis=0)
    np.testing.assert_allclose(steps, np.broadcast_to((arrival - departure) / (k + 1), steps.shape),
                               rtol=1e-9, atol=1e-9)


@st.composite
def decode_cases(draw):
    d = draw(st.sampled_from([2, 3]))
    k = draw(st.integers(1, 8))
    n_pop = draw(st.integers(1, 5))
    lo = np.array(LO)
    hi = np.array(HI)
    start = np.array([draw(xy), draw(xy), 0.0])
    goal = np.array([draw(xy), draw(xy), 0.0])
    head = np.array([start, start + [0, 0, 10.0]]) if draw(st.booleans()) else start[None].copy()
    tail = np.array([goal + [0, 0, 10.0], goal]) if draw(st.booleans()) else goal[None].copy()
    if d == 2:  # 2-D: a fixed altitude inside the bounds
        head[:, 2] = tail[:, 2] = 15.0
    line = line_points(head[-1], tail[0], k)
    half = (hi - lo) / 2.0
    us = draw(st.lists(st.lists(st.floats(-1.0, 1.0), min_size=k * d, max_size=k * d),
                       min_size=n_pop, max_size=n_pop))
    return np.array(us), line, half, lo, hi, np.ascontiguousarray(head), np.ascontiguousarray(tail), d


@SETTINGS
@given(case=decode_cases())
def test_decode_matches_twin(case):
    us, line, half, lo, hi, head, tail, d = case
    k = line.shape[0]
    n = head.shape[0] + k + tail.shape[0]
    paths_out = np.full((us.shape[0], n, 3), np.nan)
    decode_batch(us, line, half, lo, hi, head, tail, paths_out)
    for row, u in enumerate(us):
        expected = ref.decode(u, line, half, lo, hi, head, tail)
        np.testing.assert_allclose(paths_out[row], expected, rtol=1e-12, atol=1e-12)
        one = np.full((n, 3), np.nan)
        decode_into(np.ascontiguousarray(u), line, half, lo, hi, head, tail, one)
        np.testing.assert_array_equal(one, paths_out[row])
    inner = paths_out[:, head.shape[0]:head.shape[0] + k]
    assert np.all(inner >= lo) and np.all(inner <= hi)
    np.testing.assert_array_equal(paths_out[:, :head.shape[0]], np.broadcast_to(head, (us.shape[0], *head.shape)))
    np.testing.assert_array_equal(paths_out[:, head.shape[0] + k:], np.broadcast_to(tail, (us.shape[0], *tail.shape)))
    if d == 2:  # z is not free: it stays on the line
        np.testing.assert_array_equal(inner[..., 2], np.broadcast_to(line[:, 2], inner.shape[:2]))


def test_decode_of_zero_is_the_straight_line():
    head = np.array([[-50.0, -50.0, 10.0]])
    tail = np.array([[50.0, 30.0, 40.0]])
    line = line_points(head[-1], tail[0], 4)
    half = (np.array(HI) - np.array(LO)) / 2.0
    path = np.empty((6, 3))
    decode_into(np.zeros(12), line, half, np.array(LO), np.array(HI), head, tail, path)
    np.testing.assert_allclose(path[1:-1], line, rtol=0, atol=0)
    # and u = 1 on x moves x by half the extent, clamped at the bound
    u = np.zeros(12)
    u[0] = 1.0
    decode_into(u, line, half, np.array(LO), np.array(HI), head, tail, path)
    assert path[1, 0] == min(line[0, 0] + 60.0, HI[0])
    u[0] = 0.1
    decode_into(u, line, half, np.array(LO), np.array(HI), head, tail, path)
    assert path[1, 0] == pytest.approx(line[0, 0] + 6.0)
