"""What a ground station does with a mission: upload and verify, download, clear.

Each operation waits for the vehicle's heartbeat, picks the firmware flavour from it (or from
``firmware``), runs the transfer machines of ``link.client`` through ``link.driver`` and raises
``LinkError`` with one line saying what failed and what the vehicle now holds. Success is only
ever reported for what was checked: an upload is verified by downloading every list back.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from ..errors import InputError, LinkError
from ..mission.convert import for_firmware
from ..mission.items import Firmware, MissionItem, MissionPlan, MissionType, count_problem, wire_problem
from .client import ClearClient, DownloadClient, HomeClient, UploadClient
from .driver import Transport, run, start, wait_for_vehicle
from .machine import Machine, Outcome, Timing
from .messages import (
    GCS_SYSTEM_ID,
    MAV_COMP_ID_MISSIONPLANNER,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_TYPE_GCS,
    Address,
    Autopilot,
    Heartbeat,
    HomePosition,
    MissionResult,
)

HEARTBEAT_WAIT_S = 5.0
# A transfer that died of silence (or that the vehicle cancelled after its own retries) is started
# again from the beginning: on a lossy link a vehicle may give up (MAVSDK's server stops after
# about 5 repeated requests in one transfer, so at 20 % loss a 14-item list often needs a second
# or third go). A refusal (an error ACK naming an item) is final.
TRANSFER_ATTEMPTS = 6
# Vehicles store params and z as float32: compare them to float32 precision, x/y exactly.
Z_TOL_M = 1e-3
PARAM_REL_TOL = 1e-6


@dataclass(frozen=True)
class LinkOptions:
    timing: Timing = Timing()
    firmware: Firmware | None = None  # None: from the heartbeat
    heartbeat_wait_s: float = HEARTBEAT_WAIT_S
    system_id: int = GCS_SYSTEM_ID
    component_id: int = MAV_COMP_ID_MISSIONPLANNER


@dataclass(frozen=True)
class Vehicle:
    system_id: int
    component_id: int
    autopilot: int
    firmware: Firmware
    armed: bool = False  # in the heartbeat it was found by


@dataclass(frozen=True)
class UploadReport:
    vehicle: Vehicle
    counts: dict[str, int]  # list name -> items uploaded and verified
    seconds: float


Progress = Callable[[str, int, int], None]  # (phase, done, total)


def _gcs_heartbeat(options: LinkOptions) -> Heartbeat:
    return Heartbeat(Address(options.system_id, options.component_id), MAV_TYPE_GCS, Autopilot.INVALID)


def find_vehicle(transport: Transport, options: LinkOptions, name: str = "the link",
                 fallback: Firmware | None = None) -> Vehicle:
    """The first vehicle heard; its flavour is ``options.firmware`` if given, else its heartbeat's,
    else ``fallback`` (the file's own flavour) for a heartbeat that names neither."""
    try:
        hb = wait_for_vehicle(transport, timeout_s=options.heartbeat_wait_s, heartbeat=_gcs_heartbeat(options))
    except LinkError as exc:
        rejected = getattr(transport, "rejected_unsigned", 0)
        why = f" ({rejected} packets were dropped for a missing or wrong signature)" if rejected else ""
        raise LinkError(f"{name}: {exc}{why}") from None
    firmware = options.firmware
    if firmware is None:
        if hb.autopilot == Autopilot.ARDUPILOTMEGA:
            firmware = Firmware.ARDUPILOT
        elif hb.autopilot == Autopilot.PX4:
            firmware = Firmware.PX4
        elif fallback is not None:
            firmware = fallback
        else:
            raise LinkError(f"{name}: the vehicle's heartbeat names autopilot {hb.autopilot}, neither ArduPilot "
                            "(3) nor PX4 (12); say which with --firmware")
    return Vehicle(hb.addr.src_system, hb.addr.src_component, hb.autopilot, firmware,
                   armed=bool(hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED))


def transfer_budget_s(machine: Machine, timing: Timing) -> float:
    """Long enough for every retry of every item of a slow link (the machines time out first): by
    the items to send, or for a download by the count the vehicle announced, once it has."""
    per_item_s = (timing.retries + 1) * max(timing.timeout_s, timing.item_timeout_s)
    progress = getattr(machine, "progress", None)
    n_items = progress[1] if progress is not None else len(getattr(machine, "items", ()))
    return 30.0 + per_item_s * (4 + n_items)


def _drive(machine: Machine, transport: Transport, options: LinkOptions, on_progress=None,
           beside: Sequence[Machine] = ()) -> Outcome:
    return run(machine, transport, deadline_s=lambda m: transfer_budget_s(m, options.timing),
               heartbeat=_gcs_heartbeat(options), on_progress=on_progress, beside=beside)


def _kw(vehicle: Vehicle, options: LinkOptions, mission_type: int) -> dict:
    return {"own_system": options.system_id, "own_component": options.component_id,
            "target_system": vehicle.system_id, "target_component": vehicle.component_id,
            "mission_type": mission_type, "timing": options.timing}


LISTS = (("mission", MissionType.MISSION), ("fence", MissionType.FENCE), ("rally", MissionType.RALLY))


def download_list(transport: Transport, vehicle: Vehicle, options: LinkOptions, mission_type: int,
                  name: str = "the link", beside: Sequence[Machine] = ()) -> tuple[MissionItem, ...]:
    for attempt in range(TRANSFER_ATTEMPTS):
        if attempt:
            time.sleep(options.timing.timeout_s)  # let the vehicle's own transfer time out first
        outcome = _drive(DownloadClient(**_kw(vehicle, options, mission_type)), transport, options, beside=beside)
        if outcome.ok or not _vehicle_gave_up(outcome):
            break
    if not outcome.ok:
        raise LinkError(f"{name}: download of the {MissionType(mission_type).name.lower()} list failed: "
                        f"{outcome.message}")
    return outcome.items or ()


def upload_plan(transport: Transport, plan: MissionPlan, options: LinkOptions = LinkOptions(), *,
                name: str = "the link", progress: Progress | None = None,
                check: Callable[[MissionPlan], None] | None = None, flavour_fallback: bool = True) -> UploadReport:
    """Upload every non-empty list of ``plan`` (mission, fence, rally), download each back and
    compare; raises LinkError unless the vehicle holds exactly what was sent.

    ``check`` is called with the plan as it will be sent (made fit for the vehicle's firmware,
    which only the heartbeat tells) before anything is sent, and refuses it by raising. The link
    knows no world, so what the caller validated for one firmware it re-checks there for the
    vehicle's (an RTL climbs to the vehicle's own return altitude)."""
    started = time.monotonic()
    # A heartbeat naming neither firmware takes the plan's own flavour, unless the caller knows that
    # flavour to be no word on the vehicle (``plan``'s default --firmware): then it is refused.
    vehicle = find_vehicle(transport, options, name, fallback=plan.firmware if flavour_fallback else None)
    plan = for_firmware(plan, vehicle.firmware, name)
    check_wire(plan, name)
    if check is not None:
        check(plan)
    counts = {}
    for list_name, mission_type in LISTS:
        items = tuple(replace(it, mission_type=mission_type) for it in getattr(plan, list_name))
        if not items:
            continue
        report = None if progress is None else (lambda m, n=list_name: progress(f"upload {n}", *m.progress))
        for attempt in range(TRANSFER_ATTEMPTS):
            if attempt:
                time.sleep(options.timing.timeout_s)  # let the vehicle's side of the transfer time out
            outcome = _drive(UploadClient(items, **_kw(vehicle, options, mission_type)), transport, options, report)
            # Every item was asked for but the final ACK never came (lost, and some vehicles, MAVSDK's
            # server among them, do not ack a resent last item): the download below decides.
            ack_lost = outcome.result is None and outcome.sent_items == len(items)
            if outcome.ok or ack_lost or not _vehicle_gave_up(outcome):
                break
        if not outcome.ok and not ack_lost:
            raise LinkError(f"{name}: {list_name} upload failed: {outcome.message}; "
                            f"{_holds(outcome, len(items), vehicle)}")
        back = download_list(transport, vehicle, options, mission_type, name)
        problem = compare(items, back, vehicle.firmware, list_name)
        if problem:
            raise LinkError(f"{name}: {list_name} uploaded but not verified: {problem}")
        counts[list_name] = len(items)
        if progress is not None:
            progress(f"verified {list_name}", len(items), len(items))
    return UploadReport(vehicle, counts, time.monotonic() - started)


def check_wire(plan: MissionPlan, name: str = "the plan") -> None:
    """InputError naming the list, item and field of anything MAVLink cannot carry; the file
    readers refuse all of it already, this guards plans built in code and a PX4 plan that grew a
    home item for ArduPilot, before a transfer half-starts."""
    for list_name, _ in LISTS:
        items = getattr(plan, list_name)
        problem = count_problem(f"the {list_name} list", len(items))
        if problem:
            raise InputError(f"{name}: {problem}")
        for item in items:
            problem = wire_problem(item)
            if problem:
                raise InputError(f"{name}: {list_name} item {item.seq}: {problem}")


def _vehicle_gave_up(outcome: Outcome) -> bool:
    """Silence, or the vehicle cancelled: worth a fresh start. An error ACK naming a problem is not."""
    return outcome.result is None or outcome.result == MissionResult.OPERATION_CANCELLED


def _holds(outcome: Outcome, total: int, vehicle: Vehicle) -> str:
    if vehicle.firmware is Firmware.PX4:
        return "PX4 swaps a mission in only when it is complete, so the vehicle should still hold its old one"
    stored = outcome.sent_items
    if outcome.result not in (None, MissionResult.ACCEPTED, MissionResult.OPERATION_CANCELLED) and stored:
        stored -= 1  # an error ACK answers the item just sent: that one was refused, not stored
    return (f"ArduPilot stores items as they arrive, so the vehicle may now hold the first "
            f"{stored} of {total} new items and the rest of its old mission: download it to check")


def compare(sent: tuple[MissionItem, ...], back: tuple[MissionItem, ...], firmware: Firmware, list_name: str) -> str:
    """'' when the vehicle's list equals what was sent (ArduPilot's home item aside), else why not."""
    if len(back) != len(sent):
        return f"the vehicle holds {len(back)} {list_name} items, {len(sent)} were sent"
    for a, b in zip(sent, back):
        if firmware is Firmware.ARDUPILOT and list_name == "mission" and a.seq == 0:
            continue  # ArduPilot writes its own home into seq 0
        if (a.seq, a.command, a.frame, a.x, a.y) != (b.seq, b.command, b.frame, b.x, b.y):
            return (f"{list_name} item {a.seq} differs: sent command {a.command} frame {a.frame} at ({a.x}, {a.y}), "
                    f"got command {b.command} frame {b.frame} at ({b.x}, {b.y})")
        if not _near(a.z, b.z, Z_TOL_M) or not all(_near(p, q, PARAM_REL_TOL * max(1.0, abs(p)))
                                                    for p, q in zip(a.params, b.params)):
            return f"{list_name} item {a.seq} differs in z or params: sent {a.params + (a.z,)}, got {b.params + (b.z,)}"
    return ""


def _near(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol + 1e-7 * abs(a)


def download_plan(transport: Transport, options: LinkOptions = LinkOptions(), *, name: str = "the link"
                  ) -> tuple[Vehicle, dict[str, tuple[MissionItem, ...]], HomePosition | None]:
    """The vehicle, its three lists, and its home when the mission does not hold it (PX4 keeps home
    out of its mission; an empty ArduPilot mission has no item 0), else None; ArduPilot's item 0 is
    its home already, so a vehicle with a mission is not asked (the caller reads home from the item).

    The home is asked for (``HomeClient``) as soon as it is known to be needed, and the request runs
    beside the list transfers: from the start for PX4, after an empty mission for ArduPilot. So a
    vehicle that never answers costs what is left of ``home_wait_s`` once the lists are in, not a
    wait of its own after them. A home not read is not known, never an error, and never made up."""
    vehicle = find_vehicle(transport, options, name)
    home = None
    lists: dict[str, tuple[MissionItem, ...]] = {}
    for list_name, mission_type in LISTS:
        if home is None and needs_home(vehicle.firmware, lists):
            home = HomeClient(**_kw(vehicle, options, 0))
            start(home, transport)
        lists[list_name] = download_list(transport, vehicle, options, mission_type, name,
                                         beside=() if home is None else (home,))
    if home is None:  # an ArduPilot vehicle with a mission
        return vehicle, lists, None
    # Then what is left of the request's own schedule (it ends by home_wait_s from its start; a
    # second start is a no-op for the clients, so run() just goes on with it).
    outcome = home.outcome if home.done else _drive(home, transport, options)
    return vehicle, lists, outcome.home if outcome.ok else None


def needs_home(firmware: Firmware, lists: dict[str, tuple[MissionItem, ...]]) -> bool:
    """Whether a vehicle must be asked for its home, given the lists downloaded so far: not for
    ArduPilot until its mission is known to be empty (item 0 is its home). Both backends."""
    if firmware is not Firmware.ARDUPILOT:
        return True
    return "mission" in lists and not lists["mission"]


def clear(transport: Transport, options: LinkOptions = LinkOptions(), *, name: str = "the link") -> Vehicle:
    """Clear mission, fence and rally; verified by downloading each list back (ArduPilot keeps
    its home item, so one mission item left there counts as empty)."""
    vehicle = find_vehicle(transport, options, name)
    outcome = _drive(ClearClient(**_kw(vehicle, options, 255)), transport, options)
    if not outcome.ok:
        raise LinkError(f"{name}: clear failed: {outcome.message}")
    for list_name, mission_type in LISTS:
        left = len(download_list(transport, vehicle, options, mission_type, name))
        if vehicle.firmware is Firmware.ARDUPILOT and mission_type == MissionType.MISSION:
            left = max(0, left - 1)
        if left:
            raise LinkError(f"{name}: the vehicle acknowledged the clear but still holds {left} {list_name} items")
    return vehicle
