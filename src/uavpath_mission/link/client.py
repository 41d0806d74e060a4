"""The ground-station side of the mission protocol as sans-IO machines (see ``link.machine``).

``UploadClient`` (MISSION_COUNT, answer requests, final ACK), ``DownloadClient`` (REQUEST_LIST,
COUNT, request items one by one, ACK), ``ClearClient`` (MISSION_CLEAR_ALL) and
``SetCurrentClient`` (MAV_CMD_DO_SET_MISSION_CURRENT) and ``HomeClient`` (HOME_POSITION, asked for
with MAV_CMD_REQUEST_MESSAGE). Each is fed what arrived and the time and
returns what to send; none raises for what the link or the vehicle does. Protocol facts:
``../shared/reference/mavlink-missions.md`` section 3.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ..mission.items import MissionItem
from .machine import Outcome, Timing
from .messages import (
    GCS_SYSTEM_ID,
    MAV_CMD_DO_SET_MISSION_CURRENT,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_COMP_ID_AUTOPILOT1,
    MAV_COMP_ID_MISSIONPLANNER,
    MAVLINK_MSG_ID_HOME_POSITION,
    Address,
    CommandAck,
    CommandLong,
    HomePosition,
    Message,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionRequest,
    MissionRequestInt,
    MissionRequestList,
    MissionResult,
    describe_result,
)

_KIND = {0: "mission", 1: "fence", 2: "rally", 255: "mission, fence and rally"}
# MAV_RESULT (COMMAND_ACK.result)
MAV_RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                    4: "FAILED", 5: "IN_PROGRESS", 6: "CANCELLED"}
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_IN_PROGRESS = 5
# While the vehicle is still heard from, a download asks for a missing item this many times as
# often as ``retries + 1``. At 20 % loss each way a request and its item both arrive 64 % of the
# time: with six tries an attempt at 1000 items loses one with a probability near 0.9 (0.36^6 per
# item; 1000-item verifications failed in 2 and 3 of 5 runs, benchmarks/upload_speed.py), with
# 24 tries 2e-8.
LIVE_ITEM_TRY_FACTOR = 4


class _Client:
    """Addressing, the retry clock and finishing, shared by the clients."""

    def __init__(self, *, own_system: int = GCS_SYSTEM_ID, own_component: int = MAV_COMP_ID_MISSIONPLANNER,
                 target_system: int = 1, target_component: int = MAV_COMP_ID_AUTOPILOT1,
                 mission_type: int = 0, timing: Timing | None = None) -> None:
        self.own_system = own_system
        self.own_component = own_component
        self.target_system = target_system
        self.target_component = target_component
        self.mission_type = mission_type
        self.timing = timing or Timing()
        self.kind = _KIND.get(mission_type, f"mission-type-{mission_type}")
        self.done = False
        self.outcome: Outcome | None = None
        self.deadline_s: float | None = None
        self._started = False
        self._tries = 0  # resends since the last progress

    # -- the Machine contract -------------------------------------------------------------
    def start(self, now_s: float) -> list[Message]:
        if self._started or self.done:
            return []
        self._started = True
        return self._arm(now_s, self._resend())

    def receive(self, message: Message, now_s: float) -> list[Message]:
        if self.done or not self._started or not self._for_us(message):
            return []
        return self._on(message, now_s)

    def poll(self, now_s: float) -> list[Message]:
        if self.done or self.deadline_s is None or now_s < self.deadline_s:
            return []
        if self._exhausted(now_s):
            text = (f"no answer from the vehicle after {self._tries + 1} tries "
                    f"while waiting for {self._waiting_for()}")
            return self._give_up(text)
        self._tries += 1
        self.deadline_s = now_s + self._timeout()
        return self._resend()

    # -- for subclasses -------------------------------------------------------------------
    @property
    def _addr(self) -> Address:
        return Address(self.own_system, self.own_component, self.target_system, self.target_component)

    def _for_us(self, message: Message) -> bool:
        """From the target system, and addressed to us or broadcast."""
        a = message.addr
        return (a.src_system == self.target_system and a.target_system in (0, self.own_system)
                and a.target_component in (0, self.own_component))

    def _arm(self, now_s: float, out: list[Message]) -> list[Message]:
        """Progress: restart the timeout and the retry count."""
        self._tries = 0
        self.deadline_s = now_s + self._timeout()
        return out

    def _finish(self, ok: bool, text: str, out: Sequence[Message] = (), **fields) -> list[Message]:
        self.done = True
        self.deadline_s = None
        self.outcome = Outcome(ok=ok, message=text, **fields)
        return list(out)

    def _give_up(self, text: str) -> list[Message]:
        return self._finish(False, text)

    def _timeout(self) -> float:
        return self.timing.timeout_s

    def _exhausted(self, now_s: float) -> bool:
        """No more resends: the last try timed out too."""
        return self._tries >= self.timing.retries

    def _resend(self) -> list[Message]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _waiting_for(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def _on(self, message: Message, now_s: float) -> list[Message]:  # pragma: no cover - abstract
        raise NotImplementedError


class UploadClient(_Client):
    """Send ``items`` (seq 0..n-1, all of ``mission_type``): the vehicle pulls them one by one."""

    def __init__(self, items: Sequence[MissionItem], **kw) -> None:
        super().__init__(**kw)
        self.items = tuple(items)
        if not self.items:
            raise ValueError("an empty list is not an upload: clear the vehicle's list with ClearClient")
        for i, item in enumerate(self.items):
            if item.seq != i:
                raise ValueError(f"item {i} has seq {item.seq}: items must be numbered 0..{len(self.items) - 1}")
            if item.mission_type != self.mission_type:
                raise ValueError(f"item {i} has mission_type {item.mission_type}, the upload is of "
                                 f"mission_type {self.mission_type}")
        self._requested: set[int] = set()
        self._last_requested: int | None = None
        self._past_end = 0  # requests for seq >= count (answered with nothing)

    @property
    def progress(self) -> tuple[int, int]:
        """(items the vehicle has asked for, items to send)."""
        return len(self._requested), len(self.items)

    def _name(self, seq: int) -> str:
        return f"{self.kind} item {seq} of {len(self.items)}"

    def _odd(self) -> str:
        return f" (the vehicle also asked {self._past_end} time(s) for an item past the end)" if self._past_end else ""

    def _end(self, ok: bool, text: str, **fields) -> list[Message]:
        return self._finish(ok, text if ok else text + self._odd(), sent_items=len(self._requested), **fields)

    def _on(self, m: Message, now_s: float) -> list[Message]:
        n = len(self.items)
        if isinstance(m, (MissionRequestInt, MissionRequest)) and m.mission_type == self.mission_type:
            if not 0 <= m.seq < n:
                self._past_end += 1
                return []
            self._requested.add(m.seq)
            self._last_requested = m.seq
            return self._arm(now_s, [MissionItemInt(self._addr, self.items[m.seq])])
        if isinstance(m, MissionAck) and m.mission_type == self.mission_type:
            if m.result == MissionResult.ACCEPTED:
                if len(self._requested) == n:
                    return self._end(True, f"uploaded {n} {self.kind} items", result=m.result)
                return self._end(False, f"vehicle acked the upload after only {len(self._requested)} of "
                                        f"{n} {self.kind} items", result=m.result)
            if m.result == MissionResult.INVALID_SEQUENCE:
                return []  # ArduPilot: an out-of-order item, the transfer goes on
            where = (f"at {self._name(self._last_requested)}" if self._last_requested is not None
                     else f"of {n} {self.kind} items before requesting any")
            return self._end(False, f"vehicle refused the upload {where}: {describe_result(m.result)}",
                             result=m.result)
        return []

    def _resend(self) -> list[Message]:
        n = len(self.items)
        if self._last_requested is None:
            return [MissionCount(self._addr, n, self.mission_type)]
        # Everything was asked for: the final ACK (or the last item) was lost; item n-1 makes the
        # vehicle ack (again). Otherwise the item it asked for last may have been lost.
        seq = n - 1 if len(self._requested) == n else self._last_requested
        return [MissionItemInt(self._addr, self.items[seq])]

    def _waiting_for(self) -> str:
        n = len(self.items)
        if self._last_requested is None:
            return f"a request for the first {self.kind} item (MISSION_COUNT {n} sent)"
        if len(self._requested) == n:
            return f"the MISSION_ACK after all {n} {self.kind} items"
        return f"the next request after {self._name(self._last_requested)}"

    def _give_up(self, text: str) -> list[Message]:
        cancel = MissionAck(self._addr, MissionResult.OPERATION_CANCELLED, self.mission_type)
        self._end(False, text)
        return [cancel]


class DownloadClient(_Client):
    """Read the vehicle's list of ``mission_type``: the received items are ``outcome.items``."""

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self._count: int | None = None
        self._items: list[MissionItem] = []
        self._heard_s = -math.inf  # when the vehicle last sent us anything (heartbeats included)

    @property
    def progress(self) -> tuple[int, int]:
        """(items received, items the vehicle announced; 0 before its MISSION_COUNT)."""
        return len(self._items), self._count or 0

    def _timeout(self) -> float:
        return self.timing.timeout_s if self._count is None else self.timing.item_timeout_s

    def _exhausted(self, now_s: float) -> bool:
        """An item is given up after ``retries + 1`` tries if by then the vehicle has said nothing
        at all for ``timeout_s`` longer (its 1 Hz heartbeat lost twice in a row), else after
        ``LIVE_ITEM_TRY_FACTOR`` times as many: a vehicle still heard from is on a lossy link, and
        starting the whole list again would throw away what was received (PX4 answers a request
        out of sequence with an error, so a new attempt cannot resume where this one stopped)."""
        t = self.timing
        if self._count is None or self._tries < t.retries:
            return self._tries >= t.retries
        silent_s = now_s - self._heard_s
        return (silent_s >= t.timeout_s + (t.retries + 1) * t.item_timeout_s
                or self._tries + 1 >= LIVE_ITEM_TRY_FACTOR * (t.retries + 1))

    def _ack(self, result: int) -> MissionAck:
        return MissionAck(self._addr, result, self.mission_type)

    def _on(self, m: Message, now_s: float) -> list[Message]:
        mt = self.mission_type
        self._heard_s = now_s
        if isinstance(m, MissionCount) and m.mission_type == mt and self._count is None:
            self._count = m.count
            if m.count == 0:
                return self._finish(True, f"the vehicle has no {self.kind} items", [self._ack(MissionResult.ACCEPTED)],
                                    items=(), result=MissionResult.ACCEPTED)
            return self._arm(now_s, self._resend())
        if (isinstance(m, MissionItemInt) and self._count is not None and m.item.mission_type == mt
                and m.item.seq == len(self._items)):
            self._items.append(m.item)
            if len(self._items) == self._count:
                return self._finish(True, f"downloaded {self._count} {self.kind} items",
                                    [self._ack(MissionResult.ACCEPTED)], items=tuple(self._items),
                                    result=MissionResult.ACCEPTED)
            return self._arm(now_s, self._resend())
        if isinstance(m, MissionAck) and m.mission_type == mt and m.result != MissionResult.ACCEPTED:
            return self._finish(False, f"vehicle ended the download while we waited for {self._waiting_for()}: "
                                       f"{describe_result(m.result)}", result=m.result)
        return []

    def _resend(self) -> list[Message]:
        if self._count is None:
            return [MissionRequestList(self._addr, self.mission_type)]
        return [MissionRequestInt(self._addr, len(self._items), self.mission_type)]

    def _waiting_for(self) -> str:
        if self._count is None:
            return f"MISSION_COUNT (the number of {self.kind} items)"
        return f"{self.kind} item {len(self._items)} of {self._count}"

    def _give_up(self, text: str) -> list[Message]:
        out = [self._ack(MissionResult.OPERATION_CANCELLED)] if self._count is not None else []
        return self._finish(False, text, out)


class ClearClient(_Client):
    """Delete the vehicle's list of ``mission_type`` (255: all three)."""

    def _on(self, m: Message, now_s: float) -> list[Message]:
        if not isinstance(m, MissionAck) or (self.mission_type != 255 and m.mission_type != self.mission_type):
            return []
        if m.result == MissionResult.ACCEPTED:
            return self._finish(True, f"cleared the vehicle's {self.kind} items", result=m.result)
        if m.result == MissionResult.INVALID_SEQUENCE:
            return []  # a stray ack of an item transfer, not an answer to a clear
        return self._finish(False, f"vehicle refused to clear its {self.kind} items: {describe_result(m.result)}",
                            result=m.result)

    def _resend(self) -> list[Message]:
        return [MissionClearAll(self._addr, self.mission_type)]

    def _waiting_for(self) -> str:
        return "the MISSION_ACK to MISSION_CLEAR_ALL"


class SetCurrentClient(_Client):
    """Make mission item ``seq`` the current one (-1: keep it, only resets with the command's rules)."""

    def __init__(self, seq: int, **kw) -> None:
        super().__init__(**kw)
        if seq < -1:
            raise ValueError(f"seq must be >= 0 (or -1 for 'keep the current item'), not {seq}")
        self.seq = seq

    def _on(self, m: Message, now_s: float) -> list[Message]:
        if isinstance(m, CommandAck) and m.command == MAV_CMD_DO_SET_MISSION_CURRENT:
            if m.result == 0:
                return self._finish(True, f"mission item {self.seq} is now current")
            if m.result == MAV_RESULT_IN_PROGRESS:
                return self._arm(now_s, [])
            name = MAV_RESULT_NAMES.get(m.result, f"unknown MAV_RESULT {m.result}")
            return self._finish(False, f"vehicle refused to make mission item {self.seq} current: {name}")
        if isinstance(m, MissionCurrent) and self.seq >= 0 and m.seq == self.seq:
            return self._finish(True, f"mission item {self.seq} is now current (MISSION_CURRENT)")
        return []

    def _resend(self) -> list[Message]:
        params = (float(self.seq), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return [CommandLong(self._addr, MAV_CMD_DO_SET_MISSION_CURRENT, params, confirmation=min(self._tries, 255))]

    def _waiting_for(self) -> str:
        return f"COMMAND_ACK or MISSION_CURRENT {self.seq} after DO_SET_MISSION_CURRENT"


def home_wait_s(timing: Timing) -> float:
    """The longest a home request waits: ``retries + 1`` tries of ``item_timeout_s`` (see HomeClient)."""
    return (timing.retries + 1) * timing.item_timeout_s


class HomeClient(_Client):
    """Read the vehicle's home: ``outcome.home`` is the HOME_POSITION it sent.

    Asks with MAV_CMD_REQUEST_MESSAGE (param1 242) and resends after each timeout. Any HOME_POSITION
    from the target ends it, asked for or not (PX4 also streams it). A COMMAND_ACK ACCEPTED or
    IN_PROGRESS is not progress: the retry count goes on, so a vehicle that acks but has no home to
    send (ArduPilot before its first fix) ends not ok after the retries. TEMPORARILY_REJECTED is
    MAVLink's "valid, but not now; try again": the tries go on too. Any other result ends it at
    once, not ok (an old firmware's UNSUPPORTED).

    It is timed as a requested mission item, not as a command: ``item_timeout_s`` per try, so it
    ends by ``home_wait_s(timing)`` (1.5 s at the defaults, not 9 s). ArduPilot and PX4 send the
    message as they handle the request, with its ACK, so an answer comes within one round trip or
    was lost; a vehicle that never answers (MAVSDK's autopilot server, an old firmware) must not
    add the command timeout x the retries to every download."""

    _not_now = False  # the vehicle answered TEMPORARILY_REJECTED

    def _timeout(self) -> float:
        return self.timing.item_timeout_s

    def _on(self, m: Message, now_s: float) -> list[Message]:
        if isinstance(m, HomePosition):
            return self._finish(True, f"home at {m.lat_deg:.7f}, {m.lon_deg:.7f}, {m.alt_amsl_m:.3f} m AMSL",
                                home=m)
        if isinstance(m, CommandAck) and m.command == MAV_CMD_REQUEST_MESSAGE:
            if m.result in (MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS):
                return []  # HOME_POSITION should follow (or went before and was lost)
            if m.result == MAV_RESULT_TEMPORARILY_REJECTED:
                self._not_now = True
                return []  # asked again at the next timeout, within the same tries
            name = MAV_RESULT_NAMES.get(m.result, f"unknown MAV_RESULT {m.result}")
            return self._finish(False, f"vehicle refused to send its home position (REQUEST_MESSAGE "
                                       f"{MAVLINK_MSG_ID_HOME_POSITION}): {name}")
        return []

    def _resend(self) -> list[Message]:
        params = (float(MAVLINK_MSG_ID_HOME_POSITION), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return [CommandLong(self._addr, MAV_CMD_REQUEST_MESSAGE, params, confirmation=min(self._tries, 255))]

    def _waiting_for(self) -> str:
        why = " (the vehicle answered TEMPORARILY_REJECTED)" if self._not_now else ""
        return f"HOME_POSITION after REQUEST_MESSAGE {MAVLINK_MSG_ID_HOME_POSITION}{why}"
