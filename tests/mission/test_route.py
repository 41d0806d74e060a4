"""mission.route: the legs of a mission, and the flown track's gaps filled with them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.sim.test_vehicle import AIR_PATH, HOME, LAND_PATH, MISSION_START, plan, uploaded
from uavpath_mission.errors import InputError
from uavpath_mission.geo.frames import LocalFrame
from uavpath_mission.mission.items import Firmware
from uavpath_mission.mission.route import fill_gaps, mission_route, return_alt_m, rtl_legs

AP, PX4 = Firmware.ARDUPILOT, Firmware.PX4
FRAME = LocalFrame(HOME)


def seg_distance(p, a, b):
    d = b - a
    t = np.clip(np.dot(p - a, d) / max(np.dot(d, d), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(a + t * d - p))


def route_distance(p, route):
    return min(seg_distance(p, a, b) for a, b in zip(route[:-1], route[1:]))


def dedup(route):
    """The route without legs of no length (LAND's level leg, an RTL that needs no climb)."""
    return route[np.r_[True, np.linalg.norm(np.diff(route, axis=0), axis=1) > 1e-6]]


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_the_route_is_the_planned_path_with_the_ending(firmware):
    p = plan(firmware, "land", LAND_PATH)
    route, known = mission_route(p.mission, firmware, FRAME, (0.0, 0.0, 0.0))
    assert known.all()
    np.testing.assert_allclose(dedup(route), np.vstack([LAND_PATH[:-1], [[40, 160, 0]]]), atol=0.01)


# AIR_PATH ends at 35 m. (firmware, rtl_alt_m given, the altitude the vehicle flies home at): the
# documented defaults are ArduPilot's RTL_ALT 15 m (below 35: no climb) and PX4's RTL_RETURN_ALT
# 60 m (a climb); a given altitude wins, and one below the goal's never makes it descend first.
RETURNS = [(AP, None, 35.0), (PX4, None, 60.0), (AP, 50.0, 50.0), (PX4, 20.0, 35.0), (AP, 0.0, 35.0)]


@pytest.mark.parametrize("firmware, rtl_alt_m, home_at_m", RETURNS)
def test_rtl_climbs_only_when_lower_then_flies_home_at_the_return_altitude(firmware, rtl_alt_m, home_at_m):
    p = plan(firmware, "rtl", AIR_PATH)
    route, known = mission_route(p.mission, firmware, FRAME, (0.0, 0.0, 0.0), rtl_alt_m)
    assert known.all()
    tail = [[40, 160, home_at_m], [0, 0, home_at_m], [0, 0, 0]]
    np.testing.assert_allclose(dedup(route), dedup(np.vstack([AIR_PATH, tail])), atol=0.01)
    assert route[:, 2].max() == pytest.approx(home_at_m)  # never higher: a straight return at that altitude


def test_rtl_returns_to_where_the_vehicle_armed_at_its_return_altitude_above_it():
    """RTL_ALT is above home, and home is where the vehicle armed: a pad on a 5 m hill returns at
    5 + 15 m, over the pad, and lands on it."""
    pad = (30.0, -20.0, 5.0)
    assert rtl_legs((40.0, 160.0, 12.0), pad, 15.0) == [(40.0, 160.0, 20.0), (30.0, -20.0, 20.0), pad]
    assert rtl_legs((40.0, 160.0, 35.0), pad, 15.0) == [(40.0, 160.0, 35.0), (30.0, -20.0, 35.0), pad]
    assert return_alt_m(AP) == 15.0 and return_alt_m(PX4) == 60.0 and return_alt_m(PX4, 7.5) == 7.5
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(InputError):
            return_alt_m(AP, bad)


def test_an_rtl_after_altitudes_above_terrain_climbs_from_the_true_altitude():
    """Frame 10 altitudes are above the ground under the vehicle: with the terrain known, the RTL
    compares its return altitude with the vehicle's altitude above home, not above the ground."""
    def ground(e, n):
        return 0.1 * e  # 4 m under the goal at e = 40

    g = ground(AIR_PATH[:, 0], AIR_PATH[:, 1])
    p = plan(AP, "rtl", AIR_PATH, ground_m=g, frame="terrain")
    assert p.mission[-2].z == pytest.approx(31.0)  # 35 m above home is 31 m above the ground there
    route, known = mission_route(p.mission, AP, FRAME, (0.0, 0.0, 0.0), 33.0, terrain=ground)
    assert known.all()
    np.testing.assert_allclose(dedup(route)[-3:], [[40, 160, 35], [0, 0, 35], [0, 0, 0]], atol=0.01)
    # Without the terrain the altitudes above it are not known, and say so.
    _, known = mission_route(p.mission, AP, FRAME, (0.0, 0.0, 0.0), 33.0)
    assert not known[-1]


def test_the_mock_flies_exactly_the_route():
    """The mock vehicle and the track check read a mission the same way: every position the mock
    reached, every 0.1 s, lies on the route (an RTL's climb to its return altitude included)."""
    for firmware, end, path, rtl_alt_m in ((AP, "land", LAND_PATH, None), (PX4, "rtl", AIR_PATH, None),
                                           (AP, "rtl", AIR_PATH, 42.0)):
        sim, p = uploaded(firmware, end, path, rtl_alt_m=rtl_alt_m)
        sim.command(MISSION_START)
        sim.fly()
        track = np.array(sim.v.track)[:, 1:]
        route, _ = mission_route(p.mission, firmware, FRAME, tuple(track[0]), rtl_alt_m)
        assert max(route_distance(q, route) for q in track) < 1e-6
        assert np.linalg.norm(track[-1] - route[-1]) < 1e-6
        if end == "rtl":  # the way home is level at the route's top: the 0.1 s steps sample it
            assert track[:, 2].max() == pytest.approx(route[:, 2].max(), abs=1e-6)


def test_fill_gaps_puts_back_the_corners_sparse_telemetry_skipped():
    route = np.array([[0, 0, 0], [0, 0, 10], [20, 0, 10], [20, 20, 10], [20, 20, 0]], float)
    known = np.ones(len(route), bool)
    samples = np.array([[0, 0, 0], [10, 0, 10], [20, 15, 10], [20, 20, 0]], float)  # the corners were missed
    track, off = fill_gaps(samples, route, known)
    np.testing.assert_allclose(track, [[0, 0, 0], [0, 0, 10], [10, 0, 10], [20, 0, 10], [20, 15, 10],
                                       [20, 20, 10], [20, 20, 0]])
    assert off.max() == 0.0
    # a sample 1.5 m beside its leg is kept where it was, and says so
    stray = samples.copy()
    stray[1] = [10, 1.5, 10]
    track, off = fill_gaps(stray, route, known)
    assert off[1] == pytest.approx(1.5) and [10, 1.5, 10] in track.tolist()


def test_dense_samples_on_one_leg_add_nothing_and_unknown_altitudes_are_not_guessed():
    route = np.array([[0, 0, 0], [0, 0, 10], [20, 0, 10], [20, 20, 10]], float)
    samples = np.array([[0, 0, 0], [0, 0, 5], [0, 0, 10], [5, 0, 10], [15, 0, 10]], float)
    track, _ = fill_gaps(samples, route, np.ones(4, bool))
    np.testing.assert_allclose(track, samples)
    samples = np.array([[0, 0, 0], [10, 0, 10], [20, 10, 10]], float)
    track, _ = fill_gaps(samples, route, np.array([True, True, False, False]))  # above terrain from vertex 2
    np.testing.assert_allclose(track, [[0, 0, 0], [0, 0, 10], [10, 0, 10], [20, 10, 10]])


def test_a_return_over_the_outbound_legs_is_matched_in_order():
    """RTL flies back over the way out: the samples on the way back belong to the later legs."""
    route = np.array([[0, 0, 0], [0, 0, 10], [30, 0, 10], [0, 0, 10], [0, 0, 0]], float)
    samples = np.array([[0, 0, 0], [5, 0, 10], [25, 0, 10], [5, 0, 10], [0, 0, 2]], float)
    track, off = fill_gaps(samples, route, np.ones(5, bool))
    np.testing.assert_allclose(track, [[0, 0, 0], [0, 0, 10], [5, 0, 10], [25, 0, 10], [30, 0, 10],
                                       [5, 0, 10], [0, 0, 10], [0, 0, 2]])
    assert off.max() == 0.0


def test_telemetry_that_began_in_the_air_starts_from_the_route_start():
    route = np.array([[0, 0, 0], [0, 0, 10], [20, 0, 10]], float)
    track, off = fill_gaps(np.array([[0, 0, 4], [12, 0, 10]], float), route, np.ones(3, bool))
    np.testing.assert_allclose(track, [[0, 0, 0], [0, 0, 4], [0, 0, 10], [12, 0, 10]])
    assert off.max() == 0.0
