"""A planned path (local ENU metres, z above home) -> the MAVLink mission a vehicle flies.

The mission is: [ArduPilot home placeholder], NAV_TAKEOFF above the start, DO_CHANGE_SPEED,
one NAV_WAYPOINT per vertex after the take-off, then the ending (LAND, RTL or LOITER_UNLIM).
Facts and sources: ``../shared/reference/mavlink-missions.md`` sections 4 and 7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..geo.frames import Home, LocalFrame
from .items import MAX_LIST_ITEMS, Cmd, Firmware, Frame, MissionItem, MissionPlan, MissionTooLongError, deg_to_e7

FRAMES = {"relative": Frame.GLOBAL_RELATIVE_ALT, "amsl": Frame.GLOBAL, "terrain": Frame.GLOBAL_TERRAIN_ALT}
ENDINGS = ("land", "rtl", "loiter")
# A vertex is kept when the path turns there by more than this (a reversal is a turn of pi).
# Dropping vertices within it moves the flown line by < 1 mm per km of leg.
COLLINEAR_RAD = 1e-6
# Two points closer than this (m) are the same place: "on the ground", "above the start".
# Below the ~1 cm resolution of lat/lon x 1e7 and far below any GNSS accuracy.
POSITION_TOL_M = 0.01


def acceptance_radius_m(safety_margin_m: float) -> float:
    """Waypoint acceptance radius for a vehicle that keeps ``safety_margin_m`` from every solid.

    The vehicle may count a waypoint as reached anywhere within the radius and turn for the next
    one from there, so near a corner it can leave the planned line by up to the radius: give it
    at most half the margin, so half stays for tracking error. 2 m (PX4's NAV_ACC_RAD default)
    is enough for any margin; 0.1 m is the floor (PX4 reads 0 as "use the default", and a margin
    under 0.2 m is below GNSS accuracy anyway, so it is no real guarantee to protect).
    ArduPilot Copter ignores this field (it uses WPNAV_RADIUS); PX4 and ArduPlane use it.
    """
    if not (math.isfinite(safety_margin_m) and safety_margin_m >= 0.0):
        raise InputError(f"safety margin {safety_margin_m!r} m must be a finite number >= 0")
    return max(0.1, min(2.0, 0.5 * safety_margin_m))


@dataclass(frozen=True)
class MissionPolicy:
    firmware: Firmware = Firmware.ARDUPILOT
    frame: str = "relative"  # "relative" (3, above home) | "amsl" (0) | "terrain" (10, ArduPilot only)
    end: str = "land"  # "land" | "rtl" | "loiter"
    takeoff_alt_m: float | None = None  # above home; None: the first path altitude off the ground
    cruise_speed_mps: float = 10.0  # Vehicle's default
    acceptance_radius_m: float = 0.5  # acceptance_radius_m(Vehicle's default 1 m margin)
    max_leg_m: float | None = None

    def __post_init__(self):
        if not isinstance(self.firmware, Firmware):
            raise InputError(f"firmware must be one of {[f.value for f in Firmware]} (got {self.firmware!r})")
        if self.frame not in FRAMES:
            raise InputError(f"altitude frame must be one of {list(FRAMES)} (got {self.frame!r})")
        if self.frame == "terrain" and self.firmware is Firmware.PX4:
            raise InputError("terrain-following altitudes need ArduPilot; PX4 rejects frame 10")
        if self.end not in ENDINGS:
            raise InputError(f"mission ending must be one of {list(ENDINGS)} (got {self.end!r})")
        _positive("cruise speed", self.cruise_speed_mps)
        _positive("acceptance radius", self.acceptance_radius_m)
        if self.max_leg_m is not None:
            _positive("maximum leg", self.max_leg_m)
        if self.takeoff_alt_m is not None and not math.isfinite(self.takeoff_alt_m):
            raise InputError(f"take-off altitude {self.takeoff_alt_m!r} is not a finite number")


def _positive(what: str, value) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise InputError(f"{what} {value!r} must be a finite number > 0")


def check_path(path_enu, ground_m=None) -> np.ndarray:
    """(N, 4) rows east, north, up (above home), ground (above home; 0 when not given)."""
    p = np.asarray(path_enu, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise InputError(f"a path needs at least 2 points of (east, north, up) metres (got shape {p.shape})")
    if not np.isfinite(p).all():
        raise InputError("the path holds NaN or infinite coordinates")
    g = np.zeros(len(p)) if ground_m is None else np.asarray(ground_m, dtype=np.float64)
    if g.shape != (len(p),) or not np.isfinite(g).all():
        raise InputError(f"ground heights need one finite value per path point (got shape {g.shape})")
    return np.column_stack([p, g])


def profile(rows: np.ndarray, takeoff_alt_m: float | None, end: str):
    """Split a checked path into (take-off row, waypoint rows, landed).

    The take-off climbs straight up from the start to ``takeoff_alt_m`` (default: the z of the
    first vertex off the ground), so it covers the leading vertices above the start up to that
    height; the waypoints are the rest. ``landed``: the path ends on the ground and the ending is
    "land", so the final descent is the LAND itself and the on-ground goal is no waypoint.
    """
    agl = rows[:, 2] - rows[:, 3]
    if takeoff_alt_m is None:
        airborne = np.flatnonzero(agl > POSITION_TOL_M)
        if len(airborne) == 0:
            raise InputError("the path never leaves the ground: no take-off altitude (give one)")
        takeoff_alt_m = float(rows[airborne[0], 2])
    if takeoff_alt_m - rows[0, 3] <= POSITION_TOL_M:
        raise InputError(f"take-off altitude {takeoff_alt_m:g} m is not above the ground at the start "
                         f"({rows[0, 3]:g} m above home)")
    takeoff = np.array([rows[0, 0], rows[0, 1], takeoff_alt_m, rows[0, 3]])
    k = 0
    while k < len(rows) and (np.hypot(*(rows[k, :2] - rows[0, :2])) <= POSITION_TOL_M
                             and rows[k, 2] <= takeoff_alt_m + POSITION_TOL_M):
        k += 1
    waypoints = rows[k:]
    landed = end == "land" and agl[-1] <= POSITION_TOL_M and len(waypoints) > 0
    return takeoff, (waypoints[:-1] if landed else waypoints), landed


def _geometry(rows: np.ndarray, terrain: bool) -> np.ndarray:
    """Where the vehicle flies straight lines: (e, n, z), or (e, n, z - ground) in frame 10."""
    return np.column_stack([rows[:, :2], rows[:, 2] - rows[:, 3] if terrain else rows[:, 2]])


def drop_collinear(rows: np.ndarray, terrain: bool = False) -> np.ndarray:
    """Drop repeated points and interior vertices where the path goes on straight."""
    geo = _geometry(rows, terrain)
    keep = [0]
    for i in range(1, len(rows)):
        d1 = geo[i] - geo[keep[-1]]
        if np.linalg.norm(d1) <= 1e-9:
            continue
        if i == len(rows) - 1:
            keep.append(i)
            break
        d2 = geo[i + 1] - geo[i]
        if np.linalg.norm(d2) <= 1e-9:
            continue  # i + 1 repeats i: decide at i + 1
        if math.atan2(np.linalg.norm(np.cross(d1, d2)), float(d1 @ d2)) > COLLINEAR_RAD:
            keep.append(i)
    if keep[-1] != len(rows) - 1:  # the last point repeated the last kept one: keep the end
        keep[-1] = len(rows) - 1
    return rows[keep]


def leg_lengths_m(rows: np.ndarray, terrain: bool = False) -> np.ndarray:
    return np.linalg.norm(np.diff(_geometry(rows, terrain), axis=0), axis=1)


def leg_pieces(rows: np.ndarray, max_leg_m: float | None, terrain: bool = False) -> np.ndarray:
    """How many pieces ``split_legs`` cuts each leg into (1 where it is short enough)."""
    lengths = leg_lengths_m(rows, terrain)
    if max_leg_m is None:
        return np.ones(len(lengths), dtype=np.int64)
    return np.maximum(1, np.ceil(lengths / max_leg_m - 1e-9)).astype(np.int64)


def split_legs(rows: np.ndarray, max_leg_m: float | None, terrain: bool = False) -> np.ndarray:
    """Insert evenly spaced points so no leg is longer than ``max_leg_m`` (interpolating all columns)."""
    if max_leg_m is None or len(rows) < 2:
        return rows
    out = [rows[:1]]
    for i, n in enumerate(leg_pieces(rows, max_leg_m, terrain), start=1):
        t = np.arange(1, n + 1)[:, None] / n
        out.append(rows[i - 1] + t * (rows[i] - rows[i - 1]))
    return np.vstack(out)


# Items besides the waypoints: [ArduPilot home], TAKEOFF, DO_CHANGE_SPEED and the ending.
def _fixed_items(policy: MissionPolicy) -> int:
    return 3 + int(policy.firmware is Firmware.ARDUPILOT)


def _check_count(legs: np.ndarray, policy: MissionPolicy, terrain: bool) -> None:
    """MissionTooLongError before the split is made (a tiny ``max_leg_m`` would otherwise
    allocate the points first): MAVLink counts a mission's items in a uint16."""
    pieces = leg_pieces(legs, policy.max_leg_m, terrain)
    fixed = _fixed_items(policy)
    count = int(pieces.sum()) + fixed
    if count <= MAX_LIST_ITEMS:
        return
    message = (f"the mission would have {count} items, more than MAVLink can count (MISSION_COUNT is a uint16: "
               f"at most {MAX_LIST_ITEMS})")
    shortest_ok_m = None
    if policy.max_leg_m is not None:
        # ceil(L / m) <= L / m + 1 per leg, so this leg length always fits.
        room = MAX_LIST_ITEMS - fixed - len(pieces)
        if room > 0:
            shortest_ok_m = float(leg_lengths_m(legs, terrain).sum()) / room
        message += f": max_leg_m {policy.max_leg_m:g} m cuts the path into {int(pieces.sum())} legs"
    raise MissionTooLongError(message, count, max_leg_m=policy.max_leg_m, shortest_ok_max_leg_m=shortest_ok_m)


def build_mission(path_enu, home: Home, policy: MissionPolicy, ground_m=None) -> MissionPlan:
    """The mission for ``path_enu`` ((N, 3) ENU metres, z above home); ``ground_m``: ground
    height above home under each vertex (needed for frame "terrain", used for landing heights)."""
    terrain = policy.frame == "terrain"
    if terrain and ground_m is None:
        raise InputError("terrain-following altitudes need the ground height under every path point")
    rows = drop_collinear(check_path(path_enu, ground_m), terrain)
    takeoff, waypoints, _ = profile(rows, policy.takeoff_alt_m, policy.end)
    legs = np.vstack([takeoff, waypoints])
    _check_count(legs, policy, terrain)
    waypoints = split_legs(legs, policy.max_leg_m, terrain)[1:]
    goal = rows[-1]
    frame = FRAMES[policy.frame]
    ha = home.alt_amsl_m
    z_of = {"relative": lambda r: r[2], "amsl": lambda r: ha + r[2], "terrain": lambda r: r[2] - r[3]}[policy.frame]

    lat, lon, _ = LocalFrame(home).to_wgs84(np.vstack([takeoff, goal, waypoints])[:, :3])
    xy = [(deg_to_e7(a), deg_to_e7(b)) for a, b in zip(lat, lon)]
    nan = math.nan
    items: list[dict] = []
    if policy.firmware is Firmware.ARDUPILOT:
        items.append(dict(frame=Frame.GLOBAL, command=Cmd.NAV_WAYPOINT, x=deg_to_e7(home.lat_deg),
                          y=deg_to_e7(home.lon_deg), z=ha, current=1))
    items.append(dict(frame=frame, command=Cmd.NAV_TAKEOFF, param4=nan, x=xy[0][0], y=xy[0][1], z=z_of(takeoff)))
    items.append(dict(frame=Frame.MISSION, command=Cmd.DO_CHANGE_SPEED, param1=1.0,
                      param2=float(policy.cruise_speed_mps), param3=-1.0))
    for (x, y), r in zip(xy[2:], waypoints):
        items.append(dict(frame=frame, command=Cmd.NAV_WAYPOINT, param2=float(policy.acceptance_radius_m),
                          param4=nan, x=x, y=y, z=z_of(r)))
    gx, gy = xy[1]
    if policy.end == "land":
        ground_z = {"relative": goal[3], "amsl": ha + goal[3], "terrain": 0.0}[policy.frame]
        items.append(dict(frame=frame, command=Cmd.NAV_LAND, param4=nan, x=gx, y=gy, z=ground_z))
    elif policy.end == "rtl":
        items.append(dict(frame=Frame.MISSION, command=Cmd.NAV_RETURN_TO_LAUNCH))
    else:
        items.append(dict(frame=frame, command=Cmd.NAV_LOITER_UNLIM, x=gx, y=gy, z=z_of(goal)))
    # Item 0 is the current one (MAVSDK refuses an upload unless exactly one item is; QGC does so).
    items[0]["current"] = 1
    mission = tuple(MissionItem(seq=i, **{k: (float(v) if k == "z" else v) for k, v in d.items()})
                    for i, d in enumerate(items))
    # A quadrotor: QGC's hoverSpeed is the multicopter mission speed, so both are the cruise speed.
    return MissionPlan(firmware=policy.firmware, home=home, mission=mission,
                       cruise_speed_mps=float(policy.cruise_speed_mps),
                       hover_speed_mps=float(policy.cruise_speed_mps))
