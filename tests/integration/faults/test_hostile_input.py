"""Hostile input on the MAVLink links: floods of garbage, damaged, foreign and absurd datagrams at the
SITL's offboard port and at the offboard's port while step_z is flown in lockstep, and fuzzed bytes
fed straight into the autopilot.

The flights run as in tests/test_offboard.py: the SITL (sitl.autopilot.server.SitlServer) in a daemon thread on
loopback UDP, the offboard (fxt_offboard.offboard.flight.fly_mission, or OffboardClient + OffboardFlight when its
counters are needed) in the test thread. A third loopback socket floods (fault_helpers.Flood), as
fast as the receiving loop reads: every datagram sent is one the receiver had to look at.

The hostile mix (fault_helpers.HostileMix): random bytes of 1..300 bytes, truncated frames, valid
frames with a corrupted CRC, unknown message ids with a valid CRC, MAVLink 1 frames, valid
SET_ACTUATOR_CONTROL_TARGET / COMMAND_LONG (force disarm, mode) / PARAM_SET / SET_ATTITUDE_TARGET
from a stranger system (77, not on the allow list), and valid setpoints from system 1 with NaN,
infinite or out-of-range fields.

The floods start the moment the receiver has adopted its real peer as UDP partner (before that,
the first talker would be adopted, by design), so they cover the interval and parameter requests,
the mode and arming handshake, the flight and the landing. Since a link drops what does not come
from its adopted partner, the floods now end at the link; the hypothesis tests feed the same kind
of bytes straight into the autopilot's parser. The tests at the end pin down that a
datagram is parsed on its own: the bytes of a truncated frame must not swallow the next datagram's
command or acknowledgement (which under a flood delayed arming past the step, or made the offboard
give up), and junk must not reach the tlog writer (which raised and ended the flight).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog
from fxt_offboard.analysis.metrics import compute_metrics
from fxt_offboard.control.controllers import make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.px4 import Main
from fxt_offboard.mavlink.tlog import TlogWriter
from fxt_offboard.mavlink.transport import MemoryPipe, UdpEndpoint, endpoint_from_url, free_udp_ports
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.client import OffboardClient
from fxt_offboard.offboard.flight import FlightOutcome, FlyOptions, OffboardFlight, fly_mission
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.server import SitlServer, build_vehicle

from fault_helpers import MISSIONS, STRANGER_SYSID, Flood, HostileMix

STEP_Z = load_mission(MISSIONS / "step_z.toml")
HOVER = load_mission(MISSIONS / "hover.toml")
PROFILE = load_profile("recommended")
N_AT_SITL = 100_000
N_AT_OFFBOARD = 20_000
HOVER_CTRL = HOVER.airframe.hover_omega / HOVER.airframe.omega_max


class SitlThread:
    """A lockstep SITL on loopback UDP in a daemon thread; exceptions of its loop are kept."""

    def __init__(self, mission=STEP_Z, **kw):
        self.p_sitl, self.p_off = free_udp_ports(2)
        self.ep = UdpEndpoint(("127.0.0.1", self.p_sitl), ("127.0.0.1", self.p_off))
        self.srv = SitlServer(mission.vehicle, [("offboard", self.ep)], lockstep=True, **kw)
        self.errors: list[BaseException] = []
        self.thread = threading.Thread(target=self._run, daemon=True, name="sitl")

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.p_off}"

    def _run(self) -> None:
        try:
            self.srv.run()
        except BaseException as exc:  # noqa: BLE001 -- kept for the test to report, whatever it is
            self.errors.append(exc)

    def start(self) -> SitlThread:
        self.thread.start()
        return self

    def close(self) -> None:
        self.srv.stop()
        self.thread.join(timeout=5)
        self.srv.close()


def _rmse(tlog: Path) -> dict[str, float]:
    return compute_metrics(flight_from_tlog(tlog), STEP_Z.metrics)["rmse"]


@pytest.fixture(scope="module")
def clean_rmse(tmp_path_factory) -> dict[str, float]:
    """RMSE x/y/z/yaw of an undisturbed lockstep flight of step_z (the reference for the floods)."""
    tlog = tmp_path_factory.mktemp("clean") / "clean.tlog"
    s = SitlThread().start()
    try:
        out = fly_mission(STEP_Z, "afxtdobc", PROFILE, FlyOptions(), s.url, tlog)
    finally:
        s.close()
    assert out.completed and not s.errors
    return _rmse(tlog)


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= max(1e-6, 0.01 * abs(b))


# ------------------------------------------------------------------------ (a) flood at the SITL
@dataclass
class FloodAtSitl:
    outcome: FlightOutcome
    rmse: dict[str, float]
    flood: Flood
    read_during_flight: int  # stranger datagrams the SITL had read when the flight ended
    flight_wall: tuple[float, float]
    alive_at_end: bool
    errors: list
    peer: tuple | None
    offboard_addr: tuple
    flood_got_back: int  # datagrams the SITL sent to the flooding socket
    counters: object
    params: dict[str, float]
    tlog: Path


@pytest.fixture(scope="module")
def flood_at_sitl(tmp_path_factory) -> FloodAtSitl:
    """step_z flown in lockstep while 100,000 hostile datagrams hit the SITL's offboard port."""
    tlog = tmp_path_factory.mktemp("flood") / "flooded.tlog"
    datagrams = HostileMix(seed=1).datagrams(N_AT_SITL, seed=11)
    s = SitlThread().start()
    flood = Flood(datagrams, s.p_sitl, consumed=lambda: s.ep.strangers,
                  start_when=lambda: s.ep.peer is not None).start()
    try:
        t0 = time.monotonic()
        out = fly_mission(STEP_Z, "afxtdobc", PROFILE, FlyOptions(), s.url, tlog)
        t1 = time.monotonic()
        read = s.ep.strangers
        alive = s.thread.is_alive()
        flood.wait(10.0)
        got_back = 0
        while True:
            try:
                flood.sock.recv(65535)
                got_back += 1
            except (BlockingIOError, OSError):
                break
        ap = s.srv.ap
        res = FloodAtSitl(out, _rmse(tlog), flood, read, (t0, t1), alive, list(s.errors), s.ep.peer,
                          ("127.0.0.1", s.p_off), got_back, ap.counters,
                          {k: ap.params[k] for k in ("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "COM_DISARM_LAND")}, tlog)
    finally:
        flood.stop()
        s.close()
    return res


@pytest.mark.slow
def test_flight_under_a_100k_datagram_flood_at_the_sitl_matches_a_clean_flight(flood_at_sitl, clean_rmse):
    # Given step_z flown in lockstep once undisturbed and once while a third socket floods the SITL's
    # offboard port with 100,000 hostile datagrams (from the moment the SITL adopted the offboard)
    f = flood_at_sitl
    # When the flight is over
    # Then it completed normally, and every hostile datagram was sent and read by the SITL while it flew
    assert f.outcome.completed and f.outcome.invalid_ticks == 0, f.outcome
    assert f.flood.sent == N_AT_SITL and f.flood.send_errors == 0
    assert f.read_during_flight == N_AT_SITL
    assert f.flight_wall[0] < f.flood.t_start < f.flood.t_end < f.flight_wall[1]
    # and its RMSE x/y/z/yaw (from the tlog) equal the clean flight's within 1 % (or 1e-6 absolute)
    print(f"\nRMSE clean {clean_rmse}\nRMSE flood {f.rmse}")
    for axis in ("x", "y", "z", "yaw"):
        assert _close(f.rmse[axis], clean_rmse[axis]), (axis, f.rmse[axis], clean_rmse[axis])
    assert clean_rmse["z"] > 0.05  # (a real step response)


@pytest.mark.slow
def test_sitl_drops_the_flood_at_the_link_and_survives(flood_at_sitl):
    # Given the flooded flight (the flood comes from another address than the adopted offboard)
    f = flood_at_sitl
    c = f.counters
    # Then the SITL's link dropped every hostile datagram as a stranger's: none reached the parser
    # (no bad frame, no ignored stranger, no rejected setpoint: the parser's own defences are fuzzed
    # directly below)
    assert f.read_during_flight == N_AT_SITL
    assert c.bad_frames == 0 and c.stranger_ignored == 0 and c.setpoints_rejected == 0
    # without a single handler failure, and it is still serving at the end
    assert c.handler_errors == 0
    assert f.alive_at_end and not f.errors
    # and none of the stranger's parameter writes took effect
    assert f.params == {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 5.0, "COM_DISARM_LAND": 2.0}


@pytest.mark.slow
def test_flood_does_not_hijack_the_sitls_link(flood_at_sitl):
    # Given the flooded flight (the SITL adopts a new UDP partner only after 2 s of partner silence)
    f = flood_at_sitl
    # Then its partner is still the offboard's address, and it never sent a datagram to the flooder
    assert f.peer == f.offboard_addr
    assert f.flood_got_back == 0


# --------------------------------------------------------------------- (b) flood at the offboard
@pytest.mark.slow
def test_flight_completes_under_a_flood_at_the_offboards_port(clean_rmse, tmp_path):
    # Given a lockstep SITL and the offboard flying step_z with a tlog, and a third socket that sends
    # 20,000 hostile datagrams to the offboard's port from the moment the offboard adopted the SITL
    s = SitlThread()
    ep = endpoint_from_url(s.url)  # (listening before the SITL's boot heartbeat)
    s.start()
    flood = Flood(HostileMix(seed=2).datagrams(N_AT_OFFBOARD, seed=22), s.p_off, consumed=lambda: ep.strangers,
                  start_when=lambda: ep.peer is not None).start()
    tlog = tmp_path / "offboard-flooded.tlog"
    try:
        with TlogWriter(tlog) as w:
            client = OffboardClient(ep, tlog=w)
            flight = OffboardFlight(STEP_Z, make_controller("afxtdobc", STEP_Z.airframe, PROFILE), client,
                                    FlyOptions())
            # When the mission is flown
            out = flight.run()
        read = ep.strangers
        flood.wait(10.0)
        # Then the flight completes, the offboard's link dropped and counted every hostile datagram
        # (none reached the parser), and it kept its partner
        assert out.completed and out.invalid_ticks == 0
        assert flood.sent == N_AT_OFFBOARD and read == N_AT_OFFBOARD
        assert client.bad_frames == 0
        assert ep.peer == ("127.0.0.1", s.p_sitl)
        assert s.srv.ap.counters.setpoints_rejected == 0  # (nothing odd went out)
        assert not s.errors
        # and its tlog still gives the clean flight's metrics
        rmse = _rmse(tlog)
        for axis in ("x", "y", "z", "yaw"):
            assert _close(rmse[axis], clean_rmse[axis]), (axis, rmse[axis], clean_rmse[axis])
    finally:
        flood.stop()
        ep.close()
        s.close()


# ------------------------------------------------------------------- (c) autopilot, fuzzed bytes
def _bench(offboard: bool):
    """An autopilot over the hover vehicle with one MemoryPipe link; optionally armed in OFFBOARD."""
    v = build_vehicle(HOVER.vehicle)
    ap = Autopilot(v, HOVER.control_dt)
    ap_end, peer_end = MemoryPipe.pair()
    link = ap.add_link("offboard", ap_end.send)
    enc = M.MAVLink(None, srcSystem=255, srcComponent=190)

    def send(msg, now):
        ap.receive(link, bytes(msg.pack(enc)), now)
        enc.seq = (enc.seq + 1) & 0xFF

    ap.heartbeat(0.0)
    ap.publish(0.0)
    if offboard:
        send(enc.set_actuator_control_target_encode(0, 0, 1, 1, [HOVER_CTRL] * 4 + [0.0] * 4), 0.0)
        send(enc.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                     Main.OFFBOARD, 0, 0, 0, 0, 0), 0.0)
        send(enc.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0), 0.0)
        assert ap.commander.armed and ap.commander.main == Main.OFFBOARD
    peer_end.recv_all()
    return ap, link, peer_end


_mavish = st.one_of(
    st.binary(min_size=0, max_size=300),
    # something that looks like a frame start, so the parser gets past the magic byte
    st.tuples(st.sampled_from([b"\xfd", b"\xfe"]), st.binary(min_size=0, max_size=280)).map(b"".join),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.booleans(), st.lists(_mavish, min_size=1, max_size=8))
def test_random_bytes_never_raise_nor_change_arming_or_mode(offboard, datagrams):
    # Given an autopilot on in-memory links, disarmed in Hold or armed in OFFBOARD
    ap, link, peer = _bench(offboard)
    before = (ap.commander.armed, ap.commander.main, ap.commander.sub, ap.commander.failsafe, ap.intake.sp)
    errors0 = ap.counters.handler_errors
    # When random datagrams (some starting with a MAVLink magic byte) arrive on its link
    for d in datagrams:
        ap.receive(link, d, 0.0)
    peer.recv_all()
    # Then nothing raised (we got here), no handler failed, and arming, mode and setpoint are unchanged
    assert ap.counters.handler_errors == errors0
    assert (ap.commander.armed, ap.commander.main, ap.commander.sub, ap.commander.failsafe, ap.intake.sp) == before


_f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["actuator", "attitude", "position"]), st.lists(_f32, min_size=12, max_size=12),
       st.integers(0, 0xFFFF))
def test_any_valid_setpoint_frame_is_accepted_only_with_sane_values(kind, vals, mask):
    # Given an autopilot armed in OFFBOARD and CRC-valid setpoint frames from an allowed system with
    # arbitrary float fields (NaN, infinities, huge) and type masks
    ap, link, peer = _bench(True)
    enc = M.MAVLink(None, srcSystem=1, srcComponent=191)
    c = vals
    if kind == "actuator":
        msg = enc.set_actuator_control_target_encode(123, 0, 1, 1, c[:8])
    elif kind == "attitude":
        msg = enc.set_attitude_target_encode(7, 1, 1, mask & 0xFF, c[0:4], c[4], c[5], c[6], c[7])
    else:
        msg = enc.set_position_target_local_ned_encode(7, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, *c[:11])
    sp0 = ap.intake.sp
    # When one arrives
    ap.receive(link, bytes(msg.pack(enc)), 0.004)
    peer.recv_all()
    # Then handling never fails, and a setpoint that was taken holds only finite, in-range values
    assert ap.counters.handler_errors == 0
    sp = ap.intake.sp
    if sp is sp0:
        return
    cmd = sp.command
    if kind == "actuator":
        assert all(0.0 <= w <= ap.intake.omega_max for w in cmd.omega)
    # (a position target marks an axis it does not give with NaN, as PX4 does: never an infinity, and
    # every axis keeps a finite position, velocity or acceleration)
    unset_ok = {"pos_sp", "vel_sp", "acc_sp", "yaw_sp"} if kind == "position" else set()
    for fld in dataclasses.fields(cmd):
        v = getattr(cmd, fld.name)
        for x in (v if isinstance(v, tuple) else (v,)):
            assert x is None or math.isfinite(x) or (fld.name in unset_ok and math.isnan(x)), (fld.name, v)
    if kind == "position":
        axes = [getattr(cmd, n) or (math.nan,) * 3 for n in ("pos_sp", "vel_sp", "acc_sp")]
        assert all(any(math.isfinite(a[i]) for a in axes) for i in range(3)), axes
    assert 0.0 <= sp.thrust_norm <= 1.0


# ------------------------------------------------------------------ each datagram on its own
def _packed(sysid: int, compid: int, msg) -> bytes:
    enc = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return bytes(msg.pack(enc))


_STRANGER_HB = _packed(STRANGER_SYSID, 1, M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))


@pytest.mark.parametrize("cut", [1, 6, 11, 20])
def test_sitl_truncated_frame_does_not_swallow_the_next_command(cut):
    # Given an autopilot, disarmed in Hold, and a datagram holding only the first bytes of a stranger's frame
    ap, link, _peer = _bench(False)
    arm = _packed(255, 190, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                           1, 0, 0, 0, 0, 0, 0))
    ap.receive(link, _STRANGER_HB[:cut], 0.0)
    # When a ground station's ARM command arrives in the next datagram
    ap.receive(link, arm, 0.0)
    # Then it is obeyed (datagrams carry whole frames: each one stands on its own)
    assert ap.commander.armed


@pytest.mark.parametrize("cut", [1, 6, 11, 20])
def test_offboard_truncated_frame_does_not_swallow_the_next_ack(cut):
    # Given an offboard client and a datagram holding only the first bytes of a stranger's frame
    ap_end, client_end = MemoryPipe.pair()
    client = OffboardClient(client_end)
    ack = _packed(1, 1, M.MAVLink_command_ack_message(M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_ACCEPTED,
                                                      0, 0, 1, 191))
    ap_end.send(_STRANGER_HB[:cut])
    client.poll()
    # When the autopilot's COMMAND_ACK arrives in the next datagram
    ap_end.send(ack)
    client.poll()
    # Then the client has it
    assert client.acks.get(M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED


class _TruncatingPipe(MemoryPipe):
    """The offboard's end of an in-memory link to a lockstep SITL stepped in this thread; a stranger's
    truncated frame reaches the SITL just before each of the offboard's commands."""

    srv: SitlServer | None = None

    def send(self, data: bytes) -> None:
        if self.other is not None and data[0] == 0xFD and data[7] == M.MAVLINK_MSG_ID_COMMAND_LONG:
            self.other.inbox.append(_STRANGER_HB[:11])
        super().send(data)

    def recv_all(self, limit: int = 10000) -> list[bytes]:
        if self.srv is not None:
            self.srv.try_advance()
        return super().recv_all(limit)


def test_lockstep_flight_survives_a_truncated_frame_before_every_command():
    # Given a lockstep SITL stepped in this thread and an offboard whose every command is preceded, on
    # the SITL's link, by a stranger's truncated frame (as a flood delivers them, by chance)
    sitl_end, off_end = MemoryPipe(), _TruncatingPipe()
    sitl_end.other, off_end.other = off_end, sitl_end
    srv = SitlServer(HOVER.vehicle, [("offboard", sitl_end)], lockstep=True)
    off_end.srv = srv
    flight = OffboardFlight(HOVER, make_controller("afxtdobc", HOVER.airframe, PROFILE), OffboardClient(off_end),
                            FlyOptions())
    srv.start()
    # When the offboard connects, streams, asks for OFFBOARD and arms (each command in a datagram of its own)
    flight.connect()
    last_us = None
    for _ in range(200_000):  # bounded: 1000 ticks need far fewer polls
        if flight.ticks >= 1000:  # 4 s of simulated time
            break
        flight.client.poll()
        odo = flight.client.odometry
        if odo is not None and odo.time_usec != last_us:
            last_us = odo.time_usec
            flight.tick(odo)
    # Then the vehicle is armed in OFFBOARD, each command having been handled the first time
    assert srv.ap.commander.armed and srv.ap.commander.main == Main.OFFBOARD
    assert srv.ap.counters.commands == 4  # 2 x SET_MESSAGE_INTERVAL, DO_SET_MODE, ARM: no retry


def test_offboard_with_a_tlog_survives_a_junk_datagram(tmp_path):
    # Given an offboard client that records a tlog
    ap_end, client_end = MemoryPipe.pair()
    with TlogWriter(tmp_path / "junk.tlog") as w:
        client = OffboardClient(client_end, tlog=w)
        # When a datagram of junk (not starting with 0xFD/0xFE) arrives
        ap_end.send(b"hello, autopilot")
        client.poll()
    # Then it is counted as bad input, nothing raised, and the tlog holds only MAVLink frames
    assert client.bad_frames >= 1
    assert (tmp_path / "junk.tlog").stat().st_size == 0
