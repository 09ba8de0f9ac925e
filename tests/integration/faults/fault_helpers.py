"""Shared helpers of the fault-injection tests (tests/faults/): hostile MAVLink datagrams, a
flooding thread, lockstep flights with the SITL in a daemon thread, and subprocess wrappers.

Everything stays on 127.0.0.1; every wait is a deadline loop."""

from __future__ import annotations

import ctypes
import math
import random
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.codec import crc16

REPO = Path(__file__).resolve().parents[3]
MISSIONS = REPO / "missions"
FXT = [sys.executable, "-m", "fxt_offboard.cli"]
STRANGER_SYSID = 77

_HDR = struct.Struct("<BBBBBBBHB")


def fxt(*args: str, timeout: float = 120.0, cwd: Path = REPO) -> subprocess.CompletedProcess:
    """``fxt ARGS`` as a subprocess (text output captured, no stdin)."""
    return subprocess.run([*FXT, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def stderr_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


# ------------------------------------------------------------------------------ hostile frames
def raw_frame_v2(msgid: int, crc_extra: int, payload: bytes, sysid: int = 1, compid: int = 1, seq: int = 0,
                 incompat: int = 0) -> bytes:
    """A MAVLink 2 frame for any message id and CRC_EXTRA (fastlink.frame_v2's packing, by hand)."""
    hdr = _HDR.pack(0xFD, len(payload), incompat, 0, seq & 0xFF, sysid, compid, msgid & 0xFFFF, msgid >> 16)
    body = hdr + payload
    return body + struct.pack("<H", crc16(bytes((crc_extra,)), crc16(body[1:])))


def _packer(sysid: int, compid: int) -> M.MAVLink:
    return M.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def _pack(enc: M.MAVLink, msg, mavlink1: bool = False) -> bytes:
    b = bytes(msg.pack(enc, force_mavlink1=mavlink1))
    enc.seq = (enc.seq + 1) & 0xFF
    return b


@dataclass
class HostileMix:
    """Pre-built hostile datagrams (building them in the flood loop would slow it down).

    Kinds: random bytes (1..300), truncated valid frames, valid frames with a corrupted CRC, unknown
    message ids with a valid CRC, MAVLink 1 frames, valid commands/setpoints/parameter writes from a
    stranger system (77), and valid frames from system 1 with absurd or non-finite fields.
    """

    seed: int = 1
    pool_per_kind: int = 200
    kinds: dict[str, list[bytes]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        rng = random.Random(self.seed)
        stranger = _packer(STRANGER_SYSID, 1)
        own = _packer(1, 191)
        v1 = _packer(255, 190)
        nan = math.nan

        def valid_frames() -> list[bytes]:
            t = rng.randrange(1 << 40)
            return [
                _pack(own, M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID,
                                                       0, 0, 0, 3)),
                _pack(own, M.MAVLink_set_actuator_control_target_message(t, 0, 1, 1, [0.62] * 4 + [0.0] * 4)),
                _pack(own, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196,
                                                          0, 0, 0, 0, 0)),
                _pack(own, M.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 0.1, M.MAV_PARAM_TYPE_REAL32)),
            ]

        def stranger_frames() -> list[bytes]:
            t = rng.randrange(1 << 40)
            return [
                _pack(stranger, M.MAVLink_set_actuator_control_target_message(t, 0, 1, 1,
                                                                              [rng.random()] * 4 + [0.0] * 4)),
                _pack(stranger, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, 21196.0,
                                                               0, 0, 0, 0, 0)),
                _pack(stranger, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1.0, 4.0, 6.0,
                                                               0, 0, 0, 0)),
                _pack(stranger, M.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 0.05, M.MAV_PARAM_TYPE_REAL32)),
                _pack(stranger, M.MAVLink_set_attitude_target_message(t // 1000 & 0xFFFFFFFF, 1, 1,
                                                                      M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
                                                                      [1, 0, 0, 0], 3.0, 0.0, 0.0, 0.9)),
            ]

        def absurd_frames() -> list[bytes]:
            t = rng.randrange(1 << 40)
            ctl = rng.choice([[nan] * 4, [5.0] * 4, [0.6, 0.6, -0.5, 0.6], [0.6, math.inf, 0.6, 0.6]])
            return [
                _pack(own, M.MAVLink_set_actuator_control_target_message(t, 0, 1, 1, ctl + [0.0] * 4)),
                _pack(own, M.MAVLink_set_attitude_target_message(t // 1000 & 0xFFFFFFFF, 1, 1,
                                                                 M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
                                                                 [1, 0, 0, 0], 0.0, 0.0, 0.0,
                                                                 rng.choice([2.0, nan, -1.0]))),
                _pack(own, M.MAVLink_set_attitude_target_message(t // 1000 & 0xFFFFFFFF, 1, 1,
                                                                 M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
                                                                 [1, 0, 0, 0], nan, 1e6, 0.0, 0.5)),
            ]

        k: dict[str, list[bytes]] = {n: [] for n in ("random", "truncated", "bad_crc", "unknown_id", "mavlink1",
                                                    "stranger", "absurd")}
        known = set(M.mavlink_map)
        for _ in range(self.pool_per_kind):
            k["random"].append(rng.randbytes(rng.randint(1, 300)))
            # (cut from frames that could do no harm if a parser ever glued one back together:
            # a stranger's, or a heartbeat)
            f = rng.choice(valid_frames()[:1] + stranger_frames())
            k["truncated"].append(f[:rng.randint(1, len(f) - 1)])
            f = bytearray(rng.choice(valid_frames() + stranger_frames() + absurd_frames()))
            f[-1 - rng.randrange(2)] ^= 1 + rng.randrange(255)  # one CRC byte wrong
            k["bad_crc"].append(bytes(f))
            mid = rng.randrange(1 << 24)
            while mid in known:
                mid = rng.randrange(1 << 24)
            k["unknown_id"].append(raw_frame_v2(mid, rng.randrange(256), rng.randbytes(rng.randint(1, 255)),
                                                sysid=rng.choice([1, STRANGER_SYSID]), compid=1))
            k["mavlink1"].append(rng.choice([
                _pack(v1, M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), mavlink1=True),
                _pack(stranger, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, 21196.0,
                                                               0, 0, 0, 0, 0), mavlink1=True),
                _pack(stranger, M.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", 0.0, M.MAV_PARAM_TYPE_INT32),
                      mavlink1=True),
            ]))
            k["stranger"].append(rng.choice(stranger_frames()))
            k["absurd"].append(rng.choice(absurd_frames()))
        self.kinds = k

    def datagrams(self, n: int, seed: int | None = None) -> list[bytes]:
        """``n`` datagrams drawn round-robin over the kinds (random members)."""
        rng = random.Random(self.seed if seed is None else seed)
        names = list(self.kinds)
        return [rng.choice(self.kinds[names[i % len(names)]]) for i in range(n)]


class _IoVec(ctypes.Structure):
    _fields_ = [("iov_base", ctypes.c_void_p), ("iov_len", ctypes.c_size_t)]


class _MsgHdr(ctypes.Structure):
    _fields_ = [("msg_name", ctypes.c_void_p), ("msg_namelen", ctypes.c_uint32),
                ("msg_iov", ctypes.POINTER(_IoVec)), ("msg_iovlen", ctypes.c_size_t),
                ("msg_control", ctypes.c_void_p), ("msg_controllen", ctypes.c_size_t),
                ("msg_flags", ctypes.c_int)]


class _MMsgHdr(ctypes.Structure):
    _fields_ = [("msg_hdr", _MsgHdr), ("msg_len", ctypes.c_uint)]


_LIBC = ctypes.CDLL(None, use_errno=True)
_SENDMMSG = getattr(_LIBC, "sendmmsg", None)


class Flood:
    """A daemon thread sending ``datagrams`` from its own loopback socket to ``port``.

    It goes as fast as the receiver's loop takes them: at most ``backlog`` datagrams are in flight
    beyond what ``consumed()`` (the receiver's count of datagrams read from strangers) reports, so
    the kernel never drops one and every datagram sent is one the receiver had to look at. Batches
    go out with one ``sendmmsg`` call (ctypes, without the interpreter lock), so the flood is not
    throttled by the flight's threads competing for that lock.
    """

    BATCH = 128

    def __init__(self, datagrams: list[bytes], port: int, consumed: Callable[[], int],
                 start_when: Callable[[], bool] = lambda: True, backlog: int = 1000, give_up_s: float = 60.0):
        self.datagrams = datagrams
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.connect(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.consumed = consumed
        self.start_when = start_when
        self.backlog = backlog
        self.give_up_s = give_up_s
        self.sent = 0
        self.send_errors = 0
        self.t_start: float | None = None
        self.t_end: float | None = None
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True, name="flood")

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    @property
    def done(self) -> bool:
        return self.t_end is not None

    def start(self) -> Flood:
        self.thread.start()
        return self

    def _send_batch(self, batch: list[bytes]) -> int:
        if _SENDMMSG is None:  # pragma: no cover (not Linux)
            n = 0
            for d in batch:
                try:
                    self.sock.send(d)
                    n += 1
                except OSError:
                    break
            return n
        k = len(batch)
        bufs = [ctypes.create_string_buffer(d, len(d)) for d in batch]
        iov = (_IoVec * k)(*[_IoVec(ctypes.cast(b, ctypes.c_void_p), len(d)) for b, d in zip(bufs, batch)])
        msgs = (_MMsgHdr * k)()
        for i in range(k):
            msgs[i].msg_hdr.msg_iov = ctypes.pointer(iov[i])
            msgs[i].msg_hdr.msg_iovlen = 1
        n = _SENDMMSG(self.sock.fileno(), msgs, k, 0)
        if n < 0:
            self.send_errors += 1
            return 0
        return n

    def _run(self) -> None:
        end = time.monotonic() + self.give_up_s
        while not self.start_when():
            if self._stop.is_set() or time.monotonic() > end:
                return
            time.sleep(0.0005)
        self.t_start = time.monotonic()
        base = self.consumed()
        data, n = self.datagrams, len(self.datagrams)
        while self.sent < n and not self._stop.is_set():
            room = self.backlog - (self.sent - (self.consumed() - base))
            if room < self.BATCH // 2:
                if time.monotonic() > end:
                    break
                time.sleep(0.0002)  # the receiver is behind: let it read
                continue
            k = min(room, self.BATCH, n - self.sent)
            self.sent += self._send_batch(data[self.sent:self.sent + k])
        self.t_end = time.monotonic()

    def wait(self, timeout: float) -> bool:
        self.thread.join(timeout)
        return self.done

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=10)
        self.sock.close()


# ------------------------------------------------------------------------------ processes
class GcsMonitor:
    """A ground-station-like pymavlink client (sysid 255) on the SITL's GCS link, read by a daemon
    thread that keeps every HEARTBEAT, LOCAL_POSITION_NED, ODOMETRY, PARAM_VALUE, STATUSTEXT and
    COMMAND_ACK with its arrival time (time.monotonic())."""

    TYPES = ("HEARTBEAT", "LOCAL_POSITION_NED", "ODOMETRY", "PARAM_VALUE", "STATUSTEXT", "COMMAND_ACK")

    def __init__(self, port: int):
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        # a big receive buffer: on a loaded machine this thread may fall behind a lockstep SITL that
        # runs several times faster than real time, and a dropped datagram would be a gap in the record
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.lock = threading.Lock()
        self.msgs: list[tuple[float, object]] = []
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True, name="gcs")
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(type=list(self.TYPES), blocking=True, timeout=0.05)
            if m is None or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
                continue
            with self.lock:
                self.msgs.append((time.monotonic(), m))

    def of(self, type_: str, since: float = -math.inf) -> list[tuple[float, object]]:
        with self.lock:
            return [(t, m) for t, m in self.msgs if t >= since and m.get_type() == type_]

    def wait_for(self, type_: str, pred: Callable[[object], bool], timeout: float,
                 since: float = -math.inf) -> tuple[float, object] | None:
        """The first ``type_`` message since ``since`` for which ``pred`` holds, waiting up to ``timeout``.
        (Each message is looked at once: the record grows by thousands a second from a lockstep SITL,
        and rescanning it all on every poll makes a loaded machine slower still.)"""
        end = time.monotonic() + timeout
        seen = 0
        while True:
            with self.lock:
                new = self.msgs[seen:]
            seen += len(new)
            for t, m in new:
                if t >= since and m.get_type() == type_ and pred(m):
                    return t, m
            if time.monotonic() > end:
                return None
            time.sleep(0.02)

    def set_param_int(self, name: str, value: int, timeout: float = 20.0):  # (a hang guard)
        """PARAM_SET of an INT32 parameter (PX4's byte-wise encoding); returns the echoed PARAM_VALUE."""
        from fxt_offboard.mavlink.px4 import encode_param_value

        since = time.monotonic()
        end = since + timeout
        while time.monotonic() < end:
            self.conn.mav.param_set_send(1, 1, name.encode(), encode_param_value(value, M.MAV_PARAM_TYPE_INT32),
                                         M.MAV_PARAM_TYPE_INT32)
            got = self.wait_for("PARAM_VALUE", lambda m: m.param_id == name, 0.5, since)
            if got is not None:
                return got[1]
        return None

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5)
        self.conn.close()


def popen_fxt(*args: str, log_path: Path | None = None) -> subprocess.Popen:
    """``fxt ARGS`` as a background process (stdout/stderr to ``log_path``'s .out/.err, or pipes)."""
    if log_path is not None:
        # the child's output files for its whole life (the parent's copies go with the Popen object)
        out = open(log_path.with_suffix(".out"), "w")  # noqa: SIM115 -- outlives this function, see above
        err = open(log_path.with_suffix(".err"), "w")  # noqa: SIM115 -- outlives this function, see above
    else:
        out = err = subprocess.PIPE
    return subprocess.Popen([*FXT, *args], cwd=REPO, stdout=out, stderr=err, stdin=subprocess.DEVNULL, text=True)


def stop_process(p: subprocess.Popen, timeout: float = 5.0) -> None:
    """End a process this test started (SIGINT, then SIGKILL), by its own handle."""
    if p.poll() is None:
        p.send_signal(2)
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=timeout)


def fxt_times_s(tlog: Path) -> tuple[float, float]:
    """First and latest tick [s, simulated] of the offboard's FXT arrays already on disk in a tlog
    ((0, 0) if none yet)."""
    from fxt_offboard.mavlink.tlog import read_tlog

    if not tlog.exists() or tlog.stat().st_size == 0:
        return 0.0, 0.0
    a = read_tlog(tlog).arrays("DEBUG_FLOAT_ARRAY", sysid=1, compid=191)
    t = a["time_usec"][a["name"] == b"FXT"]
    return (float(t.min()) * 1e-6, float(t.max()) * 1e-6) if len(t) else (0.0, 0.0)


def fxt_time_s(tlog: Path) -> float:
    """The latest tick [s, simulated] of the offboard's FXT arrays already on disk in a tlog (0 if none)."""
    return fxt_times_s(tlog)[1]
