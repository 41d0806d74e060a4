"""Scenario loading: shipped files, documented defaults, and one precise error per bad input.

Every error test asserts the one-line ``ScenarioError`` message ``FILE: KEY: problem (got VALUE)``
names the file, the dotted key path and (where there is one) the offending value.
"""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path

import pytest
import tomli_w

from uavpath_mission.errors import InputError, ScenarioError
from uavpath_mission.scenario.load import load_scenario, parse_scenario
from uavpath_mission.scenario.model import PlannerConfig, Scenario, Vehicle
from uavpath_mission.world.obstacles import Box, Circle, Cylinder, Rectangle, Sphere

REPO = Path(__file__).resolve().parents[2]
MISSIONS = sorted((REPO / "missions").glob("*.toml"))

NO_VALUE = object()  # the message carries no "(got ...)" part

HOME = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_amsl_m": 488.0}

BASE_2D = {
    "name": "base2d",
    "dimensions": 2,
    "altitude_m": 12.5,
    "start": [0.0, 0.0],
    "goal": [40.0, 40.0],
    "home": HOME,
    "bounds": {"min": [-2.0, -2.0], "max": [42.0, 42.0]},
    "obstacles": [
        {"type": "circle", "name": "tree", "center": [20.0, 20.0], "radius_m": 5.0},
        {"type": "rectangle", "name": "shed", "min": [5.0, 25.0], "max": [10.0, 30.0]},
    ],
    "vehicle": {"safety_margin_m": 0.5},
    "planner": {"population": 4, "iterations": 1},
}

BASE_3D = {
    "name": "base3d",
    "dimensions": 3,
    "start": [0.0, 0.0, 0.0],
    "goal": [20.0, 20.0, 20.0],
    "home": HOME,
    "bounds": {"min": [-2.0, -2.0, 0.0], "max": [22.0, 22.0, 24.0]},
    "obstacles": [
        {"type": "sphere", "center": [10.0, 10.0, 10.0], "radius_m": 3.0},
        {"type": "cylinder", "name": "mast", "center": [4.0, 16.0], "radius_m": 1.5,
         "z_min_m": 0.0, "z_max_m": 12.0},
        {"type": "box", "min": [14.0, 2.0, 2.0], "max": [18.0, 6.0, 8.0]},
    ],
    "terrain": {"peaks": [{"height_m": 5.0, "center": [16.0, 12.0]}]},
    "vehicle": {"safety_margin_m": 1.0, "max_agl_m": 40.0},
    "planner": {"population": 4, "iterations": 1},
}

BASES = {2: BASE_2D, 3: BASE_3D}


def write(tmp_path: Path, data: dict, name: str = "mission.toml") -> Path:
    path = tmp_path / name
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    return path


def mutated(dims: int, mutate) -> dict:
    data = copy.deepcopy(BASES[dims])
    mutate(data)
    return data


def setter(*path_and_value):
    """``setter("vehicle", "safety_margin_m", -1.0)``: a mutation that sets one nested value."""
    *path, value = path_and_value

    def mutate(data):
        node = data
        for part in path[:-1]:
            node = node.setdefault(part, {}) if isinstance(part, str) else node[part]
        node[path[-1]] = value

    return mutate


def deleter(*path):
    def mutate(data):
        node = data
        for part in path[:-1]:
            node = node[part]
        del node[path[-1]]

    return mutate


def expect_error(path: Path, key: str, value=NO_VALUE, *, problem: str | None = None) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    err = info.value
    msg = str(err)
    assert isinstance(err, InputError)
    assert "\n" not in msg and "\r" not in msg, msg
    assert msg.startswith(f"{path}: {key}: "), msg
    assert err.key == key and err.source == str(path)
    if value is NO_VALUE:
        assert "(got " not in msg, msg
    else:
        assert msg.endswith(f"(got {value!r})"), msg
    if problem is not None:
        assert problem in msg, msg
    return err


# --------------------------------------------------------------------------------------------
# Shipped scenarios
# --------------------------------------------------------------------------------------------


def test_the_shipped_missions_are_there():
    assert len(MISSIONS) >= 5, MISSIONS


@pytest.mark.parametrize("path", MISSIONS, ids=[p.stem for p in MISSIONS])
def test_every_shipped_mission_loads(path: Path):
    s = load_scenario(path)
    assert isinstance(s, Scenario)
    assert s.name == path.stem
    assert s.source == str(path)
    assert s.description
    w = s.world
    assert w.dimensions in (2, 3)
    assert w.dimensions == (2 if path.stem.endswith("_2d") else 3)
    assert len(w.obstacles) >= 1
    for point in (s.start, s.goal):
        assert len(point) == 3
        assert all(lo <= c <= hi for lo, c, hi in zip(w.bounds_lo, point, w.bounds_hi))
        assert not any(bool(solid.contains(point, s.vehicle.safety_margin_m)) for _, solid in w.solids())
    assert s.start != s.goal
    assert s.planner.algorithm == "boa"


def test_fig08_values_are_read_exactly():
    s = load_scenario(REPO / "missions" / "fig08_circles_2d.toml")
    assert s.world.dimensions == 2
    assert s.start == (0.0, 0.0, 10.0) and s.goal == (40.0, 40.0, 10.0)
    assert s.world.bounds_lo == (-2.0, -2.0, 10.0) and s.world.bounds_hi == (42.0, 42.0, 10.0)
    assert [type(o) for o in s.world.obstacles] == [Circle] * 7
    assert s.world.obstacles[1] == Circle((20.0, 20.0), 6.0, "")
    assert s.home.lat_deg == -35.363261 and s.home.alt_amsl_m == 584.0
    assert s.vehicle.op_range_m == 3500.0 and s.vehicle.safety_margin_m == 0.5
    assert s.vehicle.cruise_speed_mps == 8.0
    assert s.vehicle.max_agl_m == 120.0  # not in the file: default
    assert s.planner == PlannerConfig("boa", 50, 200, 5, 3.0, 2.0, 1)


def test_fig12_terrain_and_mixed_obstacles():
    s = load_scenario(REPO / "missions" / "fig12_terrain_3d.toml")
    w = s.world
    assert w.dimensions == 3 and w.has_ground
    assert [p.height_m for p in w.terrain.peaks] == [20.0, 26.0, 16.0, 18.0, 22.0]
    assert [p.spread_m2 for p in w.terrain.peaks] == [20.0, 30.0, 20.0, 25.0, 20.0]  # default 20
    assert [type(o) for o in w.obstacles] == [Sphere, Sphere, Cylinder, Box]
    assert w.obstacles[2] == Cylinder((20.0, 14.0), 1.5, 0.0, 32.0, "mast")
    assert w.obstacles[3].name == "tethered sign"
    assert s.start == (0.0, 0.0, 0.0) and s.goal == (40.0, 40.0, 30.0)
    assert s.vehicle.max_agl_m == 45.0


def test_fig09_rectangles_and_planner_defaults():
    s = load_scenario(REPO / "missions" / "fig09_apf_2d.toml")
    assert s.world.obstacles[2] == Rectangle((23.0, 24.0), (29.0, 30.0), "hangar")
    assert s.start == (2.0, 38.0, 15.0)
    # [planner] gives population/iterations/max_waypoints only: the rest are defaults
    assert s.planner == PlannerConfig(algorithm="boa", population=40, iterations=150, max_waypoints=4,
                                      w1=3.0, w2=2.0, seed=1)


# --------------------------------------------------------------------------------------------
# Defaults and 2-D lifting
# --------------------------------------------------------------------------------------------


def minimal(dims: int) -> dict:
    data = copy.deepcopy(BASES[dims])
    for key in ("vehicle", "planner", "name", "altitude_m", "terrain", "obstacles"):
        data.pop(key, None)
    return data


@pytest.mark.parametrize("dims", [2, 3])
def test_defaults_when_vehicle_and_planner_are_omitted(tmp_path, dims):
    s = load_scenario(write(tmp_path, minimal(dims), "no_tables.toml"))
    # The documented defaults of model.py, written out (not read back from the dataclasses).
    v = s.vehicle
    assert v.op_range_m == 5000.0
    assert v.max_leg_m is None
    assert v.cruise_speed_mps == 10.0
    assert v.climb_rate_mps == 3.0
    assert v.descent_rate_mps == 1.5
    assert v.safety_margin_m == 1.0
    assert v.min_agl_m == 0.0
    assert v.max_agl_m == 120.0
    assert v.rtl_alt_m is None  # the firmware's own default, chosen at export
    p = s.planner
    assert (p.algorithm, p.population, p.iterations, p.max_waypoints, p.w1, p.w2, p.seed) == (
        "boa", 50, 300, 5, 3.0, 2.0, 1)
    assert s.name == "no_tables"  # the file's stem
    assert s.description == ""
    assert s.world.obstacles == ()
    assert s.world.terrain.peaks == ()


def test_partial_vehicle_table_keeps_other_defaults(tmp_path):
    data = minimal(3)
    data["vehicle"] = {"cruise_speed_mps": 7.5, "max_leg_m": 12}
    data["planner"] = {"seed": 42}
    s = load_scenario(write(tmp_path, data))
    assert s.vehicle == Vehicle(cruise_speed_mps=7.5, max_leg_m=12.0)
    assert s.vehicle.safety_margin_m == 1.0 and s.vehicle.op_range_m == 5000.0
    assert s.planner == PlannerConfig(seed=42)
    assert s.planner.population == 50


@pytest.mark.parametrize("value", [0, 12, 42.5, 10000.0])
def test_the_vehicles_rtl_return_altitude_is_read_in_metres(tmp_path, value):
    data = minimal(3)
    data["vehicle"] = {"rtl_alt_m": value}
    s = load_scenario(write(tmp_path, data))
    assert s.vehicle == Vehicle(rtl_alt_m=float(value)) and isinstance(s.vehicle.rtl_alt_m, float)


def test_empty_vehicle_and_planner_tables_give_defaults(tmp_path):
    data = minimal(2)
    data["vehicle"] = {}
    data["planner"] = {}
    s = load_scenario(write(tmp_path, data))
    assert s.vehicle == Vehicle() and s.planner == PlannerConfig()


def test_2d_world_flies_at_altitude_m(tmp_path):
    s = load_scenario(write(tmp_path, BASE_2D))
    assert s.world.altitude_m == 12.5
    assert s.start == (0.0, 0.0, 12.5)
    assert s.goal == (40.0, 40.0, 12.5)
    assert s.world.bounds_lo == (-2.0, -2.0, 12.5)
    assert s.world.bounds_hi == (42.0, 42.0, 12.5)
    assert not s.world.has_ground
    assert s.world.obstacles == (Circle((20.0, 20.0), 5.0, "tree"), Rectangle((5.0, 25.0), (10.0, 30.0), "shed"))


def test_2d_world_default_altitude_is_10_m(tmp_path):
    data = copy.deepcopy(BASE_2D)
    del data["altitude_m"]
    s = load_scenario(write(tmp_path, data))
    assert s.world.altitude_m == 10.0
    assert s.start[2] == 10.0 and s.goal[2] == 10.0
    assert s.world.bounds_lo[2] == 10.0 == s.world.bounds_hi[2]


def test_2d_integer_altitude_and_coordinates(tmp_path):
    data = copy.deepcopy(BASE_2D)
    data["altitude_m"] = 3
    data["start"] = [0, 1]
    s = load_scenario(write(tmp_path, data))
    assert s.start == (0.0, 1.0, 3.0)
    assert all(isinstance(c, float) for c in s.start)


@pytest.mark.parametrize("altitude", [0, -3, -0.5])
def test_2d_altitude_on_or_under_the_ground_is_refused(tmp_path, altitude):
    data = copy.deepcopy(BASE_2D)
    data["altitude_m"] = altitude  # the 2-D ground is flat at home: the mission would fly in it
    path = write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: altitude_m: must be > 0 (got {float(altitude)!r})"


def test_3d_world_keeps_z(tmp_path):
    s = load_scenario(write(tmp_path, BASE_3D))
    assert s.start == (0.0, 0.0, 0.0) and s.goal == (20.0, 20.0, 20.0)
    assert s.world.has_ground and s.world.altitude_m == 0.0
    assert s.world.obstacles[1] == Cylinder((4.0, 16.0), 1.5, 0.0, 12.0, "mast")
    assert s.world.terrain.peaks[0].spread_m2 == 20.0


def test_parse_scenario_uses_the_given_source_and_default_name():
    s = parse_scenario(tomli_w.dumps(minimal(2)), source="inline.toml", default_name="inline")
    assert s.source == "inline.toml" and s.name == "inline"
    with pytest.raises(ScenarioError) as info:
        parse_scenario("dimensions = 5\n", source="inline.toml")
    assert str(info.value) == "inline.toml: dimensions: must be 2 or 3 (got 5)"


# --------------------------------------------------------------------------------------------
# Points that are fine (controls for the error cases below)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dims, mutate", [
    pytest.param(2, setter("start", [-2.0, -2.0]), id="start-on-bounds-corner"),
    pytest.param(2, setter("start", [20.0, 25.6]), id="2d-start-just-outside-margin"),
    pytest.param(2, lambda d: (d["vehicle"].update(safety_margin_m=0.0), d.update(start=[20.0, 25.3])),
                 id="2d-start-near-circle-without-margin"),
    pytest.param(3, setter("start", [4.0, 16.0, 13.5]), id="3d-start-above-cylinder-margin"),
    pytest.param(3, setter("start", [16.0, 12.0, 5.0]), id="3d-start-on-peak-top"),
    pytest.param(3, lambda d: d.pop("terrain"), id="3d-flat-ground"),
    pytest.param(3, setter("obstacles", []), id="no-obstacles"),
    pytest.param(3, setter("vehicle", "safety_margin_m", 0), id="zero-margin"),
])
def test_valid_variants_load(tmp_path, dims, mutate):
    assert isinstance(load_scenario(write(tmp_path, mutated(dims, mutate))), Scenario)


# --------------------------------------------------------------------------------------------
# Errors: each names file, key and value
# --------------------------------------------------------------------------------------------

E = pytest.param

ERROR_CASES = [
    # unknown keys
    E(2, setter("colour", "red"), "colour", NO_VALUE, "unknown key", id="unknown-top-level-key"),
    E(3, setter("obstacle", [1]), "obstacle", NO_VALUE, "unknown key", id="unknown-top-level-singular"),
    E(2, setter("vehicle", "safety_margin", 1.0), "vehicle.safety_margin", NO_VALUE, "unknown key",
      id="unknown-vehicle-key"),
    E(2, setter("planner", "populaton", 10), "planner.populaton", NO_VALUE, "unknown key", id="unknown-planner-key"),
    E(2, setter("home", "altitude", 10.0), "home.altitude", NO_VALUE, "unknown key", id="unknown-home-key"),
    E(2, setter("bounds", "mid", [0.0, 0.0]), "bounds.mid", NO_VALUE, "unknown key", id="unknown-bounds-key"),
    E(2, setter("obstacles", 1, "radius_m", 2.0), "obstacles[1].radius_m", NO_VALUE, "unknown key",
      id="radius-on-rectangle"),
    E(2, setter("obstacles", 0, "z_min_m", 0.0), "obstacles[0].z_min_m", NO_VALUE, "unknown key",
      id="z-range-on-circle"),
    E(3, setter("terrain", "peak", [1]), "terrain.peak", NO_VALUE, "unknown key", id="unknown-terrain-key"),
    E(3, setter("terrain", "peaks", 0, "sigma", 2.0), "terrain.peaks[0].sigma", NO_VALUE, "unknown key",
      id="unknown-peak-key"),
    # wrong types
    E(2, setter("vehicle", "safety_margin_m", "1.0"), "vehicle.safety_margin_m", "1.0", "must be a number",
      id="string-for-number"),
    E(3, setter("obstacles", 1, "radius_m", True), "obstacles[1].radius_m", True, "must be a number",
      id="bool-for-number"),
    E(2, setter("altitude_m", False), "altitude_m", False, "must be a number", id="bool-for-altitude"),
    E(2, setter("planner", "population", 50.0), "planner.population", 50.0, "must be an integer",
      id="float-for-integer"),
    E(3, setter("dimensions", 3.0), "dimensions", 3.0, "must be an integer", id="float-dimensions"),
    E(2, setter("planner", "seed", "1"), "planner.seed", "1", "must be an integer", id="string-for-integer"),
    E(2, setter("planner", "iterations", True), "planner.iterations", True, "must be an integer",
      id="bool-for-integer"),
    E(2, setter("start", [0.0, "0"]), "start[1]", "0", "must be a number", id="string-in-vector"),
    E(3, setter("goal", [20.0, True, 20.0]), "goal[1]", True, "must be a number", id="bool-in-vector"),
    E(2, setter("start", 5), "start", 5, "must be a list of 2 numbers", id="number-for-vector"),
    E(2, setter("goal", [40.0]), "goal", [40.0], "must be a list of 2 numbers", id="short-vector"),
    E(3, setter("obstacles", 0, "center", [1.0, 2.0]), "obstacles[0].center", [1.0, 2.0],
      "must be a list of 3 numbers", id="2-vector-sphere-center"),
    E(2, setter("start", [0.0, 0.0, 12.5]), "start", [0.0, 0.0, 12.5], "must be a list of 2 numbers",
      id="3-vector-in-2d"),
    E(3, setter("terrain", "peaks", 0, "center", [16.0]), "terrain.peaks[0].center", [16.0],
      "must be a list of 2 numbers", id="short-peak-center"),
    E(2, setter("vehicle", 5), "vehicle", 5, "must be a table", id="number-for-table"),
    E(2, setter("home", "here"), "home", "here", "must be a table", id="string-for-home"),
    E(2, setter("obstacles", {"type": "circle"}), "obstacles", {"type": "circle"}, "array of tables",
      id="table-for-obstacles"),
    E(2, setter("obstacles", [1, 2]), "obstacles", [1, 2], "array of tables", id="numbers-for-obstacles"),
    E(2, setter("name", 5), "name", 5, "must be a string", id="number-for-name"),
    E(2, setter("obstacles", 0, "type", 1), "obstacles[0].type", 1, "must be a string", id="number-for-type"),
    E(2, setter("obstacles", 0, "name", ["x"]), "obstacles[0].name", ["x"], "must be a string",
      id="list-for-obstacle-name"),
    # NaN and infinities (tomli_w writes the TOML literals nan / inf / -inf)
    E(2, setter("obstacles", 0, "radius_m", math.nan), "obstacles[0].radius_m", math.nan, "finite",
      id="nan-radius"),
    E(3, setter("vehicle", "safety_margin_m", math.inf), "vehicle.safety_margin_m", math.inf, "finite",
      id="inf-margin"),
    E(2, setter("start", [-math.inf, 0.0]), "start[0]", -math.inf, "finite", id="minus-inf-in-start"),
    E(2, setter("bounds", "max", [42.0, math.inf]), "bounds.max[1]", math.inf, "finite", id="inf-bound"),
    E(2, setter("altitude_m", math.nan), "altitude_m", math.nan, "finite", id="nan-altitude"),
    E(3, setter("terrain", "peaks", 0, "spread_m2", math.inf), "terrain.peaks[0].spread_m2", math.inf,
      "finite", id="inf-spread"),
    E(2, setter("planner", "population", math.nan), "planner.population", math.nan, "integer",
      id="nan-integer"),
    E(3, setter("obstacles", 1, "z_max_m", math.inf), "obstacles[1].z_max_m", math.inf, "finite",
      id="inf-cylinder-top"),
    # negative and zero sizes
    E(2, setter("obstacles", 0, "radius_m", -1.0), "obstacles[0].radius_m", -1.0, "must be > 0",
      id="negative-circle-radius"),
    E(3, setter("obstacles", 0, "radius_m", 0), "obstacles[0].radius_m", 0.0, "must be > 0", id="zero-sphere-radius"),
    E(3, setter("obstacles", 1, "radius_m", -0.5), "obstacles[1].radius_m", -0.5, "must be > 0",
      id="negative-cylinder-radius"),
    E(3, setter("terrain", "peaks", 0, "height_m", 0.0), "terrain.peaks[0].height_m", 0.0, "must be > 0",
      id="zero-peak-height"),
    E(3, setter("terrain", "peaks", 0, "height_m", -2.0), "terrain.peaks[0].height_m", -2.0, "must be > 0",
      id="negative-peak-height"),
    E(3, setter("terrain", "peaks", 0, "spread_m2", 0.0), "terrain.peaks[0].spread_m2", 0.0, "must be > 0",
      id="zero-spread"),
    E(2, setter("vehicle", "op_range_m", 0.0), "vehicle.op_range_m", 0.0, "must be > 0", id="zero-op-range"),
    E(2, setter("vehicle", "cruise_speed_mps", -1.0), "vehicle.cruise_speed_mps", -1.0, "must be > 0",
      id="negative-speed"),
    E(2, setter("vehicle", "climb_rate_mps", 0), "vehicle.climb_rate_mps", 0.0, "must be > 0", id="zero-climb"),
    E(2, setter("vehicle", "descent_rate_mps", -0.1), "vehicle.descent_rate_mps", -0.1, "must be > 0",
      id="negative-descent"),
    E(2, setter("vehicle", "max_leg_m", 0.0), "vehicle.max_leg_m", 0.0, "must be > 0", id="zero-max-leg"),
    E(2, setter("vehicle", "safety_margin_m", -0.1), "vehicle.safety_margin_m", -0.1, "must be >= 0",
      id="negative-margin"),
    E(3, setter("vehicle", "min_agl_m", -1.0), "vehicle.min_agl_m", -1.0, "must be >= 0", id="negative-min-agl"),
    E(3, setter("vehicle", "max_agl_m", 0.0), "vehicle.max_agl_m", 0.0, "must be > 0", id="zero-max-agl"),
    E(3, setter("vehicle", "rtl_alt_m", -5.0), "vehicle.rtl_alt_m", -5.0, "must be >= 0", id="negative-rtl-alt"),
    E(3, setter("vehicle", "rtl_alt_m", 10000.5), "vehicle.rtl_alt_m", 10000.5, "must be <= 10000",
      id="rtl-alt-too-high"),
    E(2, setter("vehicle", "rtl_alt_m", "15"), "vehicle.rtl_alt_m", "15", "must be a number", id="rtl-alt-string"),
    E(3, setter("vehicle", "rtl_alt_m", True), "vehicle.rtl_alt_m", True, "must be a number", id="rtl-alt-bool"),
    E(3, setter("vehicle", "max_agl_m", 0.5), "vehicle.max_agl_m", 0.5, "above min_agl_m and safety_margin_m",
      id="max-agl-below-margin"),
    E(3, lambda d: d["vehicle"].update(min_agl_m=50.0), "vehicle.max_agl_m", 40.0, "above min_agl_m",
      id="max-agl-below-min-agl"),
    E(2, setter("planner", "population", 3), "planner.population", 3, "must be >= 4", id="population-3"),
    E(2, setter("planner", "iterations", 0), "planner.iterations", 0, "must be >= 1", id="zero-iterations"),
    E(2, setter("planner", "max_waypoints", 0), "planner.max_waypoints", 0, "must be >= 1", id="zero-waypoints"),
    E(2, setter("planner", "max_waypoints", 201), "planner.max_waypoints", 201, "must be <= 200",
      id="too-many-waypoints"),
    E(2, setter("planner", "seed", -1), "planner.seed", -1, "must be >= 0", id="negative-seed"),
    E(2, setter("planner", "w1", -1.0), "planner.w1", -1.0, "must be >= 0", id="negative-w1"),
    E(2, setter("planner", "algorithm", "rrtstar"), "planner.algorithm", "rrtstar", "must be one of boa, pso, aco, apf",
      id="unknown-algorithm"),
    E(2, setter("home", "lat_deg", 91.0), "home.lat_deg", 91.0, "must be <= 90", id="latitude-91"),
    E(2, setter("home", "lon_deg", -180.5), "home.lon_deg", -180.5, "must be >= -180", id="longitude"),
    # min >= max
    E(3, setter("obstacles", 2, "max", [14.0, 6.0, 8.0]), "obstacles[2].max", [14.0, 6.0, 8.0], "on axis x",
      id="flat-box"),
    E(3, setter("obstacles", 2, "max", [18.0, 6.0, 1.0]), "obstacles[2].max", [18.0, 6.0, 1.0], "on axis z",
      id="inverted-box"),
    E(2, setter("obstacles", 1, "max", [10.0, 20.0]), "obstacles[1].max", [10.0, 20.0], "on axis y",
      id="inverted-rectangle"),
    E(2, setter("bounds", "max", [42.0, -2.0]), "bounds.max", [42.0, -2.0], "on axis y", id="flat-bounds"),
    E(3, setter("bounds", "max", [22.0, 22.0, -1.0]), "bounds.max", [22.0, 22.0, -1.0], "on axis z",
      id="inverted-bounds-z"),
    E(3, setter("obstacles", 1, "z_max_m", 0.0), "obstacles[1].z_max_m", 0.0, "greater than z_min_m",
      id="cylinder-zero-height"),
    E(3, setter("obstacles", 1, "z_max_m", -5.0), "obstacles[1].z_max_m", -5.0, "greater than z_min_m",
      id="cylinder-inverted"),
    # end points
    E(2, setter("start", [-3.0, 0.0]), "start", [-3.0, 0.0], "outside the bounds", id="2d-start-outside"),
    E(2, setter("goal", [40.0, 42.5]), "goal", [40.0, 42.5], "outside the bounds", id="2d-goal-outside"),
    E(3, setter("goal", [20.0, 20.0, 25.0]), "goal", [20.0, 20.0, 25.0], "outside the bounds",
      id="3d-goal-above-bounds"),
    E(3, setter("start", [0.0, 0.0, -1.0]), "start", [0.0, 0.0, -1.0], "outside the bounds",
      id="3d-start-below-bounds"),
    E(2, setter("start", [20.0, 20.0]), "start", [20.0, 20.0], "inside obstacles[0] (circle 'tree')",
      id="2d-start-in-circle"),
    E(2, setter("start", [20.0, 25.3]), "start", [20.0, 25.3], "inside obstacles[0] (circle 'tree') grown by the 0.5 m",
      id="2d-start-in-circle-margin"),
    E(2, setter("goal", [7.0, 27.0]), "goal", [7.0, 27.0], "inside obstacles[1] (rectangle 'shed')",
      id="2d-goal-in-rectangle"),
    E(2, setter("goal", [10.3, 27.0]), "goal", [10.3, 27.0], "inside obstacles[1] (rectangle 'shed') grown",
      id="2d-goal-in-rectangle-margin"),
    E(3, setter("goal", [10.0, 10.0, 10.0]), "goal", [10.0, 10.0, 10.0], "inside obstacles[0] (sphere)",
      id="3d-goal-in-sphere"),
    E(3, setter("goal", [10.0, 10.0, 13.5]), "goal", [10.0, 10.0, 13.5], "inside obstacles[0] (sphere) grown by the 1 m",
      id="3d-goal-in-sphere-margin"),
    E(3, setter("start", [4.0, 18.0, 5.0]), "start", [4.0, 18.0, 5.0], "inside obstacles[1] (cylinder 'mast')",
      id="3d-start-in-cylinder-margin"),
    E(3, setter("start", [4.0, 16.0, 12.5]), "start", [4.0, 16.0, 12.5], "inside obstacles[1] (cylinder 'mast')",
      id="3d-start-above-cylinder-within-margin"),
    E(3, setter("start", [13.5, 4.0, 5.0]), "start", [13.5, 4.0, 5.0], "inside obstacles[2] (box)",
      id="3d-start-in-box-margin"),
    E(3, setter("start", [16.0, 12.0, 2.0]), "start", [16.0, 12.0, 2.0], "3 m below the ground",
      id="3d-start-below-terrain"),
    E(3, setter("vehicle", "max_agl_m", 15.0), "goal", [20.0, 20.0, 20.0], "over vehicle.max_agl_m",
      id="3d-goal-above-max-agl"),
    E(2, setter("goal", [0.0, 0.0]), "goal", [0.0, 0.0], "must differ from start", id="goal-equals-start"),
    # dimension mismatches
    E(3, setter("obstacles", 0, "type", "circle"), "obstacles[0].type", "circle", "sphere, cylinder, box",
      id="circle-in-3d"),
    E(3, setter("obstacles", 2, "type", "rectangle"), "obstacles[2].type", "rectangle", "must be one of",
      id="rectangle-in-3d"),
    E(2, setter("obstacles", 0, "type", "sphere"), "obstacles[0].type", "sphere", "circle, rectangle",
      id="sphere-in-2d"),
    E(2, setter("obstacles", 1, "type", "box"), "obstacles[1].type", "box", "must be one of", id="box-in-2d"),
    E(2, setter("obstacles", 0, "type", "Circle"), "obstacles[0].type", "Circle", "must be one of",
      id="type-is-case-sensitive"),
    E(2, setter("terrain", {"peaks": [{"height_m": 5.0, "center": [1.0, 1.0]}]}), "terrain", NO_VALUE,
      "3-D", id="terrain-in-2d"),
    E(3, setter("altitude_m", 10.0), "altitude_m", 10.0, "2-D", id="altitude-in-3d"),
    E(2, setter("dimensions", 4), "dimensions", 4, "must be 2 or 3", id="dimensions-4"),
    E(2, setter("dimensions", 1), "dimensions", 1, "must be 2 or 3", id="dimensions-1"),
    E(2, setter("dimensions", 0), "dimensions", 0, "must be 2 or 3", id="dimensions-0"),
    E(2, setter("dimensions", "2"), "dimensions", "2", "must be an integer", id="dimensions-string"),
    # missing required keys
    E(2, deleter("dimensions"), "dimensions", NO_VALUE, "required key is missing", id="missing-dimensions"),
    E(3, deleter("home"), "home", NO_VALUE, "required key is missing", id="missing-home"),
    E(2, deleter("bounds"), "bounds", NO_VALUE, "required key is missing", id="missing-bounds"),
    E(3, deleter("start"), "start", NO_VALUE, "required key is missing", id="missing-start"),
    E(2, deleter("goal"), "goal", NO_VALUE, "required key is missing", id="missing-goal"),
    E(2, deleter("home", "lon_deg"), "home.lon_deg", NO_VALUE, "required key is missing", id="missing-lon"),
    E(3, deleter("bounds", "min"), "bounds.min", NO_VALUE, "required key is missing", id="missing-bounds-min"),
    E(3, deleter("obstacles", 0, "radius_m"), "obstacles[0].radius_m", NO_VALUE, "required key is missing",
      id="missing-radius"),
    E(2, deleter("obstacles", 1, "type"), "obstacles[1].type", NO_VALUE, "required key is missing",
      id="missing-type"),
    E(3, deleter("obstacles", 1, "z_max_m"), "obstacles[1].z_max_m", NO_VALUE, "required key is missing",
      id="missing-z-max"),
    E(3, deleter("terrain", "peaks", 0, "height_m"), "terrain.peaks[0].height_m", NO_VALUE,
      "required key is missing", id="missing-peak-height"),
]


@pytest.mark.parametrize("dims, mutate, key, value, problem", ERROR_CASES)
def test_bad_scenario_is_one_precise_error(tmp_path, dims, mutate, key, value, problem):
    path = write(tmp_path, mutated(dims, mutate), "bad mission.toml")
    expect_error(path, key, value, problem=problem)


def test_every_base_scenario_is_valid(tmp_path):
    # Controls: without the mutation both bases load, so each error above is the mutation's.
    for dims, data in BASES.items():
        s = load_scenario(write(tmp_path, data, f"base{dims}.toml"))
        assert s.world.dimensions == dims


# -- raw TOML text: the literals themselves --------------------------------------------------

RAW_2D = """\
dimensions = 2
start = [0.0, 0.0]
goal = [10.0, 10.0]

[home]
lat_deg = 0.0
lon_deg = 0.0
alt_amsl_m = 0.0

[bounds]
min = [-1.0, -1.0]
max = [11.0, 11.0]

[[obstacles]]
type = "circle"
center = [5.0, 5.0]
radius_m = RADIUS
"""


@pytest.mark.parametrize("literal, value", [("nan", math.nan), ("+nan", math.nan), ("-nan", math.nan),
                                            ("inf", math.inf), ("+inf", math.inf), ("-inf", -math.inf)])
def test_nan_and_inf_literals(tmp_path, literal, value):
    path = tmp_path / "raw.toml"
    path.write_text(RAW_2D.replace("RADIUS", literal), encoding="utf-8")
    expect_error(path, "obstacles[0].radius_m", value, problem="must be a finite number")


def test_raw_text_control_is_valid(tmp_path):
    path = tmp_path / "raw.toml"
    path.write_text(RAW_2D.replace("RADIUS", "2.0"), encoding="utf-8")
    assert load_scenario(path).world.obstacles[0].radius_m == 2.0


@pytest.mark.parametrize("text, line", [
    ('dimensions = 2\nstart = [0.0 0.0]\n', 2),
    ('dimensions = \n', 1),
    ('dimensions = 2\ndimensions = 3\n', 2),
    ('[home]\nlat_deg = 1.0\n[home]\n', 3),
    ('name = "unterminated\n', 1),
])
def test_invalid_toml_syntax(tmp_path, text, line):
    path = tmp_path / "syntax.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: not valid TOML: "), msg
    assert f"line {line}" in msg, msg
    assert "\n" not in msg


# -- files that cannot be read ---------------------------------------------------------------


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere" / "missing.toml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: cannot read the file"), msg
    assert "No such file or directory" in msg


def test_directory_instead_of_file(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path)
    msg = str(info.value)
    assert msg.startswith(f"{tmp_path}: cannot read the file"), msg
    assert "directory" in msg.lower()


def test_a_fifo_or_a_device_is_refused_without_reading_it(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)  # opening it would block until a writer came: the test would hang
    for path in (fifo, Path("/dev/zero")):
        with pytest.raises(ScenarioError) as info:
            load_scenario(path)
        assert str(info.value) == f"{path}: cannot read the file: not a regular file"


def test_a_file_over_the_size_limit_is_refused(tmp_path, monkeypatch):
    import uavpath_mission.scenario.load as load

    path = tmp_path / "big.toml"
    text = tomli_w.dumps(BASE_2D)
    path.write_text(text)
    monkeypatch.setattr(load, "MAX_SCENARIO_BYTES", len(text.encode()))
    assert load_scenario(path).name == "base2d"  # exactly at the limit: read
    monkeypatch.setattr(load, "MAX_SCENARIO_BYTES", len(text.encode()) - 1)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: cannot read the file: larger than")


def test_non_utf8_bytes(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(tomli_w.dumps(BASE_2D).replace('"base2d"', '"caf\u00e9"').encode("latin-1"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: cannot read the file"), msg
    assert "utf-8" in msg and "0xe9" in msg, msg
    assert "\n" not in msg


def test_utf8_name_is_fine(tmp_path):
    data = copy.deepcopy(BASE_2D)
    data["name"] = "caf\u00e9"
    assert load_scenario(write(tmp_path, data)).name == "caf\u00e9"


# --------------------------------------------------------------------------------------------
# Bugs found while writing these tests (failing until src is fixed; see the report)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", ["bad\nkey", "bad\rkey", "esc\x1b[2Jape"])
def test_unknown_key_with_control_characters_is_one_line(tmp_path, key):
    # TOML quoted keys may hold any character; the message must stay one printable line.
    data = copy.deepcopy(BASE_2D)
    data["vehicle"][key] = 1.0
    path = write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: vehicle."), msg
    assert "unknown key" in msg
    assert msg.isprintable(), repr(msg)


@pytest.mark.parametrize("opener, closer", [("[", "]"), ("{a = ", "}")])
def test_deeply_nested_toml_is_a_scenario_error(tmp_path, opener, closer):
    # tomllib recurses per nesting level: a small file raises RecursionError, not ScenarioError.
    path = tmp_path / "deep.toml"
    path.write_text(f"x = {opener * 3000}1{closer * 3000}\n", encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: ")


@pytest.mark.parametrize("name", ["../escaped", "sub/dir", "/abs", "nul\x00byte", "two\nlines"])
def test_name_must_be_a_plain_file_name(tmp_path, name):
    # ``plan --out DIR`` writes DIR/NAME.path.json: a name with a separator writes outside DIR
    # (an absolute one anywhere), a NUL byte crashes the write with a traceback, a newline makes
    # a two-line file name. The loader accepts all of them today.
    data = copy.deepcopy(BASE_2D)
    data["name"] = name
    expect_error(write(tmp_path, data), "name", name)


def test_bounds_whose_extent_overflows_are_rejected(tmp_path):
    # Each bound is finite, but max - min overflows to inf: the planner then works on NaN.
    data = copy.deepcopy(BASE_2D)
    data["bounds"] = {"min": [-1e308, -1e308], "max": [1e308, 1e308]}
    path = write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: bounds."), str(info.value)


@pytest.mark.parametrize("peak", [
    pytest.param({"height_m": 5.0, "center": [16.0, 12.0], "spread_m2": 1e-12}, id="needle-peak"),
    pytest.param({"height_m": 1e9, "center": [5000.0, 5000.0]}, id="giant-peak-far-outside-bounds"),
])
def test_terrain_too_steep_to_sample_is_rejected(tmp_path, peak):
    # The cost kernel samples terrain every 0.2 / sqrt(1 + G^2) m, G the summed slope bound of
    # all peaks (wherever they stand). These peaks load, and then `plan` with population 4 and
    # 1 iteration does not finish in minutes (spread 1e-8 already takes 8 s).
    data = copy.deepcopy(BASE_3D)
    data["terrain"] = {"peaks": [peak]}
    path = write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: terrain.peaks[0]."), str(info.value)
