"""A scripted vehicle for the link tests: in fake time (``test_client``) or over real UDP.

``FakeVehicle`` is a sans-IO autopilot (ArduPilot-like item by item, or PX4-like atomic) that can
refuse, ack early or stay silent; ``Loopback`` is a lossy in-memory link for fake time.
``run_vehicle_over_udp`` drives a ``FakeVehicle`` over a real ``PymavlinkTransport`` in a thread,
with heartbeats at 1 Hz and optionally MAVLink 2 signing.
"""

from __future__ import annotations

import heapq
import itertools
import math
import threading
import time
from typing import Self

from uavpath_mission.link.messages import (
    Address,
    CommandAck,
    CommandLong,
    Heartbeat,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionRequest,
    MissionRequestInt,
    MissionRequestList,
    MissionResult,
)
from uavpath_mission.mission.items import MissionItem

R = MissionResult


def make_items(n: int, mission_type: int = 0) -> list[MissionItem]:
    command = {0: 16, 1: 5001, 2: 5100}[mission_type]
    return [MissionItem(seq=i, frame=6, command=command, param1=float(i % 3), param4=math.nan if i % 2 else 0.0,
                        x=473_977_000 + 37 * i, y=85_455_000 - 11 * i, z=30.0 + 0.5 * i,
                        current=int(i == 0), mission_type=mission_type) for i in range(n)]


class FakeVehicle:
    """A scripted autopilot: ArduPilot-like (item by item, INVALID_SEQUENCE acks) or PX4-like (atomic)."""

    def __init__(self, *, sysid=1, legacy=False, atomic=False, refuse_at=None, early_ack_after=None,
                 silent=False, refuse_clear=None, command_result=None, ack_commands=True, stored=None,
                 retry_s=1.0, give_up_s=8.0, heartbeat_s=None, home=None, home_result=None, home_delay_s=0.0):
        self.sysid, self.legacy, self.atomic = sysid, legacy, atomic
        self.refuse_at, self.early_ack_after, self.silent = refuse_at, early_ack_after, silent
        self.refuse_clear, self.command_result, self.ack_commands = refuse_clear, command_result, ack_commands
        self.retry_s, self.give_up_s = retry_s, give_up_s
        # In fake time: a HEARTBEAT every ``heartbeat_s`` from t = 0 (None: none, as before).
        self.heartbeat_s, self.next_heartbeat_s = heartbeat_s, 0.0 if heartbeat_s else None
        self.store = {0: [], 1: [], 2: []}
        self.store.update({k: list(v) for k, v in (stored or {}).items()})
        self.rx = None  # the upload being received
        self.completed = None  # (mission_type, count) of the last finished upload
        self.current = 0
        # MAV_CMD_REQUEST_MESSAGE 242: None (the default) no answer at all, as an old vehicle; else
        # COMMAND_ACK ``home_result`` (0 accepted; a tuple: per request) and, if accepted and ``home`` is a HomePosition,
        # that after ``home_delay_s`` (on the next poll at or after it).
        self.home, self.home_result, self.home_delay_s = home, home_result, home_delay_s
        self.home_due_s = None
        self.home_requests = 0
        self.heard = []  # every message for us, in the order it came

    @property
    def deadline_s(self):
        times = [t for t in (self.rx["deadline"] if self.rx else None, self.next_heartbeat_s, self.home_due_s)
                 if t is not None]
        return min(times) if times else None

    def _to(self, m):
        return Address(self.sysid, 1, m.addr.src_system, m.addr.src_component)

    def _request(self):
        cls = MissionRequest if self.legacy else MissionRequestInt
        return cls(self.rx["reply"], self.rx["next"], self.rx["mt"])

    def receive(self, m, now):
        if self.silent or m.addr.target_system not in (0, self.sysid):
            return []
        self.heard.append(m)
        to = self._to(m)
        if isinstance(m, MissionCount):
            if self.rx is None:
                self.rx = {"mt": m.mission_type, "count": m.count, "next": 0, "buf": [], "reply": to, "last": now}
                if not self.atomic:
                    self.store[m.mission_type] = self.store[m.mission_type][:m.count]
            self.rx["deadline"] = now + self.retry_s
            return [self._request()]
        if isinstance(m, MissionItemInt):
            return self._item(m.item, to, now)
        if isinstance(m, MissionAck):
            self.rx = None
            return []
        if isinstance(m, MissionRequestList):
            return [MissionCount(to, len(self.store[m.mission_type]), m.mission_type)]
        if isinstance(m, MissionRequestInt):
            items = self.store[m.mission_type]
            return [MissionItemInt(to, items[m.seq])] if 0 <= m.seq < len(items) else [MissionAck(to, R.ERROR, m.mission_type)]
        if isinstance(m, MissionClearAll):
            if self.refuse_clear is not None:
                return [MissionAck(to, self.refuse_clear, m.mission_type)]
            for mt in (self.store if m.mission_type == 255 else [m.mission_type]):
                self.store[mt] = []
            return [MissionAck(to, R.ACCEPTED, m.mission_type)]
        if isinstance(m, CommandLong) and m.command == 512 and int(m.params[0]) == 242:
            self.home_requests += 1
            if self.home_result is None:
                return []
            # A tuple of results: one per request, the last repeated.
            results = self.home_result if isinstance(self.home_result, tuple) else (self.home_result,)
            result = results[min(self.home_requests, len(results)) - 1]
            out = [CommandAck(to, 512, result)]
            if result == 0 and self.home is not None:
                if self.home_delay_s <= 0:
                    return [self.home] + out
                if self.home_due_s is None:  # a late answer is not put off by a repeated request
                    self.home_due_s = now + self.home_delay_s
            return out
        if isinstance(m, CommandLong) and m.command == 224:
            seq = int(m.params[0])
            if self.command_result is not None:
                return [CommandAck(to, 224, self.command_result)]
            if not 0 <= seq < len(self.store[0]):
                return [CommandAck(to, 224, 4)]
            self.current = seq
            out = [CommandAck(to, 224, 0)] if self.ack_commands else []
            return out + [MissionCurrent(Address(self.sysid, 1), seq, len(self.store[0]))]
        return []

    def _item(self, item, to, now):
        mt = item.mission_type
        rx = self.rx
        if rx is None or rx["mt"] != mt:
            if self.completed == (mt, item.seq + 1):  # the last item again: the ACK was lost (PX4 re-acks)
                return [MissionAck(to, R.ACCEPTED, mt)]
            return []
        if item.seq != rx["next"]:
            return [] if self.atomic else [MissionAck(to, R.INVALID_SEQUENCE, mt)]
        if self.refuse_at is not None and item.seq == self.refuse_at[0]:
            self.rx = None
            return [MissionAck(to, self.refuse_at[1], mt)]
        if self.atomic:
            rx["buf"].append(item)
        elif item.seq < len(self.store[mt]):
            self.store[mt][item.seq] = item
        else:
            self.store[mt].append(item)
        rx["next"] += 1
        rx["last"], rx["deadline"] = now, now + self.retry_s
        if self.early_ack_after == rx["next"]:
            self.rx = None
            return [MissionAck(to, R.ACCEPTED, mt)]
        if rx["next"] == rx["count"]:
            if self.atomic:
                self.store[mt] = rx["buf"]
            self.rx, self.completed = None, (mt, rx["count"])
            return [MissionAck(to, R.ACCEPTED, mt)]
        return [self._request()]

    def poll(self, now):
        beat = []
        if self.next_heartbeat_s is not None and now >= self.next_heartbeat_s:
            self.next_heartbeat_s = now + self.heartbeat_s
            beat = [Heartbeat(Address(self.sysid, 1), 2, 3)]
        if self.home_due_s is not None and now >= self.home_due_s:
            self.home_due_s = None
            beat.append(self.home)
        return beat + self._poll_transfer(now)

    def _poll_transfer(self, now):
        rx = self.rx
        if rx is None or now < rx["deadline"]:
            return []
        if now - rx["last"] >= self.give_up_s:
            self.rx = None
            return [MissionAck(rx["reply"], R.OPERATION_CANCELLED, rx["mt"])]
        rx["deadline"] = now + self.retry_s
        return [self._request()]


class Loopback:
    """Both directions of a link: drops, duplicates, and delivers after a jittered delay (so reorders)."""

    def __init__(self, rng=None, loss=0.0, dup=0.0, delay=(0.01, 0.01)):
        self.rng, self.loss, self.dup, self.delay = rng, loss, dup, delay
        self.queue, self.counter = [], itertools.count()

    def send(self, messages, to, now):
        for m in messages:
            copies = 2 if self.rng and self.rng.random() < self.dup else 1
            for _ in range(copies):
                if self.rng and self.rng.random() < self.loss:
                    continue
                t = now + (self.rng.uniform(*self.delay) if self.rng else self.delay[0])
                heapq.heappush(self.queue, (t, next(self.counter), to, m))

    def next_time(self):
        return self.queue[0][0] if self.queue else None

    def due(self, now):
        while self.queue and self.queue[0][0] <= now:
            _, _, to, m = heapq.heappop(self.queue)
            yield to, m


MAV_TYPE_QUADROTOR = 2
AUTOPILOT_ARDUPILOT = 3
AUTOPILOT_PX4 = 12


class UdpVehicle:
    """A ``FakeVehicle`` on a real MAVLink 2 link (system 1, component 1), run by a thread.

    ``stop()`` (or leaving the ``with`` block) ends the thread and closes the connection;
    ``errors`` holds anything the thread raised, ``rejected`` the packets the transport dropped
    for a missing or wrong signature.
    """

    def __init__(self, connection: str, vehicle: FakeVehicle | None = None, *, autopilot: int = AUTOPILOT_ARDUPILOT,
                 signing_key: bytes | None = None, heartbeat_period_s: float = 1.0):
        from uavpath_mission.link.connections import parse_connection
        from uavpath_mission.link.pymavlink_transport import PymavlinkTransport

        self.vehicle = vehicle if vehicle is not None else FakeVehicle(atomic=autopilot == AUTOPILOT_PX4)
        self.autopilot, self.period_s = autopilot, heartbeat_period_s
        self.transport = PymavlinkTransport.open(parse_connection(connection), signing_key=signing_key,
                                                 system_id=self.vehicle.sysid, component_id=1, one_peer=True)
        self.received: list = []  # every message the vehicle heard
        self.errors: list[BaseException] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"fake-vehicle-{connection}", daemon=True)
        self._thread.start()

    @property
    def rejected(self) -> int:
        return self.transport.rejected_unsigned

    def _heartbeat(self) -> Heartbeat:
        return Heartbeat(Address(self.vehicle.sysid, 1), MAV_TYPE_QUADROTOR, self.autopilot, system_status=4)

    def _run(self) -> None:
        next_heartbeat = time.monotonic()
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= next_heartbeat:
                    self.transport.send(self._heartbeat())
                    next_heartbeat = now + self.period_s
                due = self.vehicle.deadline_s
                if due is not None and now >= due:
                    self._send(self.vehicle.poll(now))
                wait = min(0.05, next_heartbeat - now)
                if due is not None:
                    wait = min(wait, due - now)
                msg = self.transport.recv(max(0.0, wait))
                if msg is not None:
                    self.received.append(msg)
                    self._send(self.vehicle.receive(msg, time.monotonic()))
        except BaseException as exc:  # noqa: BLE001 - reported to the test through .errors
            self.errors.append(exc)

    def _send(self, messages) -> None:
        for m in messages:
            self.transport.send(m)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3.0)
        self.transport.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def run_vehicle_over_udp(connection: str, vehicle: FakeVehicle | None = None, *,
                         autopilot: int = AUTOPILOT_ARDUPILOT, signing_key: bytes | None = None) -> UdpVehicle:
    """Start ``vehicle`` (a fresh ArduPilot- or PX4-like one by default) on ``connection`` (e.g.
    ``udpin:127.0.0.1:PORT``, where a ground station then connects with ``udpout:``), sending
    heartbeats of ``autopilot`` (3 ArduPilot, 12 PX4) at 1 Hz, signed with ``signing_key`` if given;
    runs until ``stop()``."""
    return UdpVehicle(connection, vehicle, autopilot=autopilot, signing_key=signing_key)
