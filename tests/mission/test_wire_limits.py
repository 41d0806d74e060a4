"""What MISSION_ITEM_INT and MISSION_COUNT can carry: float32 params and z, int32 x/y, uint16 counts.

A file whose values do not fit the wire is refused when it is read (so ``show`` says so too), in
one line naming the file, the item and the field; what the readers accept, real pymavlink packs.
"""

import json
import math

import pytest

from uavpath_mission.errors import InputError
from uavpath_mission.geo.frames import Home
from uavpath_mission.link import pymavlink_transport  # noqa: F401  (MAVLink 2 before mavutil)
from uavpath_mission.mission import qgc_plan, wpl
from uavpath_mission.mission.items import (
    FLOAT32_MAX,
    MAX_LIST_ITEMS,
    Firmware,
    MissionItem,
    MissionPlan,
    wire_problem,
)

HOME_ROW = "0\t1\t0\t16\t0\t0\t0\t0\t47.5\t8.5\t400\t1"
ROW = "1\t0\t3\t16\t0.0\t0.5\t0.0\t0.0\t47.5\t8.5\t30.0\t1"  # fields: seq cur frame cmd p1-p4 lat lon alt ac
RTL_ROW = "2\t0\t2\t20\t0.0\t0.0\t0.0\t0.0\t0\t0\t0.0\t1"
# Beyond float32 even after rounding to nearest: pymavlink raises OverflowError on it.
TOO_BIG = 3.5e38


def _pack(item: MissionItem) -> bytes:
    from pymavlink.dialects.v20 import common

    mav = common.MAVLink(None, srcSystem=255, srcComponent=190)
    msg = mav.mission_item_int_encode(1, 1, item.seq, item.frame, item.command, item.current, item.autocontinue,
                                      item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z,
                                      int(item.mission_type))
    return msg.pack(mav)


def _with_field(row: str, index: int, value: str) -> str:
    fields = row.split("\t")
    fields[index] = value
    return "\t".join(fields)


def _load_wpl(tmp_path, rows, firmware=Firmware.ARDUPILOT):
    path = tmp_path / "wire.waypoints"
    path.write_text("QGC WPL 110\n" + "\n".join(rows) + "\n")
    return path, (lambda: wpl.load(path, firmware))


@pytest.mark.parametrize("row, index, field", [
    (ROW, 4, "param1"), (ROW, 5, "param2"), (ROW, 6, "param3"), (ROW, 7, "param4"), (ROW, 10, "altitude (z)"),
    (RTL_ROW, 10, "altitude (z)"),
])
def test_a_waypoints_value_beyond_float32_is_refused_naming_line_field_and_value(tmp_path, row, index, field):
    path, load = _load_wpl(tmp_path, [HOME_ROW, _with_field(row, index, "1e39")])
    with pytest.raises(InputError) as e:
        load()
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: line 3: {field} 1e+39 ") and "float32" in msg, msg


def test_a_waypoints_x_beyond_int32_in_an_item_without_position_is_refused(tmp_path):
    path, load = _load_wpl(tmp_path, [HOME_ROW, _with_field(RTL_ROW, 8, "3000000000")])
    with pytest.raises(InputError) as e:
        load()
    msg = str(e.value)
    assert msg.startswith(f"{path}: line 3: latitude") and "3000000000" in msg and "int32" in msg, msg


def test_the_home_row_altitude_must_fit_too(tmp_path):
    path, load = _load_wpl(tmp_path, [_with_field(HOME_ROW, 10, "-1e39"), ROW])
    with pytest.raises(InputError, match=r"line 2: altitude \(z\) -1e\+39 does not fit"):
        load()


@pytest.mark.parametrize("field, value", [("current", "2"), ("autocontinue", "5")])
def test_current_and_autocontinue_are_named_one_at_a_time(tmp_path, field, value):
    index = {"current": 1, "autocontinue": 11}[field]
    path, load = _load_wpl(tmp_path, [HOME_ROW, _with_field(ROW, index, value)])
    with pytest.raises(InputError) as e:
        load()
    assert str(e.value) == f"{path}: line 3: {field} must be 0 or 1 (got {value})"


def test_a_command_beyond_uint16_is_named_with_its_value(tmp_path):
    path, load = _load_wpl(tmp_path, [HOME_ROW, _with_field(ROW, 3, "70000")])
    with pytest.raises(InputError) as e:
        load()
    assert str(e.value) == f"{path}: line 3: command 70000 is not a MAV_CMD (0..65535)"


def test_the_largest_float32_is_accepted_and_real_pymavlink_packs_what_was_read(tmp_path):
    edge = repr(FLOAT32_MAX)
    rows = [HOME_ROW, _with_field(_with_field(ROW, 4, edge), 10, "-" + edge)]
    _, load = _load_wpl(tmp_path, rows)
    plan = load()
    for item in plan.mission:
        assert wire_problem(item) is None
        assert len(_pack(item)) > 0
    with pytest.raises(OverflowError):  # what the reader now refuses is what pymavlink cannot pack
        _pack(MissionItem(1, 3, 16, param1=TOO_BIG))
    assert wire_problem(MissionItem(1, 3, 16, param1=TOO_BIG)).startswith("param1 3.5e+38 does not fit")


# -- .plan ----------------------------------------------------------------------------------------------

def _plan_dict(firmware=Firmware.ARDUPILOT) -> dict:
    home = Home(47.0, 8.0, 400.0)
    first = 0 if firmware is Firmware.PX4 else 1
    mission = ((MissionItem(0, 0, 16, x=470000000, y=80000000, z=400.0, current=1),) if first else ()) + (
        MissionItem(first, 3, 22, param4=math.nan, x=470000000, y=80000000, z=10.0),
        MissionItem(first + 1, 3, 16, x=470001000, y=80001000, z=20.0),
        MissionItem(first + 2, 2, 20))
    return json.loads(qgc_plan.dumps(MissionPlan(firmware, home, mission)))


@pytest.mark.parametrize("k, field", [(0, "param1"), (1, "param2"), (2, "param3"), (3, "param4"),
                                      (6, "z, the altitude")])
def test_a_plan_param_beyond_float32_is_refused_naming_item_and_field(tmp_path, k, field):
    d = _plan_dict()
    d["mission"]["items"][1]["params"][k] = 1e39
    path = tmp_path / "wire.plan"
    path.write_text(json.dumps(d))
    with pytest.raises(InputError) as e:
        qgc_plan.load(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: mission item 2 (mission.items[1]): params[{k}] ({field}) 1e+39 does not fit"), msg


@pytest.mark.parametrize("mutate, where", [
    (lambda d: d["mission"]["plannedHomePosition"].__setitem__(2, 1e39), "mission.plannedHomePosition: altitude"),
    (lambda d: d["rallyPoints"].update(points=[[47.0, 8.0, -1e39]]), "rallyPoints.points[0]: altitude (z) -1e+39"),
    (lambda d: d["geoFence"].update(circles=[{"circle": {"center": [47.0, 8.0], "radius": 1e39},
                                             "inclusion": True, "version": 1}]),
     "geoFence.circles[0].circle: radius (param1 of the fence item) 1e+39"),
])
def test_home_rally_and_fence_values_must_fit_the_wire_too(tmp_path, mutate, where):
    d = _plan_dict()
    mutate(d)
    path = tmp_path / "wire.plan"
    path.write_text(json.dumps(d))
    with pytest.raises(InputError) as e:
        qgc_plan.load(path)
    assert str(e.value).startswith(f"{path}: {where}"), str(e.value)


# -- uint16 counts ----------------------------------------------------------------------------------------

def _rows(n: int) -> list[str]:
    return [_with_field(ROW, 0, str(i + 1)) for i in range(n)]


def test_a_waypoints_file_of_65535_items_on_the_wire_loads_and_one_more_is_refused(tmp_path):
    # ArduPilot: the home row is seq 0, so 65534 rows after it make 65535 items on the wire.
    _, load = _load_wpl(tmp_path, [HOME_ROW] + _rows(MAX_LIST_ITEMS - 1))
    assert len(load().mission) == MAX_LIST_ITEMS
    path, load = _load_wpl(tmp_path, [HOME_ROW] + _rows(MAX_LIST_ITEMS))
    with pytest.raises(InputError) as e:
        load()
    msg = str(e.value)
    # header line 1, home line 2, seq 1 on line 3: seq 65535 (the first that cannot be counted) on 65537
    assert msg.startswith(f"{path}: line 65537: the mission has 65536 items") and "uint16" in msg, msg
    # PX4 drops the home row: the same file is 65535 items there
    assert len(wpl.load(path, Firmware.PX4).mission) == MAX_LIST_ITEMS


@pytest.mark.parametrize("firmware, n_ok", [(Firmware.ARDUPILOT, MAX_LIST_ITEMS - 1), (Firmware.PX4, MAX_LIST_ITEMS)])
def test_a_plan_with_more_items_than_a_uint16_counts_is_refused(tmp_path, firmware, n_ok):
    d = _plan_dict(firmware)
    waypoint = d["mission"]["items"][1]
    for n, verdict in ((n_ok, "ok"), (n_ok + 1, "refused")):
        d["mission"]["items"] = [dict(waypoint, doJumpId=i + 1) for i in range(n)]
        path = tmp_path / f"{verdict}.plan"
        path.write_text(json.dumps(d))
        if verdict == "ok":
            assert len(qgc_plan.load(path).mission) == MAX_LIST_ITEMS
            continue
        with pytest.raises(InputError) as e:
            qgc_plan.load(path)
        msg = str(e.value)
        assert msg.startswith(f"{path}: mission.items: the mission") and "65536 items" in msg and "uint16" in msg, msg
