"""build_mission on hand paths and on every shipped scenario, with real geodesy (pyproj)."""

import math
from pathlib import Path

import numpy as np
import pytest

from uavpath_mission.errors import InputError
from uavpath_mission.geo.frames import Home, LocalFrame
from uavpath_mission.mission.build import (
    MissionPolicy,
    acceptance_radius_m,
    build_mission,
)
from uavpath_mission.mission.items import Cmd, Firmware, Frame
from uavpath_mission.scenario.load import load_scenario

HOME = Home(-35.363261, 149.165230, 584.0)
SCENARIOS = sorted((Path(__file__).parents[2] / "missions").glob("*.toml"))
FRAME_NO = {"relative": 3, "amsl": 0, "terrain": 10}
NAN_OK = {Cmd.NAV_WAYPOINT, Cmd.NAV_TAKEOFF, Cmd.NAV_LAND}


def nav(plan, cmd=Cmd.NAV_WAYPOINT):
    return [it for it in plan.mission if it.command == cmd]


def enu(plan, items):
    lf = LocalFrame(plan.home)
    return lf.to_enu([i.lat_deg for i in items], [i.lon_deg for i in items], plan.home.alt_amsl_m)


def check_common(plan, policy):
    m = plan.mission
    assert [it.seq for it in m] == list(range(len(m)))
    for it in m:
        for k, p in enumerate(it.params):
            assert not math.isnan(p) or (k == 3 and it.command in NAN_OK), it
        assert math.isfinite(it.z)
    if policy.firmware is Firmware.ARDUPILOT:
        h = m[0]
        assert (h.command, h.frame, h.current) == (Cmd.NAV_WAYPOINT, Frame.GLOBAL, 1)
        assert (h.x, h.y, h.z) == (round(plan.home.lat_deg * 1e7), round(plan.home.lon_deg * 1e7),
                                   plan.home.alt_amsl_m)
        m = m[1:]
    assert m[0].command == Cmd.NAV_TAKEOFF and m[0].frame == FRAME_NO[policy.frame]
    assert math.isnan(m[0].param4)
    s = m[1]
    assert (s.command, s.frame, s.params, s.x, s.y, s.z) == (
        Cmd.DO_CHANGE_SPEED, Frame.MISSION, (1.0, policy.cruise_speed_mps, -1.0, 0.0), 0, 0, 0.0)
    assert all(it.command == Cmd.NAV_WAYPOINT for it in m[2:-1])
    end = m[-1]
    if policy.end == "rtl":
        assert (end.command, end.frame, end.params, end.x, end.y, end.z) == (
            Cmd.NAV_RETURN_TO_LAUNCH, Frame.MISSION, (0.0,) * 4, 0, 0, 0.0)
    else:
        assert end.command == (Cmd.NAV_LAND if policy.end == "land" else Cmd.NAV_LOITER_UNLIM)
        assert end.frame == FRAME_NO[policy.frame]
    for w in m[2:-1]:
        assert w.params[:3] == (0.0, policy.acceptance_radius_m, 0.0) and math.isnan(w.param4)
    assert plan.cruise_speed_mps == policy.cruise_speed_mps


def expected_z(z, ground, frame, home):
    return {"relative": z, "amsl": home.alt_amsl_m + z, "terrain": z - ground}[frame]


def scenario_path(sc):
    """Start, (straight up when it starts on the ground), two off-line mid points, goal."""
    s, g = np.array(sc.start), np.array(sc.goal)
    ground = lambda p: float(sc.world.terrain.height_at(p[0], p[1])) if sc.world.has_ground else 0.0
    pts = [s]
    cruise = max(s[2], g[2], 10.0)
    if s[2] - ground(s) < 0.01:
        pts.append(np.array([s[0], s[1], cruise]))
    side = np.array([-(g - s)[1], (g - s)[0], 0.0]) * 0.1
    for t, sign in ((1 / 3, 1), (2 / 3, -1)):
        p = s + t * (g - s) + sign * side
        p[2] = max(cruise, ground(p) + 5.0)
        pts.append(p)
    pts.append(g)
    path = np.array(pts)
    return path, np.array([ground(p) for p in path])


CASES = [(sc, fw, fr, end) for sc in SCENARIOS for fw in Firmware for fr in FRAME_NO
         for end in ("land", "rtl", "loiter")]


@pytest.mark.parametrize("file, firmware, frame, end", CASES,
                         ids=[f"{s.stem}-{f.value}-{fr}-{e}" for s, f, fr, e in CASES])
def test_scenario_missions(file, firmware, frame, end):
    sc = load_scenario(file)
    path, ground = scenario_path(sc)
    kw = dict(firmware=firmware, frame=frame, end=end, cruise_speed_mps=sc.vehicle.cruise_speed_mps,
              acceptance_radius_m=acceptance_radius_m(sc.vehicle.safety_margin_m), max_leg_m=7.0)
    if firmware is Firmware.PX4 and frame == "terrain":
        with pytest.raises(InputError, match="frame 10"):
            MissionPolicy(**kw)
        return
    policy = MissionPolicy(**kw)
    plan = build_mission(path, sc.home, policy, ground_m=ground)
    check_common(plan, policy)
    wps = nav(plan)[1:] if firmware is Firmware.ARDUPILOT else nav(plan)
    got = enu(plan, wps)
    # the take-off covers the start (and the vertical leg above it); every later vertex is a waypoint
    first = 2 if len(path) == 5 else 1
    for v, g in zip(path[first:], ground[first:]):
        d = np.hypot(*(got[:, :2] - v[:2]).T)
        assert d.min() < 1e-2
        assert wps[int(d.argmin())].z == pytest.approx(expected_z(v[2], g, frame, sc.home))
    legs = np.diff(np.vstack([path[first - 1, :2], got[:, :2]]), axis=0)
    assert np.hypot(legs[:, 0], legs[:, 1]).max() <= 7.0 + 1e-2
    assert np.allclose(got[-1, :2], path[-1, :2], atol=1e-2)
    takeoff = nav(plan, Cmd.NAV_TAKEOFF)[0]
    assert np.allclose(enu(plan, [takeoff])[0, :2], path[0, :2], atol=1e-2)
    top = path[first - 1, 2] if first == 2 else path[0, 2]
    assert takeoff.z == pytest.approx(expected_z(top, ground[0], frame, sc.home))
    if end != "rtl":
        last = plan.mission[-1]
        assert np.allclose(enu(plan, [last])[0, :2], path[-1, :2], atol=1e-2)
        want = expected_z(path[-1, 2], ground[-1], frame, sc.home) if end == "loiter" else \
            {"relative": ground[-1], "amsl": sc.home.alt_amsl_m + ground[-1], "terrain": 0.0}[frame]
        assert last.z == pytest.approx(want)


@pytest.mark.parametrize("frame", ["relative", "amsl"])
@pytest.mark.parametrize("firmware", list(Firmware))
def test_hand_path_vertices_round_trip(firmware, frame):
    path = np.array([[0, 0, 0], [0, 0, 20], [100, 0, 20], [200, 0, 20], [200, 150, 35], [250, 150, 0]], float)
    policy = MissionPolicy(firmware=firmware, frame=frame, cruise_speed_mps=7.5, acceptance_radius_m=1.0)
    plan = build_mission(path, HOME, policy)
    check_common(plan, policy)
    wps = nav(plan)[1:] if firmware is Firmware.ARDUPILOT else nav(plan)
    # (100,0,20) is collinear: dropped; the goal is on the ground, so the LAND is the final descent
    want = path[[3, 4]]
    got = enu(plan, wps)
    assert np.allclose(got[:, :2], want[:, :2], atol=1e-2)
    assert [w.z for w in wps] == pytest.approx([expected_z(z, 0, frame, HOME) for z in want[:, 2]])
    land = plan.mission[-1]
    assert land.command == Cmd.NAV_LAND
    assert np.allclose(enu(plan, [land])[0, :2], [250, 150], atol=1e-2)
    assert land.z == pytest.approx(0.0 if frame == "relative" else HOME.alt_amsl_m)
    assert nav(plan, Cmd.NAV_TAKEOFF)[0].z == pytest.approx(expected_z(20, 0, frame, HOME))
    if firmware is Firmware.PX4:
        assert plan.mission[0].command == Cmd.NAV_TAKEOFF


def test_three_collinear_points_give_two_waypoints_worth():
    plan = build_mission([[0, 0, 10], [50, 50, 10], [100, 100, 10]], HOME,
                         MissionPolicy(firmware=Firmware.PX4, end="loiter"))
    cmds = [it.command for it in plan.mission]
    assert cmds == [Cmd.NAV_TAKEOFF, Cmd.DO_CHANGE_SPEED, Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_UNLIM]
    assert np.allclose(enu(plan, nav(plan))[0, :2], [100, 100], atol=1e-2)


@pytest.mark.parametrize("dy, kept", [(1e-5, False), (1e-3, True)])  # turns of 2e-7 and 2e-5 rad
def test_repeated_points_and_slight_turns(dy, kept):
    path = [[0, 0, 10], [0, 0, 10], [50, 0, 10], [100, dy, 10], [100, 50, 10], [100, 50, 10]]
    plan = build_mission(path, HOME, MissionPolicy(firmware=Firmware.PX4))
    want = [[50, 0], [100, dy], [100, 50]] if kept else [[100, dy], [100, 50]]
    assert np.allclose(enu(plan, nav(plan))[:, :2], want, atol=1e-2)


def test_long_legs_split_evenly():
    plan = build_mission([[0, 0, 10], [100, 0, 10], [100, 25, 10]], HOME,
                         MissionPolicy(firmware=Firmware.PX4, end="rtl", max_leg_m=30.0))
    got = enu(plan, nav(plan))
    assert np.allclose(got[:, 0], [25, 50, 75, 100, 100], atol=1e-2)
    assert np.allclose(got[:, 1], [0, 0, 0, 0, 25], atol=1e-2)


def test_terrain_frame_heights_and_given_takeoff():
    path = np.array([[0, 0, 2], [60, 0, 30], [60, 60, 30]], float)
    ground = np.array([2.0, 12.0, 5.0])
    plan = build_mission(path, HOME, MissionPolicy(frame="terrain", takeoff_alt_m=10.0), ground_m=ground)
    m = plan.mission
    assert m[1].command == Cmd.NAV_TAKEOFF and m[1].z == pytest.approx(8.0)
    assert [w.z for w in nav(plan)[1:]] == pytest.approx([18.0, 25.0])
    assert m[-1].command == Cmd.NAV_LAND and m[-1].z == 0.0
    with pytest.raises(InputError, match="ground height"):
        build_mission(path, HOME, MissionPolicy(frame="terrain"))


@pytest.mark.parametrize("path", [[[0, 0, 10]], [[0, 0, 10], [1, math.nan, 10]], [[0, 0, 1], [math.inf, 0, 1]],
                                  [[0, 0, 0], [10, 0, 0]], np.zeros((3, 2))])
def test_bad_paths(path):
    with pytest.raises(InputError):
        build_mission(path, HOME, MissionPolicy())


@pytest.mark.parametrize("kw", [dict(frame="agl"), dict(end="hover"), dict(cruise_speed_mps=0.0),
                                dict(acceptance_radius_m=math.nan), dict(max_leg_m=-1.0),
                                dict(takeoff_alt_m=math.inf), dict(firmware="px4")])
def test_bad_policies(kw):
    with pytest.raises(InputError):
        MissionPolicy(**kw)


def test_acceptance_radius():
    assert acceptance_radius_m(1.0) == 0.5
    assert acceptance_radius_m(10.0) == 2.0
    assert acceptance_radius_m(0.0) == 0.1
    with pytest.raises(InputError):
        acceptance_radius_m(-1.0)


# -- MAVLink counts a mission's items in a uint16 -------------------------------------------------------

def test_a_leg_limit_that_makes_more_items_than_mavlink_can_count_is_a_typed_error_before_the_split():
    from uavpath_mission.mission.items import MAX_LIST_ITEMS, MissionTooLongError

    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [100.0, 0.0, 10.0]])
    # TAKEOFF at 10 m, then one 100 m leg: [home], TAKEOFF, DO_CHANGE_SPEED, n waypoints, LAND
    for firmware, fixed in ((Firmware.ARDUPILOT, 4), (Firmware.PX4, 3)):
        fits = 100.0 / (MAX_LIST_ITEMS - fixed)
        plan = build_mission(path, HOME, MissionPolicy(firmware=firmware, max_leg_m=fits * (1 + 1e-9)))
        assert len(plan.mission) == MAX_LIST_ITEMS
        with pytest.raises(MissionTooLongError) as e:
            build_mission(path, HOME, MissionPolicy(firmware=firmware, max_leg_m=fits * 0.9999))
        assert e.value.count > MAX_LIST_ITEMS and e.value.limit == MAX_LIST_ITEMS
        assert e.value.max_leg_m == pytest.approx(fits * 0.9999)
        assert e.value.shortest_ok_max_leg_m >= fits and "uint16" in str(e.value)
    # A leg limit of a nanometre would need 1e11 points: refused before they are made.
    with pytest.raises(MissionTooLongError) as e:
        build_mission(path, HOME, MissionPolicy(max_leg_m=1e-9))
    assert e.value.count > 10**10 and isinstance(e.value, InputError)
