"""A UDP fault injector between the offboard and the autopilot: loss, delay, jitter, duplication.

It is a relay on loopback::

    autopilot  <->  [side_a]  relay  [side_b]  <->  offboard

The autopilot is told to send to ``side_a``'s port; the relay forwards what it gets there to the
offboard from ``side_b`` (so the offboard adopts ``side_b`` as its partner) and forwards the
offboard's answers back to the autopilot from ``side_a``. Each direction drops a datagram with
probability ``loss``, delays it by ``delay_ms`` plus a uniform jitter in ``[-jitter_ms, jitter_ms]``
(never negative), and sends a second copy with probability ``duplicate``. A seeded RNG makes a run
repeatable. Datagrams keep their order only as far as their delays do, as on a real radio link.
"""

from __future__ import annotations

import contextlib
import heapq
import logging
import random
import select
import socket
import threading
from dataclasses import dataclass, field

from fxt_offboard.base.clock import Clock, WallClock
from fxt_offboard.mavlink.transport import RCVBUF_BYTES

__all__ = ["LinkFaults", "FaultRelay", "RelayStats"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LinkFaults:
    loss: float = 0.0  # probability a datagram is dropped
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    duplicate: float = 0.0  # probability a datagram is sent twice
    seed: int = 1

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be within [0, 1], got {v!r}")
        for name in ("delay_ms", "jitter_ms"):
            v = getattr(self, name)
            if not 0.0 <= v <= 10_000.0:
                raise ValueError(f"{name} must be within [0, 10000] ms, got {v!r}")

    @property
    def active(self) -> bool:
        return bool(self.loss or self.delay_ms or self.jitter_ms or self.duplicate)


@dataclass
class RelayStats:
    forwarded: dict = field(default_factory=lambda: {"up": 0, "down": 0})  # up: offboard -> autopilot
    dropped: dict = field(default_factory=lambda: {"up": 0, "down": 0})
    duplicated: dict = field(default_factory=lambda: {"up": 0, "down": 0})


class FaultRelay:
    """Relay with faults; ``start()`` runs it in a daemon thread, ``stop()`` ends it."""

    def __init__(self, faults: LinkFaults, autopilot_addr: tuple[str, int], offboard_addr: tuple[str, int],
                 host: str = "127.0.0.1", clock: Clock | None = None):
        self.faults = faults
        self.clock = clock if clock is not None else WallClock()
        self.rng = random.Random(faults.seed)
        self.autopilot_addr = autopilot_addr
        self.offboard_addr = offboard_addr
        self.side_a = self._socket(host)  # faces the autopilot
        self.side_b = self._socket(host)  # faces the offboard
        self.stats = RelayStats()
        self._queue: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._n = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @staticmethod
    def _socket(host: str) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        s.bind((host, 0))
        s.setblocking(False)
        return s

    @property
    def autopilot_facing_port(self) -> int:
        """Where the autopilot must send (its ``--remote-port``)."""
        return self.side_a.getsockname()[1]

    def _schedule(self, now: float, out: socket.socket, data: bytes, dest: tuple[str, int], direction: str) -> None:
        f = self.faults
        if f.loss and self.rng.random() < f.loss:
            self.stats.dropped[direction] += 1
            return
        copies = 2 if (f.duplicate and self.rng.random() < f.duplicate) else 1
        if copies == 2:
            self.stats.duplicated[direction] += 1
        for _ in range(copies):
            d = f.delay_ms + (self.rng.uniform(-f.jitter_ms, f.jitter_ms) if f.jitter_ms else 0.0)
            self._n += 1
            heapq.heappush(self._queue, (now + max(d, 0.0) * 1e-3, self._n, out, data, dest))

    def _pump(self) -> None:
        socks = [self.side_a, self.side_b]
        while not self._stop.is_set():
            now = self.clock.now()
            while self._queue and self._queue[0][0] <= now:
                _, _, out, data, dest = heapq.heappop(self._queue)
                with contextlib.suppress(OSError):  # nobody listening yet: lost, like any datagram
                    out.sendto(data, dest)
            timeout = 0.05 if not self._queue else max(0.0, self._queue[0][0] - now)
            r, _, _ = select.select(socks, [], [], min(timeout, 0.05))
            now = self.clock.now()
            for s in r:
                while True:
                    try:
                        data, _addr = s.recvfrom(65535)
                    except BlockingIOError:
                        break
                    except OSError:
                        break
                    if s is self.side_a:  # from the autopilot: down to the offboard
                        self.stats.forwarded["down"] += 1
                        self._schedule(now, self.side_b, data, self.offboard_addr, "down")
                    else:  # from the offboard: up to the autopilot
                        self.stats.forwarded["up"] += 1
                        self._schedule(now, self.side_a, data, self.autopilot_addr, "up")

    def start(self) -> FaultRelay:
        self._thread = threading.Thread(target=self._pump, name="fault-relay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.side_a.close()
        self.side_b.close()
