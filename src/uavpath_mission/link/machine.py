"""The contract every protocol state machine of ``link`` follows (sans-IO, after MAVSDK).

A machine owns no socket and no clock. The driver feeds it what arrived and the time, and
sends what it returns:

    out = machine.start(now_s)             # first messages (e.g. MISSION_COUNT); again: [] (the clients)
    out = machine.receive(message, now_s)  # a message from the link (ignored if not for us)
    out = machine.poll(now_s)              # call at ``machine.deadline_s`` or later: retries, timeouts
    machine.done                           # True once finished, successfully or not
    machine.outcome                        # Outcome once done

Times are seconds on any monotonic clock; tests pass fake time. Machines never raise for what
the link or the vehicle does (loss, duplicates, reordering, refusals): that ends in an Outcome
with ``ok=False`` and a one-line ``message`` naming the item and the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from ..mission.items import MissionItem
from .messages import HomePosition, Message

# The mission protocol's defaults (MAVLink devguide, "Timeouts and Retries").
DEFAULT_TIMEOUT_S = 1.5  # waiting for a COUNT, a request or an ACK
DEFAULT_ITEM_TIMEOUT_S = 0.25  # waiting for a requested item (download)
DEFAULT_RETRIES = 5


@dataclass(frozen=True)
class Timing:
    timeout_s: float = DEFAULT_TIMEOUT_S
    item_timeout_s: float = DEFAULT_ITEM_TIMEOUT_S
    retries: int = DEFAULT_RETRIES


@dataclass(frozen=True)
class Outcome:
    ok: bool
    message: str  # one line: what happened ("uploaded 12 mission items", "item 7: ...")
    items: tuple[MissionItem, ...] | None = None  # what a download received
    result: int | None = None  # the MAV_MISSION_RESULT that ended it, if one did
    sent_items: int = 0  # items the vehicle asked for and got (how far an upload came)
    home: HomePosition | None = None  # what a home request received


class Machine(Protocol):
    done: bool
    outcome: Outcome | None
    deadline_s: float | None  # when ``poll`` must next be called (None: not waiting)

    def start(self, now_s: float) -> list[Message]: ...

    def receive(self, message: Message, now_s: float) -> list[Message]: ...

    def poll(self, now_s: float) -> list[Message]: ...
