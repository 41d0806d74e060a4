"""A real lossy UDP link on 127.0.0.1: a proxy that drops, duplicates and delays datagrams.

    with LossyUdpProxy(upstream_port, loss=0.2, duplicate=0.1, jitter_ms=30, seed=1) as proxy:
        ...  # a client sends to 127.0.0.1:proxy.port; the server listens on upstream_port

One thread and two sockets: ``front`` (bound to ``.port``) takes the client's datagrams and
sends the server's answers back to the last client address heard; ``back`` sends the client's
datagrams to ``127.0.0.1:upstream_port`` and takes the server's answers. Each direction has its
own seeded random stream: a datagram is dropped with probability ``loss``, else forwarded, and
then forwarded a second time with probability ``duplicate``; every copy waits its own uniform
0..``jitter_ms`` delay, so datagrams overtake each other. ``configure`` changes the rates (and
re-seeds) on a running proxy, so one proxy can serve several seeds.
"""

from __future__ import annotations

import heapq
import itertools
import random
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Self

UP = "up"  # client -> server
DOWN = "down"  # server -> client


@dataclass
class Counters:
    received: int = 0  # datagrams that reached the proxy
    dropped: int = 0  # of those, lost
    duplicated: int = 0  # of those, sent twice
    forwarded: int = 0  # copies sent on (received - dropped + duplicated, once the queue is empty)


class LossyUdpProxy:
    def __init__(self, upstream_port: int, loss: float = 0.0, duplicate: float = 0.0, jitter_ms: float = 0.0,
                 seed: int = 0, host: str = "127.0.0.1", trace: bool = False):
        self.upstream = (host, upstream_port)
        # With ``trace``: (monotonic time, direction, copies sent (0 = dropped), datagram) of each arrival.
        self.trace: list[tuple[float, str, int, bytes]] | None = [] if trace else None
        self._lock = threading.Lock()
        self.configure(loss=loss, duplicate=duplicate, jitter_ms=jitter_ms, seed=seed)
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind((host, 0))
        self._back.bind((host, 0))
        self.port = self._front.getsockname()[1]
        self.client: tuple[str, int] | None = None  # the last address heard on the front socket
        self._queue: list = []  # (due, n, socket, destination, datagram)
        self._n = itertools.count()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"lossy-udp-{self.port}", daemon=True)

    def configure(self, *, loss: float, duplicate: float, jitter_ms: float, seed: int) -> None:
        """New rates and fresh random streams (``seed`` + direction); counters start again at 0."""
        if not (0.0 <= loss <= 1.0 and 0.0 <= duplicate <= 1.0 and jitter_ms >= 0.0):
            raise ValueError(f"bad link: loss {loss}, duplicate {duplicate}, jitter {jitter_ms} ms")
        with self._lock:
            self.loss, self.duplicate, self.jitter_ms, self.seed = loss, duplicate, jitter_ms, seed
            self._rng = {d: random.Random(f"{seed}/{d}") for d in (UP, DOWN)}
            self.counters = {UP: Counters(), DOWN: Counters()}

    # -- lifecycle ----------------------------------------------------------------------------

    def start(self) -> Self:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._front.close()
        self._back.close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the loop -----------------------------------------------------------------------------

    def _run(self) -> None:
        socks = [self._front, self._back]
        while not self._stop.is_set():
            now = time.monotonic()
            self._send_due(now)
            wait = 0.05
            if self._queue:
                wait = max(0.0, min(wait, self._queue[0][0] - now))
            try:
                readable, _, _ = select.select(socks, [], [], wait)
            except (OSError, ValueError):  # closed under us
                return
            for s in readable:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:  # e.g. ECONNREFUSED left by an ICMP from a port nobody listens on
                    continue
                if s is self._front:
                    self.client = addr
                    self._schedule(UP, data, self._back, self.upstream)
                elif self.client is not None:
                    self._schedule(DOWN, data, self._front, self.client)

    def _schedule(self, direction: str, data: bytes, sock: socket.socket, dest) -> None:
        with self._lock:
            rng, c = self._rng[direction], self.counters[direction]
            c.received += 1
            if rng.random() < self.loss:
                c.dropped += 1
                if self.trace is not None:
                    self.trace.append((time.monotonic(), direction, 0, data))
                return
            copies = 1
            if rng.random() < self.duplicate:
                c.duplicated += 1
                copies = 2
            now = time.monotonic()
            if self.trace is not None:
                self.trace.append((now, direction, copies, data))
            for _ in range(copies):
                due = now + rng.uniform(0.0, self.jitter_ms) / 1000.0
                heapq.heappush(self._queue, (due, next(self._n), sock, dest, data, direction))

    def _send_due(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, sock, dest, data, direction = heapq.heappop(self._queue)
            try:
                sock.sendto(data, dest)
            except OSError:
                continue
            with self._lock:
                self.counters[direction].forwarded += 1
