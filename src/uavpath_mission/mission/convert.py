"""A mission built for one firmware, made fit for the other (as QGC does when it uploads).

ArduPilot keeps a home placeholder at seq 0 and flies from seq 1; PX4 has no home item. So
ArduPilot -> PX4 drops seq 0 and renumbers; PX4 -> ArduPilot inserts a home WAYPOINT (frame
GLOBAL, the plan's home) and renumbers. What PX4 cannot fly is refused, not dropped: terrain
frames (10, 11) give InputError naming the item.
"""

from __future__ import annotations

from dataclasses import replace

from ..errors import InputError
from .items import Cmd, Firmware, Frame, MissionItem, MissionPlan, deg_to_e7


def home_item(plan: MissionPlan) -> MissionItem:
    h = plan.home
    return MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=deg_to_e7(h.lat_deg), y=deg_to_e7(h.lon_deg),
                       z=h.alt_amsl_m, current=1)


def for_firmware(plan: MissionPlan, firmware: Firmware, source: str = "mission") -> MissionPlan:
    if plan.firmware is firmware:
        return plan
    if firmware is Firmware.PX4:
        body = plan.mission[1:]
        for item in body:
            if item.frame in (Frame.GLOBAL_TERRAIN_ALT, Frame.GLOBAL_TERRAIN_ALT_INT):
                raise InputError(f"{source}: mission item {item.seq}: frame {item.frame} (above terrain) "
                                 "is not supported by PX4; export with --frame relative or amsl")
        items = tuple(replace(it, seq=i, current=int(i == 0)) for i, it in enumerate(body))
    elif not plan.home_known:
        if plan.mission:
            raise InputError(f"{source}: the file has no home position (plannedHomePosition is null), and "
                             "ArduPilot needs one as mission item 0")
        items = ()
    else:
        items = (home_item(plan),) + tuple(replace(it, seq=i + 1, current=0) for i, it in enumerate(plan.mission))
    return replace(plan, firmware=firmware, mission=items)
