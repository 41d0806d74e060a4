"""MAVLink mission items as values: what a file holds and what goes on the wire.

A :class:`MissionItem` carries exactly the fields of MISSION_ITEM_INT: for a command with a
position, ``x``/``y`` are latitude/longitude in degrees x 1e7 (rounded integers) and ``z`` is
the altitude in metres in the item's frame; for a command without one (frame MISSION) they are
0. A :class:`MissionPlan` is the three lists a vehicle stores (mission, fence, rally) plus what a
`.plan` file says about the vehicle. Facts and sources: ``../shared/reference/mavlink-missions.md``.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass, field

from ..errors import InputError
from ..geo.frames import Home


class Cmd(enum.IntEnum):
    """The MAV_CMD values this tool writes (others are read and kept as plain integers)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


class Frame(enum.IntEnum):
    """MAV_FRAME values seen in mission files."""

    GLOBAL = 0  # altitude above mean sea level
    LOCAL_NED = 1
    MISSION = 2  # no position (RTL, DO_CHANGE_SPEED)
    GLOBAL_RELATIVE_ALT = 3  # altitude above home
    LOCAL_ENU = 4
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10  # altitude above the terrain
    GLOBAL_TERRAIN_ALT_INT = 11


class MissionType(enum.IntEnum):
    MISSION = 0
    FENCE = 1
    RALLY = 2


class Firmware(enum.Enum):
    """Firmware flavour: decides the home item, frames and what the vehicle rejects."""

    ARDUPILOT = "ardupilot"
    PX4 = "px4"

    @property
    def mav_autopilot(self) -> int:
        """MAV_AUTOPILOT value (the `.plan` ``firmwareType``)."""
        return 3 if self is Firmware.ARDUPILOT else 12


# Frames whose x/y are latitude/longitude (scaled by 1e7 in MISSION_ITEM_INT).
GLOBAL_FRAMES = frozenset({Frame.GLOBAL, Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_INT,
                           Frame.GLOBAL_RELATIVE_ALT_INT, Frame.GLOBAL_TERRAIN_ALT,
                           Frame.GLOBAL_TERRAIN_ALT_INT})
# Commands whose param4 (yaw) may be NaN ("keep the yaw"): the only NaN ArduPilot accepts.
NAN_YAW_COMMANDS = frozenset({Cmd.NAV_WAYPOINT, Cmd.NAV_TAKEOFF, Cmd.NAV_LAND})

MAV_TYPE_QUADROTOR = 2

# MISSION_COUNT.count and MISSION_ITEM_INT.seq are uint16: no list on the wire holds more items.
MAX_LIST_ITEMS = 65535
INT32_MIN, INT32_MAX = -2**31, 2**31 - 1
FLOAT32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
# (field, what a file calls it) for the float32 fields of MISSION_ITEM_INT
FLOAT32_FIELDS = (("param1", "param1"), ("param2", "param2"), ("param3", "param3"), ("param4", "param4"),
                  ("z", "z (altitude)"))


class MissionTooLongError(InputError):
    """A mission with more items than MAVLink can count: ``count`` items against ``limit``.

    ``max_leg_m`` is the leg limit that split the path (None: none did), and
    ``shortest_ok_max_leg_m`` a leg limit that is sure to fit (None if none is)."""

    def __init__(self, message: str, count: int, limit: int = MAX_LIST_ITEMS, *,
                 max_leg_m: float | None = None, shortest_ok_max_leg_m: float | None = None):
        self.count, self.limit = count, limit
        self.max_leg_m, self.shortest_ok_max_leg_m = max_leg_m, shortest_ok_max_leg_m
        super().__init__(message)


def fits_float32(value: float) -> bool:
    """Would pymavlink pack ``value`` into a float32 field? (NaN and the infinities do pack.)"""
    try:
        struct.pack("<f", value)
    except OverflowError:  # finite but beyond float32 even after rounding
        return False
    return True


def float32_problem(name: str, value: float) -> str | None:
    """Why ``value`` cannot go into the float32 field ``name`` of MISSION_ITEM_INT, or None."""
    if fits_float32(value):
        return None
    return f"{name} {value!r} does not fit MISSION_ITEM_INT's float32 (at most {FLOAT32_MAX:.8g} in magnitude)"


def int32_problem(name: str, value: int) -> str | None:
    if INT32_MIN <= value <= INT32_MAX:
        return None
    return f"{name} {value!r} does not fit MISSION_ITEM_INT's int32 ({INT32_MIN}..{INT32_MAX})"


def count_problem(what: str, count: int) -> str | None:
    """Why a list of ``count`` items cannot be sent, or None."""
    if count <= MAX_LIST_ITEMS:
        return None
    return (f"{what} has {count} items on the wire, more than MAVLink can count (MISSION_COUNT is a uint16: "
            f"at most {MAX_LIST_ITEMS})")


def wire_problem(item: MissionItem) -> str | None:
    """Why ``item`` cannot be packed as MISSION_ITEM_INT (naming the field and value), or None."""
    for attr, name in FLOAT32_FIELDS:
        problem = float32_problem(name, getattr(item, attr))
        if problem:
            return problem
    for name in ("x", "y"):
        problem = int32_problem(name, getattr(item, name))
        if problem:
            return problem
    for name, top in (("seq", MAX_LIST_ITEMS - 1), ("command", 65535), ("frame", 255), ("current", 255),
                      ("autocontinue", 255), ("mission_type", 255)):
        value = int(getattr(item, name))
        if not 0 <= value <= top:
            return f"{name} {value} does not fit MISSION_ITEM_INT (0..{top})"
    return None


def nan_allowed(firmware: Firmware, command: int, frame: int, index: int) -> bool:
    """May field ``index`` (0-3 = param1-4, 6 = z) of this item be NaN on ``firmware``?

    ArduPilot (``AP_Mission::sanity_check_params``) accepts a NaN only as the yaw (param4) of
    WAYPOINT, TAKEOFF and LAND. PX4 also accepts NaN in the params of items without a position
    (QGC writes camera and gimbal items so), but never a NaN altitude for a positioned item nor
    a NaN in param1-3 of WAYPOINT, TAKEOFF and LAND, which it reads as numbers.
    """
    if index == 3 and command in NAN_YAW_COMMANDS:
        return True
    if firmware is Firmware.ARDUPILOT or command in NAN_YAW_COMMANDS:
        return False
    return frame not in GLOBAL_FRAMES


def deg_to_e7(deg: float) -> int:
    """Degrees to the wire's integer degrees x 1e7, rounded (not truncated)."""
    return int(round(deg * 1e7))


def e7_to_deg(value: int) -> float:
    return value / 1e7


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT. ``seq`` is the index in its list; params may be NaN only as allowed."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0  # latitude deg x 1e7 (global frames), else 0
    y: int = 0  # longitude deg x 1e7 (global frames), else 0
    z: float = 0.0  # altitude m in ``frame``
    current: int = 0
    autocontinue: int = 1
    mission_type: int = MissionType.MISSION

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    @property
    def has_position(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    @property
    def lat_deg(self) -> float:
        return e7_to_deg(self.x)

    @property
    def lon_deg(self) -> float:
        return e7_to_deg(self.y)

    def same_as(self, other: MissionItem, z_tol_m: float = 1e-3, param_tol: float = 1e-4) -> bool:
        """Equal as a vehicle stores it: seq, command, frame, x/y exactly; z and params nearly.

        NaN equals NaN (an unset yaw stays unset); ``current`` is not compared (vehicles set it).
        """
        if (self.seq, self.command, self.frame, self.x, self.y, self.mission_type) != (
                other.seq, other.command, other.frame, other.x, other.y, other.mission_type):
            return False
        if not _close(self.z, other.z, z_tol_m):
            return False
        if bool(self.autocontinue) != bool(other.autocontinue):
            return False
        return all(_close(a, b, param_tol * max(1.0, abs(a))) for a, b in zip(self.params, other.params))


def _close(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol


@dataclass(frozen=True)
class MissionPlan:
    """What is uploaded (three lists) and what a `.plan` file says about the vehicle.

    For ArduPilot ``mission[0]`` is the home placeholder (a WAYPOINT at home, frame GLOBAL) and
    the mission proper starts at seq 1; PX4 has no home item.

    ``home_known`` False: no home was ever read (a download from PX4, which keeps home out of the
    mission, or from a vehicle with an empty mission); ``home`` is then a placeholder that no
    writer may put in a file and no converter may turn into a home item.
    """

    firmware: Firmware
    home: Home
    mission: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()
    vehicle_type: int = MAV_TYPE_QUADROTOR
    cruise_speed_mps: float = 10.0
    hover_speed_mps: float = 5.0
    # Fence shapes as the `.plan` geoFence stores them (the fence items are derived from these).
    fence_circles: tuple[FenceCircle, ...] = field(default=())
    fence_polygons: tuple[FencePolygon, ...] = field(default=())
    home_known: bool = True


@dataclass(frozen=True)
class FenceCircle:
    lat_deg: float
    lon_deg: float
    radius_m: float
    inclusion: bool


@dataclass(frozen=True)
class FencePolygon:
    vertices: tuple[tuple[float, float], ...]  # (lat_deg, lon_deg), at least 3
    inclusion: bool
