"""Fly the stored mission: arm, MISSION_START, follow the vehicle until it lands or completes.

``FlyClient`` is a sans-IO machine (``link.machine``): ``start`` sends COMMAND_LONG
COMPONENT_ARM_DISARM (400); an accepted COMMAND_ACK is followed by MISSION_START (300); both are
resent (confirmation + 1) on a timeout; a mission seen running (MISSION_CURRENT ACTIVE, an item
reached) counts as MISSION_START's acceptance, its ACK lost. Once started it records every
GLOBAL_POSITION_INT (in the order of the vehicle's ``time_boot_ms``: a copy that overtook another
goes back to its place, a second copy of one is dropped) and MISSION_ITEM_REACHED and is done, ok, when after having been armed a HEARTBEAT shows the vehicle
disarmed (landed), or MISSION_CURRENT shows the mission COMPLETE (5; it then waits briefly for the
touchdown's disarm), or it has hovered ``hold_s`` at the last item (a loiter ending never
completes). A refused command, silence or the caller's time limit end it not ok.
"""

from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass

from ..errors import LinkError
from ..mission.items import Firmware, MissionItem
from .client import MAV_RESULT_IN_PROGRESS, MAV_RESULT_NAMES, _Client
from .driver import Transport, run
from .machine import Outcome
from .messages import (
    MAV_MODE_FLAG_SAFETY_ARMED,
    CommandAck,
    CommandLong,
    GlobalPositionInt,
    Heartbeat,
    Message,
    MissionCurrent,
    MissionItemReached,
)
from .operations import LinkOptions, Progress, _gcs_heartbeat, _kw, download_list, find_vehicle

MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_MISSION_START = 400, 300
COMMAND_NAMES = {MAV_CMD_COMPONENT_ARM_DISARM: "COMPONENT_ARM_DISARM", MAV_CMD_MISSION_START: "MISSION_START"}
MISSION_STATE_ACTIVE, MISSION_STATE_COMPLETE = 3, 5
HOVER_MPS = 0.2  # slower than this is holding position
DEFAULT_HOLD_S = 3.0
LAND_GRACE_S = 2.0  # after COMPLETE: how long to wait for a landing's disarm
# A position this much older than the newest is not a late copy: the vehicle's clock started
# again (a reboot), and the samples go on in arrival order.
REORDER_WINDOW_MS = 5000

Sample = tuple[float, int, int, int, int]  # (seconds since start, lat e7, lon e7, alt mm AMSL, relative alt mm)


class FlyClient(_Client):
    """Arm, start the mission and follow it (see the module docstring)."""

    def __init__(self, *, time_limit_s: float, hold_s: float = DEFAULT_HOLD_S, last_seq_is_total: bool = True,
                 **kw) -> None:
        super().__init__(**kw)
        if not (math.isfinite(time_limit_s) and time_limit_s > 0):
            raise ValueError(f"time limit must be a finite number of seconds > 0, not {time_limit_s!r}")
        self.time_limit_s, self.hold_s = time_limit_s, hold_s
        self.last_seq_is_total = last_seq_is_total  # ArduPilot: MISSION_CURRENT.total leaves home (seq 0) out
        self.samples: list[Sample] = []
        self._boot_ms: list[int] = []  # the samples' time_boot_ms, since the vehicle's clock last started
        self._epoch = 0  # where in ``samples`` that clock started
        self.reached: list[int] = []
        self.current: tuple[int, int] = (0, 0)  # (MISSION_CURRENT seq, total)
        self.landed = False
        self._command = MAV_CMD_COMPONENT_ARM_DISARM
        self._flying = self._armed = self._active = False
        self._t0 = self._end_s = 0.0
        self._hold_from: float | None = None
        self._grace_until: float | None = None

    @property
    def deadline_s(self) -> float | None:
        if self.done or not self._started:
            return None
        due = [self._end_s, self._retry_s, self._grace_until,
               None if self._hold_from is None else self._hold_from + self.hold_s]
        return min(t for t in due if t is not None)

    @deadline_s.setter
    def deadline_s(self, value: float | None) -> None:
        self._retry_s = None if getattr(self, "_flying", False) else value  # _Client's retry clock, while commanding

    def start(self, now_s: float) -> list[Message]:
        self._t0, self._end_s = now_s, now_s + self.time_limit_s
        return super().start(now_s)

    def poll(self, now_s: float) -> list[Message]:
        if self.done or not self._started:
            return []
        if self._grace_until is not None and now_s >= self._grace_until:
            return self._finish(True, "mission complete (the vehicle did not disarm: still in the air or standing armed)")
        if self._hold_from is not None and now_s >= self._hold_from + self.hold_s:
            return self._finish(True, f"holding at the last mission item {self.current[0]} for {self.hold_s:g} s")
        if now_s >= self._end_s:
            return self._finish(False, f"the flight did not end within the {self.time_limit_s:g} s time limit "
                                       f"(mission item {self.current[0]} of {self.current[1]})")
        if self._retry_s is not None and now_s >= self._retry_s:
            return super().poll(now_s)
        return []

    def _resend(self) -> list[Message]:
        params = (1.0,) + (0.0,) * 6 if self._command == MAV_CMD_COMPONENT_ARM_DISARM else (0.0,) * 7
        return [CommandLong(self._addr, self._command, params, confirmation=min(self._tries, 255))]

    def _waiting_for(self) -> str:
        return f"COMMAND_ACK to {COMMAND_NAMES[self._command]} ({self._command})"

    def _on(self, m: Message, now_s: float) -> list[Message]:
        if isinstance(m, CommandAck) and m.command == self._command and not self._flying:
            if m.result == MAV_RESULT_IN_PROGRESS:
                return self._arm(now_s, [])
            if m.result != 0:
                name = MAV_RESULT_NAMES.get(m.result, f"unknown MAV_RESULT {m.result}")
                return self._finish(False, f"vehicle refused {COMMAND_NAMES[m.command]} ({m.command}): {name}")
            if self._command == MAV_CMD_COMPONENT_ARM_DISARM:
                self._command = MAV_CMD_MISSION_START
                return self._arm(now_s, self._resend())
            self._flying = True
            self.deadline_s = None
            return []
        if isinstance(m, GlobalPositionInt):
            if self._record(m, now_s):
                self._hold(m, now_s)
        elif isinstance(m, MissionItemReached) and self._started_unacked():
            self.reached.append(m.seq)
        elif isinstance(m, MissionItemReached) and self._flying and (not self.reached or self.reached[-1] != m.seq):
            self.reached.append(m.seq)
        elif isinstance(m, MissionCurrent):
            self.current = (m.seq, m.total)
            if m.mission_state == MISSION_STATE_ACTIVE:
                self._started_unacked()
            if self._flying and m.mission_state == MISSION_STATE_ACTIVE:
                self._active = True
            if self._active and m.mission_state == MISSION_STATE_COMPLETE and self._grace_until is None:
                self._grace_until = now_s + LAND_GRACE_S
        elif isinstance(m, Heartbeat) and m.addr.src_component == self.target_component:
            armed = bool(m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            if self._flying and armed:
                self._armed = True
            elif self._flying and self._armed and not armed:
                self.landed = True
                return self._finish(True, "landed: the vehicle disarmed after the mission")
        return []

    def _started_unacked(self) -> bool:
        """The vehicle runs its mission while MISSION_START is still unacknowledged: the ACK was
        lost. Take that as the acceptance and stop resending, since a late copy could start a
        finished mission again. True when this is news."""
        if self._flying or self._command != MAV_CMD_MISSION_START:
            return False
        self._flying = True
        self.deadline_s = None
        return True

    def _record(self, m: GlobalPositionInt, now_s: float) -> bool:
        """Put the sample in its place by the vehicle's clock; True when it is the newest.

        A link may deliver copies out of order (UDP through a router, delayed radio packets) or
        twice (redundant links): taken in arrival order, such a sample would send the track back
        along its leg, and the flown-track check would cut a corner the vehicle flew."""
        t, sample = m.time_boot_ms, (now_s - self._t0, m.lat, m.lon, m.alt_mm, m.relative_alt_mm)
        times = self._boot_ms
        if times and t <= times[-1] and times[-1] - t <= REORDER_WINDOW_MS:
            k = bisect.bisect_left(times, t)
            if times[k] != t:
                times.insert(k, t)
                self.samples.insert(self._epoch + k, sample)
            return False
        if times and t < times[-1]:  # the clock started again
            self._epoch, times[:] = len(self.samples), []
        times.append(t)
        self.samples.append(sample)
        return True

    def _hold(self, m: GlobalPositionInt, now_s: float) -> None:
        seq, total = self.current
        last = seq >= (total if self.last_seq_is_total else total - 1)
        still = math.sqrt(m.vx ** 2 + m.vy ** 2 + m.vz ** 2) / 100.0 < HOVER_MPS
        if not (self._active and last and still and m.relative_alt_mm > 0):
            self._hold_from = None
        elif self._hold_from is None:
            self._hold_from = now_s


@dataclass(frozen=True)
class FlightReport:
    samples: tuple[Sample, ...]
    reached: tuple[int, ...]  # MISSION_ITEM_REACHED seqs, in arrival order
    items: tuple[MissionItem, ...]  # the mission the vehicle held (downloaded before the flight)
    firmware: Firmware  # the vehicle's flavour (ArduPilot's seq 0 is home, not flown)
    seconds: float
    landed: bool
    message: str


def fly_mission(transport: Transport, options: LinkOptions, *, time_limit_s: float,
                progress: Progress | None = None, hold_s: float = DEFAULT_HOLD_S,
                name: str = "the link") -> FlightReport:
    """Fly the vehicle's stored mission; the track it reported, or LinkError saying why not."""
    started = time.monotonic()
    vehicle = find_vehicle(transport, options, name, fallback=Firmware.ARDUPILOT)
    if vehicle.armed:
        # Joined mid-flight, the track would miss what was flown before: its gaps, filled with
        # the mission's route, would pass for a whole flight that was never watched.
        raise LinkError(f"{name}: the vehicle is already armed (flying, or ready to): fly arms it on the ground "
                        "and watches the whole mission; land or disarm it first")
    items = download_list(transport, vehicle, options, 0, name)
    if len(items) <= (1 if vehicle.firmware is Firmware.ARDUPILOT else 0):
        raise LinkError(f"{name}: the vehicle holds no mission to fly: upload one first")
    client = FlyClient(time_limit_s=time_limit_s, hold_s=hold_s,
                       last_seq_is_total=vehicle.firmware is Firmware.ARDUPILOT, **_kw(vehicle, options, 0))
    report = None if progress is None else (lambda m: progress("fly item", *m.current))
    outcome: Outcome = run(client, transport, deadline_s=time_limit_s + 5.0, heartbeat=_gcs_heartbeat(options),
                           on_progress=report)
    if not outcome.ok:
        raise LinkError(f"{name}: flight failed: {outcome.message}")
    return FlightReport(tuple(client.samples), tuple(client.reached), tuple(items),
                        vehicle.firmware, time.monotonic() - started, client.landed, outcome.message)
