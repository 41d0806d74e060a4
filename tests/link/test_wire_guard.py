"""upload_plan refuses, before any transfer, a plan built in code that MAVLink cannot carry
(the file readers refuse such files already): real mock vehicle, real UDP on 127.0.0.1."""

import math
from dataclasses import replace

import pytest

from uavpath_mission.errors import InputError
from uavpath_mission.geo.frames import Home
from uavpath_mission.link.operations import LinkOptions, upload_plan
from uavpath_mission.link.pymavlink_transport import PymavlinkTransport
from uavpath_mission.mission.items import Firmware, MissionItem, MissionPlan
from uavpath_mission.sim.runner import embedded

HOME = Home(47.397742, 8.545594, 488.0)


def _plan(**change) -> MissionPlan:
    items = (MissionItem(0, 3, 22, param4=math.nan, x=473977420, y=85455940, z=10.0, current=1),
             MissionItem(1, 3, 16, x=473978420, y=85456940, z=10.0))
    return MissionPlan(Firmware.PX4, HOME, (items[0], replace(items[1], **change)))


@pytest.mark.parametrize("change, words", [({"z": 1e39}, "mission item 1: z (altitude) 1e+39 does not fit"),
                                           ({"param3": -1e39}, "mission item 1: param3 -1e+39 does not fit"),
                                           ({"x": 2**31}, "mission item 1: x 2147483648 does not fit")])
def test_an_item_that_does_not_fit_the_wire_is_bad_input_and_nothing_is_sent(change, words):
    runner, conn = embedded(Firmware.PX4, HOME)
    try:
        transport = PymavlinkTransport.open(conn, signing_key=None)
        try:
            with pytest.raises(InputError) as e:
                upload_plan(transport, _plan(**change), LinkOptions(), name="mock")
        finally:
            transport.close()
        assert str(e.value).startswith("mock: ") and words in str(e.value), str(e.value)
        assert runner.server.lists["mission"] == ()  # no transfer was started
    finally:
        runner.stop()
