import math

import pytest

from uavpath_mission.errors import InputError, PlanningError
from uavpath_mission.mission.energy import check_budget, mission_budget

V = dict(op_range_m=3500.0, cruise_speed_mps=10.0, climb_rate_mps=2.0, descent_rate_mps=1.0)
STRAIGHT = [[0, 0, 10], [1000, 0, 10]]


def test_straight_path_land():
    b = mission_budget(STRAIGHT, **V)
    assert (b.length_m, b.climb_m, b.descent_m) == pytest.approx((1020.0, 10.0, 10.0))
    assert b.flight_time_s == pytest.approx(1000 / 10 + 10 / 2 + 10 / 1)
    assert b.required_m == pytest.approx(1020 * 1.2) and b.available_m == 3500.0 and b.ok
    check_budget(b)


def test_rtl_adds_the_way_back_and_loiter_the_descent():
    b = mission_budget(STRAIGHT, **V, end="rtl", reserve=0.0)
    assert b.length_m == pytest.approx(10 + 1000 + 1000 + 10)
    assert b.flight_time_s == pytest.approx(200 + 5 + 10)
    assert mission_budget(STRAIGHT, **V, end="loiter").length_m == pytest.approx(1020.0)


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
