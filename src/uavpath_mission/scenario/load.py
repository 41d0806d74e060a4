"""Read and check a scenario file. ``parse_scenario`` takes text; ``load_scenario`` a path."""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path

import numpy as np

from ..errors import ScenarioError
from ..planning.registry import PLANNERS
from ..world.obstacles import Box, Circle, Cylinder, Rectangle, Sphere, describe
from ..world.terrain import DEFAULT_SPREAD_M2, MAX_SLOPE, Peak, Terrain
from ..world.world import World
from .fields import Fields
from .model import Home, PlannerConfig, Scenario, Vehicle

TOP_KEYS = ("name", "description", "dimensions", "altitude_m", "start", "goal", "home", "bounds",
            "obstacles", "terrain", "vehicle", "planner")
OBSTACLE_KEYS = {
    "sphere": ("type", "name", "center", "radius_m"),
    "cylinder": ("type", "name", "center", "radius_m", "z_min_m", "z_max_m"),
    "box": ("type", "name", "min", "max"),
    "circle": ("type", "name", "center", "radius_m"),
    "rectangle": ("type", "name", "min", "max"),
}
KINDS_BY_DIMENSIONS = {3: ("sphere", "cylinder", "box"), 2: ("circle", "rectangle")}
DEFAULT_ALTITUDE_2D_M = 10.0
MAX_PEAK_HEIGHT_M = 20_000.0
MAX_SCENARIO_BYTES = 16 * 2**20
MAX_POPULATION = 100_000
MAX_ITERATIONS = 1_000_000
MAX_WAYPOINTS = 200
MAX_SEED = 2**63 - 1
MAX_RTL_ALT_M = 10_000.0  # the same cap as --takeoff-alt
# A start or goal this close below the ground counts as standing on it: Gaussian peaks never
# fall exactly to zero, so a pad at z = 0 sits a few nanometres "under" a distant peak's tail.
ON_GROUND_TOLERANCE_M = 1e-3


def load_scenario(path: str | Path) -> Scenario:
    source = str(path)
    try:
        # A FIFO would block (even opening it) and a device might never end: only a regular
        # file is read, and only so much of it (10 000 obstacles take about 1 MB).
        mode = os.stat(path).st_mode
        if not stat.S_ISREG(mode):
            what = "a directory" if stat.S_ISDIR(mode) else "not a regular file"
            raise ScenarioError(source, "", f"cannot read the file: {what}", has_value=False)
        with open(path, "rb") as f:
            data = f.read(MAX_SCENARIO_BYTES + 1)
        if len(data) > MAX_SCENARIO_BYTES:
            raise ScenarioError(source, "", f"cannot read the file: larger than {MAX_SCENARIO_BYTES // 2**20} MiB",
                                has_value=False)
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ScenarioError(source, "", f"cannot read the file: {reason}", has_value=False) from None
    return parse_scenario(text, source, default_name=Path(path).stem)


def parse_scenario(text: str, source: str = "<scenario>", default_name: str = "scenario") -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "", f"not valid TOML: {exc}", has_value=False) from None
    except RecursionError:
        raise ScenarioError(source, "", "not valid TOML: nested too deeply", has_value=False) from None
    top = Fields(source, data)
    top.only(TOP_KEYS)
    dims = top.integer("dimensions")
    if dims not in (2, 3):
        raise top.fail("dimensions", "must be 2 or 3", dims)

    home_f = top.sub("home")
    home_f.only(("lat_deg", "lon_deg", "alt_amsl_m"))
    home = Home(
        lat_deg=home_f.number("lat_deg", min=-90.0, max=90.0),
        lon_deg=home_f.number("lon_deg", min=-180.0, max=180.0),
        alt_amsl_m=home_f.number("alt_amsl_m", min=-500.0, max=9000.0),
    )
    vehicle = _vehicle(top.sub("vehicle", {}))
    planner = _planner(top.sub("planner", {}))

    if dims == 2:
        # Above home: on or under the ground (the 2-D ground is flat at home) nothing can fly.
        altitude = top.number("altitude_m", DEFAULT_ALTITUDE_2D_M, min=0.0, min_open=True)
    elif top.has("altitude_m"):
        raise top.fail("altitude_m", "only 2-D worlds fly at a fixed altitude", top.table["altitude_m"])
    else:
        altitude = 0.0
    lift = (lambda v: (*v, altitude)) if dims == 2 else (lambda v: v)

    bounds_f = top.sub("bounds")
    bounds_f.only(("min", "max"))
    lo = lift(bounds_f.vector("min", dims))
    hi = lift(bounds_f.vector("max", dims))
    for axis in range(dims):
        if not lo[axis] < hi[axis]:
            raise bounds_f.fail("max", f"must be greater than bounds.min on axis {'xyz'[axis]}", list(hi[:dims]))

    obstacles = tuple(_obstacle(f, dims) for f in top.tables("obstacles"))
    terrain = _terrain(top, dims, lo, hi)
    world = World(dims, lo, hi, obstacles, terrain, altitude)

    start = lift(top.vector("start", dims))
    goal = lift(top.vector("goal", dims))
    for key, point in (("start", start), ("goal", goal)):
        _check_endpoint(top, key, point, world, vehicle)
    if np.allclose(start, goal, rtol=0.0, atol=1e-9):
        raise top.fail("goal", "must differ from start", list(goal[:dims]))

    return Scenario(
        name=_name(top, default_name),
        description=top.string("description", ""),
        source=source,
        world=world,
        start=start,
        goal=goal,
        home=home,
        vehicle=vehicle,
        planner=planner,
    )


def _name(top: Fields, default: str) -> str:
    """The scenario's name becomes output file names: one plain path component."""
    name = top.string("name", default)
    plain = 0 < len(name) <= 100 and name.isprintable() and not set(name) & set("/\\") and name not in (".", "..")
    if not plain:
        raise top.fail("name", "must be a plain file name: printable, without / or \\, at most 100 characters", name)
    return name


def _vehicle(f: Fields) -> Vehicle:
    f.only(Vehicle.__dataclass_fields__)
    d = Vehicle()
    v = Vehicle(
        op_range_m=f.number("op_range_m", d.op_range_m, min=0.0, min_open=True),
        max_leg_m=f.optional_number("max_leg_m", min=0.0, min_open=True),
        cruise_speed_mps=f.number("cruise_speed_mps", d.cruise_speed_mps, min=0.0, min_open=True),
        climb_rate_mps=f.number("climb_rate_mps", d.climb_rate_mps, min=0.0, min_open=True),
        descent_rate_mps=f.number("descent_rate_mps", d.descent_rate_mps, min=0.0, min_open=True),
        safety_margin_m=f.number("safety_margin_m", d.safety_margin_m, min=0.0),
        min_agl_m=f.number("min_agl_m", d.min_agl_m, min=0.0),
        max_agl_m=f.number("max_agl_m", d.max_agl_m, min=0.0, min_open=True),
        rtl_alt_m=f.optional_number("rtl_alt_m", min=0.0, max=MAX_RTL_ALT_M),
    )
    if v.max_agl_m <= max(v.min_agl_m, v.safety_margin_m):
        raise f.fail("max_agl_m", "must be above min_agl_m and safety_margin_m", v.max_agl_m)
    return v


def _planner(f: Fields) -> PlannerConfig:
    f.only(PlannerConfig.__dataclass_fields__)
    d = PlannerConfig()
    return PlannerConfig(
        algorithm=f.string("algorithm", d.algorithm, choices=PLANNERS),
        population=f.integer("population", d.population, min=4, max=MAX_POPULATION),
        iterations=f.integer("iterations", d.iterations, min=1, max=MAX_ITERATIONS),
        max_waypoints=f.integer("max_waypoints", d.max_waypoints, min=1, max=MAX_WAYPOINTS),
        w1=f.number("w1", d.w1, min=0.0),
        w2=f.number("w2", d.w2, min=0.0),
        seed=f.integer("seed", d.seed, min=0, max=MAX_SEED),
    )


def _obstacle(f: Fields, dims: int):
    allowed = KINDS_BY_DIMENSIONS[dims]
    kind = f.string("type", choices=allowed)
    f.only(OBSTACLE_KEYS[kind])
    name = f.string("name", "")
    if not name.isprintable() or len(name) > 100:
        raise f.fail("name", "must be printable text of at most 100 characters", name)
    if kind == "sphere":
        return Sphere(f.vector("center", 3), f.number("radius_m", min=0.0, min_open=True), name)
    if kind == "circle":
        return Circle(f.vector("center", 2), f.number("radius_m", min=0.0, min_open=True), name)
    if kind == "cylinder":
        z_min = f.number("z_min_m")
        z_max = f.number("z_max_m")
        if not z_min < z_max:
            raise f.fail("z_max_m", "must be greater than z_min_m", z_max)
        return Cylinder(f.vector("center", 2), f.number("radius_m", min=0.0, min_open=True), z_min, z_max, name)
    n = 3 if kind == "box" else 2
    lo = f.vector("min", n)
    hi = f.vector("max", n)
    for axis in range(n):
        if not lo[axis] < hi[axis]:
            raise f.fail("max", f"must be greater than min on axis {'xyz'[axis]}", list(hi))
    return Box(lo, hi, name) if kind == "box" else Rectangle(lo, hi, name)


def _terrain(top: Fields, dims: int, lo, hi) -> Terrain:
    if not top.has("terrain"):
        return Terrain()
    if dims != 3:
        raise top.fail("terrain", "terrain needs a 3-D world", has_value=False)
    f = top.sub("terrain")
    f.only(("peaks",))
    peaks = []
    for p in f.tables("peaks"):
        p.only(("height_m", "center", "spread_m2"))
        peaks.append(Peak(p.number("height_m", min=0.0, min_open=True, max=MAX_PEAK_HEIGHT_M),
                          p.vector("center", 2),
                          p.number("spread_m2", DEFAULT_SPREAD_M2, min=0.0, min_open=True)))
    terrain = Terrain(tuple(peaks))
    if terrain.peaks:
        slopes = terrain.peak_slopes(lo[:2], hi[:2])
        if not slopes.sum() <= MAX_SLOPE:  # NaN fails too
            i = int(np.argmax(slopes))
            raise ScenarioError(
                top.source, f"terrain.peaks[{i}].spread_m2",
                f"makes the ground too steep to check (slope up to {slopes.sum():.3g}, at most {MAX_SLOPE:g}); "
                f"widen the peak or lower it", terrain.peaks[i].spread_m2)
    return terrain


def _check_endpoint(top: Fields, key: str, point, world: World, vehicle: Vehicle) -> None:
    shown = list(point[: world.dimensions])
    p = np.asarray(point)
    if np.any(p < np.asarray(world.bounds_lo)) or np.any(p > np.asarray(world.bounds_hi)):
        raise top.fail(key, "lies outside the bounds", shown)
    margin = vehicle.safety_margin_m
    for i, solid in world.solids():
        if solid.contains(p, margin):
            what = describe(world.obstacles[i], i)
            raise top.fail(key, f"lies inside {what} grown by the {margin:g} m safety margin", shown)
    if world.has_ground:
        agl = float(p[2] - world.terrain.height_at(p[0], p[1]))
        if agl < -ON_GROUND_TOLERANCE_M:
            raise top.fail(key, f"lies {-agl:.3g} m below the ground", shown)
        if agl > vehicle.max_agl_m:
            raise top.fail(key, f"is {agl:.3g} m above ground, over vehicle.max_agl_m", shown)
