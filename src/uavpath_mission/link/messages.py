"""The MAVLink messages of the mission protocol as our own small values (no pymavlink here).

The protocol state machines (``link.transfer``) read and write only these; a transport
(``link.pymavlink_transport``, or the in-memory pair of the tests) maps them to and from the
wire. Every message carries its sender's and its target's system/component ids, so one machine
can ignore traffic meant for someone else. Field names and meanings are MAVLink's
(``../shared/reference/mavlink-missions.md`` section 3).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Union

from ..mission.items import MissionItem


class MissionResult(enum.IntEnum):
    """MAV_MISSION_RESULT, the ``type`` of MISSION_ACK."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


RESULT_TEXT = {
    MissionResult.ACCEPTED: "accepted",
    MissionResult.ERROR: "generic error",
    MissionResult.UNSUPPORTED_FRAME: "the coordinate frame is not supported",
    MissionResult.UNSUPPORTED: "the command is not supported",
    MissionResult.NO_SPACE: "the mission does not fit in the vehicle's storage",
    MissionResult.INVALID: "one of the parameters is invalid",
    MissionResult.INVALID_PARAM1: "param1 is invalid",
    MissionResult.INVALID_PARAM2: "param2 is invalid",
    MissionResult.INVALID_PARAM3: "param3 is invalid",
    MissionResult.INVALID_PARAM4: "param4 is invalid",
    MissionResult.INVALID_PARAM5_X: "x (param5, latitude) is invalid",
    MissionResult.INVALID_PARAM6_Y: "y (param6, longitude) is invalid",
    MissionResult.INVALID_PARAM7: "z (param7, altitude) is invalid",
    MissionResult.INVALID_SEQUENCE: "an item arrived out of sequence",
    MissionResult.DENIED: "the vehicle denied the operation (busy, or another ground station)",
    MissionResult.OPERATION_CANCELLED: "the operation was cancelled",
}


def describe_result(code: int) -> str:
    try:
        result = MissionResult(code)
    except ValueError:
        return f"unknown MAV_MISSION_RESULT {code}"
    return f"{result.name} ({RESULT_TEXT[result]})"


class Autopilot(enum.IntEnum):
    """MAV_AUTOPILOT values we tell apart (the heartbeat's ``autopilot``)."""

    GENERIC = 0
    ARDUPILOTMEGA = 3
    INVALID = 8  # ground stations and other non-autopilots
    PX4 = 12


MAV_TYPE_GCS = 6
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_MISSIONPLANNER = 190
GCS_SYSTEM_ID = 255  # the customary ground-station system id (QGC, MAVProxy)
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_CMD_REQUEST_MESSAGE = 512  # param1: the message id the vehicle is to send once
MAVLINK_MSG_ID_HOME_POSITION = 242


@dataclass(frozen=True)
class Address:
    """Who sent a message and whom it is for (target 0 = broadcast)."""

    src_system: int
    src_component: int
    target_system: int = 0
    target_component: int = 0


MAV_MODE_FLAG_SAFETY_ARMED = 128  # HEARTBEAT.base_mode: the motors are armed


@dataclass(frozen=True)
class Heartbeat:
    addr: Address
    mav_type: int
    autopilot: int
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = 0


@dataclass(frozen=True)
class MissionCount:
    addr: Address
    count: int
    mission_type: int = 0


@dataclass(frozen=True)
class MissionRequestInt:
    addr: Address
    seq: int
    mission_type: int = 0


@dataclass(frozen=True)
class MissionRequest:
    """The deprecated float request (ArduPilot still sends it); answer it with MISSION_ITEM_INT."""

    addr: Address
    seq: int
    mission_type: int = 0


@dataclass(frozen=True)
class MissionItemInt:
    addr: Address
    item: MissionItem  # seq, frame, command, params, x/y (deg x 1e7), z, current, autocontinue, type


@dataclass(frozen=True)
class MissionAck:
    addr: Address
    result: int  # MissionResult
    mission_type: int = 0


@dataclass(frozen=True)
class MissionRequestList:
    addr: Address
    mission_type: int = 0


@dataclass(frozen=True)
class MissionClearAll:
    addr: Address
    mission_type: int = 0  # 255 = all types


@dataclass(frozen=True)
class MissionSetCurrent:
    """The older MISSION_SET_CURRENT (MAVSDK and QGC still send it)."""

    addr: Address
    seq: int


@dataclass(frozen=True)
class MissionCurrent:
    addr: Address
    seq: int
    total: int = 0
    mission_state: int = 0
    mission_mode: int = 0


@dataclass(frozen=True)
class MissionItemReached:
    addr: Address
    seq: int


@dataclass(frozen=True)
class CommandLong:
    addr: Address
    command: int
    params: tuple[float, float, float, float, float, float, float] = (0.0,) * 7
    confirmation: int = 0


@dataclass(frozen=True)
class CommandAck:
    addr: Address
    command: int
    result: int


@dataclass(frozen=True)
class StatusText:
    addr: Address
    severity: int
    text: str


@dataclass(frozen=True)
class GlobalPositionInt:
    """GLOBAL_POSITION_INT (broadcast): where the vehicle is and how fast it moves.

    ``lat``/``lon`` degrees x 1e7; ``alt_mm`` AMSL and ``relative_alt_mm`` above home, millimetres;
    ``vx`` north, ``vy`` east, ``vz`` down, cm/s; ``hdg`` heading in centidegrees [0, 35999]
    (65535 unknown); ``time_boot_ms`` since the vehicle booted.
    """

    addr: Address
    time_boot_ms: int
    lat: int
    lon: int
    alt_mm: int
    relative_alt_mm: int
    vx: int = 0
    vy: int = 0
    vz: int = 0
    hdg: int = 65535


@dataclass(frozen=True)
class HomePosition:
    """HOME_POSITION (id 242, broadcast): where the vehicle's home is.

    ``lat_e7``/``lon_e7`` degrees x 1e7, ``alt_mm`` AMSL in millimetres (MAVLink's ``latitude``,
    ``longitude``, ``altitude``). The local position and approach vector of the message are not
    used here: they are sent as zeros (and the identity quaternion).
    """

    addr: Address
    lat_e7: int
    lon_e7: int
    alt_mm: int

    @property
    def lat_deg(self) -> float:
        return self.lat_e7 / 1e7

    @property
    def lon_deg(self) -> float:
        return self.lon_e7 / 1e7

    @property
    def alt_amsl_m(self) -> float:
        return self.alt_mm / 1000.0


Message = Union[Heartbeat, MissionCount, MissionRequestInt, MissionRequest, MissionItemInt, MissionAck,
                MissionRequestList, MissionClearAll, MissionSetCurrent, MissionCurrent, MissionItemReached,
                CommandLong, CommandAck, StatusText, GlobalPositionInt, HomePosition]
