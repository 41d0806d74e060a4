"""``fly --connect CONN [--scenario S]`` (and ``plan --upload CONN --fly``): fly the stored mission;
with a scenario the independent validator checks the flown track (ENU around its home) against its
world: exit 1 when it rejects the track, with the first violation."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any, TextIO

import numpy as np

from ..errors import InputError
from ..geo.frames import Home, LocalFrame
from ..mission.items import Firmware
from ..mission.route import fill_gaps, launch_point, mission_route
from ..safety.validator import validate_path
from ..scenario.load import load_scenario
from ..scenario.model import Scenario
from .args import rtl_altitude
from .exit_codes import ExitCode
from .link_cmd import _Bar, _options, add_link_arguments, upload
from .sim_cmd import embedded_args
from .study import limits_of

DEFAULT_TIME_LIMIT_S = 600.0
SAME_POINT_M = 0.02  # samples this close are one point; a sample this close to a chord lies on it


def add_parser(sub) -> None:
    p = sub.add_parser("fly", help="arm, start the vehicle's mission, follow it, and check the flown track")
    add_link_arguments(p)
    p.add_argument("--scenario", help="scenario file: check the flown track against its world")
    p.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT_S, metavar="S", help="give up after S s")
    p.add_argument("--rtl-alt", type=rtl_altitude, metavar="M",
                   help="the vehicle's RTL return altitude above where it arms, for the route an RTL flies "
                        "(default: the scenario's vehicle.rtl_alt_m, else the firmware's default, 15 m "
                        "ArduPilot, 60 m PX4)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> ExitCode:
    if args.connect.kind == "sim":
        raise InputError("fly --connect sim: an embedded mock vehicle starts with no mission; use "
                         "`plan SCENARIO --upload sim --fly`, or run `sim --listen` and upload to it first")
    if not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise InputError(f"--time-limit {args.time_limit}: must be a number of seconds > 0")
    scenario = load_scenario(args.scenario) if args.scenario else None
    rtl_alt_m = args.rtl_alt if args.rtl_alt is not None else scenario.vehicle.rtl_alt_m if scenario else None
    summary = fly(args, stderr, scenario, args.time_limit, rtl_alt_m)
    stdout.write(json.dumps(summary) + "\n" if args.json else fly_line(summary) + "\n")
    problem = fly_problem(summary)
    stderr.write(f"error: {problem}\n" if problem else "")
    return ExitCode.FAILED if problem else ExitCode.OK


def fly(args: argparse.Namespace, stderr: TextIO, scenario: Scenario | None, time_limit_s: float,
        rtl_alt_m: float | None = None) -> dict[str, Any]:
    """Fly on ``args.connect`` (a real link); the summary, or LinkError. ``rtl_alt_m``: the
    vehicle's RTL return altitude (None: its firmware's default), for the route an RTL flies."""
    from ..link.fly import fly_mission
    from ..link.pymavlink_transport import PymavlinkTransport

    if args.backend != "pymavlink":
        raise InputError("fly works with --backend pymavlink only")
    conn = args.connect
    bar = _Bar(stderr)
    transport = PymavlinkTransport.open(conn, signing_key=args.signing_key)
    try:
        report = fly_mission(transport, _options(args), time_limit_s=time_limit_s, progress=bar, name=conn.text)
    finally:
        bar.close()
        transport.close()
    summary: dict[str, Any] = {"connection": conn.text, "seconds": round(report.seconds, 3), "samples": len(
        report.samples), "reached": list(report.reached), "landed": report.landed, "outcome": report.message}
    if scenario is not None:
        track, off_m, off_at_s = track_enu(report.samples, scenario.home, report.items, report.firmware, rtl_alt_m)
        summary.update(check_track(track, scenario), max_offset_m=round(off_m, 3), max_offset_at_s=round(off_at_s, 1))
    return summary


def upload_and_fly(plan, scenario: Scenario, args: argparse.Namespace, stderr: TextIO,
                   time_limit_s: float, rtl_alt_m: float | None = None,
                   check=None) -> tuple[dict[str, Any], dict[str, Any]]:
    """``plan --upload CONN --fly``: upload and verify (``check``: as ``link_cmd.upload``), then fly
    on the same link (for ``sim`` the same embedded mock); an RTL returns at ``rtl_alt_m``, the one
    the export checked, or None: the default of the firmware the heartbeat names, which ``check``
    checked for a vehicle of the other one; (upload summary, fly summary), or LinkError."""
    if args.connect.kind != "sim":
        return upload(plan, args, stderr, check), fly(args, stderr, scenario, time_limit_s, rtl_alt_m)
    # The mock stands where the mission takes off, as a vehicle would be put on the start pad.
    pad = launch_point(plan.mission, LocalFrame(plan.home))
    with embedded_args(args, stderr, firmware=plan.firmware, home=plan.home, pad_enu=pad,
                       rtl_alt_m=rtl_alt_m) as sim_args:
        up = upload(plan, sim_args, stderr, check)
        flown = fly(sim_args, stderr, scenario, time_limit_s, rtl_alt_m)
    sim = {"connection": f"{args.connect.text} (embedded mock vehicle, no hardware)", "simulated": True}
    return {**up, **sim}, {**flown, **sim}


def track_enu(samples, home: Home, items=(), firmware: Firmware = Firmware.ARDUPILOT,
              rtl_alt_m: float | None = None) -> tuple[np.ndarray, float, float]:
    """Samples -> (N, 3) ENU around ``home``, with the mission's corners put in where telemetry
    skipped them (``mission.route.fill_gaps``, an RTL returning at ``rtl_alt_m``, None: the
    firmware's default); repeats and collinear points dropped (a vertical climb is one leg). Also
    the largest distance of a sample from the mission's route and when (seconds into the flight)."""
    if not samples:
        return np.zeros((0, 3)), 0.0, 0.0  # the validator says what is wrong with that
    s = np.asarray([row[1:4] for row in samples], dtype=float)
    frame = LocalFrame(home)
    enu = frame.to_enu(s[:, 0] / 1e7, s[:, 1] / 1e7, s[:, 2] / 1000.0)
    # Telemetry may begin after the climb has: then the take-off is from under the TAKEOFF item.
    pad = tuple(enu[0]) if abs(enu[0][2]) <= PAD_RADIUS_M else launch_point(items, frame)
    route, known = mission_route(items, firmware, frame, pad, rtl_alt_m)
    pts, offsets = fill_gaps(enu, route, known)
    worst = int(np.argmax(offsets))
    kept = [pts[0]]
    for p in pts[1:]:
        if np.linalg.norm(p - kept[-1]) < SAME_POINT_M:
            continue
        kept[-1:] = [p] if len(kept) >= 2 and _on_line(kept[-2], kept[-1], p) else [kept[-1], p]
    return np.asarray(kept), float(offsets[worst]), float(samples[worst][0])


def _on_line(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
    """b lies on the segment a->c, within SAME_POINT_M (exactly, for a vertical leg)."""
    if a[0] == b[0] == c[0] and a[1] == b[1] == c[1]:
        return (a[2] - b[2]) * (b[2] - c[2]) >= 0
    if (a[0], a[1]) == (b[0], b[1]) or (b[0], b[1]) == (c[0], c[1]):
        return False  # keep the exact ends of a vertical leg
    d = c - a
    if not np.any(d):
        return False  # out to b and back: b is a turning point
    t = float(np.dot(b - a, d) / np.dot(d, d))
    return 0.0 < t < 1.0 and float(np.linalg.norm(a + t * d - b)) < SAME_POINT_M


PAD_RADIUS_M = 0.3  # samples this close (horizontally) to the first or last one are over the pad


def over_the_pads(track: np.ndarray, scenario: Scenario) -> np.ndarray:
    """The track with its take-off climb and landing descent as exact vertical legs.

    The planner and the validator exempt a vertical first and last leg over the pad from the
    clearance above ground; sampled telemetry (5 Hz, maybe lossy) never has one, so the leading
    and trailing samples over the pads become one vertical leg each (to their highest sample). A
    2-D world's bounds hold only its one altitude: there the check is of the cruise at that
    altitude, the pad legs being vertical by construction.
    """
    if len(track) < 3:
        return track
    def pad_end(points: np.ndarray) -> int:
        d = np.hypot(points[:, 0] - points[0, 0], points[:, 1] - points[0, 1])
        far = np.flatnonzero(d > PAD_RADIUS_M)
        return int(far[0]) if far.size else len(points)
    a = pad_end(track)
    b = len(track) - pad_end(track[::-1])
    if a >= b:  # never left the pad
        return track
    climb, cruise, descent = track[:a], track[a:b], track[b:]
    if scenario.world.dimensions == 2:
        alt = scenario.world.altitude_m
        ends = [np.r_[climb[0, :2], alt]] if len(climb) else []
        tails = [np.r_[descent[-1, :2], alt]] if len(descent) else []
        body = np.vstack([*ends, cruise, *tails])
        off = np.abs(body[:, 2] - alt)
        body[off <= PAD_RADIUS_M, 2] = alt  # the cruise is flown at the world's altitude, to the sensor's noise
        return body
    head = [climb[0], np.r_[climb[0, :2], climb[:, 2].max()]] if len(climb) else []
    tail = [np.r_[descent[-1, :2], descent[:, 2].max()], descent[-1]] if len(descent) else []
    return np.vstack([*head, cruise, *tail])


def check_track(track: np.ndarray, scenario: Scenario) -> dict[str, Any]:
    limits = limits_of(scenario)
    flown = over_the_pads(track, scenario)
    report = validate_path(flown, scenario.world, limits)
    num = {k: None if not math.isfinite(x) else round(float(x), 3) for k, x in (
        ("length_m", report.length_m), ("min_solid_clearance_m", report.min_solid_clearance_m),
        ("min_ground_clearance_m", report.min_ground_clearance_m),
        ("start_miss_m", distance_to_track(scenario.start, flown)),
        ("goal_miss_m", distance_to_track(scenario.goal, flown)))}
    return {**num, "op_range_m": limits.op_range_m, "safety_margin_m": limits.safety_margin_m,
            "validation": {"ok": report.ok, "violations": [v.message for v in report.violations]}}


def distance_to_track(point, track: np.ndarray) -> float:
    """How close the track (a polyline) comes to ``point``."""
    p = np.asarray(point, dtype=float)
    if len(track) == 1:
        return float(np.linalg.norm(track[0] - p))
    a, d = track[:-1], np.diff(track, axis=0)
    dd = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * d - p, axis=1)))


def fly_problem(summary: dict[str, Any]) -> str:
    """'' unless the validator rejected the flown track (its first violation), the track missed the
    scenario's start or goal, or the vehicle strayed from its mission's route, by more than the
    safety margin: the gaps between samples are filled with that route, so past the margin the
    track between them is not known well enough."""
    v = summary.get("validation")
    if v is None:
        return ""
    if not v["ok"]:
        more = f" (and {len(v['violations']) - 1} more)" if len(v["violations"]) > 1 else ""
        return f"the flown track is not valid: {v['violations'][0]}{more}"
    off_m, margin_m = summary.get("max_offset_m", 0.0), summary["safety_margin_m"]
    # Clear of everything but short of the goal (the partial mission a refused upload leaves
    # behind, say): that flight did not fly the scenario.
    for key, what in (("start_miss_m", "start"), ("goal_miss_m", "goal")):
        miss_m = summary.get(key)
        if miss_m is None or miss_m > margin_m:
            shown = "?" if miss_m is None else f"{miss_m:.2f}"
            return (f"the flight missed the scenario's {what}: the track came no closer than {shown} m to it, "
                    f"more than the safety margin ({margin_m:g} m)")
    if off_m > margin_m:
        return (f"the vehicle was {off_m:.2f} m off its mission's route at {summary['max_offset_at_s']:.1f} s, more "
                f"than the safety margin ({margin_m:g} m): between its samples the flown track is not known")
    return ""


def fly_line(s: dict[str, Any]) -> str:
    line = (f"flew on {s['connection']} in {s['seconds']:.1f} s: {s['outcome']}; {s['samples']} positions, "
            f"reached items {', '.join(map(str, s['reached'])) or 'none'}")
    if "validation" not in s:
        return line
    clear = ", ".join(f"{s[f'min_{k}_clearance_m']:.3f} m to {w}" for k, w in (("solid", "solids"), ("ground", "ground"))
                      if s[f"min_{k}_clearance_m"] is not None)
    return (line + f"; flown {s['length_m']:.2f} m of {s['op_range_m']:g} m range, at most {s['max_offset_m']:.2f} m "
            f"off the mission's route, {clear or 'no solids'} (margin "
            f"{s['safety_margin_m']:g} m), validator {'accepts' if s['validation']['ok'] else 'REJECTS'} the track")
