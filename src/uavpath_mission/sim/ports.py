"""Free loopback UDP ports for a mock vehicle or a test link that another socket binds later.

The usual probe (bind port 0, read the port, close) returns an *ephemeral* port. Between the probe
and the real bind the kernel may hand that port to any socket that binds port 0 or sends before it
binds: MAVSDK's ``udpout`` connections, our lossy test proxy, pymavlink's ``udpout``. With eight
vehicles starting at once on a loaded 2-core machine that happened (a CI run failed with "Address
already in use"). Ports below the kernel's ephemeral range are only taken by explicit binds, so we
hand those out, each at most once per process, and skip any that something holds.
"""

from __future__ import annotations

import itertools
import os
import socket
import threading
from pathlib import Path

LOWEST_PORT = 20000
# macOS and Windows hand out 49152-65535; Linux's default range starts at 32768.
DEFAULT_EPHEMERAL_LOW = 32768
_LINUX_RANGE = Path("/proc/sys/net/ipv4/ip_local_port_range")

_lock = threading.Lock()
_handed_out = itertools.count()


def ephemeral_low() -> int:
    """The lowest port the kernel picks on its own."""
    try:
        return int(_LINUX_RANGE.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return DEFAULT_EPHEMERAL_LOW


def _held(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return True
    return False


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port on ``host`` that nothing holds now, that this process has not handed out before,
    and that the kernel will not give to another socket on its own (see the module's docstring)."""
    span = ephemeral_low() - LOWEST_PORT
    if span < 1000:  # an unusually wide ephemeral range: nothing is safe, probe as usual
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind((host, 0))
            return s.getsockname()[1]
    # Start where a parallel test process most likely does not.
    start = os.getpid() * 7919
    with _lock:
        for _ in range(span):
            port = LOWEST_PORT + (start + next(_handed_out)) % span
            if not _held(host, port):
                return port
    raise OSError(f"no free UDP port on {host} between {LOWEST_PORT} and {LOWEST_PORT + span - 1}")
