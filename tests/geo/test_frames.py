"""Local ENU <-> WGS84 with pyproj: exact inverses, true distances, bearings and altitudes."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod

from uavpath_mission.errors import InputError
from uavpath_mission.geo.frames import Home, LocalFrame

GEOD = Geod(ellps="WGS84")
homes = st.builds(Home, st.floats(-84.0, 84.0), st.floats(-180.0, 180.0), st.floats(-400.0, 8000.0))
offsets = st.tuples(st.floats(-20_000.0, 20_000.0), st.floats(-20_000.0, 20_000.0), st.floats(-500.0, 3000.0))


@settings(max_examples=300, deadline=None)
@given(home=homes, points=st.lists(offsets, min_size=1, max_size=8))
def test_round_trip_stays_under_a_millimetre_within_20_km(home, points):
    enu = np.array(points)
    frame = LocalFrame(home)
    lat, lon, alt = frame.to_wgs84(enu)
    back = frame.to_enu(lat, lon, alt)
    assert np.all(np.linalg.norm(back - enu, axis=1) < 1e-3)


@settings(max_examples=200, deadline=None)
@given(home=homes, point=offsets)
def test_distance_and_bearing_from_home_are_the_geodesic_ones(home, point):
    east, north, up = point
    lat, lon, alt = LocalFrame(home).to_wgs84([point])
    azimuth, _, distance = GEOD.inv(home.lon_deg, home.lat_deg, lon[0], lat[0])
    assert distance == pytest.approx(math.hypot(east, north), abs=1e-3)
    d = math.hypot(east, north)
    if d > 1.0:
        expected = math.degrees(math.atan2(east, north))
        # the same 1 mm as the distance, across the bearing (pyproj's projection is that exact near home)
        assert (azimuth - expected + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=math.degrees(1e-3 / d))
    assert alt[0] == pytest.approx(home.alt_amsl_m + up)


def test_home_is_the_origin_and_north_is_north():
    home = Home(-35.363261, 149.165230, 584.0)
    frame = LocalFrame(home)
    lat, lon, alt = frame.to_wgs84([[0.0, 0.0, 0.0], [0.0, 1000.0, 10.0], [1000.0, 0.0, 0.0]])
    assert (lat[0], lon[0], alt[0]) == pytest.approx((home.lat_deg, home.lon_deg, 584.0))
    assert lat[1] > home.lat_deg and lon[1] == pytest.approx(home.lon_deg, abs=1e-9)
    assert lon[2] > home.lon_deg and alt[1] == 594.0
    # One degree of latitude near 35 S is ~110.95 km.
    assert (lat[1] - home.lat_deg) * 110_950 == pytest.approx(1000.0, rel=2e-3)


@pytest.mark.parametrize("bad", [(95.0, 0.0, 0.0), (0.0, 200.0, 0.0), (float("nan"), 0.0, 0.0), (0.0, 0.0, float("inf"))])
def test_impossible_homes_are_refused(bad):
    with pytest.raises(InputError):
        Home(*bad)
