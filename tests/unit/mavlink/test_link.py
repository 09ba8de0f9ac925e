"""The one MAVLink link layer (fxt_offboard.mavlink.link): every outgoing frame signed under a key,
whoever packed it; the receive path's fast and pymavlink paths agree; junk never reaches the tlog."""

from __future__ import annotations

import hashlib
import math

from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.codec import ESC_STATUS, FastMessage, split_frames, v2_msgid
from fxt_offboard.mavlink.link import Framer, Receiver
from fxt_offboard.mavlink.transport import MemoryPipe
from fxt_offboard.mission import load_mission
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.server import build_vehicle

KEY = bytes(range(32))
HOVER = load_mission("hover")
ODO = FastMessage.from_class(M.MAVLink_odometry_message)


def _signed(frame: bytes) -> bool:
    return frame[0] == 0xFD and bool(frame[2] & 0x01) and len(frame) == 12 + frame[1] + 13


def test_every_frame_type_the_sitl_sends_is_signed_under_signing():
    # Given a SITL autopilot with a signing key, every stream at its fastest and each one-shot message requested
    ap = Autopilot(build_vehicle(HOVER.vehicle), HOVER.control_dt, signing_key=KEY)
    ap_end, peer = MemoryPipe.pair()
    ap.add_link("peer", ap_end.send)
    ap.params.set_internal("SIM_GT_ENABLE", 1)
    for mid in list(ap.streams.builders):
        ap.streams.set_interval(mid, 1, 0.0)
    ap.say(M.MAV_SEVERITY_INFO, "hello")
    # When it publishes a few ticks (tick state, batched streams, ground truth, texts)
    for k in range(5):
        ap.publish(k * HOVER.control_dt, tick_state=True)
    frames = [fr for data in peer.recv_all() for fr in split_frames(data)]
    # Then every frame on the wire carries a MAVLink 2 signature, ESC_STATUS and the fast-path frames included
    ids = {v2_msgid(fr) for fr in frames}
    assert {ESC_STATUS.id, M.MAVLINK_MSG_ID_ODOMETRY, M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY,
            M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, M.MAVLINK_MSG_ID_HEARTBEAT,
            M.MAVLINK_MSG_ID_STATUSTEXT} <= ids
    unsigned = sorted({v2_msgid(fr) for fr in frames if not _signed(fr)})
    assert unsigned == [], f"unsigned message ids on the wire: {unsigned}"
    # and every signature is right for the key: sha256(key + frame up to the signature)[:6]
    assert all(hashlib.sha256(KEY + fr[:-6]).digest()[:6] == fr[-6:] for fr in frames)
    # and a receiver with the key accepts every message pymavlink knows
    rx = Receiver(KEY)
    for fr in frames:
        rx.parse(fr)
    assert rx.unsigned_rejected == 0


def test_without_a_key_the_same_frames_are_unsigned():
    ap = Autopilot(build_vehicle(HOVER.vehicle), HOVER.control_dt)
    ap_end, peer = MemoryPipe.pair()
    ap.add_link("peer", ap_end.send)
    ap.streams.set_interval(ESC_STATUS.id, 1, 0.0)
    ap.publish(0.0, tick_state=True)
    frames = [fr for data in peer.recv_all() for fr in split_frames(data)]
    assert frames and not any(fr[2] & 0x01 for fr in frames)


def test_fast_and_pymavlink_paths_decode_the_same_odometry():
    # Given one ODOMETRY framed by the fast path
    f = Framer(1, 1)
    q = (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))
    fr = f.frame(ODO, 123456, 1.0, -2.0, -3.0, *q, 0.5, 0.25, -0.125, 0.1, 0.2, 0.3, *([0.0] * 42), 1, 12, 0, 1, 100)
    # When a fast receiver and a pymavlink-only receiver parse it
    fast = Receiver(fast=(ODO,)).parse(fr)
    slow = Receiver().parse(fr)
    # Then both give the same fields
    assert len(fast) == len(slow) == 1
    a, b = fast[0], slow[0]
    assert a.get_type() == b.get_type() == "ODOMETRY"
    assert (a.get_srcSystem(), a.get_srcComponent()) == (b.get_srcSystem(), b.get_srcComponent()) == (1, 1)
    for name in ("time_usec", "x", "y", "z", "vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed"):
        assert getattr(a, name) == getattr(b, name), name
    assert list(a.q) == list(b.q)


def test_junk_is_counted_never_logged_and_frames_after_it_survive():
    # Given a datagram of junk, then a valid frame, and a frame with a corrupted CRC
    f = Framer(1, 1)
    good = f.pack(f.enc.heartbeat_encode(2, 12, 0, 0, 4))
    bad = bytearray(f.pack(f.enc.heartbeat_encode(2, 12, 0, 0, 4)))
    bad[-1] ^= 0xFF
    logged: list[bytes] = []
    rx = Receiver(on_frame=logged.append)
    # When it is parsed
    msgs = rx.parse(bytes(bad) + b"\x00garbage" + good)
    # Then the bad CRC and the junk are counted, the valid frame after the junk is still found,
    # and only frames that start with a MAVLink magic byte went to the log
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert rx.bad_frames >= 2
    assert logged and all(fr[0] in (0xFD, 0xFE) for fr in logged)


def test_a_receiver_with_a_key_refuses_unsigned_frames():
    f = Framer(255, 190)
    frame = f.pack(f.enc.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    rx = Receiver(KEY)
    assert rx.parse(frame) == [] and rx.unsigned_rejected == 1
    signer = Framer(255, 190, KEY)
    ok = Receiver(KEY).parse(signer.pack(signer.enc.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)))
    assert [m.get_type() for m in ok] == ["COMMAND_LONG"]
