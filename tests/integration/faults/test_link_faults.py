"""The UDP fault relay (fxt_offboard/mavlink/linkfault.py: FaultRelay, LinkFaults) between two loopback
sockets standing for the autopilot and the offboard, and ``fxt run --realtime`` flying through it.

    autopilot socket -> relay side_a ... relay side_b -> offboard socket   ("down")
    offboard socket  -> relay side_b ... relay side_a -> autopilot socket  ("up")

Datagrams carry their index, so every test knows exactly which ones arrived, how often and when.
"""

from __future__ import annotations

import json
import math
import select
import socket
import struct
import time
from collections import Counter
from collections.abc import Iterator

import pytest

from fxt_offboard.mavlink.linkfault import FaultRelay, LinkFaults

from fault_helpers import fxt, stderr_lines

_IDX = struct.Struct("<I")


class Ends:
    """An 'autopilot' and an 'offboard' loopback socket with a relay between them."""

    def __init__(self, faults: LinkFaults):
        self.ap = self._sock()
        self.off = self._sock()
        self.relay = FaultRelay(faults, self.ap.getsockname(), self.off.getsockname()).start()

    @staticmethod
    def _sock() -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        return s

    @property
    def side_a(self) -> tuple[str, int]:
        return ("127.0.0.1", self.relay.autopilot_facing_port)

    @property
    def side_b(self) -> tuple[str, int]:
        return self.relay.side_b.getsockname()

    def send_down(self, i: int, pad: int = 40) -> None:
        self.ap.sendto(_IDX.pack(i) + bytes(pad), self.side_a)

    def send_up(self, i: int, pad: int = 40) -> None:
        self.off.sendto(_IDX.pack(i) + bytes(pad), self.side_b)

    @staticmethod
    def drain(sock: socket.socket, until, timeout: float = 30.0) -> list[tuple[int, float]]:  # (hang guard)
        """(index, arrival time) of every datagram on ``sock`` until ``until(received)`` holds."""
        out: list[tuple[int, float]] = []
        end = time.monotonic() + timeout
        while not until(out):
            rem = end - time.monotonic()
            if rem <= 0:
                break
            r, _, _ = select.select([sock], [], [], min(rem, 0.05))
            while r:
                try:
                    data = sock.recv(65535)
                except BlockingIOError:
                    break
                out.append((_IDX.unpack_from(data)[0], time.monotonic()))
        return out

    def close(self) -> None:
        self.relay.stop()
        self.ap.close()
        self.off.close()


@pytest.fixture
def ends() -> Iterator:
    made: list[Ends] = []

    def make(**kw) -> Ends:
        e = Ends(LinkFaults(**kw))
        made.append(e)
        return e

    yield make
    for e in made:
        e.close()


def _through(ends_factory, n: int, direction: str = "down", **kw) -> tuple[list[int], Ends]:
    """Send ``n`` datagrams one way through a fresh relay; the indices that arrived (in arrival order)."""
    e = ends_factory(**kw)
    send, sock = (e.send_down, e.off) if direction == "down" else (e.send_up, e.ap)
    for i in range(n):
        send(i)
    st = e.relay.stats

    def done(got) -> bool:
        fwd, dropped, dup = st.forwarded[direction], st.dropped[direction], st.duplicated[direction]
        return fwd == n and len(got) == n - dropped + dup

    got = e.drain(sock, done)
    assert done(got), (st, len(got))
    return [i for i, _ in got], e


# ------------------------------------------------------------------------------------- loss
def test_loss_drops_about_the_given_fraction_reproducibly_per_seed(ends):
    # Given relays with 10 % loss and the same seed, and one with another seed
    n = 2000
    # When 2000 datagrams go down through each
    a, ea = _through(ends, n, loss=0.1, seed=7)
    b, eb = _through(ends, n, loss=0.1, seed=7)
    c, _ = _through(ends, n, loss=0.1, seed=8)
    # Then about 10 % are dropped (binomial: 200 +- 4.5 sigma), each arrives at most once, in order
    lost = n - len(a)
    print(f"\nloss 0.1 seed 7: {lost}/{n} dropped; seed 8: {n - len(c)}")
    assert 140 <= lost <= 260
    assert ea.relay.stats.dropped["down"] == lost and ea.relay.stats.forwarded["down"] == n
    assert a == sorted(set(a))
    # and the same seed drops exactly the same datagrams, another seed others
    assert a == b and eb.relay.stats.dropped == ea.relay.stats.dropped
    assert a != c


def test_loss_applies_to_both_directions(ends):
    # Given a relay with 30 % loss
    # When 500 datagrams go up (offboard -> autopilot)
    up, e = _through(ends, 500, direction="up", loss=0.3, seed=3)
    # Then about 30 % of them are dropped too, and nothing went down
    assert 100 <= 500 - len(up) <= 200
    assert e.relay.stats.forwarded["down"] == 0


def test_no_faults_forwards_everything_in_order(ends):
    # Given a relay without faults
    # When 1000 datagrams go each way
    down, e = _through(ends, 1000)
    # Then all arrive, once, in order
    assert down == list(range(1000))
    assert e.relay.stats.dropped == {"up": 0, "down": 0}


# ------------------------------------------------------------------------------ duplication
def test_duplication_sends_some_datagrams_twice(ends):
    # Given a relay that duplicates 30 % of datagrams
    n = 500
    # When 500 go down
    got, e = _through(ends, n, duplicate=0.3, seed=5)
    # Then every datagram arrives once or twice, the twice ones are the relay's count (~30 %)
    counts = Counter(got)
    assert set(counts) == set(range(n))
    assert set(counts.values()) <= {1, 2}
    twice = sum(1 for v in counts.values() if v == 2)
    assert twice == e.relay.stats.duplicated["down"]
    assert 100 <= twice <= 200


# ------------------------------------------------------------------------------------ delay
def _scheduled_delays(faults: LinkFaults, n: int) -> list[float]:
    """The delay [s] the relay gives each of ``n`` datagrams going down, read from its schedule (the
    heap of (due time, ...) it sends from), with no clock involved: every datagram is scheduled at
    the same ``now``."""
    r = FaultRelay(faults, ("127.0.0.1", 9), ("127.0.0.1", 9))  # (not started: nothing is sent)
    try:
        now = 1000.0
        for i in range(n):
            r._schedule(now, r.side_b, _IDX.pack(i), ("127.0.0.1", 9), "down")
        return [due - now for due, *_ in sorted(r._queue, key=lambda q: q[1])]  # in scheduling order
    finally:
        r.stop()


def _latencies(e: Ends, n: int) -> list[float]:
    """One datagram at a time (the next once the last arrived): one-way latency through the relay [s]."""
    out = []
    for i in range(n):
        t0 = time.monotonic()
        e.send_down(i)
        got = e.drain(e.off, lambda g: len(g) >= 1)
        assert [j for j, _ in got] == [i]
        out.append(got[0][1] - t0)
    return out


def test_fixed_delay_is_scheduled_exactly():
    # Given a relay with a 30 ms one-way delay
    # When 15 datagrams are scheduled
    d = _scheduled_delays(LinkFaults(delay_ms=30.0), 15)
    # Then each is due exactly 30 ms after it arrived
    assert d == pytest.approx([0.030] * 15, abs=1e-9)


def test_jitter_spreads_the_scheduled_delay_within_its_bounds_reproducibly():
    # Given relays with 20 ms +- 10 ms and the same seed, and one with another seed
    f = LinkFaults(delay_ms=20.0, jitter_ms=10.0, seed=4)
    # When 25 datagrams are scheduled by each
    a, b = _scheduled_delays(f, 25), _scheduled_delays(f, 25)
    c = _scheduled_delays(LinkFaults(delay_ms=20.0, jitter_ms=10.0, seed=5), 25)
    # Then every delay lies in [10, 30] ms and they really vary; the same seed gives the same delays
    assert all(0.010 - 1e-9 <= x <= 0.030 + 1e-9 for x in a), a
    assert max(a) - min(a) >= 0.005
    assert a == b and a != c


def test_jitter_larger_than_the_delay_never_schedules_into_the_past():
    # Given 5 ms +- 20 ms (a uniform draw below -5 ms would be a negative delay)
    d = _scheduled_delays(LinkFaults(delay_ms=5.0, jitter_ms=20.0, seed=1), 200)
    # Then no delay is negative, and the clamped ones go at once
    assert min(d) == 0.0 and max(d) <= 0.025 + 1e-9


def test_fixed_delay_is_applied_over_real_udp(ends):
    # Given a relay with a 30 ms one-way delay between two loopback sockets
    e = ends(delay_ms=30.0)
    # When 15 datagrams go through one at a time
    lat = _latencies(e, 15)
    # Then none arrived before its 30 ms were up (how late is the machine's business: only this
    # bound holds under load; the schedule itself is checked exactly above)
    print(f"\ndelay 30 ms: min {min(lat) * 1e3:.2f} ms, max {max(lat) * 1e3:.2f} ms")
    assert min(lat) >= 0.030 - 0.0005


def test_jitter_is_applied_over_real_udp(ends):
    # Given a relay with 20 ms +- 10 ms
    e = ends(delay_ms=20.0, jitter_ms=10.0, seed=4)
    # When 25 datagrams go through one at a time
    lat = _latencies(e, 25)
    # Then none arrived before the shortest delay the jitter allows, 10 ms
    print(f"\njitter 20+-10 ms: min {min(lat) * 1e3:.2f} ms, max {max(lat) * 1e3:.2f} ms")
    assert min(lat) >= 0.010 - 0.0005


# ------------------------------------------------------------------------------- validation
@pytest.mark.parametrize("kw,name", [
    ({"loss": -0.1}, "loss"), ({"loss": 1.5}, "loss"), ({"loss": math.nan}, "loss"), ({"loss": math.inf}, "loss"),
    ({"duplicate": 2.0}, "duplicate"), ({"duplicate": -1e-9}, "duplicate"),
    ({"delay_ms": -1.0}, "delay_ms"), ({"delay_ms": 10_001.0}, "delay_ms"), ({"delay_ms": math.nan}, "delay_ms"),
    ({"jitter_ms": -5.0}, "jitter_ms"), ({"jitter_ms": math.inf}, "jitter_ms"),
])
def test_link_faults_reject_values_out_of_range(kw, name):
    # Given an out-of-range or non-finite fault value
    # When LinkFaults is built with it
    # Then a ValueError names the field
    with pytest.raises(ValueError, match=name):
        LinkFaults(**kw)


def test_link_faults_are_active_only_when_some_fault_is_set():
    # Given the default and a few single-fault settings
    # Then only the default is inactive (fxt run then starts no relay)
    assert not LinkFaults().active
    assert all(LinkFaults(**kw).active for kw in ({"loss": 0.01}, {"delay_ms": 1.0}, {"jitter_ms": 1.0},
                                                    {"duplicate": 0.01}))
    assert LinkFaults(loss=0.0, delay_ms=10_000.0, duplicate=1.0).active  # (the bounds are allowed)


def test_fxt_run_with_a_bad_link_fault_exits_2_with_one_line(tmp_path):
    # Given an impossible loss probability on the command line
    # When `fxt run` is started with it
    r = fxt("run", "missions/step_z.toml", "--link-loss", "1.5", "--json", str(tmp_path / "m.json"), timeout=60)
    # Then it exits 2 with one error line about the --link-* options, before flying, without a traceback
    assert r.returncode == 2, (r.returncode, r.stderr[-500:])
    lines = stderr_lines(r.stderr)
    assert len(lines) == 1 and "--link" in lines[0] and "loss" in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "m.json").exists()


# --------------------------------------------------------------------------- fxt run, faulty
@pytest.mark.slow
def test_fxt_run_realtime_through_a_lossy_delayed_link_reaches_2_m(tmp_path):
    # Given step_z in real time through a relay with 10 % loss and 20 +- 5 ms delay each way
    out = tmp_path / "m.json"
    # When `fxt run --realtime --link-loss 0.1 --link-delay-ms 20 --link-jitter-ms 5` flies it
    r = fxt("run", "missions/step_z.toml", "--realtime", "--link-loss", "0.1", "--link-delay-ms", "20",
            "--link-jitter-ms", "5", "--json", str(out), "-q", timeout=120)
    # Then it exits 0, reports the relay's drops, and the vehicle settles at 2 m: z RMSE over the
    # steady-state window [6, 10] s is finite and below 10 cm
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    assert "link faults: dropped" in r.stdout
    m = json.loads(out.read_text())["controllers"]["afxtdobc"]
    z = m["rmse_window"]["z"]
    print(f"\nreal time, 10 % loss, 20+-5 ms: z RMSE in [6, 10] s = {z:.2e} m, stdout: "
          + next(ln for ln in r.stdout.splitlines() if ln.startswith("link faults")))
    assert math.isfinite(z) and z < 0.1
