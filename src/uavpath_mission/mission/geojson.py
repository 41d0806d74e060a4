"""GeoJSON (RFC 7946) of a mission: the planned path, the waypoints and the obstacle footprints.

Positions are ``[lon, lat, alt_amsl]`` in WGS84, as RFC 7946 requires. GeoJSON has no circles,
so a circular footprint is a 64-gon *circumscribing* the circle (it covers the whole circle, as
an exclusion zone should). Any map viewer (geojson.io, QGIS, kepler.gl) shows the result.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..geo.frames import Home, LocalFrame
from .items import Frame, MissionPlan

CIRCLE_SIDES = 64


def to_geojson(plan: MissionPlan, path_enu: np.ndarray, name: str) -> dict:
    frame = LocalFrame(plan.home)
    lat, lon, alt = frame.to_wgs84(path_enu)
    features = [_feature({"type": "LineString", "coordinates": _coords(lat, lon, alt)},
                         {"name": name, "kind": "path", "length_m": float(np.sum(np.linalg.norm(np.diff(path_enu, axis=0), axis=1)))})]
    for item in plan.mission:
        if not item.has_position:
            continue
        z = item.z
        amsl = z if item.frame in (Frame.GLOBAL, Frame.GLOBAL_INT) else plan.home.alt_amsl_m + z
        props = {"kind": "waypoint", "seq": item.seq, "command": int(item.command), "frame": int(item.frame),
                 "altitude_m": z}
        if item.frame in (Frame.GLOBAL_TERRAIN_ALT, Frame.GLOBAL_TERRAIN_ALT_INT):
            amsl = None  # above the terrain: no single AMSL value without a terrain model
        coords = [item.lon_deg, item.lat_deg] + ([amsl] if amsl is not None else [])
        features.append(_feature({"type": "Point", "coordinates": coords}, props))
    for poly in plan.fence_polygons:
        ring = [[lon_, lat_] for lat_, lon_ in poly.vertices]
        features.append(_feature({"type": "Polygon", "coordinates": [ring + ring[:1]]},
                                 {"kind": "inclusion" if poly.inclusion else "exclusion"}))
    for c in plan.fence_circles:
        features.append(_feature({"type": "Polygon", "coordinates": [_circle_ring(plan.home, c.lat_deg, c.lon_deg, c.radius_m)]},
                                 {"kind": "inclusion" if c.inclusion else "exclusion", "radius_m": c.radius_m}))
    return {"type": "FeatureCollection", "features": features}


def dumps(plan: MissionPlan, path_enu: np.ndarray, name: str) -> str:
    return json.dumps(to_geojson(plan, path_enu, name), indent=1, allow_nan=False) + "\n"


def _feature(geometry: dict, properties: dict) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _coords(lat, lon, alt) -> list[list[float]]:
    return [[float(a), float(b), float(c)] for a, b, c in zip(lon, lat, alt)]


def _circle_ring(home: Home, lat_deg: float, lon_deg: float, radius_m: float) -> list[list[float]]:
    centre = LocalFrame(home).to_enu(lat_deg, lon_deg, home.alt_amsl_m)[0]
    outer = radius_m / math.cos(math.pi / CIRCLE_SIDES)  # the polygon's edges touch the circle
    t = np.linspace(0.0, 2.0 * math.pi, CIRCLE_SIDES + 1)
    ring = np.column_stack([centre[0] + outer * np.cos(t), centre[1] + outer * np.sin(t), np.zeros_like(t)])
    lat, lon, _ = LocalFrame(home).to_wgs84(ring)
    pts = [[float(a), float(b)] for a, b in zip(lon, lat)]
    pts[-1] = pts[0]  # closed exactly
    return pts
