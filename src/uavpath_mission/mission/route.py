"""Where a multicopter flying a mission goes: the legs of each NAV item, and the flown track's gaps.

One rule set for two users: the mock vehicle flies these legs (``sim.vehicle``), and the flown-track
check fills the gaps between telemetry samples with them (``fill_gaps``). The rules, in the ENU
metres of ``LocalFrame(home)`` (z above home): TAKEOFF climbs vertically where the vehicle is;
WAYPOINT and LOITER_UNLIM fly straight to the item (lat/lon 0/0, or no position: here); LAND flies
over its point at the current altitude, then descends to the item's altitude (no position: to the
ground under the vehicle); RETURN_TO_LAUNCH climbs to the return altitude, flies home at it and
descends (``rtl_legs``); DO and unknown commands, and ArduPilot's home (seq 0), fly nothing. Frames 0/5 are AMSL, 3/6
above home; 10/11 are above the terrain, which only the vehicle knows (``altitude_known``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import InputError
from ..geo.frames import LocalFrame
from .items import Cmd, Firmware, MissionItem

AMSL_FRAMES = frozenset({0, 5})
TERRAIN_FRAMES = frozenset({10, 11})
Point = tuple[float, float, float]
Terrain = Callable[[float, float], float]  # (east, north) -> the ground's height above home
SAME_M = 1e-6  # a corner this close to a sample is that sample
TIE_M = 0.05  # legs this much farther from a sample than the nearest still count as its leg

# The return altitude a multicopter climbs to in RTL when no one says otherwise: the firmware's
# default of its parameter. ArduPilot Copter: RTL_ALT, 1500 cm ("The default value for RTL_ALT is
# 15m", https://ardupilot.org/copter/docs/rtl-mode.html; "The minimum alt above home the vehicle
# will climb to before returning. If the vehicle is flying higher than this value it will return
# at its current altitude", ArduCopter/Parameters.cpp). PX4: RTL_RETURN_ALT, 60 m ("Minimum RTL
# return altitude in meters (default: 60m). The vehicle will ascend to this altitude before
# returning. If already above this value the vehicle will return at its current altitude",
# https://docs.px4.io/v1.9.0/en/flight_modes/return.html; main's multicopter page: "Flies via a
# direct constant-altitude path").
DEFAULT_RTL_ALT_M = {Firmware.ARDUPILOT: 15.0, Firmware.PX4: 60.0}
RTL_PARAMETER = {Firmware.ARDUPILOT: "RTL_ALT", Firmware.PX4: "RTL_RETURN_ALT"}


def rtl_legs(pos: Point, launch: Point, rtl_alt_m: float) -> list[Point]:
    """The points a multicopter's RETURN_TO_LAUNCH visits from ``pos``: straight up to the return
    altitude (``rtl_alt_m`` above ``launch``, where it armed: the autopilots' home) unless it is
    already higher (then it stays at its altitude: RTL never descends first), straight over
    ``launch`` at that altitude, and down to it. Both firmwares document this (see
    ``DEFAULT_RTL_ALT_M``). Not modelled: a climb limited near home (ArduPilot's RTL_CONE_SLOPE,
    PX4's return cone), ArduPilot's RTL_CLIMB_MIN (default 0) and rally points."""
    e, n, z = pos
    up = max(z, launch[2] + rtl_alt_m)
    return [(e, n, up), (launch[0], launch[1], up), launch]


def return_alt_m(firmware: Firmware, rtl_alt_m: float | None = None) -> float:
    """``rtl_alt_m`` when given, else ``firmware``'s default return altitude (above home)."""
    return DEFAULT_RTL_ALT_M[firmware] if rtl_alt_m is None else check_rtl_alt(rtl_alt_m)


def check_rtl_alt(rtl_alt_m: float) -> float:
    """A return altitude in metres above home: finite and >= 0 (0: return at the current altitude)."""
    if isinstance(rtl_alt_m, bool) or not (isinstance(rtl_alt_m, (int, float)) and math.isfinite(rtl_alt_m)
                                           and rtl_alt_m >= 0):
        raise InputError(f"RTL return altitude {rtl_alt_m!r} m must be a finite number >= 0")
    return float(rtl_alt_m)


def item_legs(item: MissionItem, seq: int, firmware: Firmware, pos: Point, frame: LocalFrame,
              ground_z: float = 0.0, launch: Point = (0.0, 0.0, 0.0), rtl_alt_m: float | None = None,
              terrain: Terrain | None = None) -> list[Point]:
    """The points flying ``item`` visits from ``pos``, in order (empty: nothing to fly); ``launch``
    is where the vehicle armed, its home to return to, ``rtl_alt_m`` its return altitude above
    ``launch`` (None: ``firmware``'s default). ``terrain(e, n)``, the ground above home, turns
    altitudes above terrain into altitudes above home at the point they are reached (without it
    they are read as above home)."""
    e, n, z = pos
    c = item.command
    if firmware is Firmware.ARDUPILOT and seq == 0:
        return []  # home

    def alt(at_e: float, at_n: float) -> float:
        lift = terrain(at_e, at_n) if terrain is not None and not altitude_known(item) else 0.0
        return item_alt(item, frame) + lift

    if c == Cmd.NAV_TAKEOFF:
        return [(e, n, alt(e, n))]
    if c in (Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_UNLIM):
        we, wn = item_en(item, pos, frame)
        return [(we, wn, alt(we, wn))]
    if c == Cmd.NAV_LAND:
        we, wn = item_en(item, pos, frame)
        return [(we, wn, z), (we, wn, alt(we, wn) if item.has_position else ground_z)]
    if c == Cmd.NAV_RETURN_TO_LAUNCH:
        return rtl_legs(pos, launch, return_alt_m(firmware, rtl_alt_m))
    return []


def item_en(item: MissionItem, pos: Point, frame: LocalFrame) -> tuple[float, float]:
    """East/north of ``item`` (lat/lon 0/0, or no position: ``pos``)."""
    if not item.has_position or (item.x == 0 and item.y == 0):
        return pos[0], pos[1]
    p = frame.to_enu(item.lat_deg, item.lon_deg, frame.home.alt_amsl_m)[0]
    return float(p[0]), float(p[1])


def item_alt(item: MissionItem, frame: LocalFrame) -> float:
    """Altitude above home (above-terrain frames read as above home: see ``altitude_known``)."""
    return float(item.z) - frame.home.alt_amsl_m if item.frame in AMSL_FRAMES else float(item.z)


def altitude_known(item: MissionItem) -> bool:
    return item.frame not in TERRAIN_FRAMES


def mission_route(items: Sequence[MissionItem], firmware: Firmware, frame: LocalFrame, start: Point,
                  rtl_alt_m: float | None = None, terrain: Terrain | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The vertices a vehicle armed at ``start`` visits flying ``items``: ((N, 3), known (N,));
    ``rtl_alt_m``: its RTL return altitude (None: ``firmware``'s default).

    ``known[i]`` is False where the vertex's altitude is above terrain and no ``terrain`` says
    where the ground is, and for every vertex after such one (they start from it).
    """
    pts, known, pos, ok = [start], [True], start, True
    for seq, item in enumerate(items):
        legs = item_legs(item, seq, firmware, pos, frame, ground_z=start[2], launch=start, rtl_alt_m=rtl_alt_m,
                         terrain=terrain)
        ok = ok and (not legs or altitude_known(item) or terrain is not None)
        for p in legs:
            pts.append(p)
            known.append(ok)
            pos = p
        if item.command in (Cmd.NAV_LAND, Cmd.NAV_RETURN_TO_LAUNCH, Cmd.NAV_LOITER_UNLIM) and legs:
            break  # the flight ends there
    return np.asarray(pts, dtype=float), np.asarray(known, dtype=bool)


def fill_gaps(samples: np.ndarray, route: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The track with the route's corners put in between samples on different legs; and each
    sample's distance from the route.

    Telemetry arrives at a few hertz and may be lost: the chord between two samples either side
    of a corner cuts it, and near an obstacle that chord can fail a check the flight passed. Each
    sample is matched to the first leg, at or after the previous sample's (and not back along it),
    within ``TIE_M`` of the nearest such leg; between a sample on leg a and the next on leg b > a go the route's
    vertices a+1..b (those whose altitude is known), and before a first sample on leg b the
    vertices 0..b. The distances say how far the vehicle
    strayed from its mission, which is what bounds the error of filling the gaps so.
    """
    if len(samples) == 0 or len(route) < 2:
        return samples, np.zeros(len(samples))
    a, b = route[:-1], route[1:]
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    out, offsets, cur, t_cur = [], np.empty(len(samples)), 0, 0.0
    for i, p in enumerate(samples):
        t = np.clip(np.einsum("ij,ij->i", p - a[cur:], d[cur:]) / np.where(dd[cur:] > 0, dd[cur:], 1.0), 0.0, 1.0)
        dist = np.linalg.norm(a[cur:] + t[:, None] * d[cur:] - p, axis=1)
        if (t[0] - t_cur) * math.sqrt(dd[cur]) < -TIE_M:
            dist[0] = math.inf  # back along the leg it was on: it is on a later leg flying back
        offsets[i] = float(dist.min())
        j = int(np.flatnonzero(dist <= offsets[i] + TIE_M)[0])
        # before the first sample too: telemetry that began in the air starts with the route's start
        out.extend(route[k] for k in range(cur + (i > 0), cur + j + 1)
                   if known[k] and (not out or np.linalg.norm(route[k] - out[-1]) > SAME_M)
                   and np.linalg.norm(route[k] - p) > SAME_M)
        out.append(p)
        cur, t_cur = cur + j, float(t[j])
    return np.asarray(out), offsets



def launch_point(items: Sequence[MissionItem], frame: LocalFrame) -> Point:
    """Where a vehicle flying ``items`` stands before take-off, when no sample says: under the
    TAKEOFF item when it has a position (PX4 reads it; ArduPilot climbs where it stands, which
    the builder puts at the same place), else home; on the ground at home's altitude."""
    for item in items:
        if item.command == Cmd.NAV_TAKEOFF:
            if item.has_position and not (item.x == 0 and item.y == 0):
                return (*item_en(item, (0.0, 0.0, 0.0), frame), 0.0)
            break
    return (0.0, 0.0, 0.0)
