"""The geometry kernels against their NumPy twins (tests/reference.py) and against sampling.

Near tangency a chord is ill-conditioned (it is ``2 sqrt(r^2 - dist^2)``: one rounding in
``dist^2`` moves it by ~sqrt(eps) * r), so no two correct formulas agree there to 1e-9. The
random twin comparisons therefore skip lines within a relative 1e-6 of tangency; exact
tangency is checked separately with exactly representable data.
"""

import math

import numpy as np
import pytest
import reference as ref
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from uavpath_mission.core.arrays import WorldArrays, empty_rows
from uavpath_mission.core.cost import segment_solid_terms
from uavpath_mission.core.geometry import (
    box_interval,
    cylinder_interval,
    segment_terrain_length,
    sphere_interval,
    terrain_height,
)
from uavpath_mission.world.obstacles import (
    Box,
    Circle,
    Cylinder,
    Rectangle,
    Sphere,
    solid_form,
)
from uavpath_mission.world.terrain import Peak, Terrain
from uavpath_mission.world.world import KERNEL_EXTRA_MARGIN_M, World

RTOL = 1e-9
ATOL = 1e-9
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# ---------------------------------------------------------------------------------------------
# Kernel wrappers: chord length and "collides" from the interval kernels.
# ---------------------------------------------------------------------------------------------


def _vec(p):
    return np.ascontiguousarray(np.asarray(p, dtype=np.float64).reshape(3))


def _chord(interval, p0, p1):
    t_in, t_out = interval
    length = ref.segment_length(p0, p1)
    return (max(0.0, t_out - t_in) * length, t_out > t_in)


def k_sphere(p0, p1, s):
    return _chord(sphere_interval(_vec(p0), _vec(p1), *map(float, s)), p0, p1)


def k_cylinder(p0, p1, c):
    return _chord(cylinder_interval(_vec(p0), _vec(p1), *map(float, c)), p0, p1)


def k_box(p0, p1, b):
    return _chord(box_interval(_vec(p0), _vec(p1), *map(float, b)), p0, p1)


def t_sphere(p0, p1, s):
    chord, hit = ref.sphere_chords(p0, p1, [s])
    return float(chord[0]), bool(hit[0])


def t_cylinder(p0, p1, c):
    chord, hit = ref.cylinder_chords(p0, p1, [c])
    return float(chord[0]), bool(hit[0])


def t_box(p0, p1, b):
    chord, hit = ref.box_chords(p0, p1, [b])
    return float(chord[0]), bool(hit[0])


def arrays_with(spheres=None, cylinders=None, boxes=None, peaks=None, terrain_on=0.0,
                agl_lo=0.0, agl_hi=math.inf, step=1.0, pad=0.0) -> WorldArrays:
    def rows(r, n):
        return empty_rows(n) if r is None else np.ascontiguousarray(np.asarray(r, float).reshape(-1, n))

    return WorldArrays(
        bounds_lo=np.full(3, -1e3), bounds_hi=np.full(3, 1e3),
        spheres=rows(spheres, 4), cylinders=rows(cylinders, 5), boxes=rows(boxes, 6),
        peaks=rows(peaks, 4), terrain_on=float(terrain_on), agl_lo_m=float(agl_lo),
        agl_hi_m=float(agl_hi), terrain_step_m=float(step), terrain_pad_m=float(pad),
    )


# ---------------------------------------------------------------------------------------------
# Strategies
# ---------------------------------------------------------------------------------------------

coord = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
points = st.tuples(coord, coord, coord).map(lambda t: np.array(t, dtype=np.float64))


@st.composite
def segments(draw):
    """Random segments, with zero-length, vertical, horizontal and axis-parallel ones."""
    p0 = draw(points)
    p1 = draw(points)
    kind = draw(st.sampled_from(["free", "free", "free", "zero", "vertical", "horizontal", "axis"]))
    if kind == "zero":
        p1 = p0.copy()
    elif kind == "vertical":
        p1[:2] = p0[:2]
    elif kind == "horizontal":
        p1[2] = p0[2]
    elif kind == "axis":
        axis = draw(st.integers(0, 2))
        keep = [a for a in range(3) if a != axis]
        p1[keep] = p0[keep]
    assume(resolvable(p0, p1))
    return p0, p1


def resolvable(p0, p1, tiny=1e-100):
    """Zero-length or longer than ``tiny`` (also horizontally).

    The kernels treat segments under 1e-12 m as points; the twin does not, so the random
    comparisons stay clear of lengths where the two conventions may legitimately differ.
    """
    d = np.asarray(p1, float) - np.asarray(p0, float)
    length = math.hypot(*d)
    horizontal = math.hypot(d[0], d[1])
    return (length == 0.0 or length > tiny) and (horizontal == 0.0 or horizontal > tiny)


radii = st.floats(0.1, 40.0, allow_nan=False)
spheres = st.tuples(coord, coord, coord, radii).map(np.array)


@st.composite
def cylinders(draw):
    cx, cy = draw(coord), draw(coord)
    r = draw(radii)
    z0, z1 = sorted((draw(coord), draw(coord)))
    assume(z1 - z0 > 1e-3)
    return np.array([cx, cy, r, z0, z1])


@st.composite
def boxes(draw):
    lo = np.array([draw(coord) for _ in range(3)])
    size = np.array([draw(st.floats(1e-3, 60.0)) for _ in range(3)])
    return np.concatenate([lo, lo + size])


def _far_from_tangent(f, d, r, rel=1e-6):
    """False when the line ``f + t d`` is within a relative ``rel`` of touching the ball."""
    f = np.asarray(f, float)
    d = np.asarray(d, float)
    dd = float(d @ d)
    if dd == 0.0:
        return abs(float(f @ f) - r * r) > rel * (r * r + float(f @ f))
    closest = f - (f @ d) / dd * d
    dist2 = float(closest @ closest)
    return abs(r * r - dist2) > rel * (r * r + float(f @ f))


def _off_surface(f, r, rel=1e-8):
    """False when the point at offset ``f`` from the centre is (to rounding) on the surface.

    A segment that ends on the surface touches it; whether the rounded roots then give an
    empty interval or one a few ulps long is a coin toss for any formula (the kernel and the
    twin both toss it), so "collides" is only compared away from that case.
    """
    f = np.asarray(f, float)
    return abs(float(f @ f) - r * r) > rel * (r * r + float(f @ f))


def sphere_ok(p0, p1, s):
    return (_far_from_tangent(p0 - s[:3], p1 - p0, s[3])
            and _off_surface(p0 - s[:3], s[3]) and _off_surface(p1 - s[:3], s[3]))


def cylinder_ok(p0, p1, c):
    return (_far_from_tangent(p0[:2] - c[:2], (p1 - p0)[:2], c[2])
            and _off_surface(p0[:2] - c[:2], c[2]) and _off_surface(p1[:2] - c[:2], c[2]))


# ---------------------------------------------------------------------------------------------
# Kernel == twin, random
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(seg=segments(), s=spheres)
def test_sphere_chord_matches_twin(seg, s):
    p0, p1 = seg
    assume(sphere_ok(p0, p1, s))
    k, k_hit = k_sphere(p0, p1, s)
    t, t_hit = t_sphere(p0, p1, s)
    np.testing.assert_allclose(k, t, rtol=RTOL, atol=ATOL)
    assert k_hit == t_hit


@SETTINGS
@given(seg=segments(), c=cylinders())
def test_cylinder_chord_matches_twin(seg, c):
    p0, p1 = seg
    assume(cylinder_ok(p0, p1, c))
    k, k_hit = k_cylinder(p0, p1, c)
    t, t_hit = t_cylinder(p0, p1, c)
    np.testing.assert_allclose(k, t, rtol=RTOL, atol=ATOL)
    assert k_hit == t_hit


@SETTINGS
@given(seg=segments(), b=boxes())
def test_box_chord_matches_twin(seg, b):
    p0, p1 = seg
    k, k_hit = k_box(p0, p1, b)
    t, t_hit = t_box(p0, p1, b)
    np.testing.assert_allclose(k, t, rtol=RTOL, atol=ATOL)
    assert k_hit == t_hit


@SETTINGS
@given(seg=segments(), ss=st.lists(spheres, max_size=4), cs=st.lists(cylinders(), max_size=4),
       bs=st.lists(boxes(), max_size=4))
def test_segment_solid_terms_matches_twin(seg, ss, cs, bs):
    p0, p1 = seg
    assume(all(sphere_ok(p0, p1, s) for s in ss))
    assume(all(cylinder_ok(p0, p1, c) for c in cs))
    w = arrays_with(spheres=ss or None, cylinders=cs or None, boxes=bs or None)
    k_len, k_count = segment_solid_terms(_vec(p0), _vec(p1), w)
    t_len, t_count = ref.segment_solid_terms(p0, p1, w)
    np.testing.assert_allclose(k_len, t_len, rtol=RTOL, atol=ATOL)
    assert k_count == t_count


# ---------------------------------------------------------------------------------------------
# Properties of the chord itself
# ---------------------------------------------------------------------------------------------


def _off_planes(point, planes, rel=1e-9):
    """False when a coordinate of ``point`` is (to rounding) on one of the axis planes.

    ``planes`` is a list of (axis, value). An end point on a face or cap makes "collides" the
    same rounding coin toss as an end point on a curved surface.
    """
    return all(abs(point[a] - v) > rel * (1.0 + abs(v) + abs(point[a])) for a, v in planes)


@SETTINGS
@given(seg=segments(), s=spheres, c=cylinders(), b=boxes())
def test_reversing_a_segment_keeps_its_chord(seg, s, c, b):
    p0, p1 = seg
    assume(sphere_ok(p0, p1, s) and cylinder_ok(p0, p1, c))
    planes = [(2, c[3]), (2, c[4])] + [(a % 3, b[a]) for a in range(6)]
    touch_free = _off_planes(p0, planes) and _off_planes(p1, planes)
    for fn, solid in ((k_sphere, s), (k_cylinder, c), (k_box, b)):
        fwd, fwd_hit = fn(p0, p1, solid)
        back, back_hit = fn(p1, p0, solid)
        np.testing.assert_allclose(fwd, back, rtol=RTOL, atol=ATOL)
        if touch_free:
            assert fwd_hit == back_hit


@SETTINGS
@given(seg=segments(), s=spheres, c=cylinders(), b=boxes())
def test_chord_is_between_zero_and_the_segment_length(seg, s, c, b):
    p0, p1 = seg
    length = ref.segment_length(p0, p1)
    for fn, solid in ((k_sphere, s), (k_cylinder, c), (k_box, b)):
        chord, _ = fn(p0, p1, solid)
        assert 0.0 <= chord <= length * (1 + 1e-12) + 1e-12


obstacles = st.one_of(
    st.builds(lambda c, r: Sphere(c, r), st.tuples(coord, coord, coord), radii),
    st.builds(lambda c, r, z0, h: Cylinder(c, r, z0, z0 + h), st.tuples(coord, coord), radii, coord,
              st.floats(0.5, 60.0)),
    st.builds(lambda lo, s: Box(lo, tuple(np.add(lo, s))), st.tuples(coord, coord, coord),
              st.tuples(st.floats(0.5, 60.0), st.floats(0.5, 60.0), st.floats(0.5, 60.0))),
    st.builds(lambda c, r: Circle(c, r), st.tuples(coord, coord), radii),
    st.builds(lambda lo, s: Rectangle(lo, tuple(np.add(lo, s))), st.tuples(coord, coord),
              st.tuples(st.floats(0.5, 60.0), st.floats(0.5, 60.0))),
)


@SETTINGS
@given(seg=segments(), obstacle=obstacles, margin=st.floats(0.0, 5.0))
def test_chord_agrees_with_dense_sampling_of_contains(seg, obstacle, margin):
    """The exact chord of the compiled (inflated) solid vs the share of sampled points inside.

    Midpoints of N equal cells: an interval of the segment of length l holds between lN - 1 and
    lN + 1 of them, so the sampled length is within L / N of the chord (2 L / N allowed).
    """
    p0, p1 = seg
    w = World(3, (-1e3,) * 3, (1e3,) * 3, obstacles=(obstacle,)).compile(margin)
    k_len, k_count = segment_solid_terms(_vec(p0), _vec(p1), w)
    n = 4000
    t = (np.arange(n) + 0.5) / n
    pts = p0[None, :] + t[:, None] * (p1 - p0)[None, :]
    inside = obstacle.contains(pts, margin + KERNEL_EXTRA_MARGIN_M)
    length = ref.segment_length(p0, p1)
    sampled = inside.mean() * length
    assert abs(k_len - sampled) <= 2.0 * length / n + 1e-9
    if inside.any():
        assert k_count == 1
    if length == 0.0:
        assert k_count == int(inside[0])
    # The 2-D shapes and their 3-D solids must agree, also in the contains() truth.
    solid = solid_form(obstacle)
    np.testing.assert_array_equal(solid.contains(pts, margin), obstacle.contains(pts, margin))


# ---------------------------------------------------------------------------------------------
# Edge cases, with exactly representable data
# ---------------------------------------------------------------------------------------------

SPHERE = np.array([1.0, 2.0, 3.0, 5.0])  # centre (1, 2, 3), radius 5
CYL = np.array([1.0, 2.0, 5.0, -4.0, 6.0])  # axis (1, 2), radius 5, z in (-4, 6)
BOX = np.array([-1.0, -2.0, -3.0, 3.0, 4.0, 5.0])

SHAPES = {
    "sphere": (k_sphere, t_sphere, SPHERE),
    "cylinder": (k_cylinder, t_cylinder, CYL),
    "box": (k_box, t_box, BOX),
}

# (name, shape, p0, p1, expected chord, expected collides)
EDGE_CASES = [
    # zero-length segments: a point inside collides with chord 0, outside / on the boundary not
    ("zero inside", "sphere", (2, 3, 4), (2, 3, 4), 0.0, True),
    ("zero outside", "sphere", (9, 9, 9), (9, 9, 9), 0.0, False),
    ("zero on surface", "sphere", (6, 2, 3), (6, 2, 3), 0.0, False),
    ("zero inside", "cylinder", (1, 2, 0), (1, 2, 0), 0.0, True),
    ("zero on cap", "cylinder", (1, 2, 6), (1, 2, 6), 0.0, False),
    ("zero on side", "cylinder", (6, 2, 0), (6, 2, 0), 0.0, False),
    ("zero inside", "box", (0, 0, 0), (0, 0, 0), 0.0, True),
    ("zero on face", "box", (3, 0, 0), (3, 0, 0), 0.0, False),
    # vertical segments
    ("vertical through", "sphere", (1, 2, -10), (1, 2, 20), 10.0, True),
    ("vertical off-axis", "sphere", (4, 6, -10), (4, 6, 20), 0.0, False),  # 3-4-5: tangent
    ("vertical through caps", "cylinder", (1, 2, -10), (1, 2, 20), 10.0, True),
    ("vertical into cap", "cylinder", (4, 2, 10), (4, 2, 0), 6.0, True),
    ("vertical outside", "cylinder", (7, 2, -10), (7, 2, 20), 0.0, False),
    ("vertical on side", "cylinder", (6, 2, -10), (6, 2, 20), 0.0, False),
    ("vertical through", "box", (0, 0, -10), (0, 0, 20), 8.0, True),
    ("vertical on face", "box", (3, 0, -10), (3, 0, 20), 0.0, False),
    # segments ending exactly on the boundary
    ("centre to surface", "sphere", (1, 2, 3), (1, 2, 8), 5.0, True),
    ("outside to surface", "sphere", (1, 2, 13), (1, 2, 8), 0.0, False),
    ("surface to surface", "sphere", (-4, 2, 3), (6, 2, 3), 10.0, True),
    ("axis to side", "cylinder", (1, 2, 0), (6, 2, 0), 5.0, True),
    ("outside to side", "cylinder", (11, 2, 0), (6, 2, 0), 0.0, False),
    ("inside to cap", "cylinder", (1, 2, 0), (1, 2, 6), 6.0, True),
    ("inside to face", "box", (0, 0, 0), (3, 0, 0), 3.0, True),
    ("outside to face", "box", (7, 0, 0), (3, 0, 0), 0.0, False),
    ("face to face", "box", (-1, 0, 0), (3, 0, 0), 4.0, True),
    # tangent and grazing segments: no collision
    ("tangent", "sphere", (-9, 7, 3), (11, 7, 3), 0.0, False),
    ("tangent 3-4-5", "sphere", (-9, 6, 6), (11, 6, 6), 0.0, False),
    ("tangent side", "cylinder", (-9, 7, 0), (11, 7, 0), 0.0, False),
    ("along the cap", "cylinder", (-9, 2, 6), (11, 2, 6), 0.0, False),
    ("along the bottom", "cylinder", (-9, 2, -4), (11, 2, -4), 0.0, False),
    ("along a face", "box", (-9, 4, 0), (11, 4, 0), 0.0, False),
    ("along an edge", "box", (-9, 4, 5), (11, 4, 5), 0.0, False),
    ("through a corner", "box", (1, 2, 5), (5, 6, 5), 0.0, False),
    ("across an edge", "box", (2, 5, 0), (4, 3, 0), 0.0, False),
    # fully inside: the full length
    ("fully inside", "sphere", (0, 0, 0), (3, 4, 5), math.sqrt(50.0), True),
    ("fully inside", "cylinder", (0, 0, -3), (2, 3, 5), math.sqrt(77.0), True),
    ("fully inside", "box", (-0.5, -1, -2), (2.5, 3, 4), math.sqrt(61.0), True),
    # straight through
    ("diameter", "sphere", (-9, 2, 3), (11, 2, 3), 10.0, True),
    ("through the side", "cylinder", (-9, 2, 0), (11, 2, 0), 10.0, True),
    ("diagonal through", "box", (-3, -5, -7), (5, 7, 9), math.sqrt(4.0**2 + 6.0**2 + 8.0**2), True),
]


@pytest.mark.parametrize("name,shape,p0,p1,chord,hit", EDGE_CASES,
                         ids=[f"{c[1]}-{c[0]}" for c in EDGE_CASES])
def test_edge_case(name, shape, p0, p1, chord, hit):
    k_fn, t_fn, solid = SHAPES[shape]
    p0 = np.array(p0, float)
    p1 = np.array(p1, float)
    for fn in (k_fn, t_fn):
        got, got_hit = fn(p0, p1, solid)
        np.testing.assert_allclose(got, chord, rtol=1e-12, atol=1e-12)
        assert got_hit == hit
        back, back_hit = fn(p1, p0, solid)
        np.testing.assert_allclose(back, chord, rtol=1e-12, atol=1e-12)
        assert back_hit == hit


@SETTINGS
@given(seg=segments(), c=st.tuples(coord, coord, coord))
def test_segment_fully_inside_a_sphere_gives_its_full_length(seg, c):
    p0, p1 = seg
    centre = np.array(c)
    r = 1.01 * max(np.linalg.norm(p0 - centre), np.linalg.norm(p1 - centre)) + 0.1
    s = np.array([*centre, r])
    chord, hit = k_sphere(p0, p1, s)
    np.testing.assert_allclose(chord, ref.segment_length(p0, p1), rtol=RTOL, atol=ATOL)
    assert hit


@SETTINGS
@given(seg=segments())
def test_segment_fully_inside_a_box_and_cylinder_gives_its_full_length(seg):
    p0, p1 = seg
    lo = np.minimum(p0, p1) - 0.5
    hi = np.maximum(p0, p1) + 0.5
    length = ref.segment_length(p0, p1)
    chord, hit = k_box(p0, p1, np.concatenate([lo, hi]))
    np.testing.assert_allclose(chord, length, rtol=RTOL, atol=ATOL)
    assert hit
    centre = (lo + hi) / 2.0
    r = 0.5 * np.linalg.norm((hi - lo)[:2]) + 0.1
    chord, hit = k_cylinder(p0, p1, np.array([centre[0], centre[1], r, lo[2], hi[2]]))
    np.testing.assert_allclose(chord, length, rtol=RTOL, atol=ATOL)
    assert hit


@SETTINGS
@given(c=st.tuples(coord, coord, coord), r=radii, direction=st.tuples(coord, coord, coord),
       s0=st.floats(-3.0, 3.0), s1=st.floats(-3.0, 3.0))
def test_chord_of_a_line_through_the_centre_is_its_overlap_with_the_diameter(c, r, direction, s0, s1):
    """A segment on a line through the centre: the chord is |[s0, s1] ∩ (-r, r)| exactly."""
    u = np.array(direction)
    assume(np.linalg.norm(u) > 1e-3)
    u = u / np.linalg.norm(u)
    centre = np.array(c)
    p0 = centre + s0 * r * u
    p1 = centre + s1 * r * u
    lo, hi = sorted((s0, s1))
    expected = max(0.0, min(hi, 1.0) - max(lo, -1.0)) * r
    chord, _ = k_sphere(p0, p1, np.array([*centre, r]))
    np.testing.assert_allclose(chord, expected, rtol=1e-7, atol=1e-7 * r)


# ---------------------------------------------------------------------------------------------
# Terrain
# ---------------------------------------------------------------------------------------------

peak_rows = st.lists(
    st.tuples(st.floats(-20.0, 40.0), coord, coord, st.floats(1.0, 400.0)), max_size=5,
).map(lambda rows: np.ascontiguousarray(np.array(rows, float).reshape(-1, 4)))


@SETTINGS
@given(peaks=peak_rows, x=coord, y=coord)
def test_terrain_height_matches_twin_and_terrain_model(peaks, x, y):
    k = terrain_height(peaks, x, y)
    np.testing.assert_allclose(k, ref.terrain_height(peaks, x, y), rtol=RTOL, atol=ATOL)
    terrain = Terrain(tuple(Peak(h, (a, b), s) for h, a, b, s in peaks))
    np.testing.assert_allclose(k, terrain.height_at(x, y), rtol=RTOL, atol=ATOL)


def test_terrain_height_of_one_peak():
    peaks = np.array([[10.0, 3.0, -4.0, 20.0]])
    assert terrain_height(peaks, 3.0, -4.0) == pytest.approx(10.0, abs=1e-12)
    # 1/e of the height at r^2 = spread
    assert terrain_height(peaks, 3.0 + math.sqrt(20.0), -4.0) == pytest.approx(10.0 / math.e, rel=1e-12)
    assert terrain_height(empty_rows(4), 5.0, 5.0) == 0.0


@SETTINGS
@given(seg=segments(), peaks=peak_rows, lo=st.floats(0.1, 20.0), width=st.floats(0.0, 80.0),
       step=st.floats(0.05, 3.0))
def test_segment_terrain_length_matches_twin(seg, peaks, lo, width, step):
    """``lo >= 0.1`` as in every compiled world (``agl_lo + terrain_pad``)."""
    p0, p1 = seg
    hi = lo + width
    k = segment_terrain_length(_vec(p0), _vec(p1), peaks, lo, hi, step)
    t = ref.segment_terrain_length(p0, p1, peaks, lo, hi, step)
    np.testing.assert_allclose(k, t, rtol=RTOL, atol=ATOL)
    # never negative, never (beyond rounding) more than the segment
    assert 0.0 <= k <= ref.segment_length(p0, p1) * (1 + 1e-9) + 1e-12


@pytest.mark.parametrize("p0,p1,lo,hi,expected", [
    ((0, 0, 5), (30, 0, 5), 2.0, 10.0, 0.0),  # level inside the band
    ((0, 0, -1), (30, 0, -1), 2.0, 10.0, 30.0),  # level below ground
    ((0, 0, 12), (30, 0, 12), 2.0, 10.0, 30.0),  # level above the ceiling
    ((0, 0, 0), (0, 0, 4), 2.0, 10.0, 2.0),  # vertical from the ground: the first 2 m violate
    ((0, 0, 0), (0, 0, 12), 2.0, 10.0, 4.0),  # ... and the last 2 m above the ceiling
    ((0, 0, 0), (40, 0, 4), 2.0, 10.0, math.hypot(40.0, 4.0) / 2),  # slanted climb: half below
    ((0, 0, 3), (0.3, 0, 3), 2.0, 10.0, 0.0),  # shorter than one step
])
def test_segment_terrain_length_on_flat_ground_is_exact(p0, p1, lo, hi, expected):
    """On flat ground the margin is linear along a segment, so the sampled rule is exact."""
    for step in (0.7, 1.0, 5.0):
        k = segment_terrain_length(_vec(p0), _vec(p1), empty_rows(4), lo, hi, step)
        assert k == pytest.approx(expected, abs=1e-9)
        assert ref.segment_terrain_length(p0, p1, empty_rows(4), lo, hi, step) == pytest.approx(expected, abs=1e-9)


def test_segment_terrain_length_sees_a_peak_under_a_level_flight():
    """A level flight at 5 m over a 10 m peak violates around the peak, not far from it."""
    peaks = np.array([[10.0, 0.0, 0.0, 20.0]])
    # agl < 1 where 10 exp(-x^2/20) > 4, i.e. |x| < sqrt(20 ln 2.5)
    half = math.sqrt(20.0 * math.log(2.5))
    k = segment_terrain_length(_vec((-30, 0, 5)), _vec((30, 0, 5)), peaks, 1.0, 100.0, 0.01)
    assert k == pytest.approx(2.0 * half, abs=1e-3)
    far = segment_terrain_length(_vec((-30, 40, 5)), _vec((30, 40, 5)), peaks, 1.0, 100.0, 0.01)
    assert far == 0.0


@pytest.mark.parametrize("shape", ["sphere", "cylinder"])
def test_a_tiny_segment_inside_a_sphere_or_cylinder_still_collides(shape):
    """A 4e-162 m segment from the centre of a 0.125 m sphere (the axis of a cylinder): its
    squared length is subnormal, so the quadratic's discriminant would underflow to 0; the
    kernel treats segments under 1e-12 m as points and still reports the collision."""
    p0 = np.zeros(3)
    tiny = 4e-162
    k_fn, solid = {"sphere": (k_sphere, np.array([0.0, 0.0, 0.0, 0.125])),
                   "cylinder": (k_cylinder, np.array([0.0, 0.0, 0.125, -1.0, 1.0]))}[shape]
    p1 = np.array([0.0, 0.0, tiny]) if shape == "sphere" else np.array([tiny, 0.0, 0.5])
    for q1 in (p0, np.array([0.0, 0.0, 1e-3]) if shape == "sphere" else np.array([1e-3, 0.0, 0.5])):
        assert k_fn(p0, q1, solid)[1]  # the well-scaled neighbours do collide
    assert ref.segment_solid_terms(p0, p1, arrays_with(**{shape + "s": [solid]}))[1] == 1
    assert k_fn(p0, p1, solid)[1]


def test_terrain_piece_never_counts_more_than_its_length_with_subnormal_margins():
    """Band [0, 0], a 1.5 m segment (two 0.75 m pieces) rising to z = 5e-324: only the second
    piece violates, so 0.75 m. The interpolated fraction is rounded before it multiplies the
    piece, so a subnormal margin cannot round a piece up past its length."""
    p0 = _vec((0.0, 0.0, 0.0))
    p1 = _vec((0.0, 1.5, 5e-324))
    assert ref.segment_terrain_length(p0, p1, empty_rows(4), 0.0, 0.0, 1.0) == 0.75
    assert segment_terrain_length(p0, p1, empty_rows(4), 0.0, 0.0, 1.0) == pytest.approx(0.75, abs=1e-12)


def test_zero_length_segment_has_no_terrain_length():
    p = _vec((1.0, 1.0, -5.0))
    assert segment_terrain_length(p, p, empty_rows(4), 1.0, 10.0, 0.5) == 0.0


@SETTINGS
@given(seg=segments(), peaks=peak_rows, lo=st.floats(0.1, 20.0), width=st.floats(0.0, 80.0))
def test_adaptive_ground_length_matches_twin(seg, peaks, lo, width):
    from uavpath_mission.core.geometry import segment_ground_length

    p0, p1 = seg
    k = segment_ground_length(_vec(p0), _vec(p1), peaks, lo, lo + width, 0.1, 1.0)
    t = ref.segment_ground_length(p0, p1, peaks, lo, lo + width, 0.1, 1.0)
    np.testing.assert_allclose(k, t, rtol=RTOL, atol=ATOL)


@SETTINGS
@given(seg=segments(), peaks=peak_rows)
def test_adaptive_ground_test_never_misses_more_than_the_pad(seg, peaks):
    """Zero ground length with band [lo + pad, ...] means the true clearance is >= lo everywhere."""
    from uavpath_mission.core.geometry import segment_ground_length

    p0, p1 = (np.asarray(p, float) for p in seg)
    assume(np.linalg.norm(p1 - p0) > 1e-6)  # a point has no length to count
    lo, pad = 1.0, 0.1
    if segment_ground_length(_vec(p0), _vec(p1), peaks, lo + pad, 1e9, pad, 1.0) == 0.0:
        t = np.linspace(0.0, 1.0, 20001)
        p = p0 + t[:, None] * (p1 - p0)
        agl = p[:, 2] - np.array([ref.terrain_height(peaks, x, y) for x, y in p[:, :2]])
        assert agl.min() >= lo - 1e-9


def test_slope_bound_over_a_rectangle_bounds_the_true_slope():
    from uavpath_mission.core.geometry import peak_slope_bound

    peaks = np.array([[10.0, 0.0, 0.0, 20.0], [5.0, 12.0, 3.0, 8.0]])
    x, y = np.meshgrid(np.linspace(4.0, 9.0, 301), np.linspace(-2.0, 6.0, 301))
    h = sum(p[0] * np.exp(-((x - p[1]) ** 2 + (y - p[2]) ** 2) / p[3]) for p in peaks)
    gy, gx = np.gradient(h, y[:, 0], x[0])
    bound = peak_slope_bound(peaks, 4.0, -2.0, 9.0, 6.0)
    assert np.hypot(gx, gy).max() <= bound
    assert bound == pytest.approx(ref.peak_slope_bound(peaks, 4.0, -2.0, 9.0, 6.0), rel=1e-12)


@SETTINGS
@given(z0=st.floats(-50, 50), z1=st.floats(-50, 50), lo=st.floats(-10, 10), width=st.floats(0, 30),
       length=st.floats(0.0, 100.0))
def test_flat_ground_band_length_is_exact(z0, z1, lo, width, length):
    from uavpath_mission.core.geometry import flat_band_length

    k = flat_band_length(z0, z1, lo, lo + width, length)
    np.testing.assert_allclose(k, ref.flat_band_length(z0, z1, lo, lo + width, length), rtol=1e-9, atol=1e-9)
    # against dense sampling of the linear height
    t = np.linspace(0.0, 1.0, 100001)
    z = z0 + t * (z1 - z0)
    sampled = length * np.mean((z < lo) | (z > lo + width))
    assert abs(k - sampled) <= length * 2e-5 + 1e-9


def _unpruned_ground_length(p0, p1, peaks, lo, hi, pad_m, max_step_m):
    """``segment_ground_length`` sampling every point of every piece (the kernel before pruning)."""
    from uavpath_mission.core.geometry import GROUND_PIECE_M, flat_band_length, peak_slope_bound

    p0, p1 = _vec(p0), _vec(p1)
    if peaks.shape[0] == 0:
        return flat_band_length(p0[2], p1[2], lo, hi, math.sqrt((p1[0] - p0[0]) ** 2 + (p1[1] - p0[1]) ** 2 + (p1[2] - p0[2]) ** 2))
    pieces = max(1, math.ceil(np.linalg.norm(p1 - p0) / GROUND_PIECE_M))
    total = 0.0
    for k in range(pieces):
        a = np.array([p0[i] + (k / pieces) * (p1[i] - p0[i]) for i in range(3)])
        b = np.array([p0[i] + ((k + 1) / pieces) * (p1[i] - p0[i]) for i in range(3)])
        g = peak_slope_bound(peaks, min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1]))
        total += segment_terrain_length(a, b, peaks, lo, hi, min(max_step_m, 2.0 * pad_m / math.sqrt(1.0 + g * g)))
    return total


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seg=segments(), peaks=peak_rows, lo=st.floats(0.1, 20.0), width=st.floats(0.0, 80.0),
       pad=st.sampled_from([0.01, 0.1, 0.5]))
def test_pruned_ground_length_is_the_full_sampling_bit_for_bit(seg, peaks, lo, width, pad):
    from uavpath_mission.core.geometry import segment_ground_length

    k = segment_ground_length(_vec(seg[0]), _vec(seg[1]), peaks, lo, lo + width, pad, 1.0)
    assert k == _unpruned_ground_length(seg[0], seg[1], peaks, lo, lo + width, pad, 1.0)


def test_pruned_ground_length_over_hills_hugging_the_band():
    """Legs that graze the band's floor and ceiling over steep peaks: every interval scored, still equal."""
    from uavpath_mission.core.geometry import segment_ground_length

    peaks = np.array([[20.0, 12.0, 14.0, 20.0], [26.0, 24.0, 22.0, 30.0], [16.0, 30.0, 8.0, 20.0]])
    rng = np.random.default_rng(5)
    for _ in range(300):
        p0 = np.r_[rng.uniform(0, 40, 2), rng.uniform(0, 30)]
        p1 = np.r_[rng.uniform(0, 40, 2), rng.uniform(0, 30)]
        for lo, hi in ((1.1, 45.0), (1.1, 3.0), (0.1, 1e9)):
            assert segment_ground_length(p0, p1, peaks, lo, hi, 0.1, 1.0) == \
                _unpruned_ground_length(p0, p1, peaks, lo, hi, 0.1, 1.0)
