"""Attacks on the one MAVLink link layer (fxt_offboard/mavlink/), on both sides: a second local
process spoofing the autopilot's state, one unkeyed frame against signing, floods of datagrams and
of requests. Real UDP on 127.0.0.1 or in-memory links; nothing here waits on a wall-clock rate.
(docs/faults.md, "Attacks and takeovers".)"""

from __future__ import annotations

import socket
import struct

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.base.clock import FakeClock
from fxt_offboard.mavlink.budget import MAX_SOURCES, RequestBudget
from fxt_offboard.mavlink.codec import crc16
from fxt_offboard.mavlink.link import Framer, Receiver
from fxt_offboard.mavlink.signing import MAX_STREAMS
from fxt_offboard.mavlink.transport import MAX_DATAGRAMS_PER_CALL, MemoryPipe, UdpEndpoint, endpoint_from_url
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.client import JUMP_CONFIRM, OffboardClient
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.server import build_vehicle

from fault_helpers import MISSIONS

pytestmark = pytest.mark.timeout(60)

HOVER = load_mission(MISSIONS / "hover.toml")
KEY = bytes(range(32))


def _odometry(enc: M.MAVLink, t_us: int, z_ned: float = -1.0) -> bytes:
    msg = enc.odometry_encode(t_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, 0.0, 0.0, z_ned, [1, 0, 0, 0],
                              0, 0, 0, 0, 0, 0, [float("nan")] * 21, [float("nan")] * 21)
    data = bytes(msg.pack(enc))
    enc.seq = (enc.seq + 1) & 0xFF
    return data


def _udp_pair():
    """An offboard-style endpoint (udpin, adopting) and a socket of its partner, both on loopback."""
    ep = UdpEndpoint(("127.0.0.1", 0), None, adopt=True)
    partner = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    partner.bind(("127.0.0.1", 0))
    return ep, partner


def _drain(ep, rounds: int = 50) -> list[bytes]:
    out = []
    for _ in range(rounds):
        got = ep.recv_all()
        if not got and not ep.budget_stops:
            break
        out += got
    return out


# ------------------------------------------------------------------------------------------ link trust
def test_a_spoofer_on_another_port_is_dropped_and_counted_never_handed_on():
    # Given an endpoint that adopted its partner, and a second local process on another port sending
    # HEARTBEAT and ODOMETRY as system 1 / component 1 with stamps ahead of the real stream
    ep, partner = _udp_pair()
    spoofer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    enc_real, enc_fake = M.MAVLink(None, 1, 1), M.MAVLink(None, 1, 1)
    try:
        partner.sendto(_odometry(enc_real, 1_000_000), ep.address)
        assert len(_drain(ep)) == 1 and ep.peer == partner.getsockname()
        # When 200 spoofed states and 10 real ones arrive
        for k in range(200):
            spoofer.sendto(_odometry(enc_fake, 1_010_000 + k, z_ned=-433.0), ep.address)
        for k in range(10):
            partner.sendto(_odometry(enc_real, 1_004_000 + 4000 * k), ep.address)
        got = _drain(ep)
        # Then only the partner's datagrams come out, and every spoofed one is counted as a stranger's
        assert len(got) == 10 and ep.strangers == 200
        rx = Receiver()
        assert all(m.z == pytest.approx(-1.0) for d in got for m in rx.parse(d))
    finally:
        ep.close(), partner.close(), spoofer.close()


def test_a_udpout_link_takes_only_what_its_remote_sends():
    # Given a udpout endpoint aimed at a listening socket, and a stranger
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ep = endpoint_from_url(f"udpout:localhost:{target.getsockname()[1]}")
    try:
        # When both send to it
        target.sendto(b"\xfdfrom-remote", ep.address)
        stranger.sendto(b"\xfdfrom-stranger", ep.address)
        # Then only the remote's datagram comes out
        assert _drain(ep) == [b"\xfdfrom-remote"] and ep.strangers == 1
    finally:
        ep.close(), target.close(), stranger.close()


def test_a_state_far_ahead_of_the_autopilots_clock_is_dropped_counted_and_a_real_jump_followed():
    # Given an offboard client on a fake clock that has the state of t = 1 s
    clock = FakeClock()
    a, b = MemoryPipe.pair()
    client = OffboardClient(b, clock=clock)
    enc = M.MAVLink(None, 1, 1)
    a.send(_odometry(enc, 1_000_000))
    client.poll()
    # When a state 100 s ahead arrives with no time passed
    a.send(_odometry(enc, 101_000_000, z_ned=-433.0))
    client.poll()
    # Then it is dropped and counted; the state is still the one of t = 1 s
    assert client.odometry.time_usec == 1_000_000 and client.state_jumps == 1
    # and the next tick in reach is taken
    a.send(_odometry(enc, 1_004_000))
    client.poll()
    assert client.odometry.time_usec == 1_004_000
    # while JUMP_CONFIRM states in a row that carry on from a jump (an autopilot whose clock jumped) are followed
    for k in range(JUMP_CONFIRM):
        a.send(_odometry(enc, 50_000_000 + 4000 * k))
        client.poll()
    assert client.odometry.time_usec == 50_000_000 + 4000 * (JUMP_CONFIRM - 1)


# ------------------------------------------------------------------------------------------ signing
def _garbage_signed(msg, t_sig: int, sysid: int = 1, compid: int = 1) -> bytes:
    """A signed MAVLink 2 frame with a valid CRC, the given signature timestamp and a garbage signature."""
    enc = M.MAVLink(None, sysid, compid)
    frame = bytearray(msg.pack(enc))
    frame[2] |= 0x01  # incompat flags: signed
    body = bytes(frame[:-2])
    crc = crc16(bytes((msg.crc_extra,)), crc16(body[1:]))
    return body + struct.pack("<H", crc) + bytes([0]) + t_sig.to_bytes(6, "little") + b"\xde\xad\xbe\xef\x00\x01"


@pytest.mark.parametrize("side", ["offboard", "sitl"])
def test_one_unkeyed_frame_with_a_huge_timestamp_locks_no_one_out(side):
    # Given a signed receiver (the offboard's or the autopilot's) and a genuine signed peer
    rx = Receiver(KEY)
    sysid, compid = (1, 1) if side == "offboard" else (1, 191)
    peer = Framer(sysid, compid, KEY)
    hb = peer.enc.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0)
    assert len(rx.parse(peer.pack(hb))) == 1
    # When a frame with a garbage signature and timestamp 2^48 - 2 arrives on the same stream
    assert rx.parse(_garbage_signed(hb, (1 << 48) - 2, sysid, compid)) == []
    # Then it is refused, and every later genuine frame still passes
    assert rx.unsigned_rejected == 1
    assert sum(len(rx.parse(peer.pack(hb))) for _ in range(20)) == 20


def test_replays_and_streams_older_than_the_window_are_refused():
    # Given a signed receiver that took one genuine frame
    rx = Receiver(KEY)
    peer = Framer(1, 1, KEY)
    frame = peer.pack(peer.enc.heartbeat_encode(2, 12, 0, 0, 0))
    assert len(rx.parse(frame)) == 1
    # When the same frame comes again, and a new stream starts 61 s behind our timestamp
    assert rx.parse(frame) == []
    old = Framer(1, 50, KEY)
    old.enc.signing.timestamp = rx.parser.signing.timestamp - 61 * 100_000
    # Then both are refused (the MAVLink 2 rules), and a new stream 59 s behind is accepted
    assert rx.parse(old.pack(old.enc.heartbeat_encode(2, 12, 0, 0, 0))) == []
    ok = Framer(1, 51, KEY)
    ok.enc.signing.timestamp = rx.parser.signing.timestamp - 59 * 100_000
    assert len(rx.parse(ok.pack(ok.enc.heartbeat_encode(2, 12, 0, 0, 0)))) == 1


def test_the_signed_stream_table_stays_bounded_under_new_streams():
    # Given a signed receiver
    rx = Receiver(KEY)
    # When 1,000 badly signed frames on 1,000 new streams, then 200 genuine streams, arrive
    hb = M.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3)
    for k in range(1000):
        rx.parse(_garbage_signed(hb, 10 ** 12 + k, sysid=2 + k % 250, compid=k // 250))
    assert len(rx.parser.signing.stream_timestamps) == 0
    for k in range(200):
        f = Framer(3, k, KEY)
        rx.parse(f.pack(f.enc.heartbeat_encode(2, 12, 0, 0, 0)))
    # Then bad signatures stored nothing and at most MAX_STREAMS streams are remembered (the newest)
    table = rx.parser.signing.stream_timestamps
    assert len(table) == MAX_STREAMS and (0, 3, 199) in table and (0, 3, 0) not in table


# ------------------------------------------------------------------------------------------ budgets
def test_one_read_is_bounded_and_the_rest_waits_for_the_next():
    # Given a partner that sent 1,000 datagrams at once
    ep, partner = _udp_pair()
    try:
        partner.sendto(b"\xfd0", ep.address)
        ep.recv_all()
        for k in range(1000):
            partner.sendto(b"\xfd%d" % k, ep.address)
        # When the application reads once
        first = ep.recv_all()
        # Then it got at most the budget, and the rest comes with later reads, in order
        assert len(first) == MAX_DATAGRAMS_PER_CALL and ep.budget_stops >= 1
        rest = _drain(ep)
        assert first + rest == [b"\xfd%d" % k for k in range(1000)]
    finally:
        ep.close(), partner.close()


def test_request_budget_refills_per_source_and_forgets_the_oldest_source():
    # Given the default per-source budgets
    b = RequestBudget()
    # When one source asks for the parameter list 100 times at t = 0, and again 2 s later
    granted = sum(b.allow(("gcs", 255, 190), "param_list", 0.0) for _ in range(100))
    later = sum(b.allow(("gcs", 255, 190), "param_list", 2.0) for _ in range(100))
    # Then it got the burst of 2, then one more; the rest was counted as limited
    assert (granted, later) == (2, 1) and b.limited == 197
    # and another source is not affected; 1,000 sources keep the table at MAX_SOURCES
    assert b.allow(("gcs", 254, 190), "param_list", 0.0)
    for k in range(1000):
        b.allow(("offboard", k % 256, k // 256), "command", 3.0)
    assert len(b) == MAX_SOURCES


def test_a_request_flood_is_answered_within_budget_and_the_companion_still_obeyed():
    # Given an autopilot on in-memory links
    ap = Autopilot(build_vehicle(HOVER.vehicle), HOVER.control_dt)
    mine, theirs = MemoryPipe.pair()
    link = ap.add_link("gcs", mine.send)
    enc = M.MAVLink(None, 255, 190)

    def send(msg, wall):
        ap.receive(link, bytes(msg.pack(enc)), 0.0, wall)
        enc.seq = (enc.seq + 1) & 0xFF

    # When one source sends 5,000 REQUEST_MESSAGE commands and 500 parameter lists in 0.1 s of clock time
    for k in range(5000):
        send(enc.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HEARTBEAT,
                                     0, 0, 0, 0, 0, 0), k * 2e-5)
    for _ in range(500):
        send(enc.param_request_list_encode(1, 1), 0.1)
    # and the parameter lists have streamed for 1 s of clock time
    for k in range(250):
        ap.param_protocol.service(0.1 + k * 0.004)
    # Then it was answered at most the burst and the refill (100 + 50/s x 0.1 s commands; 2 lists, the
    # second restarting the first before any of it went out: one list)
    frames = b"".join(theirs.recv_all(10 ** 6))
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    msgs = parser.parse_buffer(frames) or []
    acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
    assert 100 <= len(acks) <= 106
    n_params = len(ap.params)
    assert len([m for m in msgs if m.get_type() == "PARAM_VALUE"]) == n_params
    assert ap.param_protocol.lists_restarted == 1
    assert ap.counters.requests_limited == 5000 - len(acks) + 498
    # and the companion (its own source) is still obeyed at once
    comp = M.MAVLink(None, 1, 191)
    ap.receive(link, bytes(comp.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                    M.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0).pack(comp)),
               0.0, 0.1)
    more = parser.parse_buffer(b"".join(theirs.recv_all())) or []
    assert any(m.get_type() == "COMMAND_ACK" for m in more)
