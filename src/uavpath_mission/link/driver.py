"""Runs a sans-IO machine (``link.machine``) on a transport: the only place with a clock and a loop."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Protocol

from ..errors import LinkError
from .machine import Machine, Outcome
from .messages import MAV_TYPE_GCS, Heartbeat, Message

HEARTBEAT_PERIOD_S = 1.0  # a ground station's heartbeat rate (MAVLink: 1 Hz)
MAX_WAIT_S = 0.1  # longest single receive, so heartbeats and deadlines are never late by more


class Transport(Protocol):
    def send(self, msg: Message) -> None: ...

    def recv(self, timeout_s: float) -> Message | None: ...


def start(machine: Machine, transport: Transport, *, clock: Callable[[], float] = time.monotonic) -> None:
    """Start ``machine`` and send its first messages, to be run ``beside`` the transfers that follow."""
    _send_all(transport, machine.start(clock()))


def run(machine: Machine, transport: Transport, *, clock: Callable[[], float] = time.monotonic,
        deadline_s: float | Callable[[Machine], float], heartbeat: Heartbeat | None = None,
        on_progress: Callable[[Machine], None] | None = None, beside: Sequence[Machine] = ()) -> Outcome:
    """Drive ``machine`` until it is done or ``deadline_s`` seconds (from now) have passed.

    ``deadline_s`` may be a function of the machine, read again as the transfer goes: a download
    learns from the vehicle's MISSION_COUNT how long it will take.

    Everything the machine returns is sent. ``poll`` is called once ``machine.deadline_s`` has
    passed; ``heartbeat`` (our ground-station HEARTBEAT) goes out at once and then every second;
    ``on_progress(machine)`` is called after every ``receive`` and ``poll``.

    ``beside``: machines already started (``start``) that share the link while ``machine`` runs
    (the home request during a download): each gets every message and its polls, and what they
    return is sent, but they do not end the run, and one that is done is left alone.
    """
    began = clock()
    budget = deadline_s if callable(deadline_s) else (lambda _m: deadline_s)
    next_heartbeat = began
    _send_all(transport, machine.start(began))
    while not machine.done:
        now = clock()
        end = began + budget(machine)
        if heartbeat is not None and now >= next_heartbeat:
            transport.send(heartbeat)
            next_heartbeat = now + HEARTBEAT_PERIOD_S
        if now >= end:
            return Outcome(ok=False, message=f"gave up after {now - began:.1f} s (no answer in time)")
        for other in beside:
            if not other.done and other.deadline_s is not None and now >= other.deadline_s:
                _send_all(transport, other.poll(now))
        due = machine.deadline_s
        if due is not None and now >= due:
            _send_all(transport, machine.poll(now))
            if on_progress is not None:
                on_progress(machine)
            continue
        wait = min(MAX_WAIT_S, end - now)
        for d in [due] + [o.deadline_s for o in beside if not o.done]:
            if d is not None:
                wait = min(wait, d - now)
        if heartbeat is not None:
            wait = min(wait, next_heartbeat - now)
        msg = transport.recv(max(0.0, wait))
        if msg is not None:
            at = clock()
            _send_all(transport, machine.receive(msg, at))
            for other in beside:
                if not other.done:
                    _send_all(transport, other.receive(msg, at))
            if on_progress is not None:
                on_progress(machine)
    return machine.outcome or Outcome(ok=False, message="the transfer ended without an outcome")


def wait_for_vehicle(transport: Transport, *, timeout_s: float, clock: Callable[[], float] = time.monotonic,
                     heartbeat: Heartbeat | None) -> Heartbeat:
    """The first HEARTBEAT from something that is not a ground station; ours goes out at 1 Hz."""
    start = clock()
    next_heartbeat = start
    while True:
        now = clock()
        if now - start >= timeout_s:
            name = getattr(transport, "name", "the link")
            raise LinkError(f"no heartbeat from a vehicle on {name} within {timeout_s:g} s")
        if heartbeat is not None and now >= next_heartbeat:
            transport.send(heartbeat)
            next_heartbeat = now + HEARTBEAT_PERIOD_S
        msg = transport.recv(max(0.0, min(MAX_WAIT_S, start + timeout_s - now)))
        if isinstance(msg, Heartbeat) and msg.mav_type != MAV_TYPE_GCS:
            return msg


def _send_all(transport: Transport, out: list[Message]) -> None:
    for msg in out:
        transport.send(msg)
