"""The mock vehicle on a real MAVLink 2 link: a thread, a transport, a fault filter.

``MockRunner`` opens a ``PymavlinkTransport`` as the vehicle (system 1, component 1 by default),
and loops: receive (with a short timeout), pass what came through the profile's ``FaultyLink``,
hand it to the sans-IO vehicle, send its (filtered) answers, and call ``vehicle.poll`` at its
``deadline_s`` (heartbeats, re-requests, upload timeouts). The vehicle faults of the profile are
played here: ``nack_item`` goes into the server's ``refuse`` table, ``reboot_after_items`` power-
cycles the vehicle (``reboot``; a bare server: ``power_cycle``) and mutes the link for
``reboot_silence_s``.

With ``require_signing`` the transport signs what it sends and drops every unsigned or badly
signed packet (``rejected`` counts them), as a vehicle with MAVLink 2 signing set up does.

``embedded(firmware, home)`` starts a mock on a free 127.0.0.1 UDP port and returns the
connection a ground station in the same process uses: the vehicle listens (``udpin``) and the
ground station sends first (``udpout``; our ground station sends its heartbeat at once). MAVSDK's
ground station sends nothing before it hears a vehicle, so for it pass ``gcs_listens=True``
(vehicle ``udpout``, ground station ``udpin``).
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable
from typing import Any, Self

from ..errors import LinkError
from ..link.connections import Connection, parse_connection
from ..link.messages import (
    Message,
    MissionAck,
    MissionItemInt,
    MissionRequest,
    MissionRequestInt,
    MissionResult,
)
from .faults import CLEAN, FaultProfile, FaultyLink
from .ports import free_udp_port

MAX_WAIT_S = 0.02  # longest single receive: deadlines and delayed copies are never later than this
JOIN_S = 3.0
VEHICLE_SYSTEM_ID = 1
VEHICLE_COMPONENT_ID = 1

EventSink = Callable[[str], None]
_STAMPED = re.compile(r"-?\d+(\.\d+)? s: ")  # "12.3 s: armed", as MockVehicle writes its events


class MockRunner:
    """Runs ``vehicle_factory()`` (a sans-IO vehicle: ``start``/``receive``/``poll``/``deadline_s``,
    with a ``server`` holding the lists and a ``reboot(now_s)``, or a bare ``VehicleMissionServer``)
    on ``conn`` in a thread, through ``profile``'s faults.

    ``start()`` opens the link (raising LinkError at once if it cannot) and starts the thread;
    ``stop()`` ends it and closes the link; use it as a context manager. ``events`` collects one
    line per finished transfer (the vehicle's and its server's ``events``) and per fault played;
    ``on_event`` is also called with each, from the runner's thread. Each line starts with the
    time since the runner was made ("12.3 s: ..."), the vehicle's clock. ``error`` holds anything the
    thread raised.
    """

    def __init__(self, vehicle_factory: Callable[[], Any], conn: Connection, *, profile: FaultProfile = CLEAN,
                 require_signing: bytes | None = None, system_id: int = VEHICLE_SYSTEM_ID,
                 component_id: int = VEHICLE_COMPONENT_ID, on_event: EventSink | None = None,
                 clock: Callable[[], float] | None = None):
        self.vehicle_factory, self.conn, self.profile = vehicle_factory, conn, profile
        self.require_signing = require_signing
        self.system_id, self.component_id = system_id, component_id
        if clock is None:  # seconds since the runner was made: the vehicle's times read as uptime
            t0 = time.monotonic()
            clock = lambda: time.monotonic() - t0
        self.on_event, self.clock = on_event, clock
        self.vehicle: Any = None
        self.link = FaultyLink(profile)
        self.transport = None
        self._rejected = 0
        self.events: list[str] = []
        self.error: BaseException | None = None
        self.items_taken = 0  # upload items the vehicle took (counted for reboot_after_items)
        self.rebooted = False
        self._seen: list[tuple[list[str], int]] = []  # (an event list, how much of it was reported)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- lifecycle --------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def rejected(self) -> int:
        """Packets dropped for a missing or wrong signature (kept after ``stop``)."""
        if self.transport is not None:
            self._rejected = self.transport.rejected_unsigned
        return self._rejected

    @property
    def server(self):
        return getattr(self.vehicle, "server", self.vehicle)

    def start(self) -> Self:
        if self._thread is not None:
            raise RuntimeError("a MockRunner starts once")
        from ..link.pymavlink_transport import PymavlinkTransport

        self.transport = PymavlinkTransport.open(self.conn, signing_key=self.require_signing,
                                                 system_id=self.system_id, component_id=self.component_id, one_peer=True)
        try:
            self.vehicle = self.vehicle_factory()
            if self.profile.nack_item is not None:
                self.server.refuse[self.profile.nack_item] = int(self.profile.nack_result)
            self._seen = [(lst, 0) for lst in _event_lists(self.vehicle)]
        except BaseException:
            self.transport.close()
            raise
        self._thread = threading.Thread(target=self._run, name=f"mock-vehicle-{self.conn.text or self.conn.url}",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=JOIN_S)
        if self.transport is not None and (self._thread is None or not self._thread.is_alive()):
            self._rejected = self.transport.rejected_unsigned
            self.transport.close()
            self.transport = None

    def join(self, timeout_s: float | None = None) -> bool:
        """Wait for the thread (it only ends on ``stop`` or an error); True once it has ended."""
        if self._thread is not None:
            self._thread.join(timeout_s)
        return not self.running

    def __enter__(self) -> Self:
        return self if self._thread is not None else self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- the loop ---------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._send(self.vehicle.start(self.clock()), self.clock())
            self._report()
            while not self._stop.is_set():
                self._step()
        except BaseException as exc:  # noqa: BLE001 - kept for the caller (error)
            self.error = exc

    def _step(self) -> None:
        now = self.clock()
        due = self.link.due(now)
        for msg in due.outgoing:
            self._write(msg)
        for msg in due.incoming:
            self._deliver(msg, now)
        muted = self.link.muted(now)
        deadline = getattr(self.vehicle, "deadline_s", None)
        if not muted and deadline is not None and now >= deadline:
            self._send(self.vehicle.poll(now), now)
            self._report()
            return
        wait = MAX_WAIT_S
        for t in (None if muted else deadline, self.link.next_due_s,
                  self.link.muted_until_s if muted else None):
            if t is not None:
                wait = min(wait, t - now)
        msg = self.transport.recv(max(0.0, wait))
        if msg is not None:
            now = self.clock()
            for m in self.link.incoming([msg], now):
                self._deliver(m, now)

    def _deliver(self, msg: Message, now: float) -> None:
        if self.link.muted(now):
            return
        busy = bool(getattr(self.server, "busy", False))
        out = self.vehicle.receive(msg, now)
        if busy and isinstance(msg, MissionItemInt) and _took(msg, out):
            self.items_taken += 1
            n = self.profile.reboot_after_items
            if n is not None and not self.rebooted and self.items_taken >= n:
                self._reboot(now)
                return  # its answer to that item never left
        self._send(out, now)
        self._report()

    def _reboot(self, now: float) -> None:
        self.rebooted = True
        silence = self.profile.reboot_silence_s
        self._report()  # what happened before, then the fault, then what the vehicle lost to it
        self._event(f"rebooted after {self.items_taken} upload items: the transfer in progress is lost, "
                    f"silent for {silence:g} s")
        reboot = getattr(self.vehicle, "reboot", None)
        if reboot is not None:
            reboot(now)
        else:  # a bare VehicleMissionServer: only the protocol side to power-cycle
            self.server.power_cycle()
        self.link.mute(now + silence)
        self._report()

    def _send(self, msgs: list[Message], now: float) -> None:
        for msg in self.link.outgoing(list(msgs), now):
            self._write(msg)

    def _write(self, msg: Message) -> None:
        try:
            self.transport.send(msg)
        except OSError:  # nobody listening yet (ICMP port unreachable): like a radio, just lost
            pass

    def _report(self) -> None:
        for i, (lst, n) in enumerate(self._seen):
            if len(lst) > n:
                self._seen[i] = (lst, len(lst))
                for line in lst[n:]:
                    self._event(line)

    def _event(self, line: str) -> None:
        if not _STAMPED.match(line):
            line = f"{self.clock():.1f} s: {line}"
        self.events.append(line)
        if self.on_event is not None:
            self.on_event(line)


def _event_lists(vehicle: Any) -> list[list[str]]:
    """The vehicle's event lists: its own and its server's (once if they are the same list)."""
    lists: list[list[str]] = []
    for owner in (vehicle, getattr(vehicle, "server", None)):
        lst = getattr(owner, "events", None)
        if isinstance(lst, list) and not any(lst is seen for seen in lists):
            lists.append(lst)
    return lists


def _took(item: MissionItemInt, out: list[Message]) -> bool:
    """The vehicle took ``item``: it asked for the next one, or acked the whole upload."""
    seq, t = item.item.seq, item.item.mission_type
    for m in out:
        if isinstance(m, (MissionRequestInt, MissionRequest)) and m.mission_type == t and m.seq == seq + 1:
            return True
        if isinstance(m, MissionAck) and m.mission_type == t and m.result == MissionResult.ACCEPTED:
            return True
    return False


def embedded(firmware, home, *, profile: FaultProfile = CLEAN, require_signing: bytes | None = None,
             gcs_listens: bool = False, on_event: EventSink | None = None, speed: float = 1.0,
             **vehicle_kw: Any) -> tuple[MockRunner, Connection]:
    """A started ``MockVehicle`` of ``firmware`` at ``home`` on a free 127.0.0.1 UDP port, and the
    Connection a ground station in this process uses to reach it. Stop the runner when done.

    ``speed`` > 1 runs the vehicle's clock that many times faster than the wall clock (its flight,
    its streams and its protocol timers alike), so tests can fly whole missions quickly."""
    t0 = time.monotonic()
    clock = (lambda: (time.monotonic() - t0) * speed)
    from .vehicle import MockVehicle

    def factory():
        return MockVehicle(firmware=firmware, home=home, **vehicle_kw)

    last: LinkError | None = None
    for _ in range(5):  # the free port may be taken between the probe and the bind
        port = free_udp_port()
        vehicle_side, gcs_side = ("udpout", "udpin") if gcs_listens else ("udpin", "udpout")
        conn = parse_connection(f"{vehicle_side}:127.0.0.1:{port}")
        try:
            runner = MockRunner(factory, conn, profile=profile, require_signing=require_signing,
                                on_event=on_event, clock=clock).start()
        except LinkError as exc:
            last = exc
            continue
        return runner, parse_connection(f"{gcs_side}:127.0.0.1:{port}")
    raise LinkError(f"cannot start the embedded mock vehicle: {last}")
