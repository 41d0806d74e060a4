"""Mission Planner / "QGC WPL 110" ``.waypoints`` files: write, read, save, load.

Layout (reference ``mavlink-missions.md`` section 2): a ``QGC WPL 110`` header, then one row per item
with 12 fields ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``; lat/lon are plain
degrees in global frames. Row 0 is home (current 1, frame 0, WAYPOINT, AMSL), the mission starts at 1.
The format carries no fence or rally items.

Writing: LF endings, tabs, lat/lon with 8 decimals (``deg_to_e7`` of the value read back gives the same
integer), params and altitude as ``repr(float)`` (exact; NaN is ``nan``). ArduPilot plans already hold
the home placeholder as ``mission[0]``; for PX4 plans a home row is made from ``plan.home``.

Reading is strict where vehicles are (NaN only in p4 of WAYPOINT/TAKEOFF/LAND, frames 0, 2, 3, 5, 6,
10, 11 only, lat/lon in range) and lenient where readers are (LF or CRLF, blank and ``#`` lines, tabs
or spaces). The file's seq and current values are ignored: items are renumbered from 0 and only
``mission[0]`` is current, as MAVSDK does (the writer puts current 1 on row 0 only). A first row with
seq 0, command 16 and (current 1 or frame 0) is home, as Mission Planner writes it: it becomes
``plan.home`` and, for ArduPilot, ``mission[0]`` (frame GLOBAL); PX4 drops it. A file without a home
row (MAVSDK's sample) takes ``home`` from the caller or, if that is None, Home(first positioned item's
lat, lon, 0 m AMSL); for ArduPilot a home placeholder made from it is put in front as ``mission[0]``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from pathlib import Path

from ..errors import InputError
from ..files import write_atomic
from ..geo.frames import Home
from .items import (
    GLOBAL_FRAMES,
    MAX_LIST_ITEMS,
    Cmd,
    Firmware,
    Frame,
    MissionItem,
    MissionPlan,
    count_problem,
    deg_to_e7,
    e7_to_deg,
    float32_problem,
    int32_problem,
    nan_allowed,
)

HEADER = "QGC WPL 110"
SUPPORTED_FRAMES = frozenset({0, 2, 3, 5, 6, 10, 11})
_INT = re.compile(r"[0-9]+")
_FIELDS = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
           "latitude", "longitude", "altitude", "autocontinue")
_FLOAT32 = {4: "param1", 5: "param2", 6: "param3", 7: "param4", 10: "altitude (z)"}  # the float32 wire fields


def _num(v: float) -> str:
    return repr(float(v))


def _row(seq: int, item: MissionItem, current: int) -> str:
    if item.frame in GLOBAL_FRAMES:
        x, y = f"{e7_to_deg(item.x):.8f}", f"{e7_to_deg(item.y):.8f}"
    else:
        x, y = str(int(item.x)), str(int(item.y))
    fields = [str(seq), str(current), str(int(item.frame)), str(int(item.command)),
              *(_num(p) for p in item.params), x, y, _num(item.z), str(int(item.autocontinue))]
    return "\t".join(fields)


def _home_item(home: Home) -> MissionItem:
    return MissionItem(seq=0, frame=Frame.GLOBAL, command=Cmd.NAV_WAYPOINT, x=deg_to_e7(home.lat_deg),
                       y=deg_to_e7(home.lon_deg), z=float(home.alt_amsl_m), current=1)


def dumps(plan: MissionPlan) -> str:
    """The plan's mission as QGC WPL 110 text (LF endings); fence and rally are not written.

    ValueError if an ArduPilot plan does not start with its home placeholder, or if the plan's
    home is not known (row 0 is home: a caller must refuse before it asks).
    """
    if not plan.home_known:
        raise ValueError("a .waypoints file starts with the home row, and this plan's home is not known")
    items = list(plan.mission)
    if plan.firmware is Firmware.ARDUPILOT:
        if not items or items[0].command != Cmd.NAV_WAYPOINT or items[0].frame != Frame.GLOBAL:
            raise ValueError("an ArduPilot plan must start with the home placeholder (WAYPOINT, frame 0)")
    else:
        items.insert(0, _home_item(plan.home))
    rows = [HEADER] + [_row(i, it, 1 if i == 0 else 0) for i, it in enumerate(items)]
    return "\n".join(rows) + "\n"


def _where(source: str) -> str:
    return source if source.isprintable() else json.dumps(source)


def _parse_row(fields: list[str], where: str, firmware: Firmware) -> MissionItem:
    def fail(problem: str):
        raise InputError(f"{where}: {problem}")

    if len(fields) != 12:
        fail(f"expected 12 fields, got {len(fields)}")
    ints, floats = {}, {}
    for i in (0, 1, 2, 3, 11):
        if not _INT.fullmatch(fields[i]):
            fail(f"{_FIELDS[i]} must be a non-negative whole number (got {fields[i]!r})")
        ints[i] = int(fields[i])
    for i in range(4, 11):
        try:
            if "_" in fields[i]:
                raise ValueError
            floats[i] = float(fields[i])
        except ValueError:
            fail(f"{_FIELDS[i]} must be a number (got {fields[i]!r})")
    frame, command = ints[2], ints[3]
    if frame not in SUPPORTED_FRAMES:
        fail(f"unsupported frame {frame} (use 0, 2, 3, 5, 6, 10 or 11)")
    if command > 65535:
        fail(f"command {command} is not a MAV_CMD (0..65535)")
    for i in (1, 11):
        if ints[i] > 1:
            fail(f"{_FIELDS[i]} must be 0 or 1 (got {ints[i]})")
    for i, v in floats.items():
        if math.isnan(v) and i == 10 and frame in GLOBAL_FRAMES:
            fail("altitude is NaN")
        index = {4: 0, 5: 1, 6: 2, 7: 3, 10: 6}.get(i)
        if math.isnan(v) and (index is None or not nan_allowed(firmware, command, frame, index)):
            fail(f"{_FIELDS[i]} is NaN ({firmware.value} accepts a NaN only as param4 of commands 16, 21 and 22"
                 f"{'' if firmware is Firmware.ARDUPILOT else ' and in items without a position'})")
        if math.isinf(v):
            fail(f"{_FIELDS[i]} is infinite")
        # Checked here, not at upload, so `show` says it too: pymavlink cannot pack it.
        if i in _FLOAT32 and (problem := float32_problem(_FLOAT32[i], v)):
            fail(problem)
    lat, lon = floats[8], floats[9]
    if frame in GLOBAL_FRAMES:
        if not -90.0 <= lat <= 90.0:
            fail(f"latitude {lat!r} is not in [-90, 90] degrees")
        if not -180.0 <= lon <= 180.0:
            fail(f"longitude {lon!r} is not in [-180, 180] degrees")
        x, y = deg_to_e7(lat), deg_to_e7(lon)
    else:
        x, y = round(lat), round(lon)
        for i, v in ((8, x), (9, y)):
            if problem := int32_problem(f"{_FIELDS[i]} (x/y of an item without a position)", v):
                fail(problem)
    return MissionItem(seq=ints[0], frame=frame, command=command, param1=floats[4], param2=floats[5],
                       param3=floats[6], param4=floats[7], x=x, y=y, z=floats[10], current=ints[1],
                       autocontinue=ints[11])


def loads(text: str, source: str, firmware: Firmware = Firmware.ARDUPILOT, *,
          home: Home | None = None) -> MissionPlan:
    """Parse QGC WPL 110 text; ``source`` names the file in every error (InputError, one line).

    ``home`` is used only when the file has no home row; without it home is the first positioned
    item's lat/lon at 0 m AMSL.
    """
    where = _where(source)
    lines = text.split("\n")
    if lines[0].rstrip("\r").strip().lstrip("\ufeff") != HEADER:
        raise InputError(f"{where}: line 1: header must be {HEADER!r} (got {lines[0][:40]!r})")
    rows: list[tuple[int, MissionItem]] = []
    for n, line in enumerate(lines[1:], start=2):
        line = line.strip()
        if line and not line.startswith("#"):
            rows.append((n, _parse_row(line.split(), f"{where}: line {n}", firmware)))
    file_home = None
    if rows:
        n, first = rows[0]
        if (first.seq == 0 and first.command == Cmd.NAV_WAYPOINT and first.frame in GLOBAL_FRAMES
                and (first.current == 1 or first.frame == 0)):
            try:
                file_home = Home(e7_to_deg(first.x), e7_to_deg(first.y), first.z)
            except InputError as e:
                raise InputError(f"{where}: line {n}: home row: {e}") from None
            rows = rows[1:]
    items = [it for _, it in rows]
    row_lines = [n for n, _ in rows]
    # ArduPilot's list has home at seq 0 (the file's home row or a placeholder), PX4's has none.
    extra = int(firmware is Firmware.ARDUPILOT)
    if len(items) + extra > MAX_LIST_ITEMS:
        first_over = row_lines[MAX_LIST_ITEMS - extra]
        raise InputError(f"{where}: line {first_over}: "
                         f"{count_problem('the mission', len(items) + extra)}; this line is the first one over")
    if file_home is not None:
        home = file_home
    elif home is None:
        positioned = next((it for it in items if it.frame in GLOBAL_FRAMES), None)
        if positioned is None:
            raise InputError(f"{where}: line 2: no home row and no positioned item to take home from")
        home = Home(positioned.lat_deg, positioned.lon_deg, 0.0)
    if firmware is Firmware.ARDUPILOT:
        placeholder = _home_item(home) if file_home is None else _with(first, frame=Frame.GLOBAL)
        items.insert(0, placeholder)
    mission = tuple(_with(it, seq=i, current=int(i == 0)) for i, it in enumerate(items))
    return MissionPlan(firmware=firmware, home=home, mission=mission)


def _with(item: MissionItem, **changes) -> MissionItem:
    return dataclasses.replace(item, **changes)


def save(plan: MissionPlan, path) -> None:
    """Write ``dumps(plan)`` to ``path`` atomically (whole or not at all), mode 0644.

    An OSError (no space, no permission) propagates: it is a failed operation, not bad input.
    """
    write_atomic(Path(path), dumps(plan))


def load(path: str | os.PathLike, firmware: Firmware = Firmware.ARDUPILOT, *,
         home: Home | None = None) -> MissionPlan:
    """Read a ``.waypoints`` file (see :func:`loads`); unreadable or non-UTF-8 files are InputError."""
    where = _where(str(path))
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise InputError(f"{where}: cannot read the file ({e.strerror or e})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise InputError(f"{where}: line {line}: byte {e.start} is not UTF-8 text") from None
    return loads(text, str(path), firmware, home=home)
