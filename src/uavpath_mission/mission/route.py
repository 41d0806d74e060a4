"""Where a multicopter flying a mission goes: the legs of each NAV item, and the flown track's gaps.

One rule set for two users: the mock vehicle flies these legs (``sim.vehicle``), and the flown-track
check fills the gaps between telemetry samples with them (``fill_gaps``). The rules, in the ENU
metres of ``LocalFrame(home)`` (z above home): TAKEOFF climbs vertically where the vehicle is;
WAYPOINT and LOITER_UNLIM fly straight to the item (lat/lon 0/0, or no position: here); LAND flies
over its point at the current altitude, then descends to the item's altitude (no position: to the
ground under the vehicle); RETURN_TO_LAUNCH flies over where the vehicle armed (the autopilots' home)
at the current altitude and descends to it; DO and unknown commands, and ArduPilot's home (seq 0), fly nothing. Frames 0/5 are AMSL, 3/6
above home; 10/11 are above the terrain, which only the vehicle knows (``altitude_known``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..geo.frames import LocalFrame
from .items import Cmd, Firmware, MissionItem

AMSL_FRAMES = frozenset({0, 5})
TERRAIN_FRAMES = frozenset({10, 11})
Point = tuple[float, float, float]
SAME_M = 1e-6  # a corner this close to a sample is that sample
TIE_M = 0.05  # legs this much farther from a sample than the nearest still count as its leg


def item_legs(item: MissionItem, seq: int, firmware: Firmware, pos: Point, frame: LocalFrame,
              ground_z: float = 0.0, launch: Point = (0.0, 0.0, 0.0)) -> list[Point]:
    """The points flying ``item`` visits from ``pos``, in order (empty: nothing to fly); ``launch``
    is where the vehicle armed, its home to return to."""
    e, n, z = pos
    c = item.command
    if firmware is Firmware.ARDUPILOT and seq == 0:
        return []  # home
    if c == Cmd.NAV_TAKEOFF:
        return [(e, n, item_alt(item, frame))]
    if c in (Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_UNLIM):
        return [(*item_en(item, pos, frame), item_alt(item, frame))]
    if c == Cmd.NAV_LAND:
        we, wn = item_en(item, pos, frame)
        return [(we, wn, z), (we, wn, item_alt(item, frame) if item.has_position else ground_z)]
    if c == Cmd.NAV_RETURN_TO_LAUNCH:
        return [(launch[0], launch[1], z), launch]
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


def mission_route(items: Sequence[MissionItem], firmware: Firmware, frame: LocalFrame,
                  start: Point) -> tuple[np.ndarray, np.ndarray]:
    """The vertices a vehicle armed at ``start`` visits flying ``items``: ((N, 3), known (N,)).

    ``known[i]`` is False where the vertex's altitude is above terrain (not known here), and
    for every vertex after such one (they start from it).
    """
    pts, known, pos, ok = [start], [True], start, True
    for seq, item in enumerate(items):
        legs = item_legs(item, seq, firmware, pos, frame, ground_z=start[2], launch=start)
        ok = ok and (not legs or altitude_known(item))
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
