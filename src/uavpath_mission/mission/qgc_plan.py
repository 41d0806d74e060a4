"""QGroundControl `.plan` files (JSON) <-> :class:`MissionPlan`.

The writer follows the rules of ``../shared/reference/mavlink-missions.md`` section 7 (every top
key, ``mission.version`` 2, fence/rally version 2, 7-entry params in unscaled degrees, null only
for an unset yaw). The reader checks what QGC and MAVSDK check (sections 1 and 6.4) and also what
a vehicle would reject (section 4.3), so a loaded plan can be uploaded as it is. Every problem is
an :class:`InputError` whose one-line message names the file, the item or key, and the problem.

Numbering: for ArduPilot ``plan.mission[0]`` is the home placeholder, which goes to
``plannedHomePosition`` and not into ``items``; the file's items are seq 1.. (QGC numbers them
from 1). For PX4 all items are written and are seq 0.. in the plan.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import InputError
from ..files import write_atomic
from ..geo.frames import Home
from .fence import fence_items
from .items import (
    GLOBAL_FRAMES,
    Cmd,
    FenceCircle,
    FencePolygon,
    Firmware,
    Frame,
    MissionItem,
    MissionPlan,
    MissionType,
    count_problem,
    deg_to_e7,
    e7_to_deg,
    float32_problem,
    nan_allowed,
)

# params[k] of a SimpleItem -> its MISSION_ITEM_INT field, for the float32 ones
_FLOAT32_PARAMS = {0: "param1", 1: "param2", 2: "param3", 3: "param4", 6: "z, the altitude"}

GROUND_STATION = "uavpath-mission"
SUPPORTED_FRAMES = frozenset({0, 2, 3, 5, 6, 10, 11})
_ALT_MODE = {3: 1, 6: 1, 0: 2, 5: 2, 10: 4, 11: 4}  # frame -> QGC AltitudeMode
_FIRMWARE = {3: Firmware.ARDUPILOT, 12: Firmware.PX4}
_SURVEY_VERSION = 5  # the only survey version MAVSDK reads


def _err(source: str, where: str, problem: str) -> InputError:
    src = source if source.isprintable() else json.dumps(source)
    return InputError(f"{src}: {where}: {problem}".replace("\n", " "))


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _num(value: float, where: str, *, nan_ok: bool = False):
    v = float(value)
    if math.isnan(v) and nan_ok:
        return None
    if not math.isfinite(v):
        raise _err("<plan>", where, f"value {v!r} cannot be written (a vehicle rejects it)")
    return v


def _simple_item(item: MissionItem, jump_id: int, firmware: Firmware) -> dict:
    where = f"mission item {item.seq}"
    if item.frame not in SUPPORTED_FRAMES:
        raise _err("<plan>", where, f"frame {item.frame} is not supported")
    p = [_num(v, f"{where} param{i + 1}", nan_ok=nan_allowed(firmware, item.command, item.frame, i))
         for i, v in enumerate(item.params)]
    z = _num(item.z, f"{where} z", nan_ok=nan_allowed(firmware, item.command, item.frame, 6))
    if item.has_position:
        lat, lon = e7_to_deg(item.x), e7_to_deg(item.y)
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise _err("<plan>", where, f"latitude/longitude ({lat!r}, {lon!r}) out of range")
    else:
        lat, lon = float(item.x), float(item.y)
    out = {"type": "SimpleItem", "command": int(item.command), "frame": int(item.frame),
           "params": p + [lat, lon, z], "autoContinue": bool(item.autocontinue), "doJumpId": jump_id}
    if item.has_position:
        out.update(AltitudeMode=_ALT_MODE[item.frame], Altitude=z, AMSLAltAboveTerrain=None)
    return out


def to_plan_dict(plan: MissionPlan) -> dict:
    """The `.plan` JSON object for ``plan`` (InputError if it cannot be written faithfully)."""
    ardupilot = plan.firmware is Firmware.ARDUPILOT
    items = plan.mission[1:] if ardupilot else plan.mission
    mission_items = [_simple_item(it, it.seq if ardupilot else it.seq + 1, plan.firmware) for it in items]
    derived = fence_items(plan.fence_circles, plan.fence_polygons)
    if plan.fence and (len(plan.fence) != len(derived) or not all(a.same_as(b) for a, b in zip(plan.fence, derived))):
        raise _err("<plan>", "fence", "fence items do not match fence_circles/fence_polygons")
    points = []
    for it in plan.rally:
        if it.command != Cmd.NAV_RALLY_POINT or it.frame not in (Frame.GLOBAL_RELATIVE_ALT,
                                                                Frame.GLOBAL_RELATIVE_ALT_INT):
            raise _err("<plan>", f"rally item {it.seq}", "must be a RALLY_POINT (5100) in a relative frame")
        points.append([it.lat_deg, it.lon_deg, _num(it.z, f"rally item {it.seq} z")])
    h = plan.home
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": GROUND_STATION,
        "mission": {
            "version": 2,
            "firmwareType": plan.firmware.mav_autopilot,
            "vehicleType": int(plan.vehicle_type),
            "cruiseSpeed": _num(plan.cruise_speed_mps, "cruiseSpeed"),
            "hoverSpeed": _num(plan.hover_speed_mps, "hoverSpeed"),
            "globalPlanAltitudeMode": 1,
            # QGC saves a home it does not have as its invalid (NaN) coordinate, which Qt's JSON
            # writes as [null, null, null]; inventing one would put home at (0, 0) for every reader.
            "plannedHomePosition": [h.lat_deg, h.lon_deg, h.alt_amsl_m] if plan.home_known else [None] * 3,
            "items": mission_items,
        },
        "geoFence": {
            "version": 2,
            "circles": [{"circle": {"center": [c.lat_deg, c.lon_deg], "radius": _num(c.radius_m, "circle radius")},
                         "inclusion": bool(c.inclusion), "version": 1} for c in plan.fence_circles],
            "polygons": [{"inclusion": bool(p.inclusion), "polygon": [[lat, lon] for lat, lon in p.vertices],
                          "version": 1} for p in plan.fence_polygons],
        },
        "rallyPoints": {"version": 2, "points": points},
    }


def dumps(plan: MissionPlan) -> str:
    return json.dumps(to_plan_dict(plan), indent=4, allow_nan=False) + "\n"


def save(plan: MissionPlan, path) -> None:
    """Write ``dumps(plan)`` to ``path`` atomically (whole or not at all), mode 0644.

    An OSError (no space, no permission) propagates: it is a failed operation, not bad input.
    """
    write_atomic(Path(path), dumps(plan))



# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

_MISSING = object()
_KINDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string",
          list: "an array", dict: "an object"}
_ALT_KEYS = ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain")


def _show(value) -> str:
    text = json.dumps(value, default=repr)
    return text if len(text) <= 40 else text[:37] + "..."


def _is(value, kind) -> bool:
    if kind in (int, float) and isinstance(value, bool):
        return False
    return isinstance(value, (int, float) if kind is float else kind)


def _float(value) -> float:
    try:
        return float(value)
    except OverflowError:  # an integer literal beyond the double range
        return math.inf


def _take(src: str, obj: dict, key: str, kind, where: str, default=_MISSING):
    """``obj[key]`` if it is of ``kind`` (float: any finite JSON number, returned as a float)."""
    if key not in obj:
        if default is _MISSING:
            raise _err(src, where, f"{key} is missing")
        return default
    v = obj[key]
    if not _is(v, kind) or (kind is float and not math.isfinite(_float(v))):
        raise _err(src, where, f"{key} must be {'a finite number' if kind is float else _KINDS[kind]}, got {_show(v)}")
    return _float(v) if kind is float else v


def _obj(src: str, value, where: str) -> dict:
    if not isinstance(value, dict):
        raise _err(src, where, f"must be a JSON object, got {_show(value)}")
    return value


def _version(src: str, obj: dict, where: str, want: int, why: str = "", what: str = "version") -> None:
    v = obj.get("version", _MISSING)
    if v is _MISSING:
        raise _err(src, where, f"{what} is missing (must be {want}{why})")
    if not _is(v, float) or v != want:
        raise _err(src, where, f"{what} {_show(v)} is not supported (must be {want}{why})")


def _latlon(src: str, where: str, lat: float, lon: float, names=("latitude", "longitude")) -> None:
    for name, v, limit in ((names[0], lat, 90), (names[1], lon, 180)):
        if math.isnan(v):
            raise _err(src, where, f"{name} is null")
        if not -limit <= v <= limit:
            raise _err(src, where, f"{name} {v!r} is not in [-{limit}, {limit}] degrees")


def _point(src: str, where: str, value, n: int, shape: str) -> list[float]:
    """``[lat, lon]`` or ``[lat, lon, alt]``: exactly ``n`` finite numbers, lat/lon in range."""
    if not (isinstance(value, list) and len(value) == n and all(_is(v, float) for v in value)):
        raise _err(src, where, f"must be {shape}, got {_show(value)}")
    out = [_float(v) for v in value]
    if not all(math.isfinite(v) for v in out):
        raise _err(src, where, f"must be {shape} of finite numbers, got {_show(value)}")
    _latlon(src, where, out[0], out[1])
    return out


UNKNOWN_HOME = Home(0.0, 0.0, 0.0)  # the placeholder of a plan with home_known False


def _home(src: str, m: dict) -> Home | None:
    """The planned home, or None for [null, null, null] (QGC's way of saying it has none)."""
    v = _take(src, m, "plannedHomePosition", list, "mission")
    if v == [None, None, None]:
        return None
    lat, lon, alt = _point(src, "mission.plannedHomePosition", v, 3, "[lat, lon, alt AMSL] (3 numbers)")
    problem = float32_problem("altitude (the z of the home item)", alt)
    if problem:
        raise _err(src, "mission.plannedHomePosition", problem)
    return Home(lat, lon, alt)


def _home_item(home: Home) -> MissionItem:
    return MissionItem(seq=0, frame=Frame.GLOBAL, command=Cmd.NAV_WAYPOINT, x=deg_to_e7(home.lat_deg),
                       y=deg_to_e7(home.lon_deg), z=float(home.alt_amsl_m), current=1)


def _simple(src: str, obj: dict, name: str, seq: int, firmware: Firmware) -> MissionItem:
    """One SimpleItem as MAVSDK imports it, refused where MAVSDK would change it or a vehicle reject it."""
    if "coordinate" in obj:
        raise _err(src, name, "legacy item (a coordinate key and 4 params): open and save it in a current QGC")
    command = _take(src, obj, "command", int, name)
    frame = _take(src, obj, "frame", int, name)
    raw = _take(src, obj, "params", list, name)
    autocontinue = _take(src, obj, "autoContinue", bool, name)
    if not 0 <= command <= 65535:
        raise _err(src, name, f"command {command} is not a MAV_CMD (0..65535)")
    if len(raw) != 7:
        raise _err(src, name, f"params must have 7 entries (p1-p4, lat, lon, alt), got {len(raw)}")
    p = []
    for k, v in enumerate(raw):
        if v is not None and not _is(v, float):
            raise _err(src, name, f"params[{k}] must be a number or null, got {_show(v)}")
        p.append(math.nan if v is None else _float(v))
        if math.isinf(p[k]):
            raise _err(src, name, f"params[{k}] {_show(v)} is not a finite number")
        # Checked here, not at upload, so `show` says it too: pymavlink cannot pack it.
        if k in _FLOAT32_PARAMS and (problem := float32_problem(f"params[{k}] ({_FLOAT32_PARAMS[k]})", p[k])):
            raise _err(src, name, problem)
    present = [k for k in _ALT_KEYS if k in obj]
    if present and len(present) != len(_ALT_KEYS):
        missing = ", ".join(k for k in _ALT_KEYS if k not in obj)
        raise _err(src, name, f"{', '.join(present)} without {missing}: the three altitude keys go together")
    if frame not in SUPPORTED_FRAMES:
        raise _err(src, name, f"frame {frame} is not supported (use 0, 2, 3, 5, 6, 10 or 11)")
    if firmware is Firmware.PX4 and frame in (Frame.GLOBAL_TERRAIN_ALT, Frame.GLOBAL_TERRAIN_ALT_INT):
        raise _err(src, name, f"frame {frame} (above terrain) is not supported by PX4")
    for k in (0, 1, 2, 3):
        if math.isnan(p[k]) and not nan_allowed(firmware, command, frame, k):
            allowed = "only the yaw (params[3]) of commands 16, 21 and 22 may be"
            raise _err(src, name, f"params[{k}] is null: {firmware.value} rejects it ({allowed})")
    if frame not in GLOBAL_FRAMES and math.isnan(p[6]) and not nan_allowed(firmware, command, frame, 6):
        raise _err(src, name, f"params[6] is null: {firmware.value} rejects a NaN there")
    if frame in GLOBAL_FRAMES:
        if math.isnan(p[6]):
            raise _err(src, name, "altitude (params[6]) is null: a vehicle rejects a NaN altitude")
        _latlon(src, name, p[4], p[5], ("latitude (params[4])", "longitude (params[5])"))
        x, y = deg_to_e7(p[4]), deg_to_e7(p[5])
    else:  # MAVSDK truncates p5/p6 to integers here, and a null becomes 0
        x, y = (0 if math.isnan(v) else int(v) for v in p[4:6])
        if not all(-2**31 <= v < 2**31 for v in (x, y)):
            raise _err(src, name, f"params[4], params[5] ({p[4]!r}, {p[5]!r}) do not fit MISSION_ITEM_INT x/y")
    return MissionItem(seq, frame, command, p[0], p[1], p[2], p[3], x=x, y=y, z=p[6],
                       current=int(seq == 0), autocontinue=int(autocontinue))


def _file_items(src: str, raw, i: int, seq: int, firmware: Firmware) -> list[MissionItem]:
    """``mission.items[i]``: one SimpleItem, or the simple items of a survey; seq from ``seq`` on."""
    name = f"mission item {i + 1} (mission.items[{i}])"
    obj = _obj(src, raw, name)
    kind = _take(src, obj, "type", str, name)
    if kind == "SimpleItem":
        return [_simple(src, obj, name, seq, firmware)]
    if kind != "ComplexItem":
        raise _err(src, name, f"type {_show(kind)} is not SimpleItem or ComplexItem")
    ctype = _take(src, obj, "complexItemType", str, name)
    if ctype != "survey":
        raise _err(src, name, f"complex item {_show(ctype)} is not supported (only survey, which MAVSDK reads)")
    _version(src, obj, name, _SURVEY_VERSION, what="survey version")
    transect = obj.get("TransectStyleComplexItem")
    inner = transect.get("Items") if isinstance(transect, dict) else None
    if not isinstance(inner, list):
        raise _err(src, name, "survey has no TransectStyleComplexItem.Items array (the items it flies)")
    out = []
    for j, sub in enumerate(inner):
        where = f"mission item {i + 1} (mission.items[{i}].TransectStyleComplexItem.Items[{j}])"
        if _take(src, _obj(src, sub, where), "type", str, where) != "SimpleItem":
            raise _err(src, where, f"type {_show(sub['type'])} in a survey is not SimpleItem")
        out.append(_simple(src, sub, where, seq + j, firmware))
    return out


def _circle(src: str, raw, where: str) -> FenceCircle:
    c = _obj(src, raw, where)
    inclusion = _take(src, c, "inclusion", bool, where)
    _version(src, c, where, 1)
    body = _take(src, c, "circle", dict, where)
    lat, lon = _point(src, f"{where}.circle.center", body.get("center"), 2, "[lat, lon]")
    radius = _take(src, body, "radius", float, f"{where}.circle")
    if not radius > 0:
        raise _err(src, f"{where}.circle", f"radius must be > 0 m, got {radius!r}")
    problem = float32_problem("radius (param1 of the fence item)", radius)
    if problem:
        raise _err(src, f"{where}.circle", problem)
    return FenceCircle(lat, lon, radius, inclusion)


def _polygon(src: str, raw, where: str) -> FencePolygon:
    p = _obj(src, raw, where)
    inclusion = _take(src, p, "inclusion", bool, where)
    _version(src, p, where, 1)
    vertices = _take(src, p, "polygon", list, where)
    if len(vertices) < 3:
        raise _err(src, where, f"polygon has {len(vertices)} vertices, a fence polygon needs at least 3")
    return FencePolygon(tuple(tuple(_point(src, f"{where}.polygon[{j}]", v, 2, "[lat, lon]"))
                              for j, v in enumerate(vertices)), inclusion)


def from_plan_dict(data, source: str) -> MissionPlan:
    """The plan a parsed `.plan` object describes; InputError naming ``source`` and the key if invalid."""
    src, top = source, "top level"
    data = _obj(src, data, top)
    file_type = _take(src, data, "fileType", str, top)
    if file_type != "Plan":
        raise _err(src, top, f"fileType must be \"Plan\", got {_show(file_type)}")
    _version(src, data, top, 1)
    _take(src, data, "groundStation", str, top, None)
    m = _take(src, data, "mission", dict, top)
    _version(src, m, "mission", 2)
    code = _take(src, m, "firmwareType", int, "mission")
    firmware = _FIRMWARE.get(code)
    if firmware is None:
        raise _err(src, "mission", f"firmwareType {code} is not supported (3 = ArduPilot, 12 = PX4)")
    extra = {attr: _take(src, m, key, kind, "mission") for key, attr, kind in (
        ("vehicleType", "vehicle_type", int), ("cruiseSpeed", "cruise_speed_mps", float),
        ("hoverSpeed", "hover_speed_mps", float)) if key in m}
    home = _home(src, m)
    raw_items = _take(src, m, "items", list, "mission")
    if home is None and firmware is Firmware.ARDUPILOT and raw_items:
        raise _err(src, "mission.plannedHomePosition", "is [null, null, null] (no home), but ArduPilot needs "
                                                       "one as mission item 0 in front of the file's items")
    mission = [_home_item(home)] if firmware is Firmware.ARDUPILOT and home is not None else []
    for i, raw in enumerate(raw_items):
        mission.extend(_file_items(src, raw, i, len(mission), firmware))
    fence = _take(src, data, "geoFence", dict, top)
    _version(src, fence, "geoFence", 2, "; QGC ignores the fence of another version, MAVSDK rejects it")
    if "breachReturn" in fence:
        raise _err(src, "geoFence", "breachReturn is not supported (this tool uploads no fence return point)")
    circles = tuple(_circle(src, c, f"geoFence.circles[{i}]")
                    for i, c in enumerate(_take(src, fence, "circles", list, "geoFence")))
    polygons = tuple(_polygon(src, p, f"geoFence.polygons[{i}]")
                     for i, p in enumerate(_take(src, fence, "polygons", list, "geoFence")))
    rally_obj = _take(src, data, "rallyPoints", dict, top)
    _version(src, rally_obj, "rallyPoints", 2, "; QGC ignores the points of another version, MAVSDK rejects it")
    rally = []
    for i, raw in enumerate(_take(src, rally_obj, "points", list, "rallyPoints")):
        lat, lon, alt = _point(src, f"rallyPoints.points[{i}]", raw, 3, "[lat, lon, alt] (the altitude is required)")
        problem = float32_problem("altitude (z)", alt)
        if problem:
            raise _err(src, f"rallyPoints.points[{i}]", problem)
        rally.append(MissionItem(i, Frame.GLOBAL_RELATIVE_ALT, Cmd.NAV_RALLY_POINT, x=deg_to_e7(lat),
                                 y=deg_to_e7(lon), z=alt, autocontinue=0, mission_type=MissionType.RALLY))
    fence_list = fence_items(circles, polygons)
    home_note = " (with ArduPilot's home item at seq 0)" if firmware is Firmware.ARDUPILOT else ""
    for where, what, n in (("mission.items", f"the mission{home_note}", len(mission)),
                           ("geoFence", "the fence", len(fence_list)), ("rallyPoints.points", "the rally list", len(rally))):
        problem = count_problem(what, n)
        if problem:
            raise _err(src, where, problem)
    return MissionPlan(firmware, UNKNOWN_HOME if home is None else home, tuple(mission), fence_list, tuple(rally),
                       fence_circles=circles, fence_polygons=polygons, home_known=home is not None, **extra)


def loads(text: str, source: str) -> MissionPlan:
    """Parse `.plan` JSON text (see :func:`from_plan_dict`); ``source`` names the file in every error."""
    def constant(name: str):
        raise _err(source, "JSON", f"{name} is not allowed (JSON has no NaN or Infinity; use a finite number or null)")

    def number(literal: str) -> float:
        value = float(literal)
        if not math.isfinite(value):
            raise _err(source, "JSON", f"number {literal[:40]} is beyond the range of a double")
        return value

    try:
        data = json.loads(text, parse_constant=constant, parse_float=number)
    except json.JSONDecodeError as e:
        raise _err(source, f"line {e.lineno} column {e.colno}", f"not valid JSON: {e.msg}") from None
    except (ValueError, RecursionError) as e:  # an integer of > 4300 digits, nesting too deep
        raise _err(source, "JSON", f"cannot be read: {e}") from None
    return from_plan_dict(data, source)

def load(path) -> MissionPlan:
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise _err(str(path), "file", f"cannot read: {e.strerror or e}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[:e.start].count(b"\n") + 1
        col = e.start - (raw.rfind(b"\n", 0, e.start) + 1) + 1
        raise _err(str(path), f"line {line} column {col}", "not valid UTF-8") from None
    return loads(text, str(path))
