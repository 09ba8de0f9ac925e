"""Transports for MAVLink: UDP on a socket (PX4-style partner adoption), a serial port (pymavlink's
serial support, the byte stream cut into whole frames) and an in-memory pair for tests. A transport
moves datagrams (a serial link: whole frames); it does not decode them."""

from __future__ import annotations

import collections
import errno
import logging
import os
import select
import socket
import time
from collections.abc import Sequence

from pymavlink import mavutil

from fxt_offboard.base.clock import Clock, WallClock
from fxt_offboard.mavlink.codec import FrameStream

__all__ = ["UdpEndpoint", "SerialEndpoint", "MemoryPipe", "wait_readable", "spin_readable", "endpoint_from_url",
           "RCVBUF_BYTES", "free_udp_ports", "DEFAULT_BAUD"]

log = logging.getLogger(__name__)

RCVBUF_BYTES = 4 * 1024 * 1024  # a stalled reader overflows the default buffer in ~1 s at PX4 rates
_MAX_DATAGRAM = 65535
# receive budget of one recv_all call: what is left waits in the kernel's buffer (which drops the
# excess under a flood, as a radio would) instead of in front of the control loop
MAX_DATAGRAMS_PER_CALL = 256  # the partner's datagrams handed on
MAX_BYTES_PER_CALL = 256 * 1024  # the partner's bytes handed on
MAX_DRAINED_PER_CALL = 2048  # datagrams read at all, strangers' included (each costs a system call)
DEFAULT_BAUD = 921600  # PX4's TELEM2 for a companion computer (MAV_1_CONFIG, SER_TEL2_BAUD)


class UdpEndpoint:
    """A bound UDP socket that talks to one partner.

    Like PX4's MAVLink UDP link, it sends to ``remote`` until the first datagram arrives and then
    adopts the sender's address as its partner (``adopt=True``). Unlike a naive "answer the last
    sender", another address is adopted only after the partner has been silent for ``readopt_s``
    (of ``clock``, wall time by default): a stranger spraying datagrams at the port cannot steal
    the link from a live peer, while a restarted peer on a new port takes over. Loopback by default.

    Once a partner is adopted, datagrams from any other address are dropped here and counted
    (``strangers``): they never reach the parser, so a second process on the host cannot inject
    state or commands into a live link, nor spend the application's time. Each :meth:`recv_all`
    call is bounded (``max_datagrams``, ``max_bytes`` of the partner's, ``max_drained`` read in
    all); ``budget_stops`` counts the calls that stopped at a bound with data still waiting.
    """

    def __init__(self, bind: tuple[str, int] = ("127.0.0.1", 14580), remote: tuple[str, int] | None = None,
                 adopt: bool = True, readopt_s: float = 2.0, clock: Clock | None = None,
                 max_datagrams: int = MAX_DATAGRAMS_PER_CALL, max_bytes: int = MAX_BYTES_PER_CALL,
                 max_drained: int = MAX_DRAINED_PER_CALL):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.remote = remote
        self._remote_addr = _resolved(remote)
        self.peer: tuple[str, int] | None = None
        self.adopt = adopt
        self.readopt_s = readopt_s
        self.clock = clock if clock is not None else WallClock()
        self._peer_seen = 0.0
        self.strangers = 0  # datagrams from addresses other than the partner (dropped)
        self.max_datagrams = int(max_datagrams)
        self.max_bytes = int(max_bytes)
        self.max_drained = int(max_drained)
        self.budget_stops = 0  # recv_all calls that stopped at a budget bound
        self.sent = 0
        self.send_errors = 0

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, data: bytes) -> None:
        dest = self.peer or self.remote
        if dest is None:
            return
        try:
            self.sock.sendto(data, dest)
            self.sent += 1
        except OSError as exc:
            # nobody listening (ECONNREFUSED on loopback) or a full buffer: a datagram is lost, as on a radio
            self.send_errors += 1
            if exc.errno not in (errno.ECONNREFUSED, errno.ENOBUFS, errno.EAGAIN, errno.EHOSTUNREACH):
                log.debug("send to %s failed: %s", dest, exc)

    def recv_all(self, limit: int = 10000) -> list[bytes]:
        """The partner's waiting datagrams, without blocking, within this call's budget (the rest
        stays queued for the next call); strangers' datagrams are read, counted and dropped."""
        out: list[bytes] = []
        limit = min(limit, self.max_datagrams)
        nbytes = 0
        for _ in range(self.max_drained):
            if len(out) >= limit or nbytes >= self.max_bytes:
                self.budget_stops += 1
                break
            try:
                data, addr = self.sock.recvfrom(_MAX_DATAGRAM)
            except BlockingIOError:
                break
            except OSError as exc:  # ICMP errors surface here on some kernels
                if exc.errno == errno.ECONNREFUSED:
                    continue
                raise
            if not self._from_partner(addr):
                continue
            out.append(data)
            nbytes += len(data)
        else:
            self.budget_stops += 1
        return out

    def _from_partner(self, addr) -> bool:
        """Whether a datagram from ``addr`` is the partner's (adopting it when the link is free).

        An endpoint that does not adopt (``udpout``) has its ``remote`` for partner."""
        if not self.adopt:
            if addr == self._remote_addr:
                return True
            self.strangers += 1
            return False
        now = self.clock.now()
        if addr == self.peer:
            self._peer_seen = now
            return True
        if self.peer is None or now - self._peer_seen > self.readopt_s:
            if self.peer is not None:
                log.info("UDP partner %s silent for %.1f s: adopting %s", self.peer, now - self._peer_seen, addr)
            self.peer = addr
            self._peer_seen = now
            return True
        self.strangers += 1
        return False

    def close(self) -> None:
        self.sock.close()


def _resolved(addr: tuple[str, int] | None) -> tuple[str, int] | None:
    """``addr`` as recvfrom reports a sender (a dotted IPv4 address), to compare with it."""
    if addr is None:
        return None
    try:
        return (socket.gethostbyname(addr[0]), int(addr[1]))
    except OSError:
        return (addr[0], int(addr[1]))


class SerialEndpoint:
    """A serial port carrying MAVLink (a flight controller's USB or TELEM port), opened through
    pymavlink's ``mavserial`` (pyserial underneath, non-blocking). What arrives is cut into whole
    frames (:class:`~fxt_offboard.mavlink.codec.FrameStream`), each handed on as one datagram.

    Raises OSError (pyserial's SerialException is one) when the device cannot be opened.
    """

    def __init__(self, device: str, baud: int = DEFAULT_BAUD):
        self.device = device
        self.baud = int(baud)
        self.port = mavutil.mavserial(device, baud=self.baud, autoreconnect=False)
        self.frames = FrameStream()
        self.peer = (device, self.baud)
        self.sent = 0
        self.send_errors = 0

    @property
    def address(self) -> tuple[str, int]:
        return (self.device, self.baud)

    def fileno(self) -> int:
        return self.port.port.fileno()

    def send(self, data: bytes) -> None:
        try:
            self.port.port.write(bytes(data))
            self.sent += 1
        except OSError as exc:  # unplugged, or the output buffer is full: the frame is lost, as on a radio
            self.send_errors += 1
            log.debug("serial write to %s failed: %s", self.device, exc)

    def recv_all(self, limit: int = 10000) -> list[bytes]:
        """Every whole frame that has arrived, without blocking."""
        out: list[bytes] = []
        for _ in range(limit):
            data = self.port.recv(4096)
            if not data:
                break
            out += self.frames.feed(data)
        return out

    def close(self) -> None:
        self.port.close()


class MemoryPipe:
    """In-memory datagram endpoint; ``a, b = MemoryPipe.pair()`` delivers a.send() to b.recv_all()."""

    def __init__(self) -> None:
        self.inbox: collections.deque[bytes] = collections.deque()
        self.other: MemoryPipe | None = None
        self.sent = 0

    @classmethod
    def pair(cls) -> tuple[MemoryPipe, MemoryPipe]:
        a, b = cls(), cls()
        a.other, b.other = b, a
        return a, b

    def send(self, data: bytes) -> None:
        if self.other is not None:
            self.other.inbox.append(bytes(data))
            self.sent += 1

    def recv_all(self, limit: int = 10000) -> list[bytes]:
        out: list[bytes] = []
        while self.inbox and len(out) < limit:
            out.append(self.inbox.popleft())
        return out

    def fileno(self) -> int:
        raise OSError("MemoryPipe has no file descriptor")

    def close(self) -> None:
        self.other = None


_yield = getattr(os, "sched_yield", lambda: None)  # (not on every platform)


def spin_readable(endpoints: Sequence, spin_s: float) -> bool:
    """Poll (without sleeping) up to ``spin_s`` seconds for data on socket endpoints.

    Lockstep ping-pong between two processes is dominated by the wake-up latency of a blocking
    wait (a few hundred microseconds on a virtual machine); spinning for about one tick's compute
    time first keeps the peer's answer on a hot core. Each empty poll yields the core
    (``sched_yield``): on a machine busy with other work, a spinning process that keeps its core
    takes it from the very peer it waits for. Measured on the lockstep ``fxt run paper_steps`` (2
    cores, farm-bench medians): beside one CPU hog 57 s without yielding, 17 s yielding at every
    poll, 28 s yielding only after 150 us; quiet, yielding costs 4-11 %.
    """
    fds = [e for e in endpoints if not isinstance(e, MemoryPipe)]
    if not fds:
        return False
    end = time.perf_counter() + spin_s
    while True:
        r, _, _ = select.select(fds, [], [], 0)
        if r:
            return True
        if time.perf_counter() >= end:
            return False
        _yield()


def wait_readable(endpoints: Sequence, timeout: float) -> bool:
    """Block up to ``timeout`` seconds until a socket endpoint has data (memory pipes: no wait)."""
    fds = []
    for e in endpoints:
        if isinstance(e, MemoryPipe):
            if e.inbox:
                return True
            continue
        fds.append(e)
    if not fds:
        return False
    r, _, _ = select.select(fds, [], [], max(0.0, timeout))
    return bool(r)


def endpoint_from_url(url: str) -> UdpEndpoint | SerialEndpoint:
    """An endpoint from a connection URL.

    ``udpin:HOST:PORT`` (or MAVSDK's ``udp://HOST:PORT``): listen on HOST:PORT and answer whoever
    talks first (how an offboard computer listens for PX4); ``udpout:HOST:PORT``: send to HOST:PORT
    from an ephemeral loopback port; ``serial:DEVICE[:BAUD]`` (``serial:/dev/ttyACM0:921600``): a
    serial port, BAUD default :data:`DEFAULT_BAUD`. ValueError for a malformed URL, OSError when the
    port cannot be bound or the device opened.
    """
    u = url.strip()
    if u.startswith("serial:"):
        rest = u[len("serial:"):]
        if rest.startswith("//"):
            rest = rest[2:]
        device, sep, baud_s = rest.rpartition(":")
        if not sep or not baud_s.isdigit():
            device, baud_s = rest, str(DEFAULT_BAUD)
        if not device:
            raise ValueError(f"connection URL {url!r}: expected serial:DEVICE[:BAUD], e.g. serial:/dev/ttyACM0:921600")
        baud = int(baud_s)
        if not 50 <= baud <= 20_000_000:
            raise ValueError(f"connection URL {url!r}: baud rate {baud} out of range")
        return SerialEndpoint(device, baud)
    if u.startswith("udp://"):
        kind, rest = "udpin", u[len("udp://"):]
    elif ":" in u:
        kind, rest = u.split(":", 1)
    else:
        raise ValueError(f"connection URL {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT or serial:DEVICE[:BAUD]")
    host, _, port_s = rest.rpartition(":")
    host = host or "127.0.0.1"
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"connection URL {url!r}: port {port_s!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"connection URL {url!r}: port out of range")
    if kind == "udpin":
        return UdpEndpoint((host, port), None, adopt=True)
    if kind == "udpout":
        return UdpEndpoint(("127.0.0.1", 0), (host, port), adopt=False)
    raise ValueError(f"connection URL {url!r}: scheme {kind!r} (use udpin, udpout or serial)")


def free_udp_ports(n: int) -> list[int]:
    """``n`` distinct loopback UDP ports that were free a moment ago."""
    socks, ports = [], []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
            ports.append(s.getsockname()[1])
    finally:
        for s in socks:
            s.close()
    return ports
