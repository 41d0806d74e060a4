"""What MISSION_ITEM_INT and MISSION_COUNT can carry: float32 params and z, int32 x/y, uint16 counts.

A file whose values do not fit the wire is refused when it is read (so ``show`` says so too), in
one line naming the file, the item and the field; what the readers accept, real pymavlink packs.
"""

import pytest

from uavpath_mission.errors import InputError
from uavpath_mission.mission import wpl
from uavpath_mission.mission.items import Firmware

HOME_ROW = "0\t1\t0\t16\t0\t0\t0\t0\t47.5\t8.5\t400\t1"
ROW = "1\t0\t3\t16\t0.0\t0.5\t0.0\t0.0\t47.5\t8.5\t30.0\t1"  # fields: seq cur frame cmd p1-p4 lat lon alt ac
RTL_ROW = "2\t0\t2\t20\t0.0\t0.0\t0.0\t0.0\t0\t0\t0.0\t1"
def _with_field(row: str, index: int, value: str) -> str:
    fields = row.split("\t")
    fields[index] = value
    return "\t".join(fields)


def _load_wpl(tmp_path, rows, firmware=Firmware.ARDUPILOT):
    path = tmp_path / "wire.waypoints"
    path.write_text("QGC WPL 110\n" + "\n".join(rows) + "\n")
    return path, (lambda: wpl.load(path, firmware))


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


