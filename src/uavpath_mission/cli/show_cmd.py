"""``uavpath-mission show FILE``: a `.plan` or `.waypoints` file as a table of items, checked.

The file goes through the same strict readers as everything else, so ``show`` also answers
"would a vehicle take this file?": a malformed item is the one-line error, exit 2.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TextIO

from ..errors import InputError
from ..mission import qgc_plan, wpl
from ..mission.items import Cmd, Firmware, Frame, MissionItem, MissionPlan
from .exit_codes import ExitCode

WAYPOINT_SUFFIXES = (".waypoints", ".txt")


def add_parser(sub) -> None:
    p = sub.add_parser("show", help="print a .plan or .waypoints file as a table of items, and check it")
    p.add_argument("file", type=Path, help="a QGroundControl .plan or a Mission Planner .waypoints file")
    p.add_argument("--firmware", choices=[f.value for f in Firmware], default="ardupilot",
                   help=".waypoints only: the flavour to read it as (a .plan says its own)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def read_mission_file(path: Path, firmware: Firmware = Firmware.ARDUPILOT) -> MissionPlan:
    """Either format, by suffix; anything else is bad input."""
    suffix = path.suffix.lower()
    if suffix == ".plan":
        return qgc_plan.load(path)
    if suffix in WAYPOINT_SUFFIXES:
        return wpl.load(path, firmware)
    raise InputError(f"{path}: unknown mission file type {path.suffix or '(none)'}; expected .plan or .waypoints")


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> ExitCode:
    plan = read_mission_file(args.file, Firmware(args.firmware))
    if args.json:
        stdout.write(json.dumps(_as_json(args.file, plan)) + "\n")
    else:
        stdout.write(_table(args.file, plan))
    return ExitCode.OK


def _name(enum_cls, value: int) -> str:
    try:
        return enum_cls(value).name
    except ValueError:
        return str(value)


def _fmt(v: float) -> str:
    return "nan" if math.isnan(v) else f"{v:g}"


def _rows(items: tuple[MissionItem, ...]) -> list[str]:
    out = []
    for it in items:
        where = (f"{it.lat_deg:12.7f} {it.lon_deg:13.7f} {it.z:9.2f}" if it.has_position
                 else f"{'-':>12} {'-':>13} {'-':>9}")
        params = " ".join(f"{_fmt(p):>7}" for p in it.params)
        out.append(f"{it.seq:>4}  {_name(Cmd, it.command):<34} {_name(Frame, it.frame):<23} {params}  {where}"
                   f"{'' if it.autocontinue else '  (stop)'}")
    return out


def _table(path: Path, plan: MissionPlan) -> str:
    h = plan.home
    home = f"home {h.lat_deg:.7f} {h.lon_deg:.7f} {h.alt_amsl_m:.2f} m AMSL" if plan.home_known else "home unknown"
    lines = [f"{path}: {plan.firmware.value}, {home}; "
             f"{len(plan.mission)} mission, {len(plan.fence)} fence, {len(plan.rally)} rally items",
             f"{'seq':>4}  {'command':<34} {'frame':<23} {'p1':>7} {'p2':>7} {'p3':>7} {'p4':>7}  "
             f"{'lat':>12} {'lon':>13} {'alt m':>9}"]
    for title, items in (("mission", plan.mission), ("fence", plan.fence), ("rally", plan.rally)):
        if items:
            lines.append(f"-- {title}")
            lines.extend(_rows(items))
    return "\n".join(lines) + "\n"


def _as_json(path: Path, plan: MissionPlan) -> dict:
    def item(it: MissionItem) -> dict:
        return {"seq": it.seq, "command": it.command, "frame": it.frame,
                "params": [None if math.isnan(p) else p for p in it.params],
                "x": it.x, "y": it.y, "z": it.z, "autocontinue": it.autocontinue}
    return {"file": str(path), "firmware": plan.firmware.value,
            "home": ({"lat_deg": plan.home.lat_deg, "lon_deg": plan.home.lon_deg, "alt_amsl_m": plan.home.alt_amsl_m}
                     if plan.home_known else None),
            "mission": [item(i) for i in plan.mission], "fence": [item(i) for i in plan.fence],
            "rally": [item(i) for i in plan.rally]}
