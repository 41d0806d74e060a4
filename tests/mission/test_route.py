"""mission.route: the legs of a mission, and the flown track's gaps filled with them."""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.test_vehicle import AIR_PATH, HOME, LAND_PATH, MISSION_START, plan, uploaded
from uavpath_mission.geo.frames import LocalFrame
from uavpath_mission.mission.items import Firmware
from uavpath_mission.mission.route import fill_gaps, mission_route

AP, PX4 = Firmware.ARDUPILOT, Firmware.PX4
FRAME = LocalFrame(HOME)


def seg_distance(p, a, b):
    d = b - a
    t = np.clip(np.dot(p - a, d) / max(np.dot(d, d), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(a + t * d - p))


def route_distance(p, route):
    return min(seg_distance(p, a, b) for a, b in zip(route[:-1], route[1:]))


@pytest.mark.parametrize("firmware", [AP, PX4])
@pytest.mark.parametrize("end, path", [("land", LAND_PATH), ("rtl", AIR_PATH)])
def test_the_route_is_the_planned_path_with_the_ending(firmware, end, path):
    p = plan(firmware, end, path)
    route, known = mission_route(p.mission, firmware, FRAME, (0.0, 0.0, 0.0))
    assert known.all()
    tail = [[40, 160, 35], [0, 0, 35], [0, 0, 0]] if end == "rtl" else [[40, 160, 25], [40, 160, 0]]
    expected = np.vstack([path[:-1] if end == "land" else path, tail[1:] if end == "land" else tail[1:]])
    drop = np.r_[True, np.linalg.norm(np.diff(route, axis=0), axis=1) > 1e-6]  # LAND's level leg may be empty
    np.testing.assert_allclose(route[drop], expected, atol=0.01)


def test_the_mock_flies_exactly_the_route():
    """The mock vehicle and the track check read a mission the same way: every position the mock
    reached, every 0.1 s, lies on the route."""
    for firmware, end, path in ((AP, "land", LAND_PATH), (PX4, "rtl", AIR_PATH)):
        sim, p = uploaded(firmware, end, path)
        sim.command(MISSION_START)
        sim.fly()
        track = np.array(sim.v.track)[:, 1:]
        route, _ = mission_route(p.mission, firmware, FRAME, tuple(track[0]))
        assert max(route_distance(q, route) for q in track) < 1e-6
        assert np.linalg.norm(track[-1] - route[-1]) < 1e-6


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
