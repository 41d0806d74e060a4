"""From a validated path to mission files: build, check the range, write `.plan`, `.waypoints`, GeoJSON.

Only ``plan`` calls this, and only after the independent validator accepted the path. The
files are re-read by our own strict readers before anything is written, so a file we write is
one we (and a vehicle) would accept.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import InputError, PlanningError, ScenarioError
from ..geo.frames import LocalFrame
from ..mission import geojson, qgc_plan, wpl
from ..mission.build import (
    ENDINGS,
    FRAMES,
    POSITION_TOL_M,
    MissionPolicy,
    acceptance_radius_m,
    build_mission,
)
from ..mission.energy import MissionBudget, check_budget, mission_budget
from ..mission.fence import fence_conflicts, fence_from_world, fence_items
from ..mission.items import Firmware, MissionPlan, MissionTooLongError
from ..mission.route import DEFAULT_RTL_ALT_M, RTL_PARAMETER, launch_point, mission_route
from ..scenario.model import Scenario
from .args import rtl_altitude


class _Given(argparse.Action):
    """Stores the value and sets ``firmware_given``: an explicit ``--firmware`` is the operator's
    word on the vehicle, its default is not (``link_cmd.upload``, MAVSDK backend)."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        setattr(namespace, self.dest, values)
        namespace.firmware_given = True


def add_export_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("mission export (with --out)")
    g.add_argument("--firmware", choices=[f.value for f in Firmware], default="ardupilot", action=_Given,
                   help="firmware flavour of the items (default ardupilot)")
    p.set_defaults(firmware_given=False)
    g.add_argument("--frame", choices=list(FRAMES), default="relative",
                   help="altitude frame: above home, AMSL, or above terrain (ArduPilot only)")
    g.add_argument("--end", choices=ENDINGS, default="land", help="how the mission ends (default land)")
    g.add_argument("--fence", action="store_true",
                   help="add a geofence: obstacle footprints excluded, bounds included (2-D: see docs)")
    g.add_argument("--reserve", type=_fraction, default=0.2, metavar="R",
                   help="share of the range kept in reserve (default 0.2)")
    g.add_argument("--takeoff-alt", type=_altitude, metavar="M",
                   help="take-off altitude above home (default: the first path altitude off the ground)")
    g.add_argument("--rtl-alt", type=rtl_altitude, metavar="M",
                   help="with --end rtl: the vehicle's RTL return altitude above where it arms (its RTL_ALT / "
                        "RTL_RETURN_ALT; default: the scenario's vehicle.rtl_alt_m, else the firmware's "
                        "default, 15 m ArduPilot, 60 m PX4)")


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= v < 1.0:
        raise argparse.ArgumentTypeError(f"must be a fraction in [0, 1), got {text}")
    return v


def _altitude(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres, got {text!r}") from None
    if not (math.isfinite(v) and 0.0 < v <= 10_000.0):
        raise argparse.ArgumentTypeError(f"must be in (0, 10000] m above home, got {text}")
    return v


@dataclass(frozen=True)
class Export:
    plan: MissionPlan
    budget: MissionBudget
    texts: dict[str, str]  # file suffix -> contents
    rtl_alt_m: float  # the return altitude an RTL climbs to (the vehicle's parameter), as checked


def rtl_alt_of(scenario: Scenario, args: argparse.Namespace) -> tuple[float, str]:
    """The vehicle's RTL return altitude (m above where it arms) and where it came from, for
    messages: ``--rtl-alt``, else the scenario's ``vehicle.rtl_alt_m``, else ``--firmware``'s
    documented default (``mission.route.DEFAULT_RTL_ALT_M``). The mission cannot carry it
    (NAV_RETURN_TO_LAUNCH has no parameters): the vehicle's parameter decides where it returns."""
    if args.rtl_alt is not None:
        return float(args.rtl_alt), f"--rtl-alt {args.rtl_alt:g}"
    if scenario.vehicle.rtl_alt_m is not None:
        return scenario.vehicle.rtl_alt_m, f"vehicle.rtl_alt_m = {scenario.vehicle.rtl_alt_m:g}"
    firmware = Firmware(args.firmware)
    default = DEFAULT_RTL_ALT_M[firmware]
    return default, (f"{_firmware_name(firmware)}'s default return altitude {RTL_PARAMETER[firmware]} = "
                     f"{default:g} m; give your vehicle's with --rtl-alt or vehicle.rtl_alt_m")


def build_export(scenario: Scenario, path: np.ndarray, args: argparse.Namespace) -> Export:
    """Items, range check and file contents for a validated ``path``; nothing is written."""
    v = scenario.vehicle
    path = np.asarray(path, dtype=float)
    ground = _ground_under(scenario, path)
    rtl_alt_m, _ = rtl_alt_of(scenario, args)
    policy = MissionPolicy(firmware=Firmware(args.firmware), frame=args.frame, end=args.end,
                           takeoff_alt_m=args.takeoff_alt, cruise_speed_mps=v.cruise_speed_mps,
                           acceptance_radius_m=acceptance_radius_m(v.safety_margin_m), max_leg_m=v.max_leg_m)
    try:
        budget = _budget(scenario, path, args, rtl_alt_m)
        plan = build_mission(path, scenario.home, policy, ground)
    except MissionTooLongError as exc:
        if exc.max_leg_m is None:  # not the user's key: the planned path itself is too long a mission
            raise PlanningError(f"{scenario.source}: cannot make a mission of the planned path: {exc}") from None
        hint = ("" if exc.shortest_ok_max_leg_m is None
                else f"; {exc.shortest_ok_max_leg_m:.3g} m or more fits this path")
        raise ScenarioError(scenario.source, "vehicle.max_leg_m",
                            f"splits the planned path into a mission of {exc.count} items, more than MAVLink can "
                            f"count (MISSION_COUNT is a uint16: at most {exc.limit}){hint}", exc.max_leg_m) from None
    except InputError as exc:  # the planned path, not the user's input, cannot be flown as a mission
        raise PlanningError(f"{scenario.source}: cannot make a mission of the planned path: {exc}") from None
    check_budget(budget)
    if args.fence:
        crossed = fence_conflicts(path, scenario.world, v.safety_margin_m)
        if crossed:
            raise PlanningError(f"{scenario.source}: --fence: the path flies over or under {', '.join(crossed)}; "
                                "a fence excludes the whole column above a footprint, so the vehicle would "
                                "breach it (export without --fence)")
        circles, polygons = fence_from_world(scenario.world, scenario.home, v.safety_margin_m)
        plan = replace(plan, fence=fence_items(circles, polygons), fence_circles=circles, fence_polygons=polygons)
    _check_route(plan, scenario, args)
    texts = {".plan": qgc_plan.dumps(plan), ".waypoints": wpl.dumps(plan),
             ".geojson": geojson.dumps(plan, path, scenario.name)}
    # Our readers refuse what a vehicle would refuse: read our own output back before writing it.
    qgc_plan.loads(texts[".plan"], f"{scenario.name}.plan")
    wpl.loads(texts[".waypoints"], f"{scenario.name}.waypoints", plan.firmware, home=plan.home)
    return Export(plan, budget, texts, rtl_alt_m)


def _ground_under(scenario: Scenario, path: np.ndarray) -> np.ndarray:
    """The ground under each path point; a 2-D world flies over flat ground at the home altitude."""
    if not scenario.world.has_ground:
        return np.zeros(len(path))
    return np.asarray(scenario.world.terrain.height_at(path[:, 0], path[:, 1]), dtype=float)


def _budget(scenario: Scenario, path: np.ndarray, args: argparse.Namespace, rtl_alt_m: float) -> MissionBudget:
    v = scenario.vehicle
    return mission_budget(path, op_range_m=v.op_range_m, cruise_speed_mps=v.cruise_speed_mps,
                          climb_rate_mps=v.climb_rate_mps, descent_rate_mps=v.descent_rate_mps,
                          takeoff_alt_m=args.takeoff_alt, end=args.end, reserve=args.reserve,
                          ground_m=_ground_under(scenario, path), rtl_alt_m=rtl_alt_m)


def mission_route_enu(plan: MissionPlan, scenario: Scenario, rtl_alt_m: float | None = None) -> np.ndarray:
    """(N, 3) ENU corners of the route a vehicle flies with ``plan``'s items, from the start pad;
    an RTL returns at ``rtl_alt_m`` (None: the firmware's default).

    Read from the items (``mission.route``, the rules the mock flies by), not from the path they
    were made of: the take-off altitude, the ending (the RTL's climb to its return altitude) and
    the builder all show up here. An altitude above terrain (frame 10) gets the scenario's ground
    under its corner added, as the autopilot follows the terrain (and an RTL after it climbs from
    that true altitude); a 2-D world is flown at its one altitude, its climbs being vertical.
    """
    frame = LocalFrame(plan.home)
    pad_e, pad_n, _ = launch_point(plan.mission, frame)
    world = scenario.world
    pad = (pad_e, pad_n, float(scenario.start[2]) if world.dimensions == 3 else 0.0)

    def ground(e: float, n: float) -> float:
        return float(world.terrain.height_at(e, n)) if world.has_ground else 0.0

    route, _ = mission_route(plan.mission, plan.firmware, frame, pad, rtl_alt_m, terrain=ground)
    if world.dimensions == 2:
        route[:, 2] = world.altitude_m
        keep = np.r_[True, np.any(np.abs(np.diff(route, axis=0)) > 1e-9, axis=1)]
        route = route[keep]
    return route


def _check_route(plan: MissionPlan, scenario: Scenario, args: argparse.Namespace) -> None:
    """Refuse a mission whose flown route the independent validator rejects.

    The validator accepted the planned path, but the mission flies more than the path: the
    climb to ``--takeoff-alt`` and an ``--end rtl`` return home (climbing to the vehicle's return
    altitude first, ``rtl_alt_of``) are the options', and a climb to 200 m under a 45 m ceiling,
    or a return through a building, must not be exported. The range and the longest leg are the
    planned path's (checked above, the range with its reserve).
    """
    rtl_alt_m, rtl_source = rtl_alt_of(scenario, args)
    chosen = [f"--takeoff-alt {args.takeoff_alt:g}"] if args.takeoff_alt is not None else []
    chosen += [f"--end {args.end}"] if args.end != "land" else []
    chosen += [rtl_source] if args.end == "rtl" else []  # where the return altitude came from
    listed = f"{', '.join(chosen[:-1])} and {chosen[-1]}" if len(chosen) > 1 else "".join(chosen)
    where = f"the mission's route (with {listed})" if chosen else "the mission's route"
    problem = _route_problem(plan, scenario, args.end, rtl_alt_m)
    if problem is None:
        return
    message = f"{scenario.source}: {where} is not valid: {problem}"
    if chosen:  # the options made it so: bad input
        raise InputError(message)
    raise PlanningError(message)


def _route_problem(plan: MissionPlan, scenario: Scenario, end: str, rtl_alt_m: float) -> str | None:
    """Why the independent validator rejects the route ``plan``'s items fly (an RTL returning at
    ``rtl_alt_m``), or None when it accepts it."""
    from ..safety.validator import PathLimits, validate_path  # not at import: `plan --help` stays light

    v = scenario.vehicle
    world = scenario.world
    if world.dimensions == 2 and end == "rtl" and rtl_alt_m > world.altitude_m + POSITION_TOL_M:
        # The route below flattens a 2-D world's vertical climbs, but this way home would be flown
        # level above the one altitude the world describes, where the flown-track check (which
        # holds a 2-D track to that altitude) would reject it.
        return (f"the vehicle would fly home at {rtl_alt_m:g} m, above this 2-D world's altitude_m "
                f"{world.altitude_m:g} m (--rtl-alt {world.altitude_m:g} or lower returns at it)")
    limits = PathLimits(v.safety_margin_m, v.min_agl_m, v.max_agl_m, math.inf)
    report = validate_path(mission_route_enu(plan, scenario, rtl_alt_m), world, limits)
    return None if report.ok else report.first()


def _firmware_name(firmware: Firmware) -> str:
    return "ArduPilot" if firmware is Firmware.ARDUPILOT else "PX4"


@dataclass
class VehicleCheck:
    """``plan --upload``'s check of the mission as the link will send it (``upload_plan(check=...)``),
    run once the vehicle's heartbeat has named its firmware and before any item is sent.

    An RTL with no ``--rtl-alt`` and no ``vehicle.rtl_alt_m`` was checked at ``--firmware``'s
    default return altitude, but the link converts the items for a vehicle of the other firmware,
    and that vehicle climbs to its own default (PX4's 60 m, not ArduPilot's 15 m), which nobody
    checked. So for such a vehicle the route and the range are checked again at its default; a
    failure is InputError (exit 2: the options do not match the vehicle, as a terrain frame sent
    to PX4 is), and nothing is uploaded. A given return altitude is the vehicle's on either
    firmware, and the export checked it: nothing to do then."""

    scenario: Scenario
    path: np.ndarray
    args: argparse.Namespace
    link: str  # the connection, for the message
    rechecked: MissionBudget | None = None  # the range at the vehicle's default, once its return passed there
    rechecked_rtl_alt_m: float | None = None  # that default

    def __call__(self, plan: MissionPlan) -> None:
        args, scenario = self.args, self.scenario
        checked = Firmware(args.firmware)
        if (args.end != "rtl" or plan.firmware is checked or args.rtl_alt is not None
                or scenario.vehicle.rtl_alt_m is not None):
            return
        theirs = argparse.Namespace(**{**vars(args), "firmware": plan.firmware.value})
        rtl_alt_m, _ = rtl_alt_of(scenario, theirs)
        problem = _route_problem(plan, scenario, args.end, rtl_alt_m)
        budget = _budget(scenario, np.asarray(self.path, dtype=float), theirs, rtl_alt_m)
        if problem is not None:
            problem = f"its route is not valid: {problem}"
        else:
            try:
                check_budget(budget)  # the climb to a higher return altitude and back down costs range
            except PlanningError as exc:
                problem = f"the {exc}"
        if problem is not None:
            ours, vehicle = _firmware_name(checked), _firmware_name(plan.firmware)
            raise InputError(
                f"{self.link}: the vehicle is {vehicle} (its heartbeat), but the mission's RTL return was checked "
                f"at {ours}'s default {RTL_PARAMETER[checked]} = {DEFAULT_RTL_ALT_M[checked]:g} m; at {vehicle}'s "
                f"default {RTL_PARAMETER[plan.firmware]} = {rtl_alt_m:g} m {problem}; nothing was uploaded (plan "
                f"with --firmware {plan.firmware.value}, or give the vehicle's return altitude with --rtl-alt M "
                "or vehicle.rtl_alt_m)")
        self.rechecked, self.rechecked_rtl_alt_m = budget, rtl_alt_m

    def summary(self) -> dict[str, Any]:
        """What was checked again for the vehicle (``plan``'s upload summary), or {}."""
        if self.rechecked is None:
            return {}
        return {"rtl_alt_m": self.rechecked_rtl_alt_m, "length_m": self.rechecked.length_m,
                "required_m": self.rechecked.required_m, "flight_time_s": self.rechecked.flight_time_s}


def export_summary(export: Export, args: argparse.Namespace) -> dict[str, Any]:
    b = export.budget
    return {
        "firmware": export.plan.firmware.value, "frame": args.frame, "end": args.end, "fence": bool(args.fence),
        "items": len(export.plan.mission), "fence_items": len(export.plan.fence),
        "length_m": b.length_m, "climb_m": b.climb_m, "descent_m": b.descent_m,
        "flight_time_s": b.flight_time_s, "required_m": b.required_m, "available_m": b.available_m,
        "reserve": b.reserve, "rtl_alt_m": export.rtl_alt_m if args.end == "rtl" else None,
    }
