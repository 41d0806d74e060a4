"""The second link backend: upload-with-verification, download and clear through MAVSDK.

The same three operations as ``link.operations``, but the transfers are run by MAVSDK's
``mission_raw`` plugin (``pip install 'uavpath-mission[mavsdk]'``, pinned to mavsdk 4.1.0)
instead of our own protocol machines. ``mavsdk`` is imported inside the functions only: it is an
optional extra. Every failure is a ``LinkError`` with one line naming what failed and MAVSDK's
result code (MAVSDK keeps the reason itself in its log).

What mavsdk 4.1.0 can do, checked against its own ``MissionRawServer`` on 127.0.0.1:

* upload: ``upload_mission``, ``upload_geofence``, ``upload_rally_points`` (an empty list is
  refused with NO_MISSION_AVAILABLE, so empty lists are not sent);
* download: ``download_mission``, ``download_geofence`` and ``download_rallypoints`` all work,
  so every uploaded list is verified by downloading it back;
* clear: ``MissionRaw.clear_mission`` clears the mission list only (MISSION_CLEAR_ALL with
  mission type 0). The fence is cleared with the ``geofence`` plugin's ``clear_geofence`` and the
  rally points with a MISSION_CLEAR_ALL (type 2) sent through ``mavlink_direct``, whose ACK is
  awaited; every list is then downloaded to check it is empty.

MAVSDK runs each transfer with its own timeouts and retries (a few seconds); ``timeout_s`` bounds
the wait for the vehicle's heartbeat and for the rally clear's ACK.

An upload learns the vehicle's firmware as ``link.operations`` does, from the autopilot its heartbeat
names: MAVSDK's ``System.autopilot_type()``, which mavsdk 4.1.0 sets from the first autopilot
heartbeat (PX4 for 12, ARDUPILOT for 3, GENERIC for any other value, UNKNOWN only before one was
read). The plan is then converted for it (``for_firmware``), checked for the wire and by the
caller's ``check``, and only then sent. A firmware given by the caller is used as it is (the
operator's word); a heartbeat that names neither is refused unless the caller gave a fallback.
A download learns it the same way, with no fallback (the firmware decides whether mission item 0
is the home); a clear uses it only to excuse ArduPilot's home item when checking, and for a
firmware not known excuses nothing.

A download reads the vehicle's home when the mission does not hold it (the rule of
``operations.needs_home``): the ``telemetry`` plugin's home, which MAVSDK fills from HOME_POSITION
only, asked for by MAVSDK itself (REQUEST_MESSAGE 242, four tries 0.5 s apart, queued behind its
other requests at connection) as soon as the plugin exists, and taken from a HOME_POSITION the
vehicle streams as well. The plugin is made before the lists are read, so that wait overlaps the
transfers, and after them what is left of ``home_wait_s`` from its start is waited for. Without
a finite latitude, longitude and altitude from the vehicle the home is not known: None, never
made up.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace

from ..errors import LinkError
from ..mission.convert import for_firmware
from ..mission.items import Firmware, MissionItem, MissionPlan
from .connections import Connection, to_mavsdk_url
from .messages import Address, HomePosition
from .operations import LISTS, check_wire, compare, needs_home

_UPLOAD = {"mission": "upload_mission", "fence": "upload_geofence", "rally": "upload_rally_points"}
_DOWNLOAD = {"mission": "download_mission", "fence": "download_geofence", "rally": "download_rallypoints"}
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_MISSION_ACCEPTED = 0
# MAVSDK's own home request: four tries 0.5 s apart, the first up to about 1 s after the telemetry
# plugin starts (observed with mavsdk 4.1.0 when the vehicle leaves its AUTOPILOT_VERSION request
# unanswered), the last 2.5 s after; 3 s covers that and a round trip. MAVSDK's timings do not
# follow --timeout, so neither does this.
MAVSDK_HOME_WAIT_S = 3.0
# MAVSDK knows the autopilot once it has read an autopilot heartbeat, which first_autopilot() waited
# for (seen at once with mavsdk 4.1.0); should it still say UNKNOWN, two more 1 Hz heartbeats are
# waited for, no longer.
MAVSDK_AUTOPILOT_WAIT_S = 2.0


def to_mavsdk(item: MissionItem):
    """Our item as mavsdk's ``mission_raw.MissionItem`` (the MISSION_ITEM_INT fields, NaN kept)."""
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    return RawItem(seq=int(item.seq), frame=int(item.frame), command=int(item.command), current=int(item.current),
                   autocontinue=int(item.autocontinue), param1=float(item.param1), param2=float(item.param2),
                   param3=float(item.param3), param4=float(item.param4), x=int(item.x), y=int(item.y),
                   z=float(item.z), mission_type=int(item.mission_type))


def from_mavsdk(raw) -> MissionItem:
    """mavsdk's item (``mission_raw`` or ``mission_raw_server``) as ours: x/y ints, floats as float32 gave them."""
    return MissionItem(seq=int(raw.seq), frame=int(raw.frame), command=int(raw.command), param1=float(raw.param1),
                       param2=float(raw.param2), param3=float(raw.param3), param4=float(raw.param4),
                       x=int(raw.x), y=int(raw.y), z=float(raw.z), current=int(raw.current),
                       autocontinue=int(raw.autocontinue), mission_type=int(raw.mission_type))


def _result(error: Exception) -> str:
    result = getattr(error, "result", None)
    return getattr(result, "name", None) or str(error)


@contextmanager
def _vehicle(conn: Connection, timeout_s: float, name: str) -> Iterator:
    """The first autopilot MAVSDK sees on ``conn``; every MAVSDK object is destroyed on the way out."""
    try:
        from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    except ImportError as e:
        raise LinkError(f"{name}: the MAVSDK backend needs the mavsdk package "
                        f"(pip install 'uavpath-mission[mavsdk]'): {e}") from e
    url = to_mavsdk_url(conn)
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    gcs = None
    try:
        gcs = Mavsdk(config)
        opened = gcs.add_any_connection(url)
        if opened != ConnectionResult.SUCCESS:
            raise LinkError(f"{name}: MAVSDK could not open {url}: {ConnectionResult(opened).name}")
        system = gcs.first_autopilot(float(timeout_s))
        if system is None:
            raise LinkError(f"{name}: no vehicle on {url} (no autopilot heartbeat within {timeout_s:g} s)")
        yield system
    finally:
        if gcs is not None:
            gcs.destroy()  # systems and plugins first, then the instance
        config.destroy()


def _download(mission_raw, list_name: str, name: str) -> tuple[MissionItem, ...]:
    from mavsdk import MavsdkError
    from mavsdk.plugins.mission_raw import MissionRawResult

    try:
        return tuple(from_mavsdk(r) for r in getattr(mission_raw, _DOWNLOAD[list_name])())
    except MavsdkError as e:
        if getattr(e, "result", None) == MissionRawResult.NO_MISSION_AVAILABLE:
            return ()
        raise LinkError(f"{name}: {list_name} download through MAVSDK failed: {_result(e)}") from e


@dataclass(frozen=True)
class MavsdkUploadReport:
    firmware: Firmware  # the flavour the lists were made fit for and verified as
    counts: dict[str, int]  # list name -> items uploaded and verified


def _autopilot(system, wait_s: float):
    """MAVSDK's reading of the vehicle's heartbeat, waiting up to ``wait_s`` while it is UNKNOWN."""
    from mavsdk import Autopilot

    end_s = time.monotonic() + wait_s
    autopilot = system.autopilot_type()
    while autopilot == Autopilot.UNKNOWN and time.monotonic() < end_s:
        time.sleep(0.05)
        autopilot = system.autopilot_type()
    return autopilot


def heartbeat_firmware(system, wait_s: float) -> tuple[Firmware | None, str]:
    """The firmware the vehicle's heartbeat names as MAVSDK read it (waiting up to ``wait_s`` while
    MAVSDK says UNKNOWN), or None with what was heard instead, for a message."""
    from mavsdk import Autopilot

    autopilot = _autopilot(system, wait_s)
    if autopilot == Autopilot.ARDUPILOT:
        return Firmware.ARDUPILOT, "ArduPilot"
    if autopilot == Autopilot.PX4:
        return Firmware.PX4, "PX4"
    return None, ("names neither ArduPilot nor PX4 (MAVSDK reads it as GENERIC)" if autopilot == Autopilot.GENERIC
                  else f"did not tell MAVSDK its autopilot within {wait_s:g} s")


def vehicle_firmware(system, *, firmware: Firmware | None, fallback: Firmware | None, wait_s: float,
                     name: str, nothing: str = "nothing was uploaded") -> Firmware:
    """``firmware`` when given (the operator's word), else the one the vehicle's heartbeat names (as
    MAVSDK read it), else ``fallback``; LinkError naming the link, and saying ``nothing`` was done,
    when there is none of them."""
    if firmware is not None:
        return firmware
    learned, heard = heartbeat_firmware(system, wait_s)
    if learned is not None:
        return learned
    if fallback is not None:
        return fallback
    raise LinkError(f"{name}: the vehicle's heartbeat {heard}, so its firmware is not known and {nothing}; "
                    "say which it runs with --firmware ardupilot|px4")


def upload_plan_mavsdk(conn: Connection, plan: MissionPlan, *, firmware: Firmware | None = None,
                       fallback: Firmware | None = None, timeout_s: float,
                       autopilot_wait_s: float = MAVSDK_AUTOPILOT_WAIT_S, name: str = "the link",
                       check: Callable[[MissionPlan], None] | None = None) -> MavsdkUploadReport:
    """Upload every non-empty list of ``plan``, made fit for the vehicle's firmware (``firmware``,
    else its heartbeat's, else ``fallback``: ``vehicle_firmware``), download each back and compare
    (``operations.compare``). ``check`` is called with the plan as it will be sent before anything
    is sent, and refuses it by raising (as ``operations.upload_plan``'s)."""
    from mavsdk import MavsdkError
    from mavsdk.plugins.mission_raw import MissionRaw

    counts: dict[str, int] = {}
    with _vehicle(conn, timeout_s, name) as system:
        firmware = vehicle_firmware(system, firmware=firmware, fallback=fallback, wait_s=autopilot_wait_s, name=name)
        plan = for_firmware(plan, firmware, name)
        check_wire(plan, name)
        if check is not None:
            check(plan)
        mission_raw = MissionRaw(system)
        for list_name, mission_type in LISTS:
            items = tuple(replace(it, mission_type=mission_type) for it in getattr(plan, list_name))
            if not items:
                continue
            try:
                getattr(mission_raw, _UPLOAD[list_name])([to_mavsdk(it) for it in items])
            except MavsdkError as e:
                holds = ("PX4 swaps a list in only when it is complete, so it should still hold its old one"
                         if firmware is Firmware.PX4 else
                         "ArduPilot stores items as they arrive, so it may hold part of the new list: download it")
                raise LinkError(f"{name}: {list_name} upload through MAVSDK failed: {_result(e)}; {holds}") from e
            problem = compare(items, _download(mission_raw, list_name, name), firmware, list_name)
            if problem:
                raise LinkError(f"{name}: {list_name} uploaded through MAVSDK but not verified: {problem}")
            counts[list_name] = len(items)
    return MavsdkUploadReport(firmware, counts)


class _HomeWatch:
    """The first home MAVSDK's telemetry plugin reports, as a ``HomePosition``; made, it has MAVSDK ask."""

    def __init__(self, system) -> None:
        from mavsdk.plugins.telemetry import Telemetry

        self._lock, self._got = threading.Lock(), threading.Event()
        self._home: HomePosition | None = None
        self._addr = Address(system.get_system_id(), MAV_COMP_ID_AUTOPILOT1)
        self._started_s = time.monotonic()
        self._telemetry = Telemetry(system)  # kept: a dropped plugin is destroyed
        self._sub = self._telemetry.subscribe_home(self._on_home)
        # The answer to the request the plugin sent as it started can come before the subscription:
        # MAVSDK then keeps it as the plugin's home but calls no subscriber (seen in about 1 run of 6).
        self._take(self._telemetry.home())

    def _on_home(self, home, _user_data) -> None:  # on MAVSDK's thread: must not raise
        self._take(home)

    def _take(self, home) -> None:
        values = (home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        if not all(isinstance(v, float) and math.isfinite(v) for v in values):
            return  # MAVSDK's "no home yet" is NaN: not a home
        with self._lock:
            if self._home is None:
                self._home = HomePosition(self._addr, round(values[0] * 1e7), round(values[1] * 1e7),
                                          round(values[2] * 1000))
                self._got.set()

    def wait(self, home_wait_s: float) -> HomePosition | None:
        """The home, waiting until ``home_wait_s`` after the watch began at most."""
        if not self._got.wait(max(0.0, self._started_s + home_wait_s - time.monotonic())):
            self._take(self._telemetry.home())
        self._telemetry.unsubscribe_home(self._sub)
        with self._lock:
            return self._home


def download_plan_mavsdk(conn: Connection, *, firmware: Firmware | None = None, timeout_s: float,
                         home_wait_s: float = MAVSDK_HOME_WAIT_S, autopilot_wait_s: float = MAVSDK_AUTOPILOT_WAIT_S,
                         name: str = "the link"
                         ) -> tuple[Firmware, dict[str, tuple[MissionItem, ...]], HomePosition | None]:
    """The vehicle's firmware, its mission, fence and rally as it holds them (ArduPilot's home item
    comes back as seq 0 of the mission, as it is stored), and its home when the mission does not hold
    it, or None (not asked for, or not sent within ``home_wait_s``); as ``operations.download_plan``.
    The firmware is ``firmware`` when given, else the heartbeat's (``vehicle_firmware``); a heartbeat
    naming neither is refused before anything is read, as the firmware decides what item 0 is."""
    from mavsdk.plugins.mission_raw import MissionRaw

    with _vehicle(conn, timeout_s, name) as system:
        firmware = vehicle_firmware(system, firmware=firmware, fallback=None, wait_s=autopilot_wait_s, name=name,
                                    nothing="nothing was downloaded")
        mission_raw = MissionRaw(system)
        lists: dict[str, tuple[MissionItem, ...]] = {}
        watch = None
        for list_name, _ in LISTS:
            if watch is None and needs_home(firmware, lists):
                watch = _HomeWatch(system)
            lists[list_name] = _download(mission_raw, list_name, name)
        return firmware, lists, (watch.wait(home_wait_s) if watch is not None else None)


def _clear_rally(system, timeout_s: float, name: str) -> None:
    """MISSION_CLEAR_ALL for the rally list (MAVSDK has no call for it) and wait for its ACK."""
    from mavsdk import MavsdkError
    from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkMessage

    direct = MavlinkDirect(system)
    acks: list[int] = []
    got = threading.Event()

    def on_ack(message, _user_data):
        fields = json.loads(message.fields_json or "{}")
        if int(fields.get("mission_type", 0)) == 2:
            acks.append(int(fields.get("type", -1)))
            got.set()

    sub = direct.subscribe_message("MISSION_ACK", on_ack)
    try:
        target = system.get_system_id()
        component = MAV_COMP_ID_AUTOPILOT1
        fields = {"target_system": target, "target_component": component, "mission_type": 2}
        try:
            direct.send_message(MavlinkMessage("MISSION_CLEAR_ALL", 0, 0, target, component, json.dumps(fields)))
        except MavsdkError as e:
            raise LinkError(f"{name}: rally clear through MAVSDK failed: {_result(e)}") from e
        if not got.wait(float(timeout_s)):
            raise LinkError(f"{name}: the vehicle did not acknowledge the rally clear within {timeout_s:g} s")
        if acks[0] != MAV_MISSION_ACCEPTED:
            raise LinkError(f"{name}: the vehicle refused the rally clear (MISSION_ACK type {acks[0]})")
    finally:
        direct.unsubscribe_message(sub)


def clear_mavsdk(conn: Connection, *, firmware: Firmware | None = None, timeout_s: float,
                 autopilot_wait_s: float = MAVSDK_AUTOPILOT_WAIT_S, name: str = "the link") -> Firmware | None:
    """Clear mission, fence and rally; verified by downloading each list back. Returns the firmware
    whose rule the check used: ``firmware`` when given, else the heartbeat's, else None. The clear
    itself is the same for every firmware; only the check differs: ArduPilot keeps its home item,
    so one mission item left there counts as empty. For a vehicle whose firmware is not known
    (MAVSDK says GENERIC) no item is excused: the check is PX4's, the stricter, but no firmware is
    claimed for it."""
    from mavsdk import MavsdkError
    from mavsdk.plugins.geofence import Geofence
    from mavsdk.plugins.mission_raw import MissionRaw

    with _vehicle(conn, timeout_s, name) as system:
        if firmware is None:
            firmware, _ = heartbeat_firmware(system, autopilot_wait_s)
        mission_raw = MissionRaw(system)
        for list_name, clear in (("mission", mission_raw.clear_mission), ("fence", Geofence(system).clear_geofence)):
            try:
                clear()
            except MavsdkError as e:
                raise LinkError(f"{name}: {list_name} clear through MAVSDK failed: {_result(e)}") from e
        _clear_rally(system, timeout_s, name)
        for list_name, _ in LISTS:
            left = len(_download(mission_raw, list_name, name))
            if firmware is Firmware.ARDUPILOT and list_name == "mission":
                left = max(0, left - 1)
            if left:
                raise LinkError(f"{name}: the vehicle acknowledged the clear but still holds {left} {list_name} items")
    return firmware
