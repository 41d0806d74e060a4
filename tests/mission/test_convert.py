"""ArduPilot <-> PX4 conversion: home placeholder in or out, the rest unchanged, terrain refused for PX4."""

import numpy as np
import pytest

from uavpath_mission.errors import InputError
from uavpath_mission.geo.frames import Home
from uavpath_mission.mission.build import MissionPolicy, build_mission
from uavpath_mission.mission.convert import for_firmware
from uavpath_mission.mission.items import Cmd, Firmware, Frame

HOME = Home(-35.363261, 149.165230, 584.0)
PATH = np.array([[0, 0, 0], [0, 0, 10], [40, 10, 15], [80, 0, 10]], float)


@pytest.mark.parametrize("frame", ["relative", "amsl"])
def test_each_way_gives_what_the_builder_gives_for_that_firmware(frame):
    ap = build_mission(PATH, HOME, MissionPolicy(firmware=Firmware.ARDUPILOT, frame=frame))
    px4 = build_mission(PATH, HOME, MissionPolicy(firmware=Firmware.PX4, frame=frame))
    for a, b in ((for_firmware(ap, Firmware.PX4), px4), (for_firmware(px4, Firmware.ARDUPILOT), ap)):
        assert len(a.mission) == len(b.mission)
        assert all(x.same_as(y, 0.0, 0.0) and x.current == y.current for x, y in zip(a.mission, b.mission))
    assert for_firmware(ap, Firmware.ARDUPILOT) is ap
    home = for_firmware(px4, Firmware.ARDUPILOT).mission[0]
    assert (home.command, home.frame, home.z) == (Cmd.NAV_WAYPOINT, Frame.GLOBAL, 584.0)


def test_terrain_frame_cannot_go_to_px4():
    ap = build_mission(PATH, HOME, MissionPolicy(frame="terrain"), ground_m=np.zeros(4))
    with pytest.raises(InputError, match="mission item 1: frame 10"):
        for_firmware(ap, Firmware.PX4, "x.plan")
