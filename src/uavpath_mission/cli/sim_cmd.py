"""``uavpath-mission sim --listen CONN``: a mock ArduPilot or PX4 vehicle on a real link, with faults.

Runs until interrupted (Ctrl-C: exit 130) or for ``--duration`` seconds. Prints one line when it
starts and one per finished transfer or fault played. Also home of ``--upload sim`` /
``--connect sim`` (or ``sim:PROFILE``): ``embedded_link`` starts a mock in this process on a free
127.0.0.1 port for one command, so a whole job runs with no hardware, and says so.
"""

from __future__ import annotations

import argparse
import queue
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

from ..errors import InputError, LinkError
from ..geo.frames import Home
from ..link.connections import Connection
from ..mission.items import Firmware
from .args import connection_arg, positive_int, rtl_altitude, signing_key_arg
from .exit_codes import ExitCode

SIM = "sim"
FIRMWARE_NAME = {Firmware.ARDUPILOT: "ArduPilot", Firmware.PX4: "PX4"}
DEFAULT_HOME = Home(47.397742, 8.545594, 488.0)  # PX4 SITL's default home (Zurich)
MAX_CAPACITY = 65535  # MISSION_COUNT.count is a uint16
POLL_S = 0.1


def add_parser(sub) -> None:
    p = sub.add_parser("sim", help="run a mock vehicle (mission protocol, optional faults) until interrupted")
    p.add_argument("--listen", required=True, type=connection_arg, metavar="CONN",
                   help="where the vehicle talks, e.g. udpin:0.0.0.0:14550 (a ground station then connects "
                        "with udpout:HOST:14550) or udpout:HOST:PORT to a listening ground station")
    p.add_argument("--firmware", choices=[f.value for f in Firmware], default=Firmware.ARDUPILOT.value,
                   help="which firmware to behave like (default ardupilot)")
    p.add_argument("--profile", default="clean", metavar="NAME|FILE",
                   help="fault profile: a name from sitl_fixtures/ (clean, lossy-radio-20, lossy-radio-70, "
                        "flaky-nack, reboot-mid-upload, silent) or a .toml file (default clean)")
    p.add_argument("--require-signing", type=signing_key_arg, metavar="KEY",
                   help="MAVLink 2 signing: drop unsigned or wrongly signed packets (64 hex digits or a passphrase)")
    p.add_argument("--capacity", type=positive_int(0, MAX_CAPACITY), default=700, metavar="N",
                   help="items per list the vehicle stores (default 700)")
    p.add_argument("--home", type=_home, default=DEFAULT_HOME, metavar="LAT,LON,ALT",
                   help="home position, degrees and metres AMSL (default 47.397742,8.545594,488)")
    p.add_argument("--duration", type=_duration, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--rtl-alt", type=rtl_altitude, metavar="M",
                   help="RTL return altitude above where it arms (its RTL_ALT / RTL_RETURN_ALT; default the "
                        "firmware's: 15 m ArduPilot, 60 m PX4)")
    p.set_defaults(run=run)


def _home(text: str) -> Home:
    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT (degrees, degrees, metres), got {text!r}") from None
    try:
        return Home(lat, lon, alt)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _duration(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not 0.0 < v <= 86400.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 86400] s, got {text}")
    return v


def _vehicle_factory(firmware: Firmware, home: Home, capacity: int = 700, rtl_alt_m: float | None = None):
    from ..sim.vehicle import MockVehicle

    return lambda: MockVehicle(firmware=firmware, home=home, capacity=capacity, rtl_alt_m=rtl_alt_m)


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> ExitCode:
    from ..sim.faults import load_profile  # the mock vehicle's modules only when one runs
    from ..sim.runner import MockRunner

    profile = load_profile(args.profile)
    firmware = Firmware(args.firmware)
    lines: queue.SimpleQueue[str] = queue.SimpleQueue()
    started = time.monotonic()
    runner = MockRunner(_vehicle_factory(firmware, args.home, args.capacity, args.rtl_alt), args.listen,
                        profile=profile, require_signing=args.require_signing, on_event=lines.put)
    runner.start()
    try:
        signed = ", signed links only" if args.require_signing is not None else ""
        stdout.write(f"mock {FIRMWARE_NAME[firmware]} vehicle on {args.listen.text} (profile {profile.name}: "
                     f"{profile.summary()}{signed})\n")
        stdout.flush()
        end = None if args.duration is None else started + args.duration
        while True:
            _drain(lines, stdout)
            if runner.error is not None:
                raise LinkError(f"mock vehicle on {args.listen.text} stopped: {runner.error}")
            now = time.monotonic()
            if end is not None and now >= end:
                break
            runner.join(POLL_S if end is None else max(0.0, min(POLL_S, end - now)))
    finally:
        runner.stop()
        _drain(lines, stdout)
    return ExitCode.OK


def _drain(lines: queue.SimpleQueue, stdout: TextIO) -> None:
    wrote = False
    while True:
        try:
            stdout.write(lines.get_nowait() + "\n")
            wrote = True
        except queue.Empty:
            break
    if wrote:
        stdout.flush()


# -- ``--upload sim`` / ``--connect sim``: an embedded mock for one command --------------------------

def is_sim(text: str) -> bool:
    """``sim`` or ``sim:PROFILE``: an embedded mock vehicle instead of a link."""
    s = text.strip().lower()
    return s == SIM or s.startswith(SIM + ":")


def sim_connection(text: str) -> Connection:
    """The placeholder Connection of ``sim[:PROFILE]`` (kind "sim"); the profile is checked now."""
    from ..sim.faults import load_profile

    profile = text.strip().partition(":")[2] or "clean"
    try:
        load_profile(profile)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return Connection(SIM, None, None, None, None, SIM, text.strip())


@contextmanager
def embedded_link(conn: Connection, *, firmware: Firmware, home: Home | None, stderr: TextIO,
                  signing: bytes | None = None, gcs_listens: bool = False,
                  speed: float = 1.0, pad_enu: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  rtl_alt_m: float | None = None) -> Iterator[Connection]:
    """``conn`` itself, or for ``sim[:PROFILE]`` a mock of ``firmware`` at ``home``, standing at
    ``pad_enu``, its RTL return altitude ``rtl_alt_m`` (None: the firmware's default), started in
    this process for the duration of the block, and the Connection that reaches it. Says so on
    ``stderr``."""
    if conn.kind != SIM:
        yield conn
        return
    from ..sim.faults import load_profile
    from ..sim.runner import embedded

    profile = load_profile(conn.text.partition(":")[2] or "clean")
    home = home if home is not None and (home.lat_deg, home.lon_deg) != (0.0, 0.0) else DEFAULT_HOME
    runner, gcs = embedded(firmware, home, profile=profile, require_signing=signing, gcs_listens=gcs_listens,
                           speed=speed, pad_enu=pad_enu, rtl_alt_m=rtl_alt_m)
    try:
        stderr.write(f"no hardware: {conn.text} is an embedded mock {FIRMWARE_NAME[firmware]} vehicle on "
                     f"{gcs.host}:{gcs.port} (profile {profile.name}: {profile.summary()})\n")
        yield gcs
    finally:
        runner.stop()


@contextmanager
def embedded_args(args: argparse.Namespace, stderr: TextIO, *, firmware: Firmware, home: Home | None = None,
                  pad_enu: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  rtl_alt_m: float | None = None) -> Iterator[argparse.Namespace]:
    """``args`` of a link command whose ``--connect``/``--upload`` is ``sim[:PROFILE]``, with the
    connection of a mock started for the block (signed with ``--signing-key`` if given; MAVSDK's
    backend listens, ours sends first)."""
    with embedded_link(args.connect, firmware=firmware, home=home, stderr=stderr, signing=args.signing_key,
                       gcs_listens=getattr(args, "backend", "pymavlink") == "mavsdk",
                       speed=getattr(args, "sim_speed", 1.0), pad_enu=pad_enu, rtl_alt_m=rtl_alt_m) as conn:
        yield argparse.Namespace(**{**vars(args), "connect": conn})
