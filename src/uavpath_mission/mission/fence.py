"""Geofence from the world: obstacle footprints as exclusion zones, the bounds as the inclusion.

A MAVLink fence is **2-D**: a circle or polygon excludes (or includes) a column from the ground
to the sky, with no altitude band. So an aerial obstacle (a sphere, a box or cylinder that
starts above the ground) becomes a no-fly column over its whole footprint, and a path that
passes *over* or *under* it, legal for the planner and the validator, breaches the fence.
``--fence`` is therefore off by default and the CLI says so when it is on; it suits worlds
whose obstacles stand on the ground (buildings, masts). The footprints are grown by the safety
margin, like the solids the planner avoids.
"""

from __future__ import annotations

import numpy as np

from ..geo.frames import Home, LocalFrame
from ..world.obstacles import Box, Cylinder, Sphere, describe
from ..world.world import World
from .items import Cmd, FenceCircle, FencePolygon, Frame, MissionItem, MissionType, deg_to_e7


def fence_from_world(world: World, home: Home, margin_m: float) -> tuple[tuple[FenceCircle, ...], tuple[FencePolygon, ...]]:
    """(exclusion circles, polygons): spheres and cylinders as circles, boxes as rectangles,
    and the bounds' rectangle as the one inclusion polygon (first)."""
    frame = LocalFrame(home)
    lo, hi = world.bounds_lo, world.bounds_hi
    polygons = [_polygon(frame, lo[0], lo[1], hi[0], hi[1], inclusion=True)]
    circles = []
    for _, solid in world.solids():
        if isinstance(solid, (Sphere, Cylinder)):
            (x, y), r = solid.center[:2], solid.radius_m + margin_m
            lat, lon, _ = frame.to_wgs84([[x, y, 0.0]])
            circles.append(FenceCircle(float(lat[0]), float(lon[0]), float(r), inclusion=False))
        elif isinstance(solid, Box):
            polygons.append(_polygon(frame, solid.min[0] - margin_m, solid.min[1] - margin_m,
                                     solid.max[0] + margin_m, solid.max[1] + margin_m, inclusion=False))
    return tuple(circles), tuple(polygons)


def fence_conflicts(path_enu: np.ndarray, world: World, margin_m: float) -> list[str]:
    """Obstacles whose fence footprint the path's ground track enters (it flies over or under
    them, which the 3-D plan allows and a 2-D fence forbids); ``describe`` names, in file order."""
    path = np.asarray(path_enu, dtype=float)[:, :2]
    a, b = path[:-1], path[1:]
    hits = []
    for index, solid in world.solids():
        if isinstance(solid, (Sphere, Cylinder)):
            c = np.asarray(solid.center[:2], dtype=float)
            d = b - a
            dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
            t = np.clip(np.einsum("ij,ij->i", c - a, d) / dd, 0.0, 1.0)
            inside = np.linalg.norm(a + t[:, None] * d - c, axis=1) < solid.radius_m + margin_m
        else:
            lo = np.asarray(solid.min[:2], dtype=float) - margin_m
            hi = np.asarray(solid.max[:2], dtype=float) + margin_m
            inside = np.array([_segment_meets_rect(p, q, lo, hi) for p, q in zip(a, b)])
        if inside.any():
            hits.append(describe(world.obstacles[index], index))
    return hits


def _segment_meets_rect(p: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Liang-Barsky: does the segment p-q enter the open rectangle (lo, hi)?"""
    t0, t1 = 0.0, 1.0
    for axis in range(2):
        d = q[axis] - p[axis]
        if d == 0.0:
            if not lo[axis] < p[axis] < hi[axis]:
                return False
            continue
        u, v = sorted(((lo[axis] - p[axis]) / d, (hi[axis] - p[axis]) / d))
        t0, t1 = max(t0, u), min(t1, v)
    return t0 < t1


def _polygon(frame: LocalFrame, x0: float, y0: float, x1: float, y1: float, *, inclusion: bool) -> FencePolygon:
    corners = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])  # CCW
    lat, lon, _ = frame.to_wgs84(corners)
    return FencePolygon(tuple(zip(lat.tolist(), lon.tolist())), inclusion=inclusion)


def fence_items(circles: tuple[FenceCircle, ...], polygons: tuple[FencePolygon, ...]) -> tuple[MissionItem, ...]:
    """The fence as MAVLink items (mission_type 1), as QGC uploads it: polygons vertex by vertex
    (param1 = vertex count), then circles (param1 = radius), all in frame GLOBAL."""
    items: list[MissionItem] = []
    for poly in polygons:
        cmd = Cmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION if poly.inclusion else Cmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        for lat, lon in poly.vertices:
            items.append(MissionItem(len(items), Frame.GLOBAL, cmd, param1=float(len(poly.vertices)),
                                     x=deg_to_e7(lat), y=deg_to_e7(lon), autocontinue=0,
                                     mission_type=MissionType.FENCE))
    for c in circles:
        cmd = Cmd.NAV_FENCE_CIRCLE_INCLUSION if c.inclusion else Cmd.NAV_FENCE_CIRCLE_EXCLUSION
        items.append(MissionItem(len(items), Frame.GLOBAL, cmd, param1=float(c.radius_m),
                                 x=deg_to_e7(c.lat_deg), y=deg_to_e7(c.lon_deg), autocontinue=0,
                                 mission_type=MissionType.FENCE))
    return tuple(items)
