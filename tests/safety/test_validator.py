"""The independent validator: exact for solids, sampled with a stated bound for the ground."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from uavpath_mission.core.arrays import CostParams
from uavpath_mission.core.cost import path_cost
from uavpath_mission.safety.validator import (
    TERRAIN_TOLERANCE_M,
    PathLimits,
    validate_path,
)
from uavpath_mission.world.obstacles import Box, Circle, Cylinder, Rectangle, Sphere
from uavpath_mission.world.terrain import Peak, Terrain
from uavpath_mission.world.world import KERNEL_EXTRA_MARGIN_M, World

LIMITS = PathLimits(safety_margin_m=1.0, min_agl_m=0.0, max_agl_m=100.0, op_range_m=1000.0)


def world3(*obstacles, peaks=()):
    return World(3, (0.0, 0.0, 0.0), (50.0, 50.0, 50.0), tuple(obstacles), Terrain(tuple(peaks)))


def rules(report):
    return {v.rule for v in report.violations}


def test_path_through_sphere_is_rejected_with_segment_and_obstacle_named():
    w = world3(Sphere((25.0, 25.0, 20.0), 3.0, "balloon"))
    path = np.array([[5.0, 5.0, 20.0], [25.0, 25.0, 20.0], [45.0, 45.0, 20.0]])
    report = validate_path(path, w, LIMITS)
    assert not report.ok
    assert rules(report) == {"solid"}
    assert "segment 0" in report.first() and "obstacles[0] (sphere 'balloon')" in report.first()


def test_clearance_exactly_at_margin_passes_and_just_inside_fails():
    w = world3(Sphere((25.0, 25.0, 20.0), 3.0))
    # Passing at distance r + margin = 4 from the centre.
    ok = np.array([[5.0, 29.0, 20.0], [45.0, 29.0, 20.0]])
    assert validate_path(ok, w, LIMITS).ok
    assert validate_path(ok, w, LIMITS).min_solid_clearance_m == pytest.approx(1.0, abs=1e-12)
    near = ok + np.array([0.0, -1e-6, 0.0])
    assert rules(validate_path(near, w, LIMITS)) == {"solid"}


def test_cylinder_is_checked_over_its_height_only():
    w = world3(Cylinder((25.0, 25.0), 2.0, 0.0, 10.0, "mast"))
    over = np.array([[5.0, 25.0, 11.5], [45.0, 25.0, 11.5]])  # 1.5 m above the top
    assert validate_path(over, w, LIMITS).ok
    low = np.array([[5.0, 25.0, 10.5], [45.0, 25.0, 10.5]])  # within the margin of the top
    assert rules(validate_path(low, w, LIMITS)) == {"solid"}
    beside = np.array([[5.0, 28.0, 5.0], [45.0, 28.0, 5.0]])  # 3 m from the axis: 1 m clear
    assert validate_path(beside, w, LIMITS).ok


def test_box_corner_uses_the_axis_grown_box():
    w = world3(Box((20.0, 20.0, 0.0), (30.0, 30.0, 10.0)))
    # Approaching the corner (30, 30) along the diagonal: on the grown box's corner is allowed.
    assert validate_path(np.array([[45.0, 45.0, 5.0], [31.0, 31.0, 5.0]]), w, LIMITS).ok
    # 1.27 m from the corner, yet inside the box grown 1 m along each axis: rejected. The test
    # is conservative at edges and corners, as documented, never lenient.
    assert rules(validate_path(np.array([[45.0, 45.0, 5.0], [30.9, 30.9, 5.0]]), w, LIMITS)) == {"solid"}
    crossing = np.array([[25.0, 45.0, 5.0], [25.0, 5.0, 5.0]])
    assert rules(validate_path(crossing, w, LIMITS)) == {"solid"}


def test_two_dimensional_obstacles_block_at_any_altitude():
    w = World(2, (0.0, 0.0, 10.0), (50.0, 50.0, 10.0), (Circle((25.0, 25.0), 5.0), Rectangle((5.0, 30.0), (10.0, 40.0))),
              Terrain(), 10.0)
    through = np.array([[0.0, 0.0, 10.0], [50.0, 50.0, 10.0]])
    report = validate_path(through, w, LIMITS)
    assert rules(report) == {"solid"}
    around = np.array([[0.0, 0.0, 10.0], [40.0, 5.0, 10.0], [50.0, 50.0, 10.0]])
    assert validate_path(around, w, LIMITS).ok
    assert math.isinf(validate_path(around, w, LIMITS).min_ground_clearance_m)


def test_terrain_violation_is_found_between_vertices():
    w = world3(peaks=[Peak(20.0, (25.0, 25.0))])
    # Both vertices are high above ground; the middle of the leg crosses the peak at 15 m.
    path = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, 15.0], [50.0, 50.0, 15.0]])
    report = validate_path(path, w, LIMITS)
    assert "ground" in rules(report)
    assert any(v.segment == 1 for v in report.violations if v.rule == "ground")
    assert report.min_ground_clearance_m < 0


def test_vertical_take_off_and_landing_legs_are_exempt_from_ground_clearance_only():
    w = world3()
    path = np.array([[10.0, 10.0, 0.0], [10.0, 10.0, 2.0], [40.0, 40.0, 2.0], [40.0, 40.0, 0.0]])
    assert validate_path(path, w, LIMITS).ok
    # The same vertical leg in the middle of a path is not a take-off.
    middle = np.array([[5.0, 5.0, 2.0], [10.0, 10.0, 2.0], [10.0, 10.0, 0.5], [10.0, 10.0, 2.0], [40.0, 40.0, 2.0]])
    assert "ground" in rules(validate_path(middle, w, LIMITS))
    # A first leg that descends is no take-off either.
    down = np.array([[10.0, 10.0, 2.0], [10.0, 10.0, 0.5], [40.0, 40.0, 2.0]])
    assert "ground" in rules(validate_path(down, w, LIMITS))


def test_max_agl_is_enforced():
    limits = PathLimits(1.0, 0.0, 20.0, 1000.0)
    path = np.array([[5.0, 5.0, 10.0], [45.0, 45.0, 25.0]])
    assert "ground" in rules(validate_path(path, world3(), limits))


def test_bounds_operational_range_and_max_leg():
    w = world3()
    out = np.array([[5.0, 5.0, 5.0], [55.0, 5.0, 5.0]])
    assert "bounds" in rules(validate_path(out, w, LIMITS))
    long = np.array([[5.0, 5.0, 5.0], [45.0, 45.0, 5.0]])
    assert "op_range" in rules(validate_path(long, w, PathLimits(1.0, 0.0, 100.0, 50.0)))
    assert validate_path(long, w, PathLimits(1.0, 0.0, 100.0, 57.0)).ok
    assert "max_leg" in rules(validate_path(long, w, PathLimits(1.0, 0.0, 100.0, 100.0, max_leg_m=20.0)))


def test_endpoints_must_match_start_and_goal():
    w = world3()
    path = np.array([[5.0, 5.0, 5.0], [45.0, 45.0, 5.0]])
    assert validate_path(path, w, LIMITS, start=(5.0, 5.0, 5.0), goal=(45.0, 45.0, 5.0)).ok
    assert "endpoints" in rules(validate_path(path, w, LIMITS, start=(5.0, 5.0, 6.0)))


def test_ground_sampling_error_stays_within_the_stated_tolerance():
    w = world3(peaks=[Peak(30.0, (25.0, 25.0), 8.0)])
    a, b = np.array([0.0, 20.0, 3.0]), np.array([50.0, 31.0, 3.0])
    report = validate_path(np.array([a, b]), w, PathLimits(0.0, -1e9, 1e9, 1e9))
    t = np.linspace(0.0, 1.0, 2_000_001)
    p = a + t[:, None] * (b - a)
    truth = float(np.min(p[:, 2] - w.terrain.height_at(p[:, 0], p[:, 1])))
    assert truth <= report.min_ground_clearance_m <= truth + TERRAIN_TOLERANCE_M


coords = st.floats(0.0, 50.0, allow_nan=False)
point3 = st.tuples(coords, coords, coords)


@st.composite
def solids(draw):
    kind = draw(st.sampled_from(["sphere", "cylinder", "box"]))
    if kind == "sphere":
        return Sphere(draw(point3), draw(st.floats(0.5, 8.0)))
    if kind == "cylinder":
        z0 = draw(st.floats(0.0, 40.0))
        return Cylinder((draw(coords), draw(coords)), draw(st.floats(0.5, 8.0)), z0, z0 + draw(st.floats(1.0, 20.0)))
    lo = np.array(draw(point3))
    return Box(tuple(lo), tuple(lo + np.array(draw(st.tuples(*[st.floats(1.0, 15.0)] * 3)))))


@settings(max_examples=300, deadline=None)
@given(st.lists(point3, min_size=2, max_size=5), solids())
# 1.016 m from the box: the validator's 1 m kept, the kernel's 1.02 m not (found by Hypothesis).
@example([(0.0, 0.0, 0.0), (0.0, 34.390625, 0.0)], Box((0.0, 35.40625, 0.0), (1.0, 36.40625, 1.0)))
def test_validator_and_cost_kernel_agree_on_solid_collisions(points, solid):
    """Kernel says "no collision" exactly when the validator finds the margin kept, away from
    tangency and from the band the kernel adds to the margin (``KERNEL_EXTRA_MARGIN_M``), where
    the validator accepts what the kernel, on purpose, does not."""
    w = World(3, (0.0, 0.0, 0.0), (50.0, 50.0, 50.0), (solid,), Terrain())
    path = np.array(points, dtype=float)
    report = validate_path(path, w, LIMITS)
    arrays = w.compile(1.0)._replace(terrain_on=0.0)
    cost = path_cost(path, arrays, CostParams(1.0, 0.0, 1e9))
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    kernel_clean = cost == pytest.approx(length, abs=1e-9)
    clearance_m = report.min_solid_clearance_m
    if clearance_m < 1.0 - 1e-5 or clearance_m > 1.0 + KERNEL_EXTRA_MARGIN_M + 1e-5:
        assert kernel_clean == ("solid" not in rules(report))
    elif kernel_clean:
        assert "solid" not in rules(report)


def test_slope_bound_counts_only_the_ground_inside_the_bounds():
    near = Terrain((Peak(20.0, (25.0, 25.0)),))
    far = Terrain((Peak(20.0, (25.0, 25.0)), Peak(5000.0, (900.0, 900.0))))
    lo, hi = (0.0, 0.0), (50.0, 50.0)
    assert far.max_slope(lo, hi) == pytest.approx(near.max_slope(lo, hi), rel=1e-12)
    # ... and the bound really bounds the slope: compare with finite differences on a grid.
    x, y = np.meshgrid(np.linspace(0, 50, 401), np.linspace(0, 50, 401))
    h = near.height_at(x, y)
    gy, gx = np.gradient(h, y[:, 0], x[0])
    assert np.hypot(gx, gy).max() <= near.max_slope(lo, hi)
    assert np.hypot(gx, gy).max() >= 0.95 * near.max_slope(lo, hi)  # and is tight for one peak


def test_a_huge_or_infinite_leg_is_rejected_quickly_not_crashed():
    w = world3(peaks=[Peak(10.0, (25.0, 25.0))])
    for far in (1e7, 1e300):
        report = validate_path(np.array([[5.0, 5.0, 5.0], [far, 5.0, 5.0]]), w, LIMITS)
        assert rules(report) >= {"bounds"}
    flat = World(3, (0.0, 0.0, 0.0), (9e6, 9e6, 100.0))
    report = validate_path(np.array([[0.0, 0.0, 5.0], [9e6, 9e6, 5.0]]), flat, PathLimits(1.0, 0.0, 100.0, 2e7))
    assert report.ok and report.min_ground_clearance_m == pytest.approx(5.0)


def test_take_off_leg_ends_are_still_checked():
    w = world3(peaks=[Peak(10.0, (25.0, 25.0))])
    underground = np.array([[25.0, 25.0, 5.0], [25.0, 25.0, 15.0], [40.0, 40.0, 20.0]])
    assert "ground" in rules(validate_path(underground, w, LIMITS))
    too_high = np.array([[25.0, 25.0, 10.0], [25.0, 25.0, 45.0]])  # 35 m above the peak
    assert "ground" in rules(validate_path(too_high, w, PathLimits(1.0, 0.0, 30.0, 1000.0)))


def test_max_leg_does_not_split_the_take_off_climb():
    limits = PathLimits(1.0, 0.0, 100.0, 1000.0, max_leg_m=0.5)
    path = np.array([[5.0, 5.0, 0.0], [5.0, 5.0, 1.2]] + [[5.0 + 0.4 * i, 5.0, 1.2] for i in range(1, 4)])
    assert validate_path(path, world3(), limits).ok
