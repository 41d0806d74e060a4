"""Every valid file another tool wrote round-trips: read, write in either format, read back, same items."""

import pytest
from interop import FIXTURES

from uavpath_mission.mission import qgc_plan, wpl
from uavpath_mission.mission.items import Firmware

PLANS = ["qgc/simple_square.plan", "mavsdk/qgroundcontrol_sample.plan",
         "mavsdk/qgroundcontrol_sample_with_digicam_control.plan", "mavsdk/qgroundcontrol_sample_with_survey.plan"]
WAYPOINTS = ["qgc/MissionPlanner.waypoints", "mavsdk/mission_planner_sample.txt"]


def assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.same_as(y, z_tol_m=0.0, param_tol=0.0), (x, y)


@pytest.mark.parametrize("name", PLANS)
def test_plan_fixture_round_trips_through_both_formats(name):
    plan = qgc_plan.load(FIXTURES / name)
    again = qgc_plan.loads(qgc_plan.dumps(plan), name)
    assert again.firmware is plan.firmware and again.home == plan.home
    assert_same(again.mission, plan.mission)
    assert_same(again.fence, plan.fence)
    assert_same(again.rally, plan.rally)
    via_wpl = wpl.loads(wpl.dumps(plan), name, plan.firmware, home=plan.home)
    assert_same(via_wpl.mission, plan.mission)


@pytest.mark.parametrize("firmware", list(Firmware))
@pytest.mark.parametrize("name", WAYPOINTS)
def test_waypoints_fixture_round_trips_through_both_formats(name, firmware):
    plan = wpl.load(FIXTURES / name, firmware)
    again = wpl.loads(wpl.dumps(plan), name, firmware, home=plan.home)
    assert again.home == plan.home
    assert_same(again.mission, plan.mission)
    via_plan = qgc_plan.loads(qgc_plan.dumps(plan), name)
    assert via_plan.home == plan.home
    assert_same(via_plan.mission, plan.mission)
