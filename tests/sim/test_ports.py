"""Free UDP ports: outside the kernel's own picks, never handed out twice, never one that is held."""

import itertools
import os
import socket

from uavpath_mission.sim import ports
from uavpath_mission.sim.ports import LOWEST_PORT, ephemeral_low, free_udp_port


def test_ports_are_bindable_distinct_and_below_the_ephemeral_range():
    got = [free_udp_port() for _ in range(50)]
    assert len(set(got)) == len(got)
    assert all(LOWEST_PORT <= p < ephemeral_low() for p in got)
    for p in got:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", p))


def test_the_kernel_never_hands_a_free_port_to_a_socket_that_binds_port_0():
    """The race that made CI fail: other sockets binding port 0 between our probe and our bind."""
    port = free_udp_port()
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(300)]
    try:
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        assert port not in {s.getsockname()[1] for s in sockets}
    finally:
        for s in sockets:
            s.close()


def test_a_held_port_is_skipped(monkeypatch):
    span = ephemeral_low() - LOWEST_PORT
    port = free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as held:
        held.bind(("127.0.0.1", port))
        # Rewind the hand-out order so that ``port`` is the next candidate.
        rewound = (port - LOWEST_PORT - os.getpid() * 7919) % span
        monkeypatch.setattr(ports, "_handed_out", itertools.count(rewound))
        got = free_udp_port()
    assert got != port
    assert (got - port) % span < 100  # the walk went on to the next ports, not anywhere
