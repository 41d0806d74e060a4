"""Connection strings in both spellings people paste: pymavlink's and MAVSDK's.

pymavlink: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``udp:HOST:PORT`` (= udpin), ``tcp:HOST:PORT``,
``tcpin:HOST:PORT``, or a serial device ``/dev/ttyUSB0[,BAUD]`` (also ``:BAUD``, or ``COM3``).
MAVSDK: ``udp://[HOST]:PORT`` (listen), ``udpin://``, ``udpout://``, ``tcp://`` (= tcpout),
``tcpin://``, ``tcpout://`` and ``serial:///dev/ttyUSB0[:BAUD]``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import InputError

DEFAULT_BAUD = 57600  # MAVSDK's default and the usual telemetry-radio rate
_LISTEN_ANY = "0.0.0.0"
_PYMAVLINK = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcp": "tcp", "tcpin": "tcpin"}
_MAVSDK = {"udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcp", "tcpout": "tcp",
           "tcpin": "tcpin"}
_LISTENING = {"udpin", "tcpin"}


@dataclass(frozen=True)
class Connection:
    kind: str  # "udpin", "udpout", "tcp" (client), "tcpin" (server) or "serial"
    host: str | None
    port: int | None
    device: str | None
    baud: int | None
    url: str  # what to hand to ``mavutil.mavlink_connection`` (with ``baud`` for serial)
    text: str = ""  # as the user wrote it


def parse_connection(text: str) -> Connection:
    s = text.strip()
    if not s:
        raise InputError("connection string is empty")
    m = re.fullmatch(r"([A-Za-z_]+)://(.*)", s)
    if m:
        scheme, rest = m.group(1).lower(), m.group(2)
        if scheme == "serial":
            return _serial(text, rest, ":")
        if scheme not in _MAVSDK:
            raise _bad(text, f"unknown scheme {scheme + '://'!r} (known: {', '.join(sorted(_MAVSDK))}, serial)")
        return _network(text, _MAVSDK[scheme], rest)
    if s.startswith("/") or re.fullmatch(r"(?i)COM\d+([,:].*)?", s):
        return _serial(text, s, ",:")
    scheme, sep, rest = s.partition(":")
    if not sep or scheme.lower() not in _PYMAVLINK:
        raise _bad(text, f"unknown scheme {scheme!r} (known: {', '.join(sorted(_PYMAVLINK))}, "
                         "a serial device path, or MAVSDK's udpin:// udpout:// tcp:// serial://)")
    return _network(text, _PYMAVLINK[scheme.lower()], rest)


def to_mavsdk_url(conn: Connection) -> str:
    if conn.kind == "serial":
        return f"serial://{conn.device}:{conn.baud}"
    scheme = {"udpin": "udpin", "udpout": "udpout", "tcp": "tcpout", "tcpin": "tcpin"}[conn.kind]
    return f"{scheme}://{conn.host}:{conn.port}"


def _network(text: str, kind: str, rest: str) -> Connection:
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        raise _bad(text, "expected HOST:PORT")
    if not host:
        if kind not in _LISTENING:
            raise _bad(text, f"missing host (a {kind} link must name where to connect)")
        host = _LISTEN_ANY
    if not re.fullmatch(r"\d+", port_text) or not 1 <= int(port_text) <= 65535:
        raise _bad(text, f"port must be 1..65535 (got {port_text!r})")
    port = int(port_text)
    return Connection(kind, host, port, None, None, f"{kind}:{host}:{port}", text)


def _serial(text: str, rest: str, separators: str) -> Connection:
    device, baud_text = rest, ""
    for sep in separators:
        if sep in rest:
            device, _, baud_text = rest.rpartition(sep)
            break
    if not device or device == "/":
        raise _bad(text, "missing serial device")
    baud = DEFAULT_BAUD
    if baud_text:
        if not re.fullmatch(r"\d+", baud_text) or int(baud_text) == 0:
            raise _bad(text, f"baud rate must be a positive integer (got {baud_text!r})")
        baud = int(baud_text)
    return Connection("serial", None, None, device, baud, device, text)


def _bad(text: str, problem: str) -> InputError:
    return InputError(f"connection {text!r}: {problem}")
