"""`.plan` reader/writer: round trips, real QGC/MAVSDK files, MAVSDK's own parser, broken files."""

from __future__ import annotations

import json
import math
import os
import stat

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from interop import FIXTURES

from uavpath_mission.errors import InputError
from uavpath_mission.geo.frames import Home
from uavpath_mission.mission import qgc_plan
from uavpath_mission.mission.items import (
    FenceCircle,
    FencePolygon,
    Firmware,
    MissionItem,
    MissionPlan,
)

SETTINGS = settings(max_examples=80, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])

# --------------------------------------------------------------------------------------------
# Random plans (the expected fence items are written out here, not taken from the module)
# --------------------------------------------------------------------------------------------

lat_e7 = st.integers(-900_000_000, 900_000_000)
lon_e7 = st.integers(-1_800_000_000, 1_800_000_000)
param = st.floats(-1e4, 1e4, allow_nan=False, width=32)
alt = st.floats(-500.0, 5000.0, allow_nan=False, width=32)


@st.composite
def mission_item(draw, seq: int, firmware: Firmware) -> MissionItem:
    cmd = draw(st.sampled_from([16, 22, 21, 20, 178]))
    p = [draw(param) for _ in range(4)]
    if cmd in (20, 178):
        return MissionItem(seq=seq, frame=2, command=cmd, param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                           x=draw(st.integers(-1000, 1000)), y=draw(st.integers(-1000, 1000)), z=draw(alt),
                           autocontinue=draw(st.sampled_from([0, 1])))
    frames = [0, 3, 5, 6] + ([10, 11] if firmware is Firmware.ARDUPILOT else [])
    if draw(st.booleans()):
        p[3] = math.nan
    return MissionItem(seq=seq, frame=draw(st.sampled_from(frames)), command=cmd, param1=p[0], param2=p[1],
                       param3=p[2], param4=p[3], x=draw(lat_e7), y=draw(lon_e7), z=draw(alt),
                       autocontinue=draw(st.sampled_from([0, 1])))


latlon = st.tuples(st.floats(-90, 90), st.floats(-180, 180))


def expected_fence(circles, polygons) -> tuple[MissionItem, ...]:
    out = []
    for poly in polygons:
        for lat, lon in poly.vertices:
            out.append(MissionItem(len(out), 0, 5001 if poly.inclusion else 5002, param1=float(len(poly.vertices)),
                                   x=round(lat * 1e7), y=round(lon * 1e7), autocontinue=0, mission_type=1))
    for c in circles:
        out.append(MissionItem(len(out), 0, 5003 if c.inclusion else 5004, param1=float(c.radius_m),
                               x=round(c.lat_deg * 1e7), y=round(c.lon_deg * 1e7), autocontinue=0, mission_type=1))
    return tuple(out)


@st.composite
def plans(draw, firmware=None) -> MissionPlan:
    fw = draw(st.sampled_from(list(Firmware))) if firmware is None else firmware
    home = Home(draw(st.floats(-89, 89)), draw(st.floats(-179, 179)), draw(st.floats(-400, 4000)))
    mission = []
    if fw is Firmware.ARDUPILOT:
        mission.append(MissionItem(0, 0, 16, x=round(home.lat_deg * 1e7), y=round(home.lon_deg * 1e7),
                                   z=home.alt_amsl_m, current=1))
    for _ in range(draw(st.integers(0, 8))):
        mission.append(draw(mission_item(len(mission), fw)))
    circles = tuple(draw(st.lists(st.builds(lambda ll, r, inc: FenceCircle(ll[0], ll[1], r, inc), latlon,
                                            st.floats(0.5, 1e5), st.booleans()), max_size=3)))
    polygons = tuple(draw(st.lists(st.builds(lambda v, inc: FencePolygon(tuple(v), inc),
                                             st.lists(latlon, min_size=3, max_size=6), st.booleans()), max_size=2)))
    rally = tuple(MissionItem(i, 3, 5100, x=draw(lat_e7), y=draw(lon_e7), z=draw(alt), autocontinue=0, mission_type=2)
                  for i in range(draw(st.integers(0, 3))))
    return MissionPlan(firmware=fw, home=home, mission=tuple(mission), fence=expected_fence(circles, polygons),
                       rally=rally, vehicle_type=draw(st.sampled_from([1, 2, 13])),
                       cruise_speed_mps=draw(st.floats(1, 30)), hover_speed_mps=draw(st.floats(1, 20)),
                       fence_circles=circles, fence_polygons=polygons)


def assert_same_items(got, want, exact: bool = True):
    assert len(got) == len(want)
    for a, b in zip(got, want):
        assert a.same_as(b), (a, b)
        if exact:  # our own round trip: every field, bit for bit (NaN p4 stays NaN)
            assert (a.seq, a.x, a.y, a.command, a.frame, a.autocontinue, a.mission_type) == (
                b.seq, b.x, b.y, b.command, b.frame, b.autocontinue, b.mission_type)
            assert [repr(v) for v in (*a.params, a.z)] == [repr(v) for v in (*b.params, b.z)]


# --------------------------------------------------------------------------------------------
# 1. Round trip
# --------------------------------------------------------------------------------------------


@SETTINGS
@given(plans())
def test_round_trip(plan):
    text = qgc_plan.dumps(plan)
    assert text.endswith("}\n")
    back = qgc_plan.loads(text, "mem.plan")
    assert back.firmware is plan.firmware and back.home == plan.home
    assert_same_items(back.mission, plan.mission)
    assert_same_items(back.fence, plan.fence)
    assert_same_items(back.rally, plan.rally)
    assert back.fence_circles == plan.fence_circles and back.fence_polygons == plan.fence_polygons
    assert (back.vehicle_type, back.cruise_speed_mps, back.hover_speed_mps) == (
        plan.vehicle_type, plan.cruise_speed_mps, plan.hover_speed_mps)
    assert qgc_plan.dumps(back) == text


@SETTINGS
@given(plans())
def test_written_file_follows_the_writer_rules(plan):
    d = json.loads(qgc_plan.dumps(plan))
    assert (d["fileType"], d["version"], d["groundStation"]) == ("Plan", 1, "uavpath-mission")
    m = d["mission"]
    assert (m["version"], m["firmwareType"], m["globalPlanAltitudeMode"]) == (2, plan.firmware.mav_autopilot, 1)
    assert m["plannedHomePosition"] == [plan.home.lat_deg, plan.home.lon_deg, plan.home.alt_amsl_m]
    file_items = plan.mission[1:] if plan.firmware is Firmware.ARDUPILOT else plan.mission
    assert len(m["items"]) == len(file_items)
    for n, (it, src) in enumerate(zip(m["items"], file_items), start=1):
        assert it["doJumpId"] == n and len(it["params"]) == 7 and isinstance(it["autoContinue"], bool)
        assert all(v is not None for i, v in enumerate(it["params"]) if i != 3)
        if src.frame != 2:
            assert it["AltitudeMode"] == {0: 2, 5: 2, 3: 1, 6: 1, 10: 4, 11: 4}[src.frame]
            assert it["Altitude"] == it["params"][6] and it["AMSLAltAboveTerrain"] is None
        else:
            assert "AltitudeMode" not in it
    assert d["geoFence"]["version"] == 2 and d["rallyPoints"]["version"] == 2
    assert all(c["version"] == 1 and isinstance(c["inclusion"], bool) for c in d["geoFence"]["circles"])
    assert all(p["version"] == 1 and isinstance(p["inclusion"], bool) for p in d["geoFence"]["polygons"])


def test_writer_refuses_what_it_cannot_write():
    home = Home(47.0, 8.0, 400.0)
    bad = MissionPlan(Firmware.PX4, home, (MissionItem(0, 3, 16, param2=math.nan, x=1, y=1, z=10.0),))
    with pytest.raises(InputError, match="mission item 0 param2"):
        qgc_plan.dumps(bad)
    bad = MissionPlan(Firmware.PX4, home, (MissionItem(0, 3, 16, x=1, y=1, z=math.nan),))
    with pytest.raises(InputError, match="mission item 0 z"):
        qgc_plan.dumps(bad)
    circle = FenceCircle(47.0, 8.0, 20.0, True)
    wrong = MissionPlan(Firmware.PX4, home, (), fence=expected_fence((circle,), ()), fence_circles=())
    with pytest.raises(InputError, match="fence"):
        qgc_plan.dumps(wrong)


def test_save_is_atomic_and_readable(tmp_path):
    plan = qgc_plan.load(FIXTURES / "qgc" / "simple_square.plan")
    target = tmp_path / "out.plan"
    target.write_text("old")
    qgc_plan.save(plan, target)
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.plan"]
    assert target.read_text() == qgc_plan.dumps(plan)
    assert_same_items(qgc_plan.load(target).mission, plan.mission)


# --------------------------------------------------------------------------------------------
# 2. Real files
# --------------------------------------------------------------------------------------------

VALID = {"qgc/simple_square.plan": (Firmware.PX4, 5), "mavsdk/qgroundcontrol_sample.plan": (Firmware.PX4, 6),
         "mavsdk/qgroundcontrol_sample_with_digicam_control.plan": (Firmware.ARDUPILOT, 1 + 1),
         "mavsdk/qgroundcontrol_sample_with_survey.plan": (Firmware.PX4, 13)}
MALFORMED = {"wrong_overall_version": "version", "wrong_mission_version": "mission",
             "without_mission": "mission", "with_survey_missing_items": "Items",
             "with_survey_wrong_version": "version 9", "with_structured_scan": "StructureScan"}


@pytest.mark.parametrize("name", sorted(VALID))
def test_valid_fixture_loads(name):
    plan = qgc_plan.load(FIXTURES / name)
    firmware, count = VALID[name]
    assert plan.firmware is firmware and len(plan.mission) == count
    assert [it.seq for it in plan.mission] == list(range(count))
    if firmware is Firmware.ARDUPILOT:
        assert (plan.mission[0].command, plan.mission[0].frame, plan.mission[0].current) == (16, 0, 1)


def test_simple_square_contents():
    plan = qgc_plan.load(FIXTURES / "qgc" / "simple_square.plan")
    assert [it.command for it in plan.mission] == [22, 16, 16, 16, 16]
    assert all(it.frame == 3 and it.z == 20 and math.isnan(it.param4) for it in plan.mission)
    assert (plan.mission[0].x, plan.mission[0].y) == (473977420, 85455940)
    assert plan.home.alt_amsl_m == pytest.approx(488, abs=1) and plan.fence == () and plan.rally == ()


@pytest.mark.parametrize("name", ["ArduPilotSITL-ArduCopter.plan", "PX4SITL-PX4-MultiRotor.plan"])
def test_null_altitude_fixture_is_rejected(name):
    with pytest.raises(InputError) as e:
        qgc_plan.load(FIXTURES / "qgc" / name)
    msg = str(e.value)
    assert name in msg and "mission item 6" in msg and "altitude" in msg and "\n" not in msg


@pytest.mark.parametrize("suffix", sorted(MALFORMED))
def test_malformed_mavsdk_fixture_is_rejected(suffix):
    path = FIXTURES / "mavsdk" / f"qgroundcontrol_sample_{suffix}.plan"
    with pytest.raises(InputError) as e:
        qgc_plan.load(path)
    assert path.name in str(e.value) and MALFORMED[suffix] in str(e.value) and "\n" not in str(e.value)


# --------------------------------------------------------------------------------------------
# 3. MAVSDK's own parser (a GENERIC autopilot: it returns the file's items, no home item)
# --------------------------------------------------------------------------------------------


def _ours(items, drop_home: bool):
    items = items[1:] if drop_home else items
    return [MissionItem(i, it.frame, it.command, *it.params, x=it.x, y=it.y, z=it.z, autocontinue=it.autocontinue,
                        mission_type=it.mission_type) for i, it in enumerate(items)]


def assert_matches_mavsdk(theirs, ours):
    assert len(theirs) == len(ours)
    for t, o in zip(theirs, ours):
        assert (t.seq, t.command, t.frame, t.x, t.y, t.mission_type, bool(t.autocontinue)) == (
            o.seq, o.command, o.frame, o.x, o.y, o.mission_type, bool(o.autocontinue)), (t, o)
        for a, b in zip((t.param1, t.param2, t.param3, t.param4, t.z), (*o.params, o.z)):
            if math.isnan(b):
                assert math.isnan(a), (t, o)
            else:  # MAVSDK keeps params and z as float32
                assert math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-4), (t, o)


@settings(max_examples=12, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(plans())
def test_mavsdk_reads_our_files_as_we_do(mission_raw, plan):
    data = mission_raw.import_qgroundcontrol_mission_from_string(qgc_plan.dumps(plan))
    assert_matches_mavsdk(data.mission_items, _ours(plan.mission, plan.firmware is Firmware.ARDUPILOT))
    assert_matches_mavsdk(data.geofence_items, plan.fence)
    assert_matches_mavsdk(data.rally_items, plan.rally)


@pytest.mark.parametrize("name", sorted(VALID))
def test_we_read_real_files_as_mavsdk_does(mission_raw, name):
    plan = qgc_plan.load(FIXTURES / name)
    data = mission_raw.import_qgroundcontrol_mission(str(FIXTURES / name))
    assert_matches_mavsdk(data.mission_items, _ours(plan.mission, plan.firmware is Firmware.ARDUPILOT))


# --------------------------------------------------------------------------------------------
# 4. Broken files: one line naming the file and the item or key
# --------------------------------------------------------------------------------------------


def _base() -> dict:
    home = Home(47.0, 8.0, 400.0)
    mission = (MissionItem(0, 0, 16, x=470000000, y=80000000, z=400.0, current=1),
               MissionItem(1, 3, 22, param4=math.nan, x=470000000, y=80000000, z=10.0),
               MissionItem(2, 3, 16, x=470001000, y=80001000, z=20.0),
               MissionItem(3, 2, 20))
    return json.loads(qgc_plan.dumps(MissionPlan(Firmware.ARDUPILOT, home, mission)))


def _item(d, n):  # file item n (1-based)
    return d["mission"]["items"][n - 1]


MUTATIONS = {
    "missing fileType": (lambda d: d.pop("fileType"), "fileType"),
    "missing mission.items": (lambda d: d["mission"].pop("items"), "items"),
    "missing command": (lambda d: _item(d, 2).pop("command"), "mission item 2"),
    "command is a string": (lambda d: _item(d, 2).update(command="16"), "mission item 2"),
    "autoContinue is 1": (lambda d: _item(d, 1).update(autoContinue=1), "mission item 1"),
    "6 params": (lambda d: _item(d, 2)["params"].pop(), "mission item 2"),
    "null altitude": (lambda d: _item(d, 2)["params"].__setitem__(6, None), "mission item 2"),
    "null p2 of a waypoint": (lambda d: _item(d, 2)["params"].__setitem__(1, None), "mission item 2"),
    "frame 7": (lambda d: _item(d, 3).update(frame=7), "mission item 3"),
    "lat 95": (lambda d: _item(d, 1)["params"].__setitem__(4, 95.0), "mission item 1"),
    "lon -181": (lambda d: _item(d, 2)["params"].__setitem__(5, -181.0), "mission item 2"),
    "legacy item": (lambda d: _item(d, 1).update(coordinate=[47, 8, 10], params=[0, 0, 0, 0]), "mission item 1"),
    "corridor scan": (lambda d: d["mission"]["items"].append({"type": "ComplexItem",
                                                              "complexItemType": "CorridorScan"}), "mission item 4"),
    "firmware 0": (lambda d: d["mission"].update(firmwareType=0), "firmwareType"),
    "home with 2 values": (lambda d: d["mission"]["plannedHomePosition"].pop(), "plannedHomePosition"),
    "geoFence version 1": (lambda d: d["geoFence"].update(version=1), "geoFence"),
    "missing geoFence version": (lambda d: d["geoFence"].pop("version"), "geoFence"),
    "rallyPoints version 1": (lambda d: d["rallyPoints"].update(version=1), "rallyPoints"),
    "rally point without altitude": (lambda d: d["rallyPoints"].update(points=[[47, 8]]), "rallyPoints.points[0]"),
    "circle without inclusion": (lambda d: d["geoFence"].update(circles=[{"circle": {"center": [47, 8], "radius": 5},
                                                                          "version": 1}]), "geoFence.circles[0]"),
    "polygon of 2 vertices": (lambda d: d["geoFence"].update(polygons=[{"inclusion": True, "version": 1,
                                                                        "polygon": [[47, 8], [47.1, 8]]}]),
                              "geoFence.polygons[0]"),
}


@pytest.mark.parametrize("name", sorted(MUTATIONS))
def test_broken_plan_names_file_and_key(tmp_path, name):
    d = _base()
    assert qgc_plan.from_plan_dict(json.loads(json.dumps(d)), "x.plan").firmware is Firmware.ARDUPILOT
    mutate, where = MUTATIONS[name]
    mutate(d)
    path = tmp_path / "broken name.plan"
    path.write_text(json.dumps(d))
    with pytest.raises(InputError) as e:
        qgc_plan.load(path)
    msg = str(e.value)
    assert str(path) in msg and where in msg and "\n" not in msg, msg


@pytest.mark.parametrize("raw, where", [(b'{"fileType": "Plan",\n  "version": 1,,}', "line 2"),
                                        (b'{"fileType": "Pl\xe9n"}', "line 1 column 17"),
                                        (b'{"version": NaN}', "NaN"), (b"", "line 1 column 1"),
                                        (b"[1, 2]", "top level")])
def test_unreadable_file_names_file_and_position(tmp_path, raw, where):
    path = tmp_path / "bad.plan"
    path.write_bytes(raw)
    with pytest.raises(InputError) as e:
        qgc_plan.load(path)
    assert str(path) in str(e.value) and where in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="nope.plan"):
        qgc_plan.load(tmp_path / "nope.plan")
