"""The vehicle side of the mission protocol as a sans-IO machine (see ``link.machine``).

``VehicleMissionServer`` holds a vehicle's three lists (mission, fence, rally) and answers a
ground station the way ArduPilot or PX4 would: it pulls uploads item by item (re-requesting
what is lost), checks each item as the firmware does, answers downloads, clears and "set
current". It owns no socket and no clock: feed it with ``receive(message, now_s)``, call
``poll(now_s)`` at ``deadline_s`` (re-requests and the upload timeout), send what they return.
It never finishes (``done`` stays False). Protocol facts: ``../shared/reference/mavlink-missions.md``
sections 3 and 4.3.

Behaviours chosen where the firmwares differ or the spec is silent:

* Timing: ``timing=None`` uses the firmware's own numbers (ArduPilot: re-request every 1 s and
  give up 8 s after the last item; PX4: 0.25 s and 5 s). A ``Timing`` re-requests every
  ``item_timeout_s`` and gives up after ``retries`` re-requests without progress. Giving up
  sends ACK OPERATION_CANCELLED and a STATUSTEXT "Mission upload timeout".
* One upload at a time. A COUNT from the same ground station (same type) restarts the upload
  (as ArduPilot does); one from another station or of another type gets ACK DENIED. A non-
  ACCEPTED MISSION_ACK from the uploading station cancels the upload.
* Out-of-sequence items: ArduPilot flavour acks INVALID_SEQUENCE (the transfer goes on); PX4
  ignores them. Items from another station during an upload: ArduPilot DENIED, PX4 ignored.
* A repeat of the last item of the upload just accepted is acked ACCEPTED again (PX4 does; it
  is what lets a ground station recover a lost final ACK).
* ``storage="itemwise"`` (ArduPilot): COUNT truncates the stored list to the new count and items
  replace it one by one, so an upload refused at item k leaves ``new[:k] + old[k:count]``.
  ``"atomic"`` (PX4): the new list replaces the old one only when complete.
* ArduPilot flavour: seq 0 of the mission is home: what was uploaded there is stored (``lists``)
  but a download returns ``home`` at seq 0 (when given and the mission is not empty), and
  MISSION_CURRENT's ``total`` leaves home out. An empty mission downloads as count 0.
* A download is stateless: any request in range is answered (repeats are fine), one past the
  end gets ACK INVALID_SEQUENCE, REQUEST_LIST of the type being uploaded gets DENIED; the
  station's final ACK needs no answer.
* Clear while an upload of a cleared type runs: ArduPilot ACK ERROR; PX4 ignores it (only a
  STATUSTEXT "WPM: IGN CLEAR CMD: Busy"). Unknown mission types get ACK UNSUPPORTED.
* Set current: a seq outside the mission gets COMMAND_ACK DENIED (for the command) and a
  STATUSTEXT; -1 keeps the current item. Other COMMAND_LONGs are left to the caller (no answer).
* ``power_cycle()`` is a reboot: the lists stay as the storage mode left them (itemwise: an
  interrupted upload's items over the old list cut to its count; atomic: the old list), the upload
  in progress and the last ACK to repeat are lost (items of the old transfer get no answer), and
  the current item is 0 again. ``refuse`` (a fault hook, not vehicle state) stays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

from ..mission.items import Firmware, MissionItem, nan_allowed
from .machine import Timing
from .messages import (
    MAV_CMD_DO_SET_MISSION_CURRENT,
    Address,
    CommandAck,
    CommandLong,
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
    MissionSetCurrent,
    StatusText,
    describe_result,
)

R = MissionResult
MISSION_TYPES = {0: "mission", 1: "fence", 2: "rally"}
MISSION_TYPE_ALL = 255
ARDUPILOT_FRAMES = frozenset({0, 2, 3, 5, 6, 10, 11})  # 10/11 need terrain support (assumed)
PX4_FRAMES = frozenset({0, 2, 3, 5, 6})  # terrain and local frames: UNSUPPORTED_FRAME
FIRMWARE_TIMING = {Firmware.ARDUPILOT: (1.0, 8.0), Firmware.PX4: (0.25, 5.0)}  # (re-request, give up) s
FENCE_RALLY_COMMANDS = frozenset({5000, 5001, 5002, 5003, 5004, 5100})
MAX_LAT_E7 = 900_000_000
MAX_LON_E7 = 1_800_000_000
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_SEVERITY_WARNING = 4
MISSION_STATE_NO_MISSION = 1
MISSION_STATE_NOT_STARTED = 2


def check_item(firmware: Firmware, item: MissionItem) -> MissionResult:
    """What ``firmware`` answers to ``item`` at upload (ACCEPTED or the MAV_MISSION_RESULT)."""
    frames = ARDUPILOT_FRAMES if firmware is Firmware.ARDUPILOT else PX4_FRAMES
    if item.frame not in frames:
        return R.UNSUPPORTED_FRAME
    for index, value in enumerate(item.params):
        if math.isinf(value) or (math.isnan(value) and not nan_allowed(firmware, item.command, item.frame, index)):
            return MissionResult(R.INVALID_PARAM1 + index)
    if item.has_position:
        if not -MAX_LAT_E7 <= item.x <= MAX_LAT_E7:
            return R.INVALID_PARAM5_X
        if not -MAX_LON_E7 <= item.y <= MAX_LON_E7:
            return R.INVALID_PARAM6_Y
    if math.isinf(item.z) or (math.isnan(item.z) and not nan_allowed(firmware, item.command, item.frame, 6)):
        return R.INVALID_PARAM7
    if firmware is Firmware.PX4 and item.mission_type == 0 and item.command in FENCE_RALLY_COMMANDS:
        return R.ERROR  # a fence or rally command inside a mission upload
    return R.ACCEPTED


@dataclass
class _Upload:
    gcs: tuple[int, int]
    mission_type: int
    count: int
    last_item_s: float  # the COUNT or the last item taken: the give-up clock
    request_s: float  # when to re-request ``seq``
    seq: int = 0  # the item expected next
    received: list[MissionItem] = field(default_factory=list)  # atomic storage only


class VehicleMissionServer:
    """A vehicle's mission, fence and rally lists behind the MAVLink mission protocol."""

    done = False  # a server never finishes
    outcome = None

    def __init__(self, *, system_id: int = 1, component_id: int = 1, firmware: Firmware,
                 request_kind: str = "int", storage: str | None = None, capacity: int = 700,
                 timing: Timing | None = None, home: MissionItem | None = None,
                 refuse: dict[int, int] | None = None,
                 initial: Mapping[int, Sequence[MissionItem]] | None = None) -> None:
        """``storage`` None: the firmware's (ArduPilot itemwise, PX4 atomic). ``capacity``: items per
        list. ``refuse``: seq -> MAV_MISSION_RESULT answered for that item of any upload (checked
        before the firmware's own checks; public, may be changed between uploads). ``initial``:
        mission_type -> the items stored at power-on."""
        if request_kind not in ("int", "legacy"):
            raise ValueError(f"request_kind must be 'int' or 'legacy', not {request_kind!r}")
        storage = storage or ("itemwise" if firmware is Firmware.ARDUPILOT else "atomic")
        if storage not in ("atomic", "itemwise"):
            raise ValueError(f"storage must be 'atomic' or 'itemwise', not {storage!r}")
        if capacity < 0:
            raise ValueError(f"capacity must be >= 0, not {capacity}")
        self.system_id, self.component_id = system_id, component_id
        self.firmware, self.request_kind, self.storage, self.capacity = firmware, request_kind, storage, capacity
        if timing is None:
            self.retry_s, self.give_up_s = FIRMWARE_TIMING[firmware]
        else:
            self.retry_s = timing.item_timeout_s
            self.give_up_s = timing.item_timeout_s * (timing.retries + 1)
        self.home = home
        self.refuse: dict[int, int] = dict(refuse or {})  # fault hook: seq -> MAV_MISSION_RESULT
        self.current = 0  # the current mission item
        self.events: list[str] = []  # one line per finished or failed upload, clear, set current
        self._store: dict[int, list[MissionItem]] = {t: [] for t in MISSION_TYPES}
        for t, items in (initial or {}).items():
            self._store[int(t)] = list(items)
        self._rx: _Upload | None = None
        self._acked: tuple[tuple[int, int], int, int] | None = None  # (gcs, type, count) last accepted
        self._handlers = {MissionCount: self._on_count, MissionItemInt: self._on_item,
                          MissionRequestList: self._on_request_list, MissionRequestInt: self._on_request,
                          MissionRequest: self._on_request, MissionAck: self._on_ack,
                          MissionClearAll: self._on_clear, MissionSetCurrent: self._on_set_current,
                          CommandLong: self._on_command}

    # -- what the caller may read ---------------------------------------------------------
    @property
    def lists(self) -> dict[str, tuple[MissionItem, ...]]:
        """The stored lists by name, as uploaded (ArduPilot's seq 0 as the GCS sent it)."""
        return {name: tuple(self._store[t]) for t, name in MISSION_TYPES.items()}

    @property
    def busy(self) -> bool:
        """An upload is in progress."""
        return self._rx is not None

    @property
    def deadline_s(self) -> float | None:
        rx = self._rx
        return None if rx is None else min(rx.request_s, rx.last_item_s + self.give_up_s)

    def served(self, mission_type: int = 0) -> tuple[MissionItem, ...]:
        """The list of ``mission_type`` as a download returns it."""
        return tuple(self._served_item(mission_type, seq) for seq in range(len(self._store[mission_type])))

    def current_message(self) -> MissionCurrent:
        """MISSION_CURRENT (seq, total, state) for the caller's 1 Hz stream (broadcast)."""
        n = len(self._store[0])
        total = max(0, n - 1) if self.firmware is Firmware.ARDUPILOT else n  # ArduPilot leaves home out
        state = MISSION_STATE_NOT_STARTED if n else MISSION_STATE_NO_MISSION
        return MissionCurrent(Address(self.system_id, self.component_id), self.current, total, state)

    # -- a reboot -------------------------------------------------------------------------
    def power_cycle(self) -> None:
        """Switched off and on: only what the firmware keeps in storage survives (see the module doc)."""
        rx = self._rx
        if rx is not None:
            kept = len(self._store[rx.mission_type])  # itemwise: the items so far over the old list
            self._end_upload(f"{self._name(rx)} upload of {rx.count} items lost to a power cycle while waiting "
                             f"for item {rx.seq} ({kept} items stored)")
        self._acked = None  # in RAM only: a repeated last item is no longer acked
        self.current = 0

    # -- the Machine contract -------------------------------------------------------------
    def start(self, now_s: float) -> list[Message]:
        return []

    def receive(self, message: Message, now_s: float) -> list[Message]:
        a = message.addr
        if a.target_system not in (0, self.system_id) or (a.src_system, a.src_component) == self._own:
            return []
        handler = self._handlers.get(type(message))
        return handler(message, now_s) if handler is not None else []

    def poll(self, now_s: float) -> list[Message]:
        rx = self._rx
        if rx is None or now_s < self.deadline_s:
            return []
        to = self._addr(rx.gcs)
        if now_s >= rx.last_item_s + self.give_up_s:
            self._end_upload(f"{self._name(rx)} upload timed out waiting for item {rx.seq} of {rx.count}")
            return [MissionAck(to, R.OPERATION_CANCELLED, rx.mission_type),
                    StatusText(to, MAV_SEVERITY_WARNING, "Mission upload timeout")]
        rx.request_s = now_s + self.retry_s
        return [self._request(to, rx)]

    # -- handlers -------------------------------------------------------------------------
    @property
    def _own(self) -> tuple[int, int]:
        return (self.system_id, self.component_id)

    def _addr(self, gcs: tuple[int, int]) -> Address:
        return Address(self.system_id, self.component_id, gcs[0], gcs[1])

    @staticmethod
    def _src(m: Message) -> tuple[int, int]:
        return (m.addr.src_system, m.addr.src_component)

    @staticmethod
    def _name(rx: _Upload) -> str:
        return MISSION_TYPES[rx.mission_type]

    def _request(self, to: Address, rx: _Upload) -> Message:
        kind = MissionRequestInt if self.request_kind == "int" else MissionRequest
        return kind(to, rx.seq, rx.mission_type)

    def _end_upload(self, event: str) -> None:
        self._rx = None
        self.events.append(event)

    def _served_item(self, mission_type: int, seq: int) -> MissionItem:
        item = self._store[mission_type][seq]
        if mission_type != 0:
            return item
        if seq == 0 and self.home is not None and self.firmware is Firmware.ARDUPILOT:
            item = replace(self.home, seq=0, mission_type=0)
        return replace(item, current=int(seq == self.current))

    def _on_count(self, m: MissionCount, now_s: float) -> list[Message]:
        t, gcs, to = m.mission_type, self._src(m), self._addr(self._src(m))
        if t not in MISSION_TYPES:
            return [MissionAck(to, R.UNSUPPORTED, t)]
        rx = self._rx
        if rx is not None and (rx.gcs != gcs or rx.mission_type != t):
            return [MissionAck(to, R.DENIED, t)]
        if m.count > self.capacity:
            return [MissionAck(to, R.NO_SPACE, t),
                    StatusText(to, MAV_SEVERITY_WARNING, f"Only {self.capacity} items are supported")]
        self._rx, self._acked = None, None
        if m.count == 0:
            self._store[t] = []
            if t == 0:
                self.current = 0
            self.events.append(f"{MISSION_TYPES[t]} cleared by an upload of 0 items")
            return [MissionAck(to, R.ACCEPTED, t)]
        if self.storage == "itemwise":
            del self._store[t][m.count:]
        self._rx = _Upload(gcs, t, m.count, last_item_s=now_s, request_s=now_s + self.retry_s)
        return [self._request(to, self._rx)]

    def _on_item(self, m: MissionItemInt, now_s: float) -> list[Message]:
        item, gcs, to = m.item, self._src(m), self._addr(self._src(m))
        t, rx, ardupilot = item.mission_type, self._rx, self.firmware is Firmware.ARDUPILOT
        if rx is None or rx.mission_type != t:
            if self._acked == (gcs, t, item.seq + 1):  # the final ACK was lost: ack again
                return [MissionAck(to, R.ACCEPTED, t)]
            return []
        if rx.gcs != gcs:
            return [MissionAck(to, R.DENIED, t)] if ardupilot else []
        if item.seq != rx.seq:
            return [MissionAck(to, R.INVALID_SEQUENCE, t)] if ardupilot else []
        result = self.refuse.get(item.seq)
        if result is None:
            result = check_item(self.firmware, item)
        if result != R.ACCEPTED:
            self._end_upload(f"{self._name(rx)} item {item.seq} of {rx.count} refused: {describe_result(result)}")
            return [MissionAck(to, result, t)]
        if self.storage == "itemwise":
            stored = self._store[t]
            if item.seq < len(stored):
                stored[item.seq] = item
            else:
                stored.append(item)
        else:
            rx.received.append(item)
        rx.seq += 1
        rx.last_item_s, rx.request_s = now_s, now_s + self.retry_s
        if rx.seq < rx.count:
            return [self._request(to, rx)]
        if self.storage == "atomic":
            self._store[t] = rx.received
        if t == 0 and self.current >= rx.count:
            self.current = 0
        self._acked = (gcs, t, rx.count)
        self._end_upload(f"{self._name(rx)} upload of {rx.count} items accepted")
        return [MissionAck(to, R.ACCEPTED, t)]

    def _on_request_list(self, m: MissionRequestList, now_s: float) -> list[Message]:
        t, to = m.mission_type, self._addr(self._src(m))
        if t not in MISSION_TYPES:
            return [MissionAck(to, R.UNSUPPORTED, t)]
        if self._rx is not None and self._rx.mission_type == t:
            return [MissionAck(to, R.DENIED, t)]
        return [MissionCount(to, len(self._store[t]), t)]

    def _on_request(self, m: MissionRequestInt | MissionRequest, now_s: float) -> list[Message]:
        t, to = m.mission_type, self._addr(self._src(m))
        if t not in MISSION_TYPES:
            return [MissionAck(to, R.UNSUPPORTED, t)]
        if not 0 <= m.seq < len(self._store[t]):
            return [MissionAck(to, R.INVALID_SEQUENCE, t)]
        return [MissionItemInt(to, self._served_item(t, m.seq))]

    def _on_ack(self, m: MissionAck, now_s: float) -> list[Message]:
        rx = self._rx
        if (rx is not None and rx.gcs == self._src(m) and rx.mission_type == m.mission_type
                and m.result != R.ACCEPTED):
            self._end_upload(f"{self._name(rx)} upload cancelled by the ground station at item {rx.seq} "
                             f"of {rx.count}: {describe_result(m.result)}")
        return []  # a download's final ACK needs no answer

    def _on_clear(self, m: MissionClearAll, now_s: float) -> list[Message]:
        t, to = m.mission_type, self._addr(self._src(m))
        types = tuple(MISSION_TYPES) if t == MISSION_TYPE_ALL else (t,) if t in MISSION_TYPES else ()
        if not types:
            return [MissionAck(to, R.UNSUPPORTED, t)]
        if self._rx is not None and self._rx.mission_type in types:
            if self.firmware is Firmware.ARDUPILOT:
                return [MissionAck(to, R.ERROR, t)]
            return [StatusText(to, MAV_SEVERITY_WARNING, "WPM: IGN CLEAR CMD: Busy")]
        for k in types:
            self._store[k] = []
        if 0 in types:
            self.current = 0
        self._acked = None
        self.events.append(f"cleared {', '.join(MISSION_TYPES[k] for k in types)}")
        return [MissionAck(to, R.ACCEPTED, t)]

    def _on_set_current(self, m: MissionSetCurrent, now_s: float) -> list[Message]:
        return self._set_current(m.seq, self._addr(self._src(m)), command=False)

    def _on_command(self, m: CommandLong, now_s: float) -> list[Message]:
        if m.command != MAV_CMD_DO_SET_MISSION_CURRENT:
            return []
        p1 = m.params[0]
        seq = int(p1) if math.isfinite(p1) else -2
        return self._set_current(seq, self._addr(self._src(m)), command=True)

    def _set_current(self, seq: int, to: Address, *, command: bool) -> list[Message]:
        n = len(self._store[0])
        ok = seq == -1 or 0 <= seq < n
        out: list[Message] = []
        if command:
            out.append(CommandAck(to, MAV_CMD_DO_SET_MISSION_CURRENT, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED))
        if not ok:
            out.append(StatusText(to, MAV_SEVERITY_WARNING, f"Mission item {seq} does not exist ({n} items)"))
            return out
        if seq >= 0:
            self.current = seq
        self.events.append(f"mission item {self.current} is current")
        out.append(replace(self.current_message(), addr=to))
        return out
