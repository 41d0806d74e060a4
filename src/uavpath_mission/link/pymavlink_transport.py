"""Our message values on a real MAVLink 2 link, through pymavlink (the only module importing it)."""

from __future__ import annotations

import errno
import os
import socket
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: mission_type needs MAVLink 2

from pymavlink import mavutil

# If pymavlink was imported before us, its global dialect module is still MAVLink 1 while
# mavutil.mavlink20() now says 2 (mavwp would then build messages with a field the module lacks):
# reload it as MAVLink 2 so the whole process agrees.
mavutil.set_dialect("common")

from ..errors import LinkError
from ..mission.items import MissionItem
from . import messages as m
from .connections import Connection


class PymavlinkTransport:
    """``send(Message)`` and ``recv(timeout_s) -> Message | None`` over one pymavlink connection."""

    def __init__(self, conn, name: str, *, one_peer: bool = False):
        self._conn = conn
        self.name = name
        self.rejected_unsigned = 0  # packets dropped because they were unsigned or badly signed
        # pymavlink's udpin sends to every address it ever heard from (``clients``, no timeout)
        self._peers = getattr(conn, "clients", None) if one_peer else None

    @classmethod
    def open(cls, conn: Connection, *, signing_key: bytes | None, system_id: int = m.GCS_SYSTEM_ID,
             component_id: int = m.MAV_COMP_ID_MISSIONPLANNER, one_peer: bool = False) -> PymavlinkTransport:
        """``one_peer``: on a listening UDP link, send only to the address heard from last, as a
        vehicle's telemetry port serves one ground station. A vehicle side wants that: with
        pymavlink's default it keeps sending to a ground station's closed socket, whose port the
        kernel may give to another ground station's socket, which then hears two vehicles (a
        flown-track check in CI once failed so, merging two vehicles' telemetry)."""
        name = conn.text or conn.url
        if conn.kind == "udpin":
            _refuse_taken_udp_port(conn, name)
        try:
            link = mavutil.mavlink_connection(conn.url, baud=conn.baud or 57600, source_system=system_id,
                                              source_component=component_id, dialect="common")
        except (OSError, ValueError) as exc:  # port in use, no such device/address (SerialException is an OSError)
            raise LinkError(f"cannot open connection {name!r}: {exc}") from None
        except ImportError:  # pymavlink opens serial ports with pyserial, an optional dependency
            raise LinkError(f"cannot open connection {name!r}: serial links need pyserial "
                            "(pip install pyserial)") from None
        if not link.mavlink20():
            link.close()
            raise LinkError(f"connection {name!r}: pymavlink did not switch to MAVLink 2")
        if signing_key is not None:
            if len(signing_key) != 32:
                link.close()
                raise LinkError(f"connection {name!r}: a signing key has 32 bytes, not {len(signing_key)}")
            link.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=None)
        return cls(link, name, one_peer=one_peer)

    def close(self) -> None:
        self._conn.close()

    def send(self, msg: m.Message) -> None:
        mav = self._conn.mav
        mav.srcSystem, mav.srcComponent = msg.addr.src_system, msg.addr.src_component
        mav.send(_encode(mav, msg))

    def recv(self, timeout_s: float) -> m.Message | None:
        end = time.monotonic() + max(0.0, timeout_s)
        while True:
            raw = self._conn.recv_msg()
            if self._peers is not None and len(self._peers) > 1:
                self._keep_last_peer()
            if raw is not None:
                if raw.get_type() == "BAD_DATA":
                    if "signature" in str(getattr(raw, "reason", "")):
                        self.rejected_unsigned += 1
                    continue
                msg = _decode(raw)
                if msg is not None:
                    return msg
                continue
            left = end - time.monotonic()
            if left <= 0:
                return None
            self._conn.select(left)

    def _keep_last_peer(self) -> None:
        alive = self._conn.clients_last_alive
        last = max(self._peers, key=lambda addr: alive.get(addr, 0.0))
        self._peers.intersection_update({last})
        for addr in [a for a in alive if a != last]:
            del alive[addr]


def _refuse_taken_udp_port(conn: Connection, name: str) -> None:
    """LinkError if another socket listens on ``conn``'s UDP port.

    pymavlink binds udpin with SO_REUSEADDR, and Linux then lets a second such socket bind the same
    port: a second mock or ground station started silently, and the kernel handed each datagram to
    one of the two. A probe without SO_REUSEADDR cannot bind a port that any socket holds.
    """
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((conn.host, conn.port))
        except OSError as exc:
            why = "another socket already listens there" if exc.errno == errno.EADDRINUSE else exc.strerror or exc
            raise LinkError(f"cannot open connection {name!r}: UDP port {conn.port} on {conn.host}: {why}") from None


def _encode(mav, msg: m.Message):
    a = msg.addr
    ts, tc = a.target_system, a.target_component
    if isinstance(msg, m.MissionItemInt):
        i = msg.item
        return mav.mission_item_int_encode(ts, tc, i.seq, i.frame, i.command, i.current, i.autocontinue,
                                           i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z,
                                           int(i.mission_type))
    if isinstance(msg, m.Heartbeat):
        return mav.heartbeat_encode(msg.mav_type, msg.autopilot, msg.base_mode, msg.custom_mode,
                                    msg.system_status)
    if isinstance(msg, m.MissionCount):
        return mav.mission_count_encode(ts, tc, msg.count, msg.mission_type)
    if isinstance(msg, m.MissionRequestInt):
        return mav.mission_request_int_encode(ts, tc, msg.seq, msg.mission_type)
    if isinstance(msg, m.MissionRequest):
        return mav.mission_request_encode(ts, tc, msg.seq, msg.mission_type)
    if isinstance(msg, m.MissionAck):
        return mav.mission_ack_encode(ts, tc, int(msg.result), msg.mission_type)
    if isinstance(msg, m.MissionRequestList):
        return mav.mission_request_list_encode(ts, tc, msg.mission_type)
    if isinstance(msg, m.MissionClearAll):
        return mav.mission_clear_all_encode(ts, tc, msg.mission_type)
    if isinstance(msg, m.MissionSetCurrent):
        return mav.mission_set_current_encode(ts, tc, msg.seq)
    if isinstance(msg, m.MissionCurrent):
        return mav.mission_current_encode(msg.seq, msg.total, msg.mission_state, msg.mission_mode)
    if isinstance(msg, m.MissionItemReached):
        return mav.mission_item_reached_encode(msg.seq)
    if isinstance(msg, m.CommandLong):
        return mav.command_long_encode(ts, tc, msg.command, msg.confirmation, *msg.params)
    if isinstance(msg, m.CommandAck):
        return mav.command_ack_encode(msg.command, msg.result, target_system=ts, target_component=tc)
    if isinstance(msg, m.StatusText):
        return mav.statustext_encode(msg.severity, msg.text.encode("utf-8")[:50])
    if isinstance(msg, m.GlobalPositionInt):
        return mav.global_position_int_encode(msg.time_boot_ms, msg.lat, msg.lon, msg.alt_mm, msg.relative_alt_mm,
                                              msg.vx, msg.vy, msg.vz, msg.hdg)
    if isinstance(msg, m.HomePosition):
        return mav.home_position_encode(msg.lat_e7, msg.lon_e7, msg.alt_mm, 0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0),
                                        0.0, 0.0, 0.0)
    raise TypeError(f"cannot send {type(msg).__name__}")


def _decode(raw) -> m.Message | None:
    kind = raw.get_type()
    addr = m.Address(raw.get_srcSystem(), raw.get_srcComponent(), getattr(raw, "target_system", 0),
                     getattr(raw, "target_component", 0))
    if kind == "MISSION_ITEM_INT":
        return m.MissionItemInt(addr, MissionItem(
            seq=raw.seq, frame=raw.frame, command=raw.command, param1=raw.param1, param2=raw.param2,
            param3=raw.param3, param4=raw.param4, x=raw.x, y=raw.y, z=raw.z, current=raw.current,
            autocontinue=raw.autocontinue, mission_type=raw.mission_type))
    if kind == "HEARTBEAT":
        return m.Heartbeat(addr, raw.type, raw.autopilot, raw.base_mode, raw.custom_mode, raw.system_status)
    if kind == "MISSION_COUNT":
        return m.MissionCount(addr, raw.count, raw.mission_type)
    if kind == "MISSION_REQUEST_INT":
        return m.MissionRequestInt(addr, raw.seq, raw.mission_type)
    if kind == "MISSION_REQUEST":
        return m.MissionRequest(addr, raw.seq, raw.mission_type)
    if kind == "MISSION_ACK":
        return m.MissionAck(addr, raw.type, raw.mission_type)
    if kind == "MISSION_REQUEST_LIST":
        return m.MissionRequestList(addr, raw.mission_type)
    if kind == "MISSION_CLEAR_ALL":
        return m.MissionClearAll(addr, raw.mission_type)
    if kind == "MISSION_SET_CURRENT":
        return m.MissionSetCurrent(addr, raw.seq)
    if kind == "MISSION_CURRENT":
        return m.MissionCurrent(addr, raw.seq, raw.total, raw.mission_state, raw.mission_mode)
    if kind == "MISSION_ITEM_REACHED":
        return m.MissionItemReached(addr, raw.seq)
    if kind == "COMMAND_LONG":
        return m.CommandLong(addr, raw.command, (raw.param1, raw.param2, raw.param3, raw.param4, raw.param5,
                                                 raw.param6, raw.param7), raw.confirmation)
    if kind == "COMMAND_ACK":
        return m.CommandAck(addr, raw.command, raw.result)
    if kind == "STATUSTEXT":
        text = raw.text if isinstance(raw.text, str) else raw.text.decode("utf-8", "replace")
        return m.StatusText(addr, raw.severity, text.rstrip("\x00"))
    if kind == "GLOBAL_POSITION_INT":
        return m.GlobalPositionInt(addr, raw.time_boot_ms, raw.lat, raw.lon, raw.alt, raw.relative_alt,
                                   raw.vx, raw.vy, raw.vz, raw.hdg)
    if kind == "HOME_POSITION":
        return m.HomePosition(addr, raw.latitude, raw.longitude, raw.altitude)
    return None
