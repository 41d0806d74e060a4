"""Geofence from the world and the GeoJSON export, checked back through the real geodesy."""

import json
from pathlib import Path

import numpy as np
import pytest

from uavpath_mission.geo.frames import LocalFrame
from uavpath_mission.mission.fence import fence_from_world, fence_items
from uavpath_mission.mission.geojson import dumps
from uavpath_mission.mission.items import Cmd, Firmware, MissionPlan, MissionType
from uavpath_mission.scenario.load import load_scenario
from uavpath_mission.world.obstacles import Box, Cylinder, Sphere

MISSIONS = sorted((Path(__file__).parents[2] / "missions").glob("*.toml"))


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.stem)
def test_fence_footprints_map_back_onto_the_world(path):
    sc = load_scenario(path)
    margin = sc.vehicle.safety_margin_m
    circles, polygons = fence_from_world(sc.world, sc.home, margin)
    frame = LocalFrame(sc.home)
    solids = [s for _, s in sc.world.solids()]
    round_ones = [s for s in solids if isinstance(s, (Sphere, Cylinder))]
    boxes = [s for s in solids if isinstance(s, Box)]
    assert len(circles) == len(round_ones) and len(polygons) == 1 + len(boxes)
    for c, s in zip(circles, round_ones):
        e, n, _ = frame.to_enu(c.lat_deg, c.lon_deg, sc.home.alt_amsl_m)[0]
        assert np.hypot(e - s.center[0], n - s.center[1]) < 1e-6
        assert c.radius_m == pytest.approx(s.radius_m + margin) and not c.inclusion
    inclusion = polygons[0]
    assert inclusion.inclusion and all(not p.inclusion for p in polygons[1:])
    back = frame.to_enu([v[0] for v in inclusion.vertices], [v[1] for v in inclusion.vertices], sc.home.alt_amsl_m)
    lo, hi = np.array(sc.world.bounds_lo[:2]), np.array(sc.world.bounds_hi[:2])
    np.testing.assert_allclose(back[:, :2], [[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]], atol=1e-6)
    items = fence_items(circles, polygons)
    assert [i.seq for i in items] == list(range(len(items)))
    assert all(i.mission_type == MissionType.FENCE and i.autocontinue == 0 for i in items)
    n_vertices = sum(len(p.vertices) for p in polygons)
    assert sum(i.command in (Cmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, Cmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
               for i in items) == n_vertices
    assert [i.param1 for i in items if i.command == Cmd.NAV_FENCE_CIRCLE_EXCLUSION] == [c.radius_m for c in circles]


def test_geojson_has_the_path_waypoints_and_circumscribed_footprints():
    sc = load_scenario(MISSIONS[0])
    circles, polygons = fence_from_world(sc.world, sc.home, sc.vehicle.safety_margin_m)
    path = np.array([sc.start, [10.0, 30.0, 10.0], sc.goal])
    plan = MissionPlan(Firmware.PX4, sc.home, (), fence_circles=circles, fence_polygons=polygons)
    doc = json.loads(dumps(plan, path, sc.name))
    assert doc["type"] == "FeatureCollection"
    line = doc["features"][0]
    assert line["geometry"]["type"] == "LineString" and len(line["geometry"]["coordinates"]) == 3
    frame = LocalFrame(sc.home)
    lon, lat, alt = np.array(line["geometry"]["coordinates"]).T
    np.testing.assert_allclose(frame.to_enu(lat, lon, alt), path, atol=1e-6)
    rings = [f for f in doc["features"] if f["properties"].get("radius_m")]
    assert len(rings) == len(circles)
    for f, c in zip(rings, circles):
        ring = np.array(f["geometry"]["coordinates"][0])
        assert (ring[0] == ring[-1]).all()
        pts = frame.to_enu(ring[:, 1], ring[:, 0], sc.home.alt_amsl_m)
        centre = frame.to_enu(c.lat_deg, c.lon_deg, sc.home.alt_amsl_m)[0]
        # Circumscribed: every edge stays outside the circle, so the zone covers it all.
        mids = 0.5 * (pts[1:] + pts[:-1])
        assert np.all(np.hypot(*(mids[:, :2] - centre[:2]).T) >= c.radius_m - 1e-6)
