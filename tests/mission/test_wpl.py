"""QGC WPL 110 writer/reader: round trip, real fixtures, pymavlink and MAVSDK interop, broken files."""

import math
import os
import stat

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from interop import FIXTURES

from uavpath_mission.errors import InputError
from uavpath_mission.geo.frames import Home
from uavpath_mission.mission import wpl
from uavpath_mission.mission.items import (
    Cmd,
    Firmware,
    Frame,
    MissionItem,
    MissionPlan,
    deg_to_e7,
)

MP_FILE = FIXTURES / "qgc" / "MissionPlanner.waypoints"
MAVSDK_FILE = FIXTURES / "mavsdk" / "mission_planner_sample.txt"
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

POSITIONED = (Cmd.NAV_WAYPOINT, Cmd.NAV_TAKEOFF, Cmd.NAV_LAND)
FRAMES = {Firmware.ARDUPILOT: (0, 3, 5, 6, 10, 11), Firmware.PX4: (0, 3, 5, 6)}
f32 = st.floats(allow_nan=False, allow_infinity=False, width=32)
small = st.floats(-1e4, 1e4, allow_nan=False, width=32)


@st.composite
def plans(draw, finite=f32):
    fw = draw(st.sampled_from(Firmware))
    home = Home(draw(st.floats(-90, 90)), draw(st.floats(-180, 180)), draw(st.floats(-400, 9000)))
    items = []
    if fw is Firmware.ARDUPILOT:
        items.append(MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=deg_to_e7(home.lat_deg),
                                 y=deg_to_e7(home.lon_deg), z=home.alt_amsl_m, current=1))
    for _ in range(draw(st.integers(0, 7))):
        cmd = draw(st.sampled_from(POSITIONED + (Cmd.NAV_RETURN_TO_LAUNCH, Cmd.DO_CHANGE_SPEED)))
        p = [draw(finite) for _ in range(3)]
        if cmd in POSITIONED:
            p4 = draw(st.one_of(st.just(math.nan), finite))
            item = MissionItem(len(items), draw(st.sampled_from(FRAMES[fw])), cmd, *p, p4,
                               x=draw(st.integers(-900_000_000, 900_000_000)),
                               y=draw(st.integers(-1_800_000_000, 1_800_000_000)), z=draw(finite),
                               autocontinue=draw(st.sampled_from((0, 1))))
        else:
            item = MissionItem(len(items), Frame.MISSION, cmd, *p, 0.0)
        items.append(item)
    return MissionPlan(firmware=fw, home=home, mission=tuple(items))


_H = Home(-35.363261, 149.165230, 584.0)
# Every frame an ArduPilot file may hold, NaN yaw, RTL and DO_CHANGE_SPEED in frame 2, autocontinue 0.
FIXED = MissionPlan(Firmware.ARDUPILOT, _H, (
    MissionItem(0, 0, 16, x=-353632610, y=1491652300, z=584.0, current=1),
    MissionItem(1, 3, 22, param4=math.nan, x=-353632610, y=1491652300, z=10.0),
    *(MissionItem(2 + i, f, 16, 0.5, 2.0, 0.0, math.nan, -353630000 - i, 1491650000 + i, 30.25)
      for i, f in enumerate((0, 3, 5, 6, 10, 11))),
    MissionItem(8, 2, 178, 1.0, 10.0, -1.0),
    MissionItem(9, 3, 21, 0.0, 0.0, 0.0, 90.0, -353632610, 1491652300, 0.0, autocontinue=0),
    MissionItem(10, 2, 20)))


def rows_of(plan):
    """The items our file holds, row by row (PX4: the home row first)."""
    if plan.firmware is Firmware.ARDUPILOT:
        return list(plan.mission)
    h = plan.home
    return [MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=deg_to_e7(h.lat_deg), y=deg_to_e7(h.lon_deg),
                        z=h.alt_amsl_m)] + list(plan.mission)


def assert_same_items(got, want):
    assert len(got) == len(want)
    for a, b in zip(got, want):
        assert a.same_as(b), (a, b)


# 1. Round trip ---------------------------------------------------------------------------------

@SETTINGS
@given(plans())
def test_round_trip(plan):
    text = wpl.dumps(plan)
    back = wpl.loads(text, "rt.waypoints", plan.firmware, home=plan.home)
    assert back.firmware is plan.firmware
    assert_same_items(back.mission, plan.mission)
    assert wpl.dumps(back) == text
    lines = text.split("\n")
    assert lines[0] == "QGC WPL 110" and lines[-1] == "" and "\r" not in text
    assert all(len(line.split("\t")) == 12 for line in lines[1:-1])
    assert lines[1].split("\t")[1:4] == ["1", "0", "16"]
    # Windows line endings read the same.
    crlf = wpl.loads(text.replace("\n", "\r\n"), "crlf.waypoints", plan.firmware, home=plan.home)
    assert_same_items(crlf.mission, plan.mission)


def test_save_is_atomic_and_readable(tmp_path):
    plan = wpl.load(MP_FILE)
    path = tmp_path / "m.waypoints"
    wpl.save(plan, path)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o644
    assert os.listdir(tmp_path) == ["m.waypoints"]
    assert_same_items(wpl.load(path).mission, plan.mission)


# 2. Fixtures -----------------------------------------------------------------------------------

def test_mission_planner_fixture_with_crlf():
    assert b"\r\n" in MP_FILE.read_bytes()
    ap = wpl.load(MP_FILE)
    assert ap.home == Home(47.660459, -122.103167, 5.21)
    assert len(ap.mission) == 6 and ap.mission[0].frame == Frame.GLOBAL and ap.mission[0].x == 476604590
    assert [(it.seq, it.command, it.frame, it.z) for it in ap.mission[1:]] == [(i, 16, 3, 100.0) for i in range(1, 6)]
    assert ap.mission[1].x == 476612980 and ap.mission[1].y == -1221032740
    px4 = wpl.load(MP_FILE, Firmware.PX4)
    assert px4.home == ap.home
    assert [it.seq for it in px4.mission] == list(range(5))
    assert [(it.x, it.y) for it in px4.mission] == [(it.x, it.y) for it in ap.mission[1:]]


def test_mavsdk_fixture_without_home_row():
    px4 = wpl.load(MAVSDK_FILE, Firmware.PX4)
    assert [(it.seq, it.command, it.frame) for it in px4.mission] == [(0, 22, 5), (1, 16, 5), (2, 16, 5), (3, 20, 5)]
    assert px4.home == Home(47.3978101, 8.5455380, 0.0)  # first positioned item, 0 m AMSL
    assert px4.mission[0].x == 473978101 and px4.mission[0].z == 15.0
    given_home = Home(47.39, 8.54, 400.0)
    ap = wpl.load(MAVSDK_FILE, home=given_home)
    assert ap.home == given_home
    assert len(ap.mission) == 5 and (ap.mission[0].command, ap.mission[0].frame, ap.mission[0].z) == (16, 0, 400.0)
    assert_same_items(ap.mission[1:], [MissionItem(**{**it.__dict__, "seq": it.seq + 1}) for it in px4.mission])


def test_comments_blank_lines_spaces_and_seq_gaps():
    text = "QGC WPL 110\n\n# home\n0 1 0 16 0 0 0 0 1.5 2.5 10 1\n\n9\t0\t3\t16\t0\t0\t0\tnan\t1.6\t2.6\t20\t1\n"
    plan = wpl.loads(text, "x.waypoints")
    assert [it.seq for it in plan.mission] == [0, 1] and math.isnan(plan.mission[1].param4)


# 3. Interop with pymavlink and MAVSDK ----------------------------------------------------------

def _close(a, b, tol):
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tol * max(1.0, abs(b))


@settings(max_examples=15, deadline=None)
@given(plans(finite=small))
@example(FIXED)
def test_pymavlink_reads_our_file(tmp_path_factory, plan):
    from pymavlink import mavwp

    path = tmp_path_factory.mktemp("pmv") / "m.waypoints"
    wpl.save(plan, path)
    loader = mavwp.MAVWPLoader()
    rows = rows_of(plan)
    assert loader.load(str(path)) == len(rows) == loader.count()
    for i, ours in enumerate(rows):
        wp = loader.wp(i)
        assert (wp.seq, wp.command, wp.frame) == (i, ours.command, ours.frame)
        if ours.has_position:
            assert abs(wp.x - ours.lat_deg) <= 1e-6 and abs(wp.y - ours.lon_deg) <= 1e-6
        assert abs(wp.z - ours.z) <= 1e-3


@settings(max_examples=40, deadline=None)
@given(plans(finite=small))
@example(FIXED)
def test_mavsdk_imports_our_rows(mission_raw, plan):
    data = mission_raw.import_mission_planner_mission_from_string(wpl.dumps(plan))
    rows = rows_of(plan)
    assert len(data.mission_items) == len(rows) and not data.geofence_items and not data.rally_items
    for i, (theirs, ours) in enumerate(zip(data.mission_items, rows)):
        assert (theirs.seq, theirs.command, theirs.frame, theirs.x, theirs.y) == (
            i, ours.command, ours.frame, ours.x, ours.y)
        assert bool(theirs.autocontinue) == bool(ours.autocontinue)
        for a, b in zip((theirs.param1, theirs.param2, theirs.param3, theirs.param4, theirs.z),
                        (*ours.params, ours.z)):
            assert _close(a, b, 1e-4), (a, b)


def test_mavsdk_and_we_agree_on_its_own_sample(mission_raw):
    data = mission_raw.import_mission_planner_mission_from_string(MAVSDK_FILE.read_text())
    ours = wpl.load(MAVSDK_FILE, Firmware.PX4).mission
    assert [(t.command, t.frame, t.x, t.y) for t in data.mission_items] == [(o.command, o.frame, o.x, o.y) for o in ours]


# 4. Broken files -------------------------------------------------------------------------------

GOOD_ROW = "1\t0\t3\t16\t0\t0\t0\t0\t47.5\t8.5\t30\t1"
HOME_ROW = "0\t1\t0\t16\t0\t0\t0\t0\t47.5\t8.5\t400\t1"


@pytest.mark.parametrize("text, line, words", [
    ("QGC WPL 120\n" + HOME_ROW + "\n", 1, "header"),
    ("\n" + HOME_ROW + "\n", 1, "header"),
    ("QGC WPL 110\n" + HOME_ROW + "\n1\t0\t3\t16\t0\t0\t0\t0\t47.5\t8.5\t30\n", 3, "12 fields"),
    ("QGC WPL 110\n" + HOME_ROW + "\n\n# c\n" + GOOD_ROW.replace("\t16\t", "\tabc\t", 1) + "\n", 5, "command"),
    ("QGC WPL 110\n" + HOME_ROW + "\n" + GOOD_ROW.replace("\t30\t", "\tnan\t") + "\n", 3, "altitude is NaN"),
    ("QGC WPL 110\n" + HOME_ROW + "\n" + GOOD_ROW.replace("0\t0\t0\t0", "nan\t0\t0\t0") + "\n", 3, "NaN"),
    ("QGC WPL 110\n" + HOME_ROW + "\n" + GOOD_ROW.replace("\t3\t16", "\t7\t16") + "\n", 3, "frame 7"),
    ("QGC WPL 110\r\n" + HOME_ROW + "\r\n" + GOOD_ROW.replace("47.5", "95") + "\r\n", 3, "latitude"),
    ("QGC WPL 110\n" + HOME_ROW + "\n" + GOOD_ROW.replace("8.5", "-180.5") + "\n", 3, "longitude"),
    ("QGC WPL 110\n" + HOME_ROW + "\n" + GOOD_ROW.replace("\t0\t0\t0\t0", "\t0\t0\tinf\t0") + "\n", 3, "infinite"),
])
def test_malformed_text(tmp_path, text, line, words):
    path = tmp_path / "bad.waypoints"
    path.write_bytes(text.encode())
    with pytest.raises(InputError) as e:
        wpl.load(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg and f"line {line}:" in msg and words in msg, msg


def test_undecodable_bytes(tmp_path):
    path = tmp_path / "bin.waypoints"
    path.write_bytes(b"QGC WPL 110\n" + HOME_ROW.encode() + b"\n1\t0\t3\t16\t0\xff\t0\n")
    with pytest.raises(InputError) as e:
        wpl.load(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg and "line 3:" in msg and "UTF-8" in msg, msg


def test_missing_file_is_input_error(tmp_path):
    with pytest.raises(InputError, match="nope.waypoints"):
        wpl.load(tmp_path / "nope.waypoints")
