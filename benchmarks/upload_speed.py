"""Issue 7, item 4: how fast our mission client uploads, side by side with MAVSDK's C++ client.

    .venv/bin/python benchmarks/upload_speed.py [--repeats 5] [--sizes 10,100,1000]
        [--profiles clean,lossy-radio-20] [--firmware ardupilot|px4|both] [--clients ours,mavsdk]
        [--no-cprofile] [--no-what-if] [--what-if-lossy-items 100] [--raw PICKLE]
        [--out benchmarks/upload_speed/RESULTS.md]

Both clients upload the same 10-, 100- and 1000-item missions (``MissionPlan`` / ``MissionItem``
built here) to the mock vehicle (``sim.runner.embedded``) over UDP on 127.0.0.1, on a clean link
and through the 20 % loss profile (``sitl_fixtures/lossy-radio-20.toml``), and writes the medians
to ``benchmarks/upload_speed/RESULTS.md``.

* Ours: ``link.operations.upload_plan`` on a ``PymavlinkTransport``, as ``uavpath-mission upload``
  runs it (default ``LinkOptions``: 1.5 s timeout, 0.25 s item timeout, 5 retries). One call gives
  both numbers: "upload" ends at the last progress callback of the upload phase (the final
  MISSION_ACK, or the last give-up of the last attempt), "upload + verify" when ``upload_plan``
  returns (the mission downloaded back and compared).
* MAVSDK: mavsdk 4.1.0's ``MissionRaw.upload_mission`` (its C++ ``MavlinkMissionTransferClient``)
  and, for the verify column, ``download_mission`` + ``operations.compare``. mavsdk 4.x is the
  native binding: the C++ library (``libcmavsdk.so``) runs inside this process through ctypes;
  there is no separate ``mavsdk_server`` process to start in this version.

Fairness. Every run gets a fresh mock (new port, empty lists) of the same firmware and profile,
and a fresh client (transport, or ``Mavsdk`` instance). Untimed for both: starting the mock,
opening the link (``PymavlinkTransport.open`` / ``Mavsdk()`` + ``add_any_connection``), waiting
for the vehicle's heartbeat (our ``find_vehicle`` inside ``upload_plan``: timing starts when the
first vehicle HEARTBEAT is received; MAVSDK's ``first_autopilot``), creating the ``MissionRaw``
plugin and converting the items to mavsdk's type. The ground station listens (``udpin``) and the
mock sends (``udpout``) for both, as ``embedded(..., gcs_listens=True)`` sets up. Repeat ``r``
of a lossy profile uses seed ``profile.seed + r`` for both clients, and the two clients swap
order every repeat. A run counts only if the mock holds exactly the items sent afterwards
(``MissionItem.same_as`` on ``runner.server.lists``); failures are counted, never timed. The
mock's capacity is max(700, the largest size): its default of 700 would refuse 1000 items.

Where the mock runs (``--mock``). By default in a spawned process of its own (``RemoteMock``), as a
vehicle is never inside its ground station: neither client shares anything with it. ``--mock
thread`` runs it as ``embedded`` does in the tests, a thread of this process (``LocalMock``).
There MAVSDK's client runs in C++ threads outside the GIL while ours takes turns with the mock for
it, which costs ours 9-18 % (measured: the clean what-if below times both placements).

"Where the time goes" comes from the same runs (wall and CPU clocks of both threads, the
timestamps of the mission traffic), from one cProfile'd clean upload of ours (both threads), and
from "what-if" runs that measure the suggested fixes without touching ``src/``: the mock in the
other placement, and a shorter upload timeout through ``LinkOptions``. (An earlier what-if, the
mock's per-item MISSION_CURRENT patched out, was adopted in ``sim/vehicle.py``.) ``--raw`` keeps
every run in a pickle as it goes; ``--report-from`` rewrites the report from one.
"""

from __future__ import annotations

import argparse
import cProfile
import ctypes
import datetime as dt
import importlib.metadata
import itertools
import multiprocessing as mp
import os
import pickle
import platform
import pstats
import statistics
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import SimpleNamespace

from uavpath_mission.errors import LinkError
from uavpath_mission.geo.frames import Home
from uavpath_mission.link.connections import parse_connection
from uavpath_mission.link.machine import Timing
from uavpath_mission.link.messages import (
    MAV_TYPE_GCS,
    Heartbeat,
    MissionAck,
    MissionCount,
    MissionItemInt,
    MissionRequest,
    MissionRequestInt,
    MissionRequestList,
)
from uavpath_mission.link.operations import TRANSFER_ATTEMPTS, LinkOptions, compare, upload_plan
from uavpath_mission.link.pymavlink_transport import PymavlinkTransport
from uavpath_mission.mission.convert import home_item
from uavpath_mission.mission.items import Cmd, Firmware, Frame, MissionItem, MissionPlan, deg_to_e7
from uavpath_mission.sim.faults import CLEAN, FaultProfile, load_profile
from uavpath_mission.sim.ports import free_udp_port
from uavpath_mission.sim.runner import JOIN_S, MockRunner, embedded
from uavpath_mission.sim.vehicle import MockVehicle

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "benchmarks" / "upload_speed" / "RESULTS.md"
HOME = Home(47.397742, 8.545594, 488.0)
GOAL_1000_CLEAN_S = 2.0
GOAL_RATIO = 2.0
STALL_S = 0.2  # a gap in the mission traffic longer than this is a wait for a retry timer
PROTOCOL = (MissionItemInt, MissionRequest, MissionRequestInt, MissionAck, MissionCount, MissionRequestList)
HEARTBEAT_TIMEOUT_S = 10.0
ATTEMPTS = TRANSFER_ATTEMPTS  # MAVSDK's "≤ N calls" column: as many attempts as upload_plan makes


# -- missions ------------------------------------------------------------------------------------

def build_plan(firmware: Firmware, n: int) -> MissionPlan:
    """``n`` items on the wire: [ArduPilot's home], TAKEOFF, a lawnmower of WAYPOINTs, RTL."""
    if n < 3:
        raise ValueError("a benchmark mission has at least 3 items")
    empty = MissionPlan(firmware=firmware, home=HOME, mission=())
    items: list[MissionItem] = [home_item(empty)] if firmware is Firmware.ARDUPILOT else []
    lat0, lon0 = deg_to_e7(HOME.lat_deg), deg_to_e7(HOME.lon_deg)
    items.append(MissionItem(seq=len(items), frame=Frame.GLOBAL_RELATIVE_ALT, command=Cmd.NAV_TAKEOFF,
                             x=lat0, y=lon0, z=30.0))
    k = 0
    while len(items) < n - 1:
        row, col = divmod(k, 20)
        col = col if row % 2 == 0 else 19 - col  # lawnmower: every other row backwards
        items.append(MissionItem(seq=len(items), frame=Frame.GLOBAL_RELATIVE_ALT, command=Cmd.NAV_WAYPOINT,
                                 param2=0.5, x=lat0 + 900 * row, y=lon0 + 1300 * col, z=30.0 + (k % 5)))
        k += 1
    items.append(MissionItem(seq=len(items), frame=Frame.MISSION, command=Cmd.NAV_RETURN_TO_LAUNCH))
    items = [replace(it, current=int(it.seq == 0)) for it in items]  # MAVSDK wants exactly one current
    return MissionPlan(firmware=firmware, home=HOME, mission=tuple(items))


def holds(runner: MockRunner, sent: tuple[MissionItem, ...]) -> bool:
    """The mock's stored mission is exactly ``sent`` (as a vehicle stores it)."""
    held = runner.server.lists["mission"]
    return len(held) == len(sent) and all(a.same_as(b) for a, b in zip(sent, held))


class LocalMock:
    """The mock as ``sim.runner.embedded`` starts it: a thread of this process."""

    def __init__(self, firmware: Firmware, profile: FaultProfile, capacity: int):
        self.runner, self.conn = embedded(firmware, HOME, profile=profile, gcs_listens=True, capacity=capacity)
        self.cpu_clock = time.pthread_getcpuclockid(self.runner._thread.ident)
        self.inside = True  # its CPU time is part of this process's

    def holds(self, sent: tuple[MissionItem, ...]) -> bool:
        return holds(self.runner, sent)

    def stop(self) -> str | None:
        self.runner.stop()
        return None if self.runner.error is None else repr(self.runner.error)


def _mock_child(pipe, firmware: str, profile: FaultProfile, capacity: int) -> None:
    runner, conn = embedded(Firmware(firmware), HOME, profile=profile, gcs_listens=True, capacity=capacity)
    pipe.send((conn.host, conn.port))
    while True:
        cmd, arg = pipe.recv()
        if cmd == "holds":
            pipe.send(holds(runner, arg))
        else:
            runner.stop()
            pipe.send(None if runner.error is None else repr(runner.error))
            return


def _process_cpu_clock(pid: int) -> int | None:
    """The CPU-time clock of process ``pid`` (Linux, glibc), for ``time.clock_gettime``."""
    try:
        clock = ctypes.c_int()
        libc = ctypes.CDLL(None)
        return clock.value if libc.clock_getcpuclockid(pid, ctypes.byref(clock)) == 0 else None
    except (OSError, AttributeError):
        return None


class RemoteMock:
    """The same mock in a process of its own (no GIL shared with the ground station)."""

    def __init__(self, firmware: Firmware, profile: FaultProfile, capacity: int):
        ctx = mp.get_context("spawn")
        self.pipe, child = ctx.Pipe()
        self.process = ctx.Process(target=_mock_child, args=(child, firmware.value, profile, capacity),
                                   daemon=True)
        self.process.start()
        host, port = self.pipe.recv()
        self.conn = parse_connection(f"udpin:{host}:{port}")
        self.cpu_clock = _process_cpu_clock(self.process.pid)
        self.inside = False

    def holds(self, sent: tuple[MissionItem, ...]) -> bool:
        self.pipe.send(("holds", sent))
        return self.pipe.recv()

    def stop(self) -> str | None:
        self.pipe.send(("stop", None))
        error = self.pipe.recv()
        self.process.join(JOIN_S)
        return error


# -- one run of each client ----------------------------------------------------------------------

@dataclass
class Run:
    client: str  # "ours" | "mavsdk"
    firmware: str
    profile: str
    size: int
    repeat: int
    upload_ok: bool = False
    verify_ok: bool = False
    upload_s: float | None = None  # time to the end of the upload (also when it failed)
    total_s: float | None = None  # upload + verifying download
    error: str = ""
    attempts: int = 0  # MAVSDK: upload_mission calls until one succeeded (or all failed)
    retry_s: float | None = None  # MAVSDK: time to a successful upload_mission within ATTEMPTS calls
    up: dict = field(default_factory=dict)  # ours: the upload phase's traffic (see _traffic)
    down: dict = field(default_factory=dict)  # ours: the verifying download's traffic
    notes: list[str] = field(default_factory=list)
    cpu_up: dict = field(default_factory=dict)  # CPU seconds during the upload (see _cpu)
    cpu_down: dict = field(default_factory=dict)  # ... during the verifying download
    load: float = 0.0  # 1-minute load average when the run started
    variant: str = ""  # a lossy what-if's label


class Clocks:
    """Wall time, and CPU time of this thread, of the mock (its thread or its process) and of the
    rest of this process."""

    def __init__(self, mock_clock: int | None, mock_inside: bool):
        self._mock, self._inside = mock_clock, mock_inside

    def snap(self) -> tuple[float, float, float, float]:
        """(wall, this thread, the mock, this process without the mock)."""
        wall = time.perf_counter()
        mock = time.clock_gettime(self._mock) if self._mock is not None else 0.0
        return wall, time.thread_time(), mock, time.process_time() - (mock if self._inside else 0.0)


def _cpu(a: tuple, b: tuple) -> dict:
    """CPU seconds between two snapshots: this thread, the mock's, and the rest of this process."""
    main, mock, rest = b[1] - a[1], b[2] - a[2], b[3] - a[3]
    return {"wall": b[0] - a[0], "main": main, "mock": mock, "other": rest - main}


class Recorder:
    """A transport that timestamps what passes: the first vehicle heartbeat, the first REQUEST_LIST
    (the verifying download's start), and the mission traffic."""

    def __init__(self, inner: PymavlinkTransport, clocks: Clocks):
        self.inner, self.name, self.clocks = inner, inner.name, clocks
        self.heartbeat_at: float | None = None
        self.heartbeat_snap: tuple | None = None
        self.download_snap: tuple | None = None
        self.log: list[tuple[float, bool, object]] = []  # (time, sent by us, message)

    @property
    def rejected_unsigned(self) -> int:
        return self.inner.rejected_unsigned

    def send(self, msg) -> None:
        if isinstance(msg, PROTOCOL):
            if self.download_snap is None and isinstance(msg, MissionRequestList):
                self.download_snap = self.clocks.snap()
            self.log.append((time.perf_counter(), True, msg))
        self.inner.send(msg)

    def recv(self, timeout_s: float):
        msg = self.inner.recv(timeout_s)
        if msg is not None:
            now = time.perf_counter()
            if self.heartbeat_at is None and isinstance(msg, Heartbeat) and msg.mav_type != MAV_TYPE_GCS:
                self.heartbeat_at = now
                self.heartbeat_snap = self.clocks.snap()
            self.log.append((now, False, msg))  # everything received (heartbeats, MISSION_CURRENT, ...)
        return msg


def _traffic(log, start: float, end: float) -> dict:
    """What the mission traffic between ``start`` and ``end`` did: gaps > STALL_S (waits for a retry
    timer) and who ended them, items sent more than once, REQUEST_LISTs sent (download attempts)."""
    window = [(t, ours, m) for t, ours, m in log if start <= t <= end]
    events = [e for e in window if isinstance(e[2], PROTOCOL)]
    sent: set[int] = set()
    received: dict[str, int] = {}
    for _, ours, m in window:
        if not ours:
            received[type(m).__name__] = received.get(type(m).__name__, 0) + 1
    out = {"stalls": 0, "stall_s": 0.0, "ended_by_vehicle": 0, "resent_items": 0, "request_lists": 0,
           "received": received}
    for t, ours, m in events:
        if ours and isinstance(m, MissionItemInt):
            out["resent_items"] += m.item.seq in sent
            sent.add(m.item.seq)
        if ours and isinstance(m, MissionRequestList):
            out["request_lists"] += 1
    for (t0, _, _), (t1, ours, _) in itertools.pairwise(events):
        if t1 - t0 > STALL_S:
            out["stalls"] += 1
            out["stall_s"] += t1 - t0
            out["ended_by_vehicle"] += not ours
    return out


def run_ours(plan: MissionPlan, profile: FaultProfile, repeat: int, capacity: int, *,
             mock: Callable = RemoteMock, options: LinkOptions | None = None) -> Run:
    run = Run("ours", plan.firmware.value, profile.name, len(plan.mission), repeat)
    vehicle = mock(plan.firmware, profile, capacity)
    conn = vehicle.conn
    transport = None
    try:
        transport = PymavlinkTransport.open(conn, signing_key=None)
        rec = Recorder(transport, Clocks(vehicle.cpu_clock, vehicle.inside))
        marks: list[tuple[float, str]] = []
        failure = ""
        try:
            upload_plan(rec, plan, options or LinkOptions(), name=conn.text,
                        progress=lambda phase, done, total: marks.append((time.perf_counter(), phase)))
        except LinkError as exc:
            failure = str(exc)
        end_snap = rec.clocks.snap()
        end = end_snap[0]
        landed = vehicle.holds(plan.mission)
        start = rec.heartbeat_at
        uploaded = [t for t, phase in marks if phase == "upload mission"]
        if start is None or not uploaded:
            run.error = failure or "no heartbeat or no upload progress"
            return run
        run.upload_s, run.total_s = uploaded[-1] - start, end - start
        upload_phase_failed = " upload failed: " in failure
        run.upload_ok = landed and not upload_phase_failed
        run.verify_ok = landed and not failure
        if failure:
            run.error = failure
        elif not landed:
            run.error = "upload_plan reported success but the mock does not hold the mission"
        run.up = _traffic(rec.log, start, uploaded[-1])
        run.down = _traffic(rec.log, uploaded[-1], end)
        if rec.download_snap is not None:
            run.cpu_up = _cpu(rec.heartbeat_snap, rec.download_snap)
            run.cpu_down = _cpu(rec.download_snap, end_snap)
    finally:
        if transport is not None:
            transport.close()
        error = vehicle.stop()
    if error is not None:
        run.upload_ok = run.verify_ok = False
        run.error = f"mock thread failed: {error}"
    return run


MAVSDK_LOG: list[str] = []


def _mavsdk_log(level, message, file, line) -> bool:
    if int(level) >= 2:  # WARN, ERROR: kept as the reason of a failure
        MAVSDK_LOG.append(message)
    return True  # nothing on the terminal


def run_mavsdk(plan: MissionPlan, profile: FaultProfile, repeat: int, capacity: int, *,
               mock: Callable = RemoteMock, verify: bool = True) -> Run:
    from mavsdk import ComponentType, Configuration, Mavsdk, MavsdkError
    from mavsdk.plugins.mission_raw import MissionRaw

    from uavpath_mission.link.mavsdk_link import from_mavsdk, to_mavsdk

    run = Run("mavsdk", plan.firmware.value, profile.name, len(plan.mission), repeat)
    vehicle = mock(plan.firmware, profile, capacity)
    conn = vehicle.conn
    config = gcs = mr = None
    try:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        gcs = Mavsdk(config)
        gcs.add_any_connection(f"udpin://{conn.host}:{conn.port}")
        system = gcs.first_autopilot(HEARTBEAT_TIMEOUT_S)
        if system is None:
            run.error = "MAVSDK heard no autopilot"
            return run
        mr = MissionRaw(system)
        raw = [to_mavsdk(it) for it in plan.mission]
        log_from = len(MAVSDK_LOG)
        clocks = Clocks(vehicle.cpu_clock, vehicle.inside)
        first = clocks.snap()
        t0 = first[0]
        for attempt in range(1, ATTEMPTS + 1):
            failure = ""
            try:
                mr.upload_mission(raw)
            except MavsdkError as exc:
                result = getattr(exc, "result", None)
                failure = f"upload_mission: {getattr(result, 'name', None) or exc}"
            after = clocks.snap()
            t1 = after[0]
            if attempt == 1:
                run.cpu_up = _cpu(first, after)
            landed = vehicle.holds(plan.mission)
            if not failure and not landed:
                failure = "MAVSDK reported success but the mock does not hold the mission"
            run.attempts = attempt
            if attempt == 1:  # MAVSDK's own upload: one call
                run.upload_s, run.upload_ok, run.error = t1 - t0, not failure, failure
            if not failure:
                run.retry_s = t1 - t0
                break
            if "does not hold" in failure:
                break  # a false success: never retried into a success
        if run.retry_s is not None and verify:
            before = clocks.snap()
            try:
                back = tuple(from_mavsdk(r) for r in mr.download_mission())
                problem = compare(plan.mission, back, plan.firmware, "mission")
            except MavsdkError as exc:
                result = getattr(exc, "result", None)
                problem = f"download_mission: {getattr(result, 'name', None) or exc}"
            done = clocks.snap()
            run.cpu_down = _cpu(before, done)
            run.total_s = done[0] - t0
            run.verify_ok = not problem
            if problem:
                run.error = (run.error + "; " if run.error else "") + problem
        if MAVSDK_LOG[log_from:]:
            run.notes = sorted(set(MAVSDK_LOG[log_from:]))
    finally:
        if mr is not None:
            mr.destroy()
        if gcs is not None:
            gcs.destroy()
        if config is not None:
            config.destroy()
        error = vehicle.stop()
    if error is not None:
        run.upload_ok = run.verify_ok = False
        run.error = f"mock thread failed: {error}"
    return run


# -- where our time goes: cProfile of one upload, both threads -----------------------------------

class _ProfiledRunner(MockRunner):
    def _run(self) -> None:
        self.prof = cProfile.Profile()
        self.prof.enable()
        try:
            super()._run()
        finally:
            self.prof.disable()


def profile_ours(plan: MissionPlan, capacity: int) -> dict:
    """One clean upload_plan under cProfile: the ground station (main thread) and the mock (its thread)."""
    port = free_udp_port()
    t0 = time.monotonic()
    runner = _ProfiledRunner(lambda: MockVehicle(firmware=plan.firmware, home=HOME, capacity=capacity),
                             parse_connection(f"udpout:127.0.0.1:{port}"), profile=CLEAN,
                             clock=lambda: time.monotonic() - t0).start()
    transport = PymavlinkTransport.open(parse_connection(f"udpin:127.0.0.1:{port}"), signing_key=None)
    rec = Recorder(transport, Clocks(time.pthread_getcpuclockid(runner._thread.ident), True))
    marks: list[tuple[float, str]] = []
    prof = cProfile.Profile()
    try:
        prof.enable()
        upload_plan(rec, plan, LinkOptions(), progress=lambda p, d, n: marks.append((time.perf_counter(), p)))
        prof.disable()
        end = time.perf_counter()
        ok = holds(runner, plan.mission)
    finally:
        transport.close()
        runner.stop()
    upload_end = max(t for t, p in marks if p == "upload mission")
    return {"ok": ok, "upload_s": upload_end - rec.heartbeat_at, "total_s": end - rec.heartbeat_at,
            "firmware": plan.firmware.value,
            "gcs": pstats.Stats(prof), "mock": pstats.Stats(runner.prof), "n": len(plan.mission)}


def _rows(stats: pstats.Stats, key: Callable, limit: int) -> list[tuple[str, int, float, float]]:
    out = []
    for (path, line, func), (cc, nc, tt, ct, _) in stats.stats.items():
        name = f"{Path(path).name}:{func}" if path not in ("~", "") else func
        out.append((name, nc, tt, ct))
    out.sort(key=key, reverse=True)
    return out[:limit]


def _find(stats: pstats.Stats, file_part: str, func: str) -> tuple[int, float, float]:
    """(calls, own seconds, cumulative seconds) of a function, summed over matching entries."""
    calls = tt_sum = ct_sum = 0
    for (path, line, name), (cc, nc, tt, ct, _) in stats.stats.items():
        if name == func and file_part in path:
            calls, tt_sum, ct_sum = calls + nc, tt_sum + tt, ct_sum + ct
    return calls, tt_sum, ct_sum


# -- what the suggested fixes would gain (src unchanged: the mock patched or moved, options changed) --

MOCKS = {"process": RemoteMock, "thread": LocalMock}
MOCK_LABELS = {"process": "the mock in a process of its own", "thread": "the mock a thread of this process"}


LOSSY_WHAT_IF = [  # (label, options, size: None for --what-if-lossy-items, "max" for the largest size)
    ("upload timeout 0.3 s, 30 retries (instead of 1.5 s, 5: the same ~9 s give-up horizon)",
     LinkOptions(timing=Timing(timeout_s=0.3, retries=30)), None),
    ("50 retries (instead of 5): no restarts, and a download budget of 336 s instead of 66 s",
     LinkOptions(timing=Timing(retries=50)), "max"),
]


def clean_what_if(firmware: Firmware, n: int, repeats: int, capacity: int, table_mock: str,
                  log: Callable[[str], None]) -> list[dict]:
    """Both placements of the mock, side by side (the table's one again, then the other)."""
    rows = []
    plan = build_plan(firmware, n)
    for kind in sorted(MOCKS, key=lambda k: k != table_mock):
        label, mock = MOCK_LABELS[kind] + (" (as in the table)" if kind == table_mock else ""), MOCKS[kind]
        runs: list[Run] = []
        for r in range(repeats):
            for client in (("ours", "mavsdk") if r % 2 == 0 else ("mavsdk", "ours")):
                fn = run_ours if client == "ours" else run_mavsdk
                runs.append(fn(plan, CLEAN, r, capacity, mock=mock))
                log(f"what-if {firmware.value} clean {n} {label}: {client} "
                    f"{fmt_s(runs[-1].upload_s) if runs[-1].upload_ok else 'FAILED ' + runs[-1].error[:100]}")
        rows.append({"firmware": firmware.value, "profile": "clean", "items": n, "variant": label, "mock": kind,
                     **summarize(runs, firmware.value, "clean", n)})
    return rows


# -- jobs: the clean runs one at a time, the lossy ones optionally several at once ---------------

@dataclass(frozen=True)
class Job:
    client: str
    firmware: str
    profile: FaultProfile  # with the repeat's seed
    size: int
    repeat: int
    capacity: int
    variant: str = ""  # a lossy what-if's label ("" for the main table)
    options: LinkOptions | None = None
    mock: str = "process"  # where the mock runs: a key of MOCKS


def run_job(job: Job) -> Run:
    plan = build_plan(Firmware(job.firmware), job.size)
    load = float(Path("/proc/loadavg").read_text().split()[0])
    mock = MOCKS[job.mock]
    if job.client == "ours":
        run = run_ours(plan, job.profile, job.repeat, job.capacity, mock=mock, options=job.options)
    else:
        run = run_mavsdk(plan, job.profile, job.repeat, job.capacity, mock=mock)
    run.load, run.variant = load, job.variant
    return run


def _init_worker() -> None:
    from mavsdk import log_subscribe

    log_subscribe(_mavsdk_log)


def _line(run: Run) -> str:
    return (f"{run.client:6} {run.firmware:9} {run.profile:15} {run.size:5} #{run.repeat}"
            f"{' [' + run.variant + ']' if run.variant else ''}: "
            f"upload {fmt_s(run.upload_s) if run.upload_ok else 'FAILED'}, "
            f"+verify {fmt_s(run.total_s) if run.verify_ok else 'FAILED'}"
            f"{'  ' + run.error[:160] if run.error else ''}")


def run_jobs(jobs: list[Job], workers: int, done: Callable[[Run], None]) -> list[Run]:
    """``jobs`` one at a time here (workers 1), or in that many spawned processes; in the order given."""
    if workers <= 1:
        out = []
        for job in jobs:
            out.append(run_job(job))
            done(out[-1])
            time.sleep(0.1)
        return out
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                             initializer=_init_worker) as pool:
        futures = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
        results: dict[int, Run] = {}
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            done(results[futures[fut]])
    return [results[i] for i in range(len(jobs))]


# -- the report ----------------------------------------------------------------------------------

def med(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def fmt_s(v: float | None) -> str:
    if v is None:
        return "–"
    return f"{v * 1000:.1f} ms" if v < 1.0 else f"{v:.2f} s"


def _per(v: float, n: int) -> str:
    return f"{v / n * 1e6:.0f} µs"


def fmt_ratio(a: float | None, b: float | None) -> str:
    return "–" if a is None or b is None or b <= 0 else f"{a / b:.2f}"


def summarize(runs: list[Run], firmware: str, profile: str, size: int) -> dict:
    def pick(client: str) -> list[Run]:
        return [r for r in runs if (r.client, r.firmware, r.profile, r.size) == (client, firmware, profile, size)]

    ours, theirs = pick("ours"), pick("mavsdk")

    def ok(rs: list[Run], attr: str) -> str:
        return f"{sum(bool(getattr(r, attr)) for r in rs)}/{len(rs)}"

    return {
        "ours_up": med([r.upload_s for r in ours if r.upload_ok]),
        "ours_total": med([r.total_s for r in ours if r.verify_ok]),
        "mavsdk_up": med([r.upload_s for r in theirs if r.upload_ok]),
        "mavsdk_retry": med([r.retry_s for r in theirs if r.retry_s is not None]),
        "mavsdk_total": med([r.total_s for r in theirs if r.verify_ok]),
        "mavsdk_fail_s": med([r.upload_s for r in theirs if not r.upload_ok and r.upload_s is not None]),
        "mavsdk_attempts": med([r.attempts for r in theirs if r.retry_s is not None]),
        "ours_ok": ok(ours, "upload_ok"), "ours_vok": ok(ours, "verify_ok"),
        "mavsdk_ok": ok(theirs, "upload_ok"), "mavsdk_rok": ok(theirs, "retry_s"),
        "mavsdk_vok": ok(theirs, "verify_ok"),
        "ours_all": bool(ours) and all(r.upload_ok for r in ours),
        "ours_up_all": [r.upload_s for r in ours if r.upload_ok],
        "mavsdk_up_all": [r.upload_s for r in theirs if r.upload_ok],
    }


def fmt_spread(values: list[float]) -> str:
    """``median (min–max)``."""
    if not values:
        return "–"
    if len(values) == 1:
        return fmt_s(values[0])
    return f"{fmt_s(med(values))} ({fmt_s(min(values))}–{fmt_s(max(values))})"


def best_ratio(s: dict) -> str:
    return fmt_ratio(min(s["ours_up_all"], default=None), min(s["mavsdk_up_all"], default=None))


def _budget_s(t: Timing, items: int = 0) -> float:
    """``operations._drive``'s overall deadline for a machine with ``items`` items (0: a download)."""
    worst = max(t.timeout_s, t.item_timeout_s)
    return 30.0 + (t.retries + 1) * worst * 4 + items * (t.retries + 1) * worst


def findings(args, runs: list[Run], summaries: dict, prof: dict | None, whatif: list[dict]) -> list[str]:
    """The numbers that say where the time goes, as sentences."""
    out: list[str] = []
    big = max(args.sizes)

    def pick(client, fw, profile, n, ok="upload_ok"):
        return [r for r in runs if (r.client, r.firmware, r.profile, r.size) == (client, fw, profile, n)
                and getattr(r, ok)]

    for fw in args.firmwares:
        ours, theirs = pick("ours", fw, "clean", big), pick("mavsdk", fw, "clean", big)
        if ours and theirs and all(r.cpu_up for r in ours + theirs):
            def per(rs, f):
                return med([f(r.cpu_up) for r in rs]) / big * 1e6
            gs_o, gs_m = per(ours, lambda c: c["main"] + c["other"]), per(theirs, lambda c: c["main"] + c["other"])
            mk_o, mk_m = per(ours, lambda c: c["mock"]), per(theirs, lambda c: c["mock"])
            wall_o, wall_m = per(ours, lambda c: c["wall"]), per(theirs, lambda c: c["wall"])
            waits = sum(r.up.get("stalls", 0) for r in ours)
            out.append(f"{fw}, clean, {big} items: the transfer is a ping-pong of one message at a time, bound by "
                       f"CPU on both ends. Per item, ours takes {wall_o:.0f} µs of wall time: {gs_o:.0f} µs of ground "
                       f"station CPU, {mk_o:.0f} µs of mock CPU, the rest waiting for the mock or a core; "
                       f"MAVSDK {wall_m:.0f} µs: {gs_m:.0f} µs of C++ CPU and {mk_m:.0f} µs of mock CPU. So "
                       f"the gap is our ground station's CPU ({gs_o - gs_m:.0f} µs per item more) plus the hand-overs. "
                       f"No run waited on a timer: {waits} gaps > {STALL_S:g} s in all {len(ours)} clean uploads, so "
                       "neither the 1 Hz heartbeat nor the receive caps (`driver.MAX_WAIT_S` 0.1 s, "
                       "`runner.MAX_WAIT_S` 0.02 s) add latency: `select` returns as soon as a datagram arrives.")
    if prof is not None:
        g = prof["gcs"]
        _, _, recv_ct = _find(g, "mavutil.py", "recv_msg")
        _, sendto_tt, _ = _find(g, "", "<method 'sendto' of '_socket.socket' objects>")
        _, _, send_ct = _find(g, "pymavlink_transport.py", "send")
        _, _, run_ct = _find(g, "driver.py", "run")
        _, sel_tt, _ = _find(g, "", "<built-in method select.select>")
        post_ct = _find(g, "mavutil.py", "post_message")[2]
        own = sum(_find(g, part, func)[1] for part, func in (
            ("pymavlink_transport.py", "_decode"), ("pymavlink_transport.py", "_encode"),
            ("pymavlink_transport.py", "recv"), ("pymavlink_transport.py", "send"), ("client.py", "_on"),
            ("client.py", "_arm"), ("client.py", "receive"), ("client.py", "_for_us"), ("driver.py", "run"),
            ("driver.py", "_send_all"), ("operations.py", "<lambda>")))
        busy = run_ct - sel_tt
        sleep_calls = _find(g, "", "<built-in method time.sleep>")[0]
        out.append(f"cProfile of one clean {prof['n']}-item `upload_plan` ({prof['firmware']}, profiled run "
                   f"{fmt_s(prof['total_s'])}): the ground station spent {fmt_s(sel_tt)} blocked in `select` "
                   f"(waiting for the mock) and {fmt_s(busy)} working. Of that work, pymavlink's receive path "
                   f"(`mavutil.recv_msg`: `recvfrom`, `parse_char`, `decode`, `post_message`) took {fmt_s(recv_ct)} "
                   f"({100 * recv_ct / busy:.0f} %; `post_message`'s bookkeeping alone {fmt_s(post_ct)}), the send "
                   f"path (`PymavlinkTransport.send`: pymavlink `_pack` + `sendto`) {fmt_s(send_ct)} "
                   f"({100 * send_ct / busy:.0f} %, of it the `sendto` syscall {fmt_s(sendto_tt)}), and our own "
                   f"code (the machines, `driver.run`, `_decode`/`_encode`, the transport loop) about {fmt_s(own)} "
                   f"({100 * own / busy:.0f} %). `time.sleep` was called {sleep_calls} times.")
    for fw in args.firmwares:
        rs = pick("ours", fw, "clean", big, "verify_ok")
        if rs:
            cur = med([r.up.get("received", {}).get("MissionCurrent", 0) for r in rs]) / big
            if cur > 0.5:
                out.append(f"{fw}: the mock sent {cur:.2f} MISSION_CURRENT per item during an upload, so our "
                           "ground station decoded about two messages per item instead of one (`MockVehicle._out` "
                           "should announce only changes of the flight's state).")
    for fw in args.firmwares:
        base = next((x for x in whatif if x["firmware"] == fw and x.get("mock") == "thread"), None)
        remote = next((x for x in whatif if x["firmware"] == fw and x.get("mock") == "process"), None)
        if base and remote and base["ours_up"] and remote["ours_up"]:
            change = remote["ours_up"] / base["ours_up"] - 1
            verdict = ("did not make ours faster" if change >= -0.05 else f"made ours {-100 * change:.0f} % faster")
            out.append(f"{fw}, clean, {big} items: the mock in a process of its own (no GIL shared with our "
                       f"ground station) rather than a thread of ours {verdict}: ours {fmt_s(remote['ours_up'])} "
                       f"(in-process {fmt_s(base['ours_up'])}), MAVSDK {fmt_s(remote['mavsdk_up'])} (in-process "
                       f"{fmt_s(base['mavsdk_up'])}); ours / MAVSDK {fmt_ratio(remote['ours_up'], remote['mavsdk_up'])}"
                       f" (in-process {fmt_ratio(base['ours_up'], base['mavsdk_up'])}).")
    lossy_names = [p for p in args.profile_names if p != "clean"]
    for fw in args.firmwares:
        for p in lossy_names:
            rs = [r for r in runs if (r.client, r.firmware, r.profile, r.size) == ("ours", fw, p, big)
                  and r.upload_s is not None]
            if not rs:
                continue
            up = med([r.upload_s for r in rs])
            wait = med([r.up["stall_s"] for r in rs])
            stalls = med([r.up["stalls"] for r in rs])
            by_vehicle = med([r.up["ended_by_vehicle"] for r in rs])
            out.append(f"{fw}, {p}, {big} items: ours' upload took {fmt_s(up)}, {fmt_s(wait)} "
                       f"({100 * wait / up:.0f} %) of it in {stalls:g} waits of about {wait / stalls:.2f} s for a "
                       f"retry timer, {by_vehicle:g} of them ended by the mock's re-request (every "
                       f"{'1 s, as ArduPilot does' if fw == 'ardupilot' else '0.25 s, as PX4 does'}) before our "
                       "1.5 s timeout: on a "
                       "lossy link the speed is the retry timers', not the code's.")
            t = Timing()
            short = [r for r in rs if "gave up after" in r.error]
            tries = [r for r in rs if "after 6 tries while waiting for mission item" in r.error]
            if short or tries:
                out.append(f"{fw}, {p}, {big} items: the verifying download failed in {len(short) + len(tries)} of "
                           f"{len(rs)} runs although every upload landed. {len(short)} hit `operations._drive`'s "
                           f"overall deadline, \"gave up after {_budget_s(t):.1f} s\": the budget grows with "
                           "`machine.items`, which only an `UploadClient` has, so a `DownloadClient` of any size gets "
                           f"30 + (retries + 1) × {max(t.timeout_s, t.item_timeout_s):g} s × 4 = {_budget_s(t):g} s "
                           f"(an upload of {big} gets {_budget_s(t, big):g} s)"
                           + (f"; {len(tries)} ran out of tries on one item ({t.retries + 1} × {t.item_timeout_s:g} s)"
                              if tries else "")
                           + ". Every new attempt starts again at item 0 (median REQUEST_LISTs sent: "
                           f"{med([r.down.get('request_lists', 0) for r in rs]):g}).")
        for label, _, size in LOSSY_WHAT_IF:
            for p in lossy_names:
                n = _what_if_size(size, args)
                row = next((x for x in whatif if (x["firmware"], x["profile"], x["items"], x["variant"])
                            == (fw, p, n, label)), None)
                base = next((x for x in whatif if (x["firmware"], x["profile"], x["items"]) == (fw, p, n)
                             and x["variant"].startswith("default timing")), None)
                if row and base:
                    out.append(f"{fw}, {p}, {n} items, what-if {label}: ours' upload {fmt_s(row['ours_up'])} "
                               f"({row['ours_ok']} ok) against {fmt_s(base['ours_up'])} ({base['ours_ok']} ok); "
                               f"upload + verify {fmt_s(row['ours_total'])} ({row['ours_vok']} verified) against "
                               f"{fmt_s(base['ours_total'])} ({base['ours_vok']} verified).")
    for fw in args.firmwares:
        for p in lossy_names:
            theirs = [r for r in runs if (r.client, r.firmware, r.profile) == ("mavsdk", fw, p)]
            if not theirs:
                continue
            reasons: dict[str, int] = {}
            for r in theirs:
                if not r.upload_ok:
                    key = r.error.split(";")[0].replace("upload_mission: ", "")
                    reasons[key] = reasons.get(key, 0) + 1
            dup = sum("mission items," in r.error and "were sent" in r.error for r in theirs)
            ok = sum(r.upload_ok for r in theirs)
            by_size = ", ".join(f"{n}: {sum(r.upload_ok for r in theirs if r.size == n)}/"
                                f"{sum(r.size == n for r in theirs)}" for n in args.sizes)
            text = (f"{fw}, {p}: MAVSDK's `upload_mission` succeeded in {ok} of {len(theirs)} runs ({by_size}); "
                    f"the failures: {', '.join(f'{k} {v}' for k, v in sorted(reasons.items()))}. Its upload client "
                    "(`MavlinkMissionTransferClient::UploadWorkItem`) never resends an item on its own timeout, it "
                    "waits for the vehicle to ask again and gives up after a few timeouts (MAVSDK's source: "
                    "`retries = 5` of its 0.5 s default timeout), and a re-request of an item already sent counts as "
                    "a retry too, so a few losses in a row on one item end the upload")
            if fw == "ardupilot":
                text += ("; the ArduPilot-flavour mock (like ArduPilot) asks again only every 1 s, and MAVSDK ends "
                         "the upload on any MISSION_ACK, including the INVALID_SEQUENCE that flavour answers to a "
                         "duplicated item")
            else:
                text += "; the PX4-flavour mock asks again every 0.25 s, so short uploads get through"
            if dup:
                text += (f". In {dup} run(s) its `download_mission` returned more items than the vehicle holds "
                         "(a duplicated MISSION_COUNT restarts its download without clearing the items already "
                         "received), which our `compare` caught")
            out.append(text + ".")
    return out


def write_results(path: Path, args, runs: list[Run], meta: dict, prof: dict | None, whatif: list[dict]) -> str:
    lines: list[str] = []
    w = lines.append
    big = max(args.sizes)
    w("# Upload speed: our mission client against MAVSDK's C++ client (issue 7, item 4)")
    w("")
    w(f"Command: `{meta['command']}`")
    w("")
    w(f"Machine: `{meta['machine']}` (`uname -m`), {meta['cores']} cores, Python {meta['python']}, "
      f"mavsdk {meta['mavsdk']}, pymavlink {meta['pymavlink']}. Run {meta['started']} to {meta['finished']} UTC "
      f"({meta['wall_min']:.1f} min).")
    w("")
    loads = [r.load for r in runs]
    w(f"Load average (`cat /proc/loadavg`), the machine being shared with other work: `{meta['load_start']}` at "
      f"the start, `{meta['load_end']}` at the end; the 1-minute load at the start of each run ranged "
      f"{min(loads, default=0):.2f} to {max(loads, default=0):.2f} (median {med(loads) or 0:.2f}; per run in the "
      "last table).")
    w("")
    w("## Method")
    w("")
    w(f"- Missions built with `MissionItem`/`MissionPlan`: {', '.join(map(str, args.sizes))} items on the wire "
      "(ArduPilot: home at seq 0, then TAKEOFF, a lawnmower of WAYPOINTs, RTL; PX4 the same without home). "
      "Every single run uploads to a fresh `sim.runner.embedded` mock (same firmware, same fault profile, empty "
      f"lists; its capacity set to {meta['capacity']} items, the mock's default being 700) over UDP on "
      f"127.0.0.1, at real-time speed, {MOCK_LABELS[getattr(args, 'mock', 'thread')]} (`--mock`). "
      f"{args.repeats} repeats; medians over the runs that succeeded.")
    w("- **ours**: `link.operations.upload_plan` on a `PymavlinkTransport` with the default `LinkOptions` "
      "(what `uavpath-mission upload` does: 1.5 s timeout, 0.25 s item timeout, 5 retries, up to "
      f"{TRANSFER_ATTEMPTS} attempts per transfer). *upload*: from receiving the vehicle's first HEARTBEAT to "
      "the end of the upload phase (its last progress callback: the final MISSION_ACK; retries and pauses "
      "between attempts included). *upload + verify*: until `upload_plan` returns (the mission downloaded "
      "back and compared). Both from the same call.")
    w("- **MAVSDK**: mavsdk 4.1.0 `MissionRaw.upload_mission`, i.e. its C++ `MavlinkMissionTransferClient` "
      "with its default timeouts, one call. mavsdk 4.x is the native binding: the C++ library runs inside "
      "this Python process through ctypes, and no `mavsdk_server` process exists in this version, so there "
      "is no server start-up to exclude. What *is* excluded from its timing: creating `Mavsdk`, "
      "`add_any_connection`, `first_autopilot` (discovery by heartbeat), creating the `MissionRaw` plugin and "
      "converting the items to its type. Likewise excluded for ours: opening the transport and waiting for "
      "the vehicle's heartbeat.")
    w("- Both ground stations listen (`udpin`) and the mock sends (`udpout`). Lossy repeat *r* uses seed "
      "`profile.seed + r` for both clients; the two clients take turns going first.")
    jobs = meta.get("jobs", 1)
    w("- The clean runs (CPU-bound), the cProfile and the clean what-ifs ran first, one at a time. "
      + ("The lossy runs then ran one at a time too." if jobs <= 1 else
         f"The lossy runs then ran {jobs} at a time, each in its own spawned process (mock and client together): "
         "their time is waiting for retry timers of 0.25 to 1.5 s, while each uses a few ms of CPU per second, "
         "so running them side by side shortens the benchmark without changing what they measure."))
    w("- A run counts only if afterwards the mock holds exactly the items sent (`MissionItem.same_as` on its "
      "stored list). A run whose client reports a failure, or reports success without the items on the mock, "
      "counts as a failure and is not timed. *ok* = successful runs / runs.")
    if getattr(args, "mock", "thread") == "process":
        w("- The mock runs in a spawned process of its own, as a vehicle is never inside its ground station, so "
          "neither client shares anything with it. (As a thread of the benchmark's process, `--mock thread`, "
          "MAVSDK's transfer would run in C++ threads that do not hold the GIL while ours took turns with the "
          "mock for it; the what-if section times both placements.)")
    else:
        w("- Caveat: the mock is a Python thread in the benchmark's process. MAVSDK's transfer runs in C++ "
          "threads that do not hold the GIL, while ours takes turns with the mock for the GIL. The what-if "
          "section measures the mock in a process of its own as well.")
    w("- On this shared 2-core machine the clean timings swing with the load other work puts on it (see the "
      "min–max and the per-run load).")
    w("")
    w("## Results")
    w("")
    w("Wall time: median (min–max) over the successful runs; ratio = ours / MAVSDK, upload against upload, of "
      "the medians (and of the fastest runs: best of each).")
    w("")
    w("| firmware | profile | items | ours upload | ours upload + verify | MAVSDK upload | ratio ours/MAVSDK "
      "| ratio, best runs | ok ours (upload / verified) | ok MAVSDK |")
    w("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    combos = [(f, p, n) for f in args.firmwares for p in args.profile_names for n in args.sizes]
    summaries = {c: summarize(runs, *c) for c in combos}
    for (f, p, n), s in summaries.items():
        mav_up = fmt_s(s["mavsdk_up"])
        if s["mavsdk_up"] is None and s["mavsdk_fail_s"] is not None:
            mav_up = f"failed every run (after {fmt_s(s['mavsdk_fail_s'])})"
        else:
            mav_up = fmt_spread(s["mavsdk_up_all"])
        w(f"| {f} | {p} | {n} | {fmt_spread(s['ours_up_all'])} | {fmt_s(s['ours_total'])} | {mav_up} | "
          f"{fmt_ratio(s['ours_up'], s['mavsdk_up'])} | {best_ratio(s)} | {s['ours_ok']} / {s['ours_vok']} | "
          f"{s['mavsdk_ok']} |")
    w("")
    w(f"Beyond the brief, MAVSDK called again at once after each failed `upload_mission` (up to {ATTEMPTS} calls, "
      "as many attempts as `upload_plan` makes), and its `download_mission` + `compare` after the upload, "
      "against our upload + verify:")
    w("")
    w(f"| firmware | profile | items | MAVSDK upload, ≤ {ATTEMPTS} calls | calls (median) | ratio ours/that "
      "| MAVSDK upload + download | ratio ours/that (with verify) | ok (≤ calls / verified) |")
    w("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for (f, p, n), s in summaries.items():
        att = "–" if s["mavsdk_attempts"] is None else f"{s['mavsdk_attempts']:g}"
        w(f"| {f} | {p} | {n} | {fmt_s(s['mavsdk_retry'])} | {att} | {fmt_ratio(s['ours_up'], s['mavsdk_retry'])} | "
          f"{fmt_s(s['mavsdk_total'])} | {fmt_ratio(s['ours_total'], s['mavsdk_total'])} | "
          f"{s['mavsdk_rok']} / {s['mavsdk_vok']} |")
    w("")
    w("## Goals")
    w("")
    w(f"The goal is for a {big}-item upload: ≤ {GOAL_1000_CLEAN_S:g} s on the clean loopback link, and no slower "
      f"than {GOAL_RATIO:g}× MAVSDK's C++ client on the same link.")
    w("")
    for f in args.firmwares:
        if "clean" in args.profile_names:
            s = summaries[(f, "clean", big)]
            met = s["ours_up"] is not None and s["ours_up"] <= GOAL_1000_CLEAN_S and s["ours_all"]
            w(f"- {f}, clean, ≤ {GOAL_1000_CLEAN_S:g} s: **{'met' if met else 'NOT met'}**: median upload "
              f"{fmt_s(s['ours_up'])} ({s['ours_ok']} runs succeeded), {fmt_s(s['ours_total'])} with the "
              "verifying download.")
        for p in args.profile_names:
            s = summaries[(f, p, big)]
            others = ", ".join(f"{n}: {fmt_ratio(summaries[(f, p, n)]['ours_up'], summaries[(f, p, n)]['mavsdk_up'])}"
                               for n in args.sizes if n != big)
            if s["ours_up"] is not None and s["mavsdk_up"] is not None:
                ratio = s["ours_up"] / s["mavsdk_up"]
                text = (f"- {f}, {p}, ≤ {GOAL_RATIO:g}× MAVSDK: **{'met' if ratio <= GOAL_RATIO else 'NOT met'}**: "
                        f"ratio of the medians {ratio:.2f} at {big} items (of the best runs {best_ratio(s)}; ours "
                        f"{fmt_spread(s['ours_up_all'])}, MAVSDK {fmt_spread(s['mavsdk_up_all'])})")
            elif s["mavsdk_ok"].endswith("/0") and s["ours_up"] is not None:
                text = (f"- {f}, {p}, ≤ {GOAL_RATIO:g}× MAVSDK: **not measured** (MAVSDK not run, `--clients`); "
                        f"ours succeeded in {s['ours_ok']} (median {fmt_s(s['ours_up'])})")
            elif s["mavsdk_up"] is None and s["ours_up"] is not None:
                text = (f"- {f}, {p}, ≤ {GOAL_RATIO:g}× MAVSDK: **not measurable, MAVSDK failed**: its "
                        f"`upload_mission` failed in every run at {big} items ({s['mavsdk_ok']} succeeded; "
                        f"≤ {ATTEMPTS} calls: {s['mavsdk_rok']}), while ours succeeded in {s['ours_ok']} "
                        f"(median {fmt_s(s['ours_up'])})")
            else:
                text = f"- {f}, {p}, ≤ {GOAL_RATIO:g}× MAVSDK: **not met: ours failed every run at {big} items**"
            if others:
                text += f" (ratios at the other sizes, {others})"
            w(text + ".")
    w("")
    failures = [r for r in runs if not (r.upload_ok and r.verify_ok)]
    if failures:
        w("## Failures")
        w("")
        w("Every run that did not both upload and verify. For MAVSDK *what* is its first `upload_mission` call's "
          "result (and the warnings its log gave); *after* is how long that call took.")
        w("")
        w("| client | firmware | profile | items | repeat | after | what |")
        w("|---|---|---|---:|---:|---:|---|")
        for r in failures:
            what = r.error or "verify not run"
            if r.client == "mavsdk" and r.retry_s is not None and not r.upload_ok:
                what += f"; call {r.attempts} succeeded after {fmt_s(r.retry_s)}"
            elif r.client == "mavsdk" and r.retry_s is None:
                what += f"; all {r.attempts} calls failed"
            if r.notes:
                what += f" (MAVSDK log: {'; '.join(r.notes)[:200]})"
            after = r.upload_s if r.client == "mavsdk" else (r.total_s if r.total_s is not None else r.upload_s)
            w(f"| {r.client} | {r.firmware} | {r.profile} | {r.size} | {r.repeat} | {fmt_s(after)} | "
              f"{what.replace('|', '/')} |")
        w("")
    w("## Where the time goes")
    w("")
    w("Generated from the runs above and the what-ifs below (no change to `src/`).")
    w("")
    w("### Findings")
    w("")
    for line in findings(args, runs, summaries, prof, whatif):
        w(f"- {line}")
    w("")
    if any(r.profile == "clean" and r.cpu_up for r in runs):
        w("### Clean link: wall time and CPU time per item")
        w("")
        w("Medians over the clean runs, per item on the wire. *ground station CPU*: the process's CPU time "
          "minus the mock's, if the mock is a thread of it (ours: the main thread; MAVSDK: its C++ threads); *mock "
          "CPU*: the mock thread's CPU clock (`pthread_getcpuclockid`), or its process's (`clock_getcpuclockid`); "
          "*neither*: wall time minus both, i.e. wake-ups, loopback and GIL hand-overs, since the transfer is a "
          "strict ping-pong (one message in flight).")
        w("")
        w("| firmware | items | phase | client | wall | ground station CPU | mock CPU | neither |")
        w("|---|---:|---|---|---:|---:|---:|---:|")
        for f in args.firmwares:
            for n in args.sizes:
                for phase, key, ok in (("upload", "cpu_up", "upload_ok"), ("verify download", "cpu_down", "verify_ok")):
                    for client in ("ours", "mavsdk"):
                        rs = [r for r in runs if (r.client, r.firmware, r.profile, r.size) == (client, f, "clean", n)
                              and getattr(r, ok) and getattr(r, key)]
                        if not rs:
                            continue
                        cpu = [getattr(r, key) for r in rs]
                        wall = med([c["wall"] for c in cpu])
                        gs = med([c["main"] + c["other"] for c in cpu])
                        mock = med([c["mock"] for c in cpu])
                        idle = med([c["wall"] - c["main"] - c["other"] - c["mock"] for c in cpu])
                        w(f"| {f} | {n} | {phase} | {client} | {_per(wall, n)} | {_per(gs, n)} | {_per(mock, n)} | "
                          f"{_per(idle, n)} |")
        w("")
        w("Messages our ground station received per item on the wire, clean runs (median), by phase:")
        w("")
        w("| firmware | items | phase | messages received per item, by type |")
        w("|---|---:|---|---|")
        for f in args.firmwares:
            for n in args.sizes:
                rs = [r for r in runs if (r.client, r.firmware, r.profile, r.size) == ("ours", f, "clean", n)
                      and r.verify_ok]
                for phase, key in (("upload", "up"), ("verify download", "down")):
                    if not rs:
                        continue
                    kinds = sorted({k for r in rs for k in getattr(r, key).get("received", {})})
                    counts = {k: med([getattr(r, key)["received"].get(k, 0) for r in rs]) / n for k in kinds}
                    text = ", ".join(f"{k} {v:.2f}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))
                    w(f"| {f} | {n} | {phase} | {text} (total {sum(counts.values()):.2f}) |")
        w("")
    if prof is not None:
        n = prof["n"]
        g, m = prof["gcs"], prof["mock"]
        w(f"### Clean link: one {n}-item `upload_plan` under cProfile, both threads ({prof['firmware']})")
        w("")
        w(f"Profiled run (cProfile slows both threads, so these are not the medians above): upload "
          f"{fmt_s(prof['upload_s'])}, upload + verify {fmt_s(prof['total_s'])}, mission held by the mock: "
          f"{'yes' if prof['ok'] else 'NO'}.")
        w("")
        w("Ground station (main thread), selected functions:")
        w("")
        w("| function | calls | own time | cumulative |")
        w("|---|---:|---:|---:|")
        for label, part, func in [("`operations.upload_plan`", "operations.py", "upload_plan"),
                                  ("`driver.run` (upload, then download)", "driver.py", "run"),
                                  ("`PymavlinkTransport.recv`", "pymavlink_transport.py", "recv"),
                                  ("`mavutil.mavudp.select` (blocked, waiting for the mock)", "mavutil.py", "select"),
                                  ("`mavutil.recv_msg` (pymavlink parse)", "mavutil.py", "recv_msg"),
                                  ("`pymavlink_transport._decode`", "pymavlink_transport.py", "_decode"),
                                  ("`PymavlinkTransport.send`", "pymavlink_transport.py", "send"),
                                  ("`pymavlink_transport._encode`", "pymavlink_transport.py", "_encode"),
                                  ("`client.*._on` (the protocol machines)", "client.py", "_on"),
                                  ("`operations.compare`", "operations.py", "compare"),
                                  ("`time.sleep`", "", "<built-in method time.sleep>")]:
            c, tt, ct = _find(g, part, func)
            w(f"| {label} | {c} | {fmt_s(tt)} | {fmt_s(ct)} |")
        w("")
        for title, stats in (("Ground station (main thread)", g), ("Mock vehicle (its thread, from its start)", m)):
            w(f"{title}, top 12 by own time:")
            w("")
            w("| function | calls | own time | cumulative |")
            w("|---|---:|---:|---:|")
            for name, nc, tt, ct in _rows(stats, lambda r: r[2], 12):
                w(f"| `{name}` | {nc} | {fmt_s(tt)} | {fmt_s(ct)} |")
            w("")
    lossy = [r for r in runs if r.client == "ours" and r.profile != "clean" and r.upload_s is not None]
    if lossy:
        w("### Lossy link: waiting for retry timers")
        w("")
        w(f"From the timestamps of our mission traffic. A gap > {STALL_S:g} s between two mission messages is a "
          "wait for a retry timer: in the upload, the mock's re-request (ArduPilot 1 s, PX4 0.25 s: *ended by the "
          "vehicle*) or our 1.5 s timeout; in the download, our 0.25 s item timeout; plus the 1.5 s pause before "
          "a new attempt. Medians over the runs of ours.")
        w("")
        w("| firmware | profile | items | upload | waits | time waiting | share | ended by the vehicle | items sent "
          "again | verify download | waits | time waiting | share | REQUEST_LISTs sent |")
        w("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for f in args.firmwares:
            for p in args.profile_names:
                for n in args.sizes:
                    rs = [r for r in lossy if (r.firmware, r.profile, r.size) == (f, p, n)]
                    if not rs:
                        continue
                    up = med([r.upload_s for r in rs])
                    up_wait = med([r.up["stall_s"] for r in rs])
                    dl = [r for r in rs if r.total_s is not None]
                    dls = med([r.total_s - r.upload_s for r in dl])
                    dl_wait = med([r.down["stall_s"] for r in dl])
                    share = lambda a, b: "–" if a is None or not b else f"{100 * a / b:.0f} %"
                    w(f"| {f} | {p} | {n} | {fmt_s(up)} | {med([r.up['stalls'] for r in rs]):g} | {fmt_s(up_wait)} | "
                      f"{share(up_wait, up)} | {med([r.up['ended_by_vehicle'] for r in rs]):g} | "
                      f"{med([r.up['resent_items'] for r in rs]):g} | {fmt_s(dls)} | "
                      f"{med([r.down['stalls'] for r in dl]) if dl else 0:g} | {fmt_s(dl_wait)} | "
                      f"{share(dl_wait, dls)} | {med([r.down['request_lists'] for r in dl]) if dl else 0:g} |")
        w("")
    if whatif:
        w("## What the suggested fixes would gain")
        w("")
        w("Measured the same way as above (fresh mock per run, medians, the mock checked), with `src/` unchanged: "
          "the mock in a process of its own (`RemoteMock`, multiprocessing spawn: nothing shared with the ground "
          "station, as with a real vehicle) and as a thread of the benchmark's process (`LocalMock`), or ours with "
          "other `Timing` through `LinkOptions` (what `--timeout` and `--retries` set).")
        w("")
        w("| firmware | profile | items | variant | ours upload | MAVSDK upload | ratio | ours upload + verify "
          "| ok ours | ok MAVSDK |")
        w("|---|---|---:|---|---:|---:|---:|---:|---:|---:|")
        for row in whatif:
            w(f"| {row['firmware']} | {row['profile']} | {row['items']} | {row['variant']} | {fmt_s(row['ours_up'])} | "
              f"{fmt_s(row['mavsdk_up'])} | {fmt_ratio(row['ours_up'], row['mavsdk_up'])} | "
              f"{fmt_s(row['ours_total'])} | {row['ours_ok']} | {row['mavsdk_ok'] if row['mavsdk_ok'] != '0/0' else '–'} |")
        w("")
    w("## All runs")
    w("")
    w("| client | firmware | profile | items | repeat | load | upload | upload + verify | upload ok | verified | notes |")
    w("|---|---|---|---:|---:|---:|---:|---:|---|---|---|")
    for r in runs:
        note = ""
        if r.client == "mavsdk" and r.attempts > 1:
            note = (f"≤ {ATTEMPTS} calls: call {r.attempts} succeeded after {fmt_s(r.retry_s)}" if r.retry_s is not None
                    else f"all {r.attempts} calls failed")
        w(f"| {r.client} | {r.firmware} | {r.profile} | {r.size} | {r.repeat} | {r.load:.2f} | {fmt_s(r.upload_s)} | "
          f"{fmt_s(r.total_s)} | {'yes' if r.upload_ok else 'no'} | {'yes' if r.verify_ok else 'no'} | {note} |")
    w("")
    text = "\n".join(lines)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


# -- main ----------------------------------------------------------------------------------------

def _what_if_size(size, args) -> int:
    return args.what_if_lossy_items if size is None else max(args.sizes) if size == "max" else int(size)


def _save(args, runs: list[Run], meta: dict, prof: dict | None, whatif: list[dict]) -> None:
    if args.raw is None:
        return
    keep = argparse.Namespace(**{k: v for k, v in vars(args).items() if k not in ("raw", "report_from")})
    if prof is not None:  # pstats.Stats holds a stream: keep its table only
        prof = {**prof, "gcs": SimpleNamespace(stats=prof["gcs"].stats), "mock": SimpleNamespace(stats=prof["mock"].stats)}
    args.raw.write_bytes(pickle.dumps({"args": keep, "runs": runs, "meta": meta, "prof": prof, "whatif": whatif}))


def _csv(kind: Callable) -> Callable:
    return lambda text: [kind(x) for x in text.split(",") if x.strip()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sizes", type=_csv(int), default=[10, 100, 1000])
    ap.add_argument("--profiles", type=_csv(str), default=["clean", "lossy-radio-20"])
    ap.add_argument("--firmware", choices=["ardupilot", "px4", "both"], default="ardupilot")
    ap.add_argument("--clients", type=_csv(str), default=["ours", "mavsdk"])
    ap.add_argument("--no-cprofile", action="store_true", help="skip the cProfile of one clean upload of ours")
    ap.add_argument("--no-what-if", action="store_true",
                    help="skip measuring what the suggested fixes would gain (mock patched or in its own process)")
    ap.add_argument("--what-if-lossy-items", type=int, default=100,
                    help="mission size of the lossy what-if runs (default 100)")
    ap.add_argument("--jobs", type=int, default=1,
                    help="lossy runs (their time is retry timers, not CPU) this many at once, each in its own "
                         "process; clean runs are always one at a time (default 1)")
    ap.add_argument("--mock", choices=sorted(MOCKS), default="process",
                    help="where the mock runs for the tables: a process of its own (default) or a thread of this one")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--raw", type=Path, metavar="PICKLE",
                    help="also keep every run in this pickle, rewritten after each run (a long run's safety net)")
    ap.add_argument("--report-from", type=Path, metavar="PICKLE", help="only rewrite --out from a --raw pickle")
    args = ap.parse_args(argv)
    if args.report_from is not None:
        saved = pickle.loads(args.report_from.read_bytes())
        text = write_results(args.out, saved["args"], saved["runs"], saved["meta"], saved["prof"], saved["whatif"])
        print(text)
        return 0
    args.firmwares = ["ardupilot", "px4"] if args.firmware == "both" else [args.firmware]
    profiles = [load_profile(p) for p in args.profiles]
    args.profile_names = [p.name for p in profiles]
    capacity = max(700, max(args.sizes))
    if "mavsdk" in args.clients:
        from mavsdk import log_subscribe

        log_subscribe(_mavsdk_log)
    shown = list(sys.argv[1:] if argv is None else argv)
    if "--raw" in shown:  # a local safety net, not part of what the command measures
        i = shown.index("--raw")
        del shown[i:i + 2]
    meta = {"command": " ".join([".venv/bin/python", "benchmarks/upload_speed.py", *shown]),
            "machine": platform.machine(), "cores": os.cpu_count(), "python": platform.python_version(),
            "mavsdk": importlib.metadata.version("mavsdk"), "pymavlink": importlib.metadata.version("pymavlink"),
            "started": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M"),
            "load_start": Path("/proc/loadavg").read_text().strip(), "capacity": capacity}
    began = time.monotonic()

    def log(line: str) -> None:
        print(f"{time.monotonic() - began:7.1f} s  {line}", file=sys.stderr, flush=True)

    runs: list[Run] = []

    def done(run: Run) -> None:
        if not run.variant:
            runs.append(run)
        else:
            lossy_whatif.append(run)
        log(_line(run))
        _save(args, runs, meta, None, [])

    main_jobs = [Job(client, fw, replace(profile, seed=profile.seed + r), n, r, capacity, mock=args.mock)
                 for fw in args.firmwares for profile in profiles for n in args.sizes for r in range(args.repeats)
                 for client in (args.clients if r % 2 == 0 else list(reversed(args.clients)))]
    clean_jobs = [j for j in main_jobs if j.profile.name == "clean"]
    lossy_jobs = [j for j in main_jobs if j.profile.name != "clean"]
    lossy_whatif: list[Run] = []
    whatif_jobs: list[Job] = []
    lossy = next((p for p in profiles if p.name != "clean"), None)
    if not args.no_what_if and lossy is not None and "ours" in args.clients:
        whatif_jobs = [Job("ours", fw, replace(lossy, seed=lossy.seed + r), _what_if_size(size, args), r, capacity,
                           label, options, args.mock)
                       for fw in args.firmwares for label, options, size in LOSSY_WHAT_IF for r in range(args.repeats)]
    # 1. everything CPU-bound, one run at a time: the clean runs, the cProfile, the clean what-ifs
    run_jobs(clean_jobs, 1, done)
    prof = None
    if not args.no_cprofile and "ours" in args.clients:
        prof = profile_ours(build_plan(Firmware(args.firmwares[0]), max(args.sizes)), capacity)
        log("cProfile done")
    whatif: list[dict] = []
    if not args.no_what_if and set(args.clients) >= {"ours", "mavsdk"}:
        for fw in args.firmwares:
            whatif += clean_what_if(Firmware(fw), max(args.sizes), args.repeats, capacity, args.mock, log)
    # 2. the lossy runs (timer-bound): --jobs at a time, the longest first
    pending = sorted(lossy_jobs + whatif_jobs, key=lambda j: (-j.size * (4 if j.firmware == "ardupilot" else 1),
                                                              j.variant, j.client))
    run_jobs(pending, args.jobs, done)
    order = {id(j): i for i, j in enumerate(main_jobs)}
    key = {(j.client, j.firmware, j.profile.name, j.size, j.repeat): order[id(j)] for j in main_jobs}
    runs.sort(key=lambda r: key[(r.client, r.firmware, r.profile, r.size, r.repeat)])
    for fw in args.firmwares:
        if lossy is None or not whatif_jobs:
            continue
        for n in sorted({_what_if_size(size, args) for _, _, size in LOSSY_WHAT_IF}):
            base = [r for r in runs if (r.client, r.firmware, r.profile, r.size) == ("ours", fw, lossy.name, n)]
            if base:
                whatif.append({"firmware": fw, "profile": lossy.name, "items": n,
                               "variant": "default timing (1.5 s timeout, 5 retries: the table's runs)",
                               **summarize(base, fw, lossy.name, n)})
            for label, _, size in LOSSY_WHAT_IF:
                if _what_if_size(size, args) != n:
                    continue
                rs = [r for r in lossy_whatif if r.firmware == fw and r.variant == label]
                whatif.append({"firmware": fw, "profile": lossy.name, "items": n, "variant": label,
                               **summarize(rs, fw, lossy.name, n)})
    meta["jobs"] = args.jobs
    meta["finished"] = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M")
    meta["load_end"] = Path("/proc/loadavg").read_text().strip()
    meta["wall_min"] = (time.monotonic() - began) / 60
    _save(args, runs, meta, prof, whatif)
    text = write_results(args.out, args, runs, meta, prof, whatif)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
