"""Hypothesis-generated broken scenario files, run through the real ``plan`` command.

A strategy builds a valid scenario (2-D or 3-D, with obstacles, terrain, optional tables), one
mutation breaks exactly one thing and names the key it broke, and the CLI must answer with exit
code 2 and exactly one stderr line naming the file and that key: no traceback, nothing on
stdout, no output directory.
"""

from __future__ import annotations

import copy
import io
import math
import tempfile
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from uavpath_mission.cli.main import main
from uavpath_mission.scenario.load import parse_scenario

SETTINGS = settings(max_examples=100, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

# The schema as documented (written out here, not imported from the loader).
TOP_KEYS = {"name", "description", "dimensions", "altitude_m", "start", "goal", "home", "bounds",
            "obstacles", "terrain", "vehicle", "planner"}
HOME_KEYS = {"lat_deg", "lon_deg", "alt_amsl_m"}
BOUNDS_KEYS = {"min", "max"}
VEHICLE_KEYS = {"op_range_m", "max_leg_m", "cruise_speed_mps", "climb_rate_mps", "descent_rate_mps",
                "safety_margin_m", "min_agl_m", "max_agl_m", "rtl_alt_m"}
PLANNER_KEYS = {"algorithm", "population", "iterations", "max_waypoints", "w1", "w2", "seed"}
OBSTACLE_KEYS = {
    "sphere": {"type", "name", "center", "radius_m"},
    "cylinder": {"type", "name", "center", "radius_m", "z_min_m", "z_max_m"},
    "box": {"type", "name", "min", "max"},
    "circle": {"type", "name", "center", "radius_m"},
    "rectangle": {"type", "name", "min", "max"},
}
OBSTACLE_REQUIRED = {k: v - {"name"} for k, v in OBSTACLE_KEYS.items()}
TERRAIN_KEYS = {"peaks"}
PEAK_KEYS = {"height_m", "center", "spread_m2"}
KINDS = {2: ("circle", "rectangle"), 3: ("sphere", "cylinder", "box")}
INT_KEYS = {"dimensions", "population", "iterations", "max_waypoints", "seed"}
STR_KEYS = {"name", "description", "algorithm", "type"}
VEC_KEYS = {"start", "goal", "min", "max", "center"}
DEFAULT_MARGIN_M = 1.0
DEFAULT_SPREAD_M2 = 20.0


# --------------------------------------------------------------------------------------------
# Paths into the scenario dict: ("obstacles", 1, "radius_m") <-> "obstacles[1].radius_m"
# --------------------------------------------------------------------------------------------


def key_of(path: tuple) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def get(data, path: tuple):
    for part in path:
        data = data[part]
    return data


def put(data, path: tuple, value) -> None:
    for part in path[:-1]:
        data = data.setdefault(part, {}) if isinstance(part, str) else data[part]
    data[path[-1]] = value


def delete(data, path: tuple) -> None:
    del get(data, path[:-1])[path[-1]]


def leaves(node, path: tuple = ()):
    """(path, kind) for every value in the scenario: kind is float, int, str or vec."""
    for name, value in node.items():
        p = path + (name,)
        if isinstance(value, dict):
            yield from leaves(value, p)
        elif name in ("obstacles", "peaks"):
            for i, item in enumerate(value):
                yield from leaves(item, p + (i,))
        elif name in VEC_KEYS:
            yield p, "vec"
            for i in range(len(value)):
                yield p + (i,), "float"
        elif name in INT_KEYS:
            yield p, "int"
        elif name in STR_KEYS:
            yield p, "str"
        else:
            yield p, "float"


def ground(data, x: float, y: float) -> float:
    peaks = data.get("terrain", {}).get("peaks", [])
    return sum(p["height_m"] * math.exp(-((x - p["center"][0]) ** 2 + (y - p["center"][1]) ** 2)
                                        / p.get("spread_m2", DEFAULT_SPREAD_M2)) for p in peaks)


def margin_of(data) -> float:
    return data.get("vehicle", {}).get("safety_margin_m", DEFAULT_MARGIN_M)


# --------------------------------------------------------------------------------------------
# Valid scenarios
# --------------------------------------------------------------------------------------------


def num(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False).map(lambda v: round(v, 3))


@st.composite
def valid_scenarios(draw, dims: int | None = None, min_obstacles: int = 0, min_peaks: int = 0) -> dict:
    """A valid scenario, valid by construction.

    Obstacles and peaks stand in the middle 30-70 % of the xy bounds and are at most 5 % of the
    smaller side across; start and goal sit 1 m in from opposite corners, so they clear every
    obstacle and its margin (<= 2 m) and stand on (or a little above) nearly flat ground.
    """
    dims = draw(st.sampled_from((2, 3))) if dims is None else dims
    lo = [draw(num(-100.0, 20.0)) for _ in range(2)]
    size = [draw(num(30.0, 150.0)) for _ in range(2)]
    hi = [lo[a] + size[a] for a in range(2)]
    r_max = 0.05 * min(size)

    def mid(axis):
        return num(lo[axis] + 0.3 * size[axis], lo[axis] + 0.7 * size[axis])

    data: dict = {}
    if draw(st.booleans()):
        data["name"] = draw(st.from_regex(r"[a-z][a-z0-9_-]{0,12}", fullmatch=True))
    if draw(st.booleans()):
        data["description"] = draw(st.text(max_size=30))
    data["dimensions"] = dims
    data["home"] = {"lat_deg": draw(num(-90.0, 90.0)), "lon_deg": draw(num(-180.0, 180.0)),
                    "alt_amsl_m": draw(num(-500.0, 9000.0))}

    if draw(st.booleans()):
        v = {}
        for key, strategy in (("safety_margin_m", num(0.0, 2.0)), ("min_agl_m", num(0.0, 2.0)),
                              ("max_agl_m", num(30.0, 300.0)), ("op_range_m", num(100.0, 1e5)),
                              ("max_leg_m", num(1.0, 200.0)), ("cruise_speed_mps", num(0.5, 40.0)),
                              ("climb_rate_mps", num(0.5, 10.0)), ("descent_rate_mps", num(0.5, 10.0)),
                              ("rtl_alt_m", num(0.0, 200.0))):
            if draw(st.booleans()):
                v[key] = draw(strategy)
        data["vehicle"] = v
    planner = {"population": 4, "iterations": 1}
    if draw(st.booleans()):
        planner["algorithm"] = "boa"
    if draw(st.booleans()):
        planner["max_waypoints"] = draw(st.integers(1, 3))
    if draw(st.booleans()):
        planner["seed"] = draw(st.integers(0, 2**63 - 1))
    if draw(st.booleans()):
        planner["w1"] = draw(num(0.0, 10.0))
        planner["w2"] = draw(num(0.0, 10.0))
    data["planner"] = planner

    obstacles = []
    if dims == 3:
        lo_z = draw(num(-5.0, 0.0))
        hi_z = lo_z + draw(num(30.0, 100.0))
        for _ in range(draw(st.integers(min_obstacles, 4))):
            kind = draw(st.sampled_from(KINDS[3]))
            if kind == "sphere":
                r = draw(num(0.5, r_max))
                o = {"type": kind, "center": [draw(mid(0)), draw(mid(1)), draw(num(lo_z + r + 0.5, hi_z - r - 0.5))],
                     "radius_m": r}
            elif kind == "cylinder":
                z_min = draw(num(lo_z, hi_z - 2.0))
                o = {"type": kind, "center": [draw(mid(0)), draw(mid(1))], "radius_m": draw(num(0.5, r_max)),
                     "z_min_m": z_min, "z_max_m": draw(num(z_min + 1.0, hi_z))}
            else:
                bmin = [draw(mid(0)), draw(mid(1)), draw(num(lo_z, hi_z - 2.0))]
                bmax = [bmin[0] + draw(num(0.5, r_max)), bmin[1] + draw(num(0.5, r_max)),
                        bmin[2] + draw(num(1.0, hi_z - bmin[2]))]
                o = {"type": kind, "min": bmin, "max": [min(bmax[2], hi_z) if i == 2 else bmax[i] for i in range(3)]}
            obstacles.append(o)
        peaks = []
        for _ in range(draw(st.integers(min_peaks, 3))):
            p = {"height_m": draw(num(1.0, 8.0)), "center": [draw(mid(0)), draw(mid(1))]}
            if draw(st.booleans()):
                p["spread_m2"] = draw(num(5.0, 30.0))
            peaks.append(p)
        if peaks or draw(st.booleans()):
            data["terrain"] = {"peaks": peaks}
        data["bounds"] = {"min": [lo[0], lo[1], lo_z], "max": [hi[0], hi[1], hi_z]}
        sx, sy = lo[0] + 1.0, lo[1] + 1.0
        gx, gy = hi[0] - 1.0, hi[1] - 1.0
        data["start"] = [sx, sy, round(ground(data, sx, sy) + draw(num(0.0, 5.0)), 3) + 0.001]
        data["goal"] = [gx, gy, round(ground(data, gx, gy) + draw(num(0.0, 5.0)), 3) + 0.001]
    else:
        for _ in range(draw(st.integers(min_obstacles, 4))):
            if draw(st.booleans()):
                o = {"type": "circle", "center": [draw(mid(0)), draw(mid(1))], "radius_m": draw(num(0.5, r_max))}
            else:
                rmin = [draw(mid(0)), draw(mid(1))]
                o = {"type": "rectangle", "min": rmin,
                     "max": [rmin[0] + draw(num(0.5, r_max)), rmin[1] + draw(num(0.5, r_max))]}
            obstacles.append(o)
        if draw(st.booleans()):
            data["altitude_m"] = draw(num(0.5, 500.0))  # above home: on or under the ground is an error
        data["bounds"] = {"min": lo, "max": hi}
        data["start"] = [lo[0] + 1.0, lo[1] + 1.0]
        data["goal"] = [hi[0] - 1.0, hi[1] - 1.0]
    for o in obstacles:
        if draw(st.booleans()):
            o["name"] = draw(st.from_regex(r"[A-Za-z][A-Za-z0-9 ]{0,10}", fullmatch=True))
    if obstacles or draw(st.booleans()):
        data["obstacles"] = obstacles
    return data


# --------------------------------------------------------------------------------------------
# Mutations: each breaks one thing and returns the key path the message must name
# --------------------------------------------------------------------------------------------

ANY_SCALAR = st.one_of(st.integers(-10**6, 10**6), num(-1e6, 1e6), st.booleans(), st.text(max_size=8))
NOT_A_NUMBER = st.one_of(st.text(max_size=8), st.booleans(), st.lists(num(-10, 10), max_size=2),
                         st.dates(), st.fixed_dictionaries({"x": st.integers(0, 9)}))
NOT_AN_INT = st.one_of(num(-1e6, 1e6), st.text(max_size=8), st.booleans(), st.dates())
NOT_A_STR = st.one_of(st.integers(-10**6, 10**6), num(-1e6, 1e6), st.booleans(), st.lists(st.text(max_size=3), max_size=2))
NOT_A_VEC = st.one_of(st.integers(-10**6, 10**6), num(-1e6, 1e6), st.booleans(), st.text(max_size=8), st.dates())
NOT_A_TABLE = st.one_of(st.integers(-10**6, 10**6), num(-1e6, 1e6), st.booleans(), st.text(max_size=8),
                        st.lists(st.integers(0, 9), max_size=2))
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


def pick(draw, options):
    """One of ``options``, spread evenly (a bare sampled_from over a list whose length changes
    from example to example leans heavily towards its first entries)."""
    options = list(options)
    return draw(st.permutations(options))[0] if len(options) > 1 else options[0]


def obstacle_indices(data, kinds=None) -> list[int]:
    return [i for i, o in enumerate(data.get("obstacles", [])) if kinds is None or o["type"] in kinds]


def m_unknown_key(draw, data, dims):
    tables = [(), ("home",), ("bounds",), ("vehicle",), ("planner",)]
    allowed = {(): TOP_KEYS, ("home",): HOME_KEYS, ("bounds",): BOUNDS_KEYS, ("vehicle",): VEHICLE_KEYS,
               ("planner",): PLANNER_KEYS}
    for i in obstacle_indices(data):
        tables.append(("obstacles", i))
        allowed[("obstacles", i)] = OBSTACLE_KEYS[data["obstacles"][i]["type"]]
    if dims == 3:
        tables.append(("terrain",))
        allowed[("terrain",)] = TERRAIN_KEYS
        for i in range(len(data.get("terrain", {}).get("peaks", []))):
            tables.append(("terrain", "peaks", i))
            allowed[("terrain", "peaks", i)] = PEAK_KEYS
    table = pick(draw, tables)
    # Another table's key is unknown here too (radius_m on a box, z_min_m on a sphere ...).
    known_elsewhere = sorted(set().union(*OBSTACLE_KEYS.values(), VEHICLE_KEYS, PLANNER_KEYS, TOP_KEYS))
    name = draw(st.one_of(st.sampled_from(known_elsewhere),
                          st.from_regex(r"[A-Za-z_][A-Za-z0-9_-]{0,15}", fullmatch=True))
                .filter(lambda k: k not in allowed[table]))
    put(data, table + (name,), draw(ANY_SCALAR))
    return table + (name,)


def m_wrong_type(draw, data, dims):
    path, kind = pick(draw, leaves(data))
    value = draw({"float": NOT_A_NUMBER, "int": NOT_AN_INT, "str": NOT_A_STR, "vec": NOT_A_VEC}[kind])
    put(data, path, value)
    return path


def m_non_finite(draw, data, dims):
    path, _ = pick(draw, [(p, k) for p, k in leaves(data) if k in ("float", "int")])
    put(data, path, draw(NON_FINITE))
    return path


OPEN_ZERO = st.one_of(st.just(0.0), st.just(-0.0), st.just(0), num(-1e6, -1e-3), st.integers(-10**6, -1))  # for > 0
CLOSED_ZERO = st.one_of(num(-1e6, -1e-3), st.integers(-10**6, -1))  # for >= 0


def _set_one(draw, data, choices):
    path, strategy = pick(draw, choices)
    put(data, path, draw(strategy))
    return path


def m_vehicle_size(draw, data, dims):
    choices = [(("vehicle", k), OPEN_ZERO) for k in ("op_range_m", "max_leg_m", "cruise_speed_mps", "climb_rate_mps",
                                                     "descent_rate_mps", "max_agl_m")]
    choices += [(("vehicle", k), CLOSED_ZERO) for k in ("safety_margin_m", "min_agl_m")]
    choices.append((("vehicle", "rtl_alt_m"), st.one_of(CLOSED_ZERO, num(10_000.001, 1e6))))  # [0, 10000] m
    return _set_one(draw, data, choices)


def m_planner_range(draw, data, dims):
    return _set_one(draw, data, [
        (("planner", "population"), st.one_of(st.integers(-100, 3), st.integers(100_001, 2**62))),
        (("planner", "iterations"), st.one_of(st.integers(-100, 0), st.integers(1_000_001, 2**62))),
        (("planner", "max_waypoints"), st.one_of(st.integers(-100, 0), st.integers(201, 2**62))),
        (("planner", "seed"), st.integers(-2**63, -1)),
        (("planner", "w1"), CLOSED_ZERO), (("planner", "w2"), CLOSED_ZERO),
        (("planner", "algorithm"), st.text(max_size=8).filter(lambda s: s != "boa")),
    ])


def m_home_range(draw, data, dims):
    return _set_one(draw, data, [
        (("home", "lat_deg"), st.one_of(num(90.001, 1e6), num(-1e6, -90.001))),
        (("home", "lon_deg"), st.one_of(num(180.001, 1e6), num(-1e6, -180.001))),
        (("home", "alt_amsl_m"), st.one_of(num(9000.001, 1e6), num(-1e6, -500.001))),
    ])


def m_obstacle_size(draw, data, dims):
    assume(obstacle_indices(data, ("sphere", "cylinder", "circle")))
    return _set_one(draw, data, [(("obstacles", i, "radius_m"), OPEN_ZERO)
                                 for i in obstacle_indices(data, ("sphere", "cylinder", "circle"))])


def m_peak_size(draw, data, dims):
    return _set_one(draw, data, [(("terrain", "peaks", i, k), OPEN_ZERO)
                                 for i in range(len(data["terrain"]["peaks"])) for k in ("height_m", "spread_m2")])


def _invert(draw, node, where: tuple) -> tuple:
    gap = draw(st.one_of(st.just(0.0), num(0.0, 50.0)))
    if node.get("type") == "cylinder":
        node["z_max_m"] = node["z_min_m"] - gap
        return where + ("z_max_m",)
    axis = draw(st.integers(0, len(node["min"]) - 1))
    node["max"][axis] = node["min"][axis] - gap
    return where + ("max",)


def m_inverted_bounds(draw, data, dims):
    return _invert(draw, data["bounds"], ("bounds",))


def m_inverted_obstacle(draw, data, dims):
    # box or rectangle max <= min on some axis, cylinder z_max_m <= z_min_m
    indices = obstacle_indices(data, ("box", "rectangle", "cylinder"))
    assume(indices)
    i = pick(draw, indices)
    return _invert(draw, data["obstacles"][i], ("obstacles", i))


def m_outside_bounds(draw, data, dims):
    which = draw(st.sampled_from(("start", "goal")))
    axis = draw(st.integers(0, dims - 1))
    step = draw(num(0.01, 1e4))
    lo, hi = data["bounds"]["min"][axis], data["bounds"]["max"][axis]
    data[which][axis] = lo - step if draw(st.booleans()) else hi + step
    return (which,)


def m_inside_obstacle(draw, data, dims):
    which = draw(st.sampled_from(("start", "goal")))
    o = data["obstacles"][pick(draw, obstacle_indices(data))]
    m = margin_of(data)
    in_margin = m > 0 and draw(st.booleans())
    push = (m / 2.0) if in_margin else 0.0  # inside the solid grown by the margin, maybe not the solid
    kind = o["type"]
    if kind in ("sphere", "circle"):
        point = list(o["center"])
        point[0] += o["radius_m"] + push if in_margin else 0.0
    elif kind == "cylinder":
        cx, cy = o["center"]
        point = [cx + (o["radius_m"] + push if in_margin else 0.0), cy, (o["z_min_m"] + o["z_max_m"]) / 2.0]
    else:
        point = [(a + b) / 2.0 for a, b in zip(o["min"], o["max"])]
        if in_margin:
            point[0] = o["max"][0] + push
    data[which] = point[:dims]
    return (which,)


def m_delete_required(draw, data, dims):
    choices = [("dimensions",), ("home",), ("bounds",), ("start",), ("goal",), ("bounds", "min"), ("bounds", "max")]
    choices += [("home", k) for k in sorted(HOME_KEYS)]
    for i, o in enumerate(data.get("obstacles", [])):
        choices += [("obstacles", i, k) for k in sorted(OBSTACLE_REQUIRED[o["type"]])]
    for i, _ in enumerate(data.get("terrain", {}).get("peaks", [])):
        choices += [("terrain", "peaks", i, "height_m"), ("terrain", "peaks", i, "center")]
    path = pick(draw, choices)
    delete(data, path)
    return path


def m_bad_dimensions(draw, data, dims):
    data["dimensions"] = draw(st.integers(-2**63, 2**63 - 1).filter(lambda d: d not in (2, 3)))
    return ("dimensions",)


def m_obstacle_type(draw, data, dims):
    # a shape of the other dimension (circle in 3-D, sphere in 2-D ...) or no shape at all
    i = pick(draw, obstacle_indices(data))
    other = st.sampled_from(KINDS[5 - dims])
    data["obstacles"][i]["type"] = draw(st.one_of(other, other, st.text(max_size=10)).filter(lambda t: t not in KINDS[dims]))
    return ("obstacles", i, "type")


def m_terrain_in_2d(draw, data, dims):
    data["terrain"] = draw(st.sampled_from([{}, {"peaks": []}, {"peaks": [{"height_m": 3.0, "center": [0.0, 0.0]}]}]))
    return ("terrain",)


def m_altitude_in_3d(draw, data, dims):
    data["altitude_m"] = draw(num(-100.0, 100.0))
    return ("altitude_m",)


def m_vector_length(draw, data, dims):
    path, _ = pick(draw, [(p, k) for p, k in leaves(data) if k == "vec"])
    n = len(get(data, path))
    put(data, path, draw(st.lists(num(-10.0, 10.0), max_size=5).filter(lambda v: len(v) != n)))
    return path


def m_not_a_table(draw, data, dims):
    choices = [("home",), ("bounds",), ("vehicle",), ("planner",), ("obstacles",)]
    if dims == 3:
        choices += [("terrain",), ("terrain", "peaks")]
    path = pick(draw, choices)
    if path[-1] in ("obstacles", "peaks"):  # must be an array of tables; [] would be valid
        value = draw(st.one_of(NOT_A_TABLE.filter(lambda v: v != []), st.just({"type": "sphere"}),
                               st.lists(st.integers(0, 9), min_size=1, max_size=2),
                               st.just([{"height_m": 1.0}, 5])))
    else:
        value = draw(NOT_A_TABLE)
    put(data, path, value)
    return path


def m_goal_is_start(draw, data, dims):
    data["goal"] = list(data["start"])
    return ("goal",)


def m_below_ground(draw, data, dims):
    which = draw(st.sampled_from(("start", "goal")))
    peak = pick(draw, data["terrain"]["peaks"])
    x, y = peak["center"]
    data[which] = [x, y, peak["height_m"] * draw(num(0.0, 0.8))]
    return (which,)


def m_above_max_agl(draw, data, dims):
    which = draw(st.sampled_from(("start", "goal")))
    v = data.setdefault("vehicle", {})
    agls = [data[k][2] - ground(data, data[k][0], data[k][1]) for k in ("start", "goal")]
    ceiling = max(v.get("safety_margin_m", DEFAULT_MARGIN_M), v.get("min_agl_m", 0.0), *agls) + 0.5
    v["max_agl_m"] = ceiling
    point = data[which]
    point[2] = ground(data, point[0], point[1]) + ceiling + draw(num(0.01, 5.0))
    return (which,)


def m_max_agl_not_above(draw, data, dims):
    v = data.setdefault("vehicle", {})
    floor = max(v.get("safety_margin_m", DEFAULT_MARGIN_M), v.get("min_agl_m", 0.0))
    v["max_agl_m"] = floor - draw(st.one_of(st.just(0.0), num(0.0, 10.0)))
    return ("vehicle", "max_agl_m")


# mutation -> what the valid scenario it breaks must have (dims, obstacles, terrain peaks)
MUTATIONS = {
    m_unknown_key: {}, m_wrong_type: {}, m_non_finite: {}, m_vehicle_size: {}, m_planner_range: {},
    m_home_range: {}, m_obstacle_size: {"min_obstacles": 1}, m_peak_size: {"dims": 3, "min_peaks": 1},
    m_inverted_bounds: {}, m_inverted_obstacle: {"min_obstacles": 1}, m_outside_bounds: {}, m_delete_required: {}, m_bad_dimensions: {},
    m_obstacle_type: {"min_obstacles": 1}, m_terrain_in_2d: {"dims": 2}, m_altitude_in_3d: {"dims": 3},
    m_vector_length: {}, m_not_a_table: {}, m_goal_is_start: {}, m_max_agl_not_above: {},
    m_inside_obstacle: {"min_obstacles": 1}, m_above_max_agl: {"dims": 3},
    m_below_ground: {"dims": 3, "min_peaks": 1},
}


@st.composite
def broken_scenarios(draw, mutation):
    data = draw(valid_scenarios(**MUTATIONS[mutation]))
    path = mutation(draw, data, data["dimensions"])
    return data, key_of(path)


# --------------------------------------------------------------------------------------------
# Running the CLI
# --------------------------------------------------------------------------------------------

# A fixed valid control: a 2-D box with nothing in it, planned with the tiniest settings.
SMALL_2D = {
    "dimensions": 2, "start": [0.0, 0.0], "goal": [10.0, 10.0],
    "home": {"lat_deg": 0.0, "lon_deg": 0.0, "alt_amsl_m": 0.0},
    "bounds": {"min": [-1.0, -1.0], "max": [11.0, 11.0]},
    "planner": {"population": 4, "iterations": 1},
}

FILE_NAMES = st.sampled_from(["mission.toml", "my mission.toml", "m\u00efssion-2.toml", "x.TOML"])


def run_plan(path: Path, *extra: str) -> tuple[int, str, str]:
    stdout, stderr = io.StringIO(), io.StringIO()
    rc = main(["plan", str(path), *extra], stdout=stdout, stderr=stderr)
    return rc, stdout.getvalue(), stderr.getvalue()


def assert_one_line_error(rc: int, out: str, err: str, path: Path, key: str) -> None:
    assert rc == 2, (rc, err)
    assert "Traceback" not in err
    assert err.endswith("\n") and err.count("\n") == 1 and "\r" not in err, repr(err)
    assert str(path) in err, err
    assert f"{path}: {key}: " in err, (key, err)
    assert out == ""


@pytest.mark.parametrize("mutation", list(MUTATIONS), ids=[m.__name__[2:] for m in MUTATIONS])
def test_broken_file_is_one_line_exit_2(tmp_path, mutation):
    @SETTINGS
    @given(case=broken_scenarios(mutation), file_name=FILE_NAMES, with_out=st.booleans())
    def check(case, file_name, with_out):
        data, key = case
        work = Path(tempfile.mkdtemp(dir=tmp_path))
        path = work / file_name
        path.write_text(tomli_w.dumps(data), encoding="utf-8")
        out_dir = work / "out"
        extra = ("--out", str(out_dir / "nested")) if with_out else ()
        rc, out, err = run_plan(path, *extra)
        assert_one_line_error(rc, out, err, path, key)
        assert not out_dir.exists()
        assert sorted(p.name for p in work.iterdir()) == [file_name]

    check()


@SETTINGS
@given(data=valid_scenarios())
def test_generated_base_scenarios_are_valid(data):
    # The control for the test above: without a mutation every generated file loads.
    s = parse_scenario(tomli_w.dumps(data), "generated.toml", default_name="generated")
    dims = data["dimensions"]
    assert s.world.dimensions == dims
    assert len(s.world.obstacles) == len(data.get("obstacles", []))
    z = data.get("altitude_m", 10.0) if dims == 2 else None
    for key, point in (("start", s.start), ("goal", s.goal)):
        assert point[:dims] == tuple(float(c) for c in data[key])
        if dims == 2:
            assert point[2] == z
    assert s.name == data.get("name", "generated")


@settings(max_examples=6, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=valid_scenarios())
def test_valid_control_files_plan_through_the_cli(tmp_path, data):
    work = Path(tempfile.mkdtemp(dir=tmp_path))
    path = work / "control.toml"
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    out_dir = work / "out"
    rc, out, err = run_plan(path, "--out", str(out_dir), "--json")
    assert rc in (0, 1), (rc, err)  # planned: a path was found or not, but the input was fine
    assert "Traceback" not in err
    assert out.count("\n") == 1 and out.startswith("{")
    written = sorted(out_dir.iterdir()) if out_dir.exists() else []
    name = data.get("name", "control")
    if rc == 0:
        assert [p.name for p in written] == sorted(f"{name}{suffix}" for suffix in
                                                   (".geojson", ".path.json", ".plan", ".waypoints"))
    else:
        assert written == []


def test_fixed_control_file_plans_and_writes(tmp_path):
    data = dict(copy.deepcopy(SMALL_2D), name="control")
    path = tmp_path / "control.toml"
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    rc, out, err = run_plan(path, "--out", str(tmp_path / "out"))
    assert rc == 0, err
    assert "control" in out
    assert (tmp_path / "out" / "control.path.json").is_file()


@pytest.mark.parametrize("mutation", ["missing", "directory", "latin1", "syntax"])
def test_unreadable_and_unparsable_files_through_the_cli(tmp_path, mutation):
    path = tmp_path / "bad.toml"
    if mutation == "directory":
        path.mkdir()
    elif mutation == "latin1":
        path.write_bytes(b'name = "caf\xe9"\n')
    elif mutation == "syntax":
        path.write_text("dimensions = = 2\n", encoding="utf-8")
    rc, out, err = run_plan(path, "--out", str(tmp_path / "out"))
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"error: {path}: ")
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------------
# Bugs found while writing these tests (failing until src is fixed; see the report)
# --------------------------------------------------------------------------------------------


@SETTINGS
@given(data=valid_scenarios(), key=st.text(min_size=1, max_size=12).filter(lambda k: k not in VEHICLE_KEYS))
@example(data=SMALL_2D, key="bad\nkey")
@example(data=SMALL_2D, key="bad\rkey")
def test_unknown_key_of_any_spelling_is_one_line(tmp_path, data, key):
    data = copy.deepcopy(data)
    data.setdefault("vehicle", {})[key] = 1
    work = Path(tempfile.mkdtemp(dir=tmp_path))
    path = work / "mission.toml"
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    rc, out, err = run_plan(path)
    assert rc == 2 and out == ""
    assert err.endswith("\n") and err.count("\n") == 1 and "\r" not in err, repr(err)
    assert err.startswith(f"error: {path}: vehicle."), repr(err)


def test_deeply_nested_file_exits_2_without_traceback(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 3000 + "]" * 3000 + "\n", encoding="utf-8")
    try:
        rc, out, err = run_plan(path)
    except RecursionError:
        pytest.fail("main() let a RecursionError out of the TOML parser (a traceback for the user)")
    assert rc == 2 and out == "" and err.count("\n") == 1 and str(path) in err


def test_scenario_name_cannot_write_outside_the_out_dir(tmp_path):
    data = dict(copy.deepcopy(SMALL_2D), name="../escaped")
    path = tmp_path / "mission.toml"
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    rc, out, err = run_plan(path, "--out", str(tmp_path / "out" / "sub"))
    escaped = tmp_path / "out" / "escaped.path.json"
    assert not escaped.exists(), f"plan wrote {escaped}, outside --out"
    assert rc == 2, (rc, err)
    assert f"{path}: name: " in err
