"""``upload``, ``download`` and ``clear``: missions to and from a vehicle, verified.

Also used by ``plan SCENARIO --upload CONN``. Every command exits 0 only for what it checked:
an upload only when the vehicle's lists, downloaded back, equal what was sent.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from ..errors import InputError
from ..files import write_atomic
from ..geo.frames import Home
from ..link.connections import Connection
from ..link.machine import Timing
from ..mission import qgc_plan, wpl
from ..mission.items import Cmd, FenceCircle, FencePolygon, Firmware, MissionPlan
from .args import connection_arg, positive_int, signing_key_arg
from .exit_codes import ExitCode
from .show_cmd import read_mission_file
from .sim_cmd import embedded_args, is_sim, sim_connection

BACKENDS = ("pymavlink", "mavsdk")


def add_link_arguments(p: argparse.ArgumentParser, *, connect_flag: str = "--connect", required: bool = True,
                       firmware_flag: str | None = "--firmware") -> None:
    g = p.add_argument_group("link")
    g.add_argument(connect_flag, dest="connect", type=_connection, required=required, metavar="CONN",
                   help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, a serial device[,BAUD], or "
                        "MAVSDK's udp://, udpin://, udpout://, tcp://, serial://, or sim[:PROFILE] for an "
                        "embedded mock vehicle (no hardware)")
    g.add_argument("--signing-key", type=signing_key_arg, metavar="KEY",
                   help="MAVLink 2 signing: 64 hex digits, or a passphrase (hashed with SHA-256)")
    g.add_argument("--backend", choices=BACKENDS, default="pymavlink", help="protocol implementation")
    g.add_argument("--timeout", type=_seconds, default=Timing().timeout_s, metavar="S",
                   help="seconds to wait for an answer before a retry (default 1.5; raise it for slow radios)")
    g.add_argument("--retries", type=positive_int(0, 100), default=Timing().retries, metavar="N",
                   help="retries before giving up (default 5)")
    if firmware_flag is not None:
        g.add_argument(firmware_flag, dest="link_firmware", choices=[f.value for f in Firmware],
                       help="the vehicle's firmware (default: from its heartbeat, else the file's)")
    else:
        p.set_defaults(link_firmware=None)


def add_parsers(sub) -> None:
    up = sub.add_parser("upload", help="upload a .plan or .waypoints file and verify it by downloading it back")
    up.add_argument("file", type=Path)
    add_link_arguments(up)
    up.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    up.set_defaults(run=run_upload)
    down = sub.add_parser("download", help="download the vehicle's mission into a .plan or .waypoints file")
    add_link_arguments(down)
    down.add_argument("-o", "--output", type=Path, required=True, metavar="FILE")
    down.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    down.set_defaults(run=run_download)
    clr = sub.add_parser("clear", help="clear the vehicle's mission, fence and rally points, and check")
    add_link_arguments(clr)
    clr.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    clr.set_defaults(run=run_clear)


def _connection(text: str) -> Connection:
    if is_sim(text):
        return sim_connection(text)
    return connection_arg(text)


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(v) and 0.05 <= v <= 600.0):
        raise argparse.ArgumentTypeError(f"must be in [0.05, 600] s, got {text}")
    return v


def _options(args: argparse.Namespace):
    from ..link.operations import LinkOptions

    timing = Timing(timeout_s=args.timeout, item_timeout_s=min(args.timeout, Timing().item_timeout_s * args.timeout
                                                               / Timing().timeout_s), retries=args.retries)
    firmware = Firmware(args.link_firmware) if args.link_firmware else None
    return LinkOptions(timing=timing, firmware=firmware)


class _Bar:
    """``phase [####....] done/total`` on a terminal; nothing otherwise."""

    def __init__(self, stream: TextIO):
        self.stream = stream
        self.enabled = hasattr(stream, "isatty") and stream.isatty()
        self.shown = False

    def __call__(self, phase: str, done: int, total: int) -> None:
        if self.enabled and total:
            filled = int(30 * done / total)
            self.stream.write(f"\r{phase:<16} [{'#' * filled}{'.' * (30 - filled)}] {done}/{total}")
            self.stream.flush()
            self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")


def _flavour_fallback(args: argparse.Namespace) -> bool:
    """Whether a vehicle whose heartbeat names neither ArduPilot nor PX4 takes the mission's own
    flavour, on both backends (``upload --firmware`` decides before this): for ``upload FILE`` the
    file's, yes; for ``plan`` only when its ``--firmware`` was given, its default being no word on
    the vehicle (``plan`` sets ``firmware_given``; ``upload`` has no such option). Else refused."""
    return getattr(args, "firmware_given", True)


def upload(plan: MissionPlan, args: argparse.Namespace, stderr: TextIO,
           check: Callable[[MissionPlan], None] | None = None) -> dict[str, Any]:
    """Upload ``plan`` over ``args.connect`` and verify it; the summary, or LinkError. ``check``:
    run on the plan as it will be sent, once the vehicle's firmware is known (``upload_plan``)."""
    if args.connect.kind == "sim":  # an embedded mock vehicle instead of a link
        firmware = Firmware(args.link_firmware) if args.link_firmware else plan.firmware
        with embedded_args(args, stderr, firmware=firmware, home=plan.home if plan.home_known else None) as sim_args:
            summary = upload(plan, sim_args, stderr, check)
        return {**summary, "connection": f"{args.connect.text} (embedded mock vehicle, no hardware)",
                "simulated": True}
    conn = args.connect
    if args.backend == "mavsdk":
        from ..link.mavsdk_link import upload_plan_mavsdk

        if args.signing_key is not None:
            raise InputError("--signing-key works with --backend pymavlink only")
        report = upload_plan_mavsdk(conn, plan, firmware=Firmware(args.link_firmware) if args.link_firmware else None,
                                    fallback=plan.firmware if _flavour_fallback(args) else None,
                                    timeout_s=args.timeout * (args.retries + 1), name=conn.text, check=check)
        return {"connection": conn.text, "backend": "mavsdk", "firmware": report.firmware.value,
                "verified": report.counts}
    from ..link.operations import upload_plan
    from ..link.pymavlink_transport import PymavlinkTransport

    bar = _Bar(stderr)
    transport = PymavlinkTransport.open(conn, signing_key=args.signing_key)
    try:
        report = upload_plan(transport, plan, _options(args), name=conn.text, progress=bar, check=check,
                             flavour_fallback=_flavour_fallback(args))
    finally:
        bar.close()
        transport.close()
    return {"connection": conn.text, "backend": "pymavlink", "firmware": report.vehicle.firmware.value,
            "vehicle": {"system_id": report.vehicle.system_id, "autopilot": report.vehicle.autopilot},
            "signed": args.signing_key is not None, "verified": report.counts, "seconds": round(report.seconds, 3)}


def run_upload(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> ExitCode:
    plan = read_mission_file(args.file, Firmware(args.link_firmware) if args.link_firmware else Firmware.ARDUPILOT)
    items = plan.mission[1:] if plan.firmware is Firmware.ARDUPILOT else plan.mission  # without home
    if not (items or plan.fence or plan.rally):
        # Empty lists are not sent, so the vehicle would keep its old mission under a "verified".
        raise InputError(f"{args.file}: no mission, fence or rally items to upload (the vehicle would keep "
                         "what it holds; `clear` empties it)")
    summary = upload(plan, args, stderr)
    _report(stdout, args.json, summary, f"uploaded and verified {_counts(summary['verified'])} on {args.connect.text} "
                                        f"({summary['firmware']})")
    return ExitCode.OK


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{n} {k} items" for k, n in counts.items()) or "nothing"


def _report(stdout: TextIO, as_json: bool, summary: dict[str, Any], line: str) -> None:
    stdout.write(json.dumps(summary) + "\n" if as_json else line + "\n")


OUTPUT_SUFFIXES = (".plan", ".waypoints")


def check_output(path: Path) -> str:
    """The suffix of a download's ``-o`` file; InputError for one we cannot write, before connecting."""
    suffix = path.suffix.lower()
    if suffix not in OUTPUT_SUFFIXES:
        raise InputError(f"-o {path}: the file must end in .plan or .waypoints")
    if path.is_dir():
        raise InputError(f"-o {path}: is a directory; name a file ending in .plan or .waypoints")
    parent = next((p for p in path.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise InputError(f"-o {path}: {parent} is not a directory")
    return suffix


def run_download(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> ExitCode:
    suffix = check_output(args.output)
    if args.connect.kind == "sim":
        with embedded_args(args, stderr, firmware=Firmware(args.link_firmware or "ardupilot")) as sim_args:
            return run_download(sim_args, stdout, stderr)
    conn = args.connect
    if args.backend == "mavsdk":
        from ..link.mavsdk_link import download_plan_mavsdk

        # As the pymavlink path: --firmware decides, else the vehicle's heartbeat (one naming neither
        # is refused); the firmware decides whether mission item 0 is the home (_plan_of).
        firmware, lists, home_position = download_plan_mavsdk(
            conn, firmware=Firmware(args.link_firmware) if args.link_firmware else None,
            timeout_s=args.timeout * (args.retries + 1), name=conn.text)
    else:
        from ..link.operations import download_plan
        from ..link.pymavlink_transport import PymavlinkTransport

        transport = PymavlinkTransport.open(conn, signing_key=args.signing_key)
        try:
            vehicle, lists, home_position = download_plan(transport, _options(args), name=conn.text)
        finally:
            transport.close()
        firmware = vehicle.firmware
    plan = _plan_of(lists, firmware, home_position)
    counts = {k: len(v) for k, v in lists.items()}
    summary = {"connection": conn.text, "firmware": firmware.value, "items": counts, "file": str(args.output)}
    if suffix == ".plan":
        write_atomic(args.output, qgc_plan.dumps(plan))
        home = "" if plan.home_known else " (no home was read, so plannedHomePosition is null, as QGC writes it)"
        _report(stdout, args.json, summary, f"downloaded {_counts(counts)} from {conn.text} into {args.output}{home}")
        return ExitCode.OK
    # Mission Planner writes row 0 from the home it knows and then the mission; it has no rows for
    # fence or rally. A file without a true home row would be one our readers (and an upload) refuse,
    # and one with a made-up home would be a lie, so without a home we write nothing and say why.
    if not plan.mission or not plan.home_known:
        if not plan.mission:
            why = "the vehicle holds no mission items, so there is " + (
                "nothing to write after the home row" if plan.home_known else "no home to write as row 0")
        else:
            why = (f"{firmware.value} keeps home out of its mission, and the vehicle did not send its "
                   "HOME_POSITION, so no home was read")
        stderr.write(f"error: {conn.text}: {why}: {args.output} not written (a .waypoints file starts with the "
                     f"home row; -o FILE.plan keeps what was downloaded)\n")
        return ExitCode.FAILED
    write_atomic(args.output, wpl.dumps(plan))
    lost = {k: counts[k] for k in ("fence", "rally") if counts.get(k)}
    summary["saved"] = {"mission": counts["mission"], "fence": 0, "rally": 0}
    summary["not_saved"] = {"fence": counts.get("fence", 0), "rally": counts.get("rally", 0)}
    line = f"downloaded {_counts(counts)} from {conn.text}; saved the {counts['mission']} mission items into {args.output}"
    if lost:
        line += (f"; {' and '.join(f'{n} {k}' for k, n in lost.items())} items were NOT saved: .waypoints cannot hold "
                 "fence or rally items (use -o FILE.plan to keep them)")
    _report(stdout, args.json, summary, line)
    return ExitCode.OK


def _plan_of(lists, firmware: Firmware, home_position=None) -> MissionPlan:
    """A MissionPlan of downloaded lists; home from ArduPilot's item 0, else from the vehicle's
    HOME_POSITION (``home_position``, a ``link.messages.HomePosition``), else not known."""
    mission = tuple(lists.get("mission", ()))
    home, home_known = qgc_plan.UNKNOWN_HOME, False
    if firmware is Firmware.ARDUPILOT and mission:
        home, home_known = Home(mission[0].lat_deg, mission[0].lon_deg, mission[0].z), True
    elif home_position is not None:
        try:
            home = Home(home_position.lat_deg, home_position.lon_deg, home_position.alt_amsl_m)
            home_known = True
        except InputError:  # a latitude or longitude out of range: not a home
            pass
    fence = tuple(lists.get("fence", ()))
    circles, polygons, vertices = [], [], []
    for it in fence:  # the shapes a .plan geoFence stores, back from the vertex and circle items
        if it.command in (Cmd.NAV_FENCE_CIRCLE_INCLUSION, Cmd.NAV_FENCE_CIRCLE_EXCLUSION):
            circles.append(FenceCircle(it.lat_deg, it.lon_deg, it.param1, it.command == Cmd.NAV_FENCE_CIRCLE_INCLUSION))
        elif it.command in (Cmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, Cmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            vertices.append((it.lat_deg, it.lon_deg))
            if len(vertices) == int(it.param1):
                polygons.append(FencePolygon(tuple(vertices), it.command == Cmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION))
                vertices = []
    return MissionPlan(firmware=firmware, home=home, mission=mission, fence=fence,
                       rally=tuple(lists.get("rally", ())), fence_circles=tuple(circles),
                       fence_polygons=tuple(polygons), home_known=home_known)


def run_clear(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> ExitCode:
    if args.connect.kind == "sim":
        with embedded_args(args, stderr, firmware=Firmware(args.link_firmware or "ardupilot")) as sim_args:
            return run_clear(sim_args, stdout, stderr)
    conn = args.connect
    if args.backend == "mavsdk":
        from ..link.mavsdk_link import clear_mavsdk

        # The firmware only decides whether one mission item left is ArduPilot's home; not known
        # (MAVSDK says GENERIC), none is excused, and none is claimed (null).
        firmware = clear_mavsdk(conn, firmware=Firmware(args.link_firmware) if args.link_firmware else None,
                                timeout_s=args.timeout * (args.retries + 1), name=conn.text)
    else:
        from ..link.operations import clear
        from ..link.pymavlink_transport import PymavlinkTransport

        transport = PymavlinkTransport.open(conn, signing_key=args.signing_key)
        try:
            firmware = clear(transport, _options(args), name=conn.text).firmware
        finally:
            transport.close()
    _report(stdout, args.json, {"connection": conn.text, "cleared": True,
                                "firmware": firmware.value if firmware is not None else None},
            f"cleared and checked {conn.text}")
    return ExitCode.OK

