import math

import numpy as np
import pytest

from uavpath_mission.errors import InputError, PlanningError
from uavpath_mission.geo.frames import Home, LocalFrame
from uavpath_mission.mission.build import MissionPolicy, build_mission
from uavpath_mission.mission.energy import check_budget, mission_budget
from uavpath_mission.mission.items import Firmware
from uavpath_mission.mission.route import mission_route, return_alt_m

V = dict(op_range_m=3500.0, cruise_speed_mps=10.0, climb_rate_mps=2.0, descent_rate_mps=1.0)
STRAIGHT = [[0, 0, 10], [1000, 0, 10]]


def test_straight_path_land():
    b = mission_budget(STRAIGHT, **V)
    assert (b.length_m, b.climb_m, b.descent_m) == pytest.approx((1020.0, 10.0, 10.0))
    assert b.flight_time_s == pytest.approx(1000 / 10 + 10 / 2 + 10 / 1)
    assert b.required_m == pytest.approx(1020 * 1.2) and b.available_m == 3500.0 and b.ok
    check_budget(b)


def test_rtl_adds_the_way_back_and_loiter_the_descent():
    # a return altitude below the last one (10 m): home at 10 m, no climb, no descent first
    b = mission_budget(STRAIGHT, **V, end="rtl", reserve=0.0, rtl_alt_m=5.0)
    assert b.length_m == pytest.approx(10 + 1000 + 1000 + 10)
    assert b.flight_time_s == pytest.approx(200 + 5 + 10)
    assert mission_budget(STRAIGHT, **V, end="loiter").length_m == pytest.approx(1020.0)


def test_rtl_climbs_to_the_return_altitude_before_the_way_back():
    b = mission_budget(STRAIGHT, **V, end="rtl", reserve=0.0, rtl_alt_m=25.0)
    assert (b.length_m, b.climb_m, b.descent_m) == pytest.approx((10 + 1000 + 15 + 1000 + 25, 25.0, 25.0))
    assert b.flight_time_s == pytest.approx(10 / 2 + 100 + 15 / 2 + 100 + 25 / 1)
    with pytest.raises(InputError, match="rtl_alt_m"):  # the firmware's parameter: no silent default
        mission_budget(STRAIGHT, **V, end="rtl")
    with pytest.raises(InputError):
        mission_budget(STRAIGHT, **V, end="rtl", rtl_alt_m=-1.0)


def test_rtl_returns_to_the_start_pad_where_the_vehicle_armed():
    """The autopilots' home is where they armed: a mission from (30, 40) comes back there, not to
    the scenario's home at (0, 0)."""
    b = mission_budget([[30, 40, 0], [30, 40, 10], [330, 440, 10]], **V, end="rtl", reserve=0.0, rtl_alt_m=0.0)
    assert b.length_m == pytest.approx(10 + 500 + 500 + 10)


@pytest.mark.parametrize("firmware, rtl_alt_m", [(Firmware.ARDUPILOT, None), (Firmware.PX4, None),
                                                  (Firmware.ARDUPILOT, 40.0)])
def test_the_range_is_that_of_the_route_the_mission_flies(firmware, rtl_alt_m):
    """The budget and the route model (the export's check, the mock's flight) fly one return."""
    home = Home(47.397742, 8.545594, 488.0)
    path = np.array([[0, 0, 0], [0, 0, 12], [120, 0, 12], [120, 90, 30]], float)
    plan = build_mission(path, home, MissionPolicy(firmware=firmware, end="rtl"))
    route, _ = mission_route(plan.mission, firmware, LocalFrame(home), (0.0, 0.0, 0.0), rtl_alt_m)
    b = mission_budget(path, **V, end="rtl", rtl_alt_m=return_alt_m(firmware, rtl_alt_m))
    assert b.length_m == pytest.approx(float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum()), abs=0.05)


def test_ground_start_and_end_and_takeoff_alt():
    path = [[0, 0, 0], [0, 0, 20], [300, 400, 20], [300, 400, 0]]
    b = mission_budget(path, **V)
    assert (b.length_m, b.climb_m, b.descent_m) == pytest.approx((540.0, 20.0, 20.0))
    b = mission_budget([[0, 0, 10], [30, 40, 10]], **V, takeoff_alt_m=5.0)
    assert b.length_m == pytest.approx(5 + 5 + 50 + 10)  # up to 5, up to the start at 10, leg, down
    b = mission_budget([[0, 0, 0], [30, 40, 20]], **V)  # slanted: up 20 over the start, then level
    assert b.length_m == pytest.approx(20 + 50 + 20)
    slant = mission_budget([[0, 0, 10], [30, 40, 30]], **V, takeoff_alt_m=10.0)
    assert slant.flight_time_s == pytest.approx(10 / 2 + max(50 / 10, 20 / 2) + 30 / 1)


def test_over_the_limit_raises_with_both_numbers():
    b = mission_budget([[0, 0, 10], [2915, 0, 10]], **V)
    assert not b.ok
    with pytest.raises(PlanningError) as e:
        check_budget(b)
    msg = str(e.value)
    assert "3522 m of range" in msg and "3500 m (op_range_m)" in msg and "20 % reserve" in msg
    assert "2935 m flown + 587 m reserve" in msg and "\n" not in msg


@pytest.mark.parametrize("reserve", [-0.1, 1.0, 2.0, math.nan])
def test_reserve_validation(reserve):
    with pytest.raises(InputError):
        mission_budget(STRAIGHT, **V, reserve=reserve)


def test_bad_inputs():
    with pytest.raises(InputError):
        mission_budget(STRAIGHT, **{**V, "cruise_speed_mps": 0.0})
    with pytest.raises(InputError):
        mission_budget(STRAIGHT, **V, end="hover")
    with pytest.raises(InputError):
        mission_budget([[0, 0, 10]], **V)
