"""MAVLink 2 signing (fxt_offboard/mavlink/signing.py, ``--signing-key FILE``): a SITL with a key obeys only
frames signed with it; clients without a key or with the wrong one have no effect; the offboard with
the key flies normally and, with its key, ignores an unsigned autopilot. Key files: 32 raw bytes are
the key, anything else is a passphrase hashed with SHA-256; unusable files are clear CLI errors.

The SITL runs lockstep in a daemon thread on loopback UDP (paused until an offboard answers its
ticks: commands and parameters are handled at once all the same); clients are stock pymavlink
``mavutil`` connections bound before the SITL starts, so its boot heartbeat reaches them.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog
from fxt_offboard.control.controllers import make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.px4 import AutoSub, Main
from fxt_offboard.mavlink.signing import SigningError, enable_signing, load_key
from fxt_offboard.mavlink.tlog import read_tlog
from fxt_offboard.mavlink.transport import MemoryPipe, UdpEndpoint, endpoint_from_url, free_udp_ports
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.client import OffboardClient
from fxt_offboard.offboard.flight import FlightError, FlyOptions, OffboardFlight, fly_mission
from sitl.autopilot.server import SitlServer

from fault_helpers import MISSIONS, fxt, stderr_lines

HOVER = load_mission(MISSIONS / "hover.toml")
STEP_Z = load_mission(MISSIONS / "step_z.toml")
PROFILE = load_profile("recommended")
KEY = hashlib.sha256(b"fxt fault tests: the right key").digest()
WRONG_KEY = hashlib.sha256(b"fxt fault tests: a wrong key").digest()
HOVER_CTRL = HOVER.airframe.hover_omega / HOVER.airframe.omega_max


class SignedSitl:
    """A lockstep SITL (with ``key``, or unsigned) in a daemon thread, and a pymavlink client (sysid 255)
    listening where the SITL sends first."""

    def __init__(self, key: bytes | None, mission=HOVER, client: bool = True):
        self.p_sitl, self.p_client = free_udp_ports(2)
        self.conn = None
        if client:
            self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.p_client}", source_system=255,
                                                   source_component=190)
        self.ep = UdpEndpoint(("127.0.0.1", self.p_sitl), ("127.0.0.1", self.p_client))
        self.srv = SitlServer(mission.vehicle, [("offboard", self.ep)], lockstep=True, signing_key=key)
        self.errors: list[BaseException] = []
        self.thread = threading.Thread(target=self._run, daemon=True, name="sitl")
        if client:
            self.thread.start()

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.p_client}"

    def start(self) -> SignedSitl:
        self.thread.start()
        return self

    def _run(self) -> None:
        try:
            self.srv.run()
        except BaseException as exc:  # noqa: BLE001 -- kept for the test to report, whatever it is
            self.errors.append(exc)

    @property
    def ap(self):
        return self.srv.ap

    def settle(self, pred, timeout: float = 30.0) -> None:  # (a hang guard)
        """Wait until ``pred()`` holds and then until the server loop has gone round twice more (all the
        input that made it true is handled, and whatever it answered is in the client's socket)."""
        end = time.monotonic() + timeout
        while not pred():
            assert time.monotonic() < end, "the SITL did not get there in time"
            time.sleep(0.005)
        w0 = self.srv.stats.lockstep_waits
        while self.srv.stats.lockstep_waits < w0 + 2:
            assert time.monotonic() < end, "the SITL loop stalled"
            time.sleep(0.005)

    def drain(self, types=("COMMAND_ACK", "PARAM_VALUE")) -> list:
        """Every message of ``types`` already waiting on the client's socket."""
        out = []
        while (m := self.conn.recv_match(type=list(types), blocking=False)) is not None:
            out.append(m)
        return out

    def close(self) -> None:
        self.srv.stop()
        self.thread.join(timeout=5)
        self.srv.close()
        if self.conn is not None:
            self.conn.close()


@pytest.fixture
def signed_sitl() -> Iterator:
    made: list[SignedSitl] = []

    def make(key: bytes | None = KEY, mission=HOVER, client: bool = True) -> SignedSitl:
        s = SignedSitl(key, mission, client)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()
        assert not s.thread.is_alive() and not s.errors, s.errors


def _send_the_four(mav) -> None:
    """ARM, DO_SET_MODE OFFBOARD, a hover SET_ACTUATOR_CONTROL_TARGET and PARAM_SET COM_OF_LOSS_T = 2.5."""
    mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    mav.set_actuator_control_target_send(123, 0, 1, 1, [HOVER_CTRL] * 4 + [0.0] * 4)
    mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.OFFBOARD,
                          0, 0, 0, 0, 0)
    mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.5, M.MAV_PARAM_TYPE_REAL32)


def _assert_no_effect(s: SignedSitl, rejected0: int) -> None:
    ap = s.ap
    s.settle(lambda: ap.unsigned_rejected >= rejected0 + 4)
    assert s.drain() == []  # no COMMAND_ACK, no PARAM_VALUE
    assert ap.params["COM_OF_LOSS_T"] == 1.0
    assert (ap.commander.main, ap.commander.sub) == (Main.AUTO, AutoSub.LOITER) and not ap.commander.armed
    assert ap.intake.sp is None
    assert ap.counters.commands == 0 and ap.counters.setpoints == 0


# ------------------------------------------------------------------------ clients and the SITL
def test_unsigned_client_has_no_effect_on_a_signed_sitl(signed_sitl):
    # Given a SITL with a signing key and a pymavlink client without signing that hears its heartbeat
    s = signed_sitl()
    assert s.conn.wait_heartbeat(timeout=20) is not None  # (signed frames are readable without a key)
    r0 = s.ap.unsigned_rejected
    # When the client sends ARM, DO_SET_MODE OFFBOARD, SET_ACTUATOR_CONTROL_TARGET and PARAM_SET
    _send_the_four(s.conn.mav)
    # Then none has any effect (no COMMAND_ACK, no PARAM_VALUE, parameter, mode and arming unchanged)
    # and the refused frames are counted
    _assert_no_effect(s, r0)
    assert s.ap.unsigned_rejected >= r0 + 4


def test_client_with_the_wrong_key_has_no_effect_on_a_signed_sitl(signed_sitl):
    # Given a signed SITL and a client that signs with another key (its receiving side keeps no key, so
    # it would see any answer)
    s = signed_sitl()
    assert s.conn.wait_heartbeat(timeout=20) is not None
    signer = M.MAVLink(s.conn, srcSystem=255, srcComponent=190)
    enable_signing(signer, WRONG_KEY, sign_outgoing=True)
    r0 = s.ap.unsigned_rejected
    # When it sends the same four messages
    _send_the_four(signer)
    # Then none has any effect, and they are counted as badly signed
    _assert_no_effect(s, r0)


def test_each_badly_signed_frame_is_counted_once(signed_sitl):
    # Given a signed SITL and a client with the wrong key
    s = signed_sitl()
    assert s.conn.wait_heartbeat(timeout=20) is not None
    signer = M.MAVLink(s.conn, srcSystem=255, srcComponent=190)
    enable_signing(signer, WRONG_KEY, sign_outgoing=True)
    r0 = s.ap.unsigned_rejected
    # When it sends four frames
    _send_the_four(signer)
    s.settle(lambda: s.ap.unsigned_rejected >= r0 + 4)
    # Then the SITL counts four refused frames (pymavlink counts a bad signature twice internally)
    assert s.ap.unsigned_rejected - r0 == 4


def test_client_with_the_right_key_is_obeyed(signed_sitl):
    # Given a signed SITL and a client signing with the same key (enable_signing on conn.mav)
    s = signed_sitl()
    assert s.conn.wait_heartbeat(timeout=20) is not None
    enable_signing(s.conn.mav, KEY, sign_outgoing=True)
    ap = s.ap
    # When it arms (in Hold), sends a setpoint, asks for OFFBOARD and writes COM_OF_LOSS_T
    _send_the_four(s.conn.mav)
    s.settle(lambda: ap.params["COM_OF_LOSS_T"] == 2.5)
    msgs = s.drain()
    # Then both commands are acknowledged as accepted, the parameter is echoed and changed, and the
    # vehicle is armed in OFFBOARD; the signed client verified every answer it read
    acks = {m.command: m.result for m in msgs if m.get_type() == "COMMAND_ACK"}
    assert acks == {M.MAV_CMD_COMPONENT_ARM_DISARM: M.MAV_RESULT_ACCEPTED,
                    M.MAV_CMD_DO_SET_MODE: M.MAV_RESULT_ACCEPTED}
    pv = [m for m in msgs if m.get_type() == "PARAM_VALUE"]
    assert len(pv) == 1 and pv[0].param_id == "COM_OF_LOSS_T" and pv[0].param_value == pytest.approx(2.5)
    assert ap.commander.armed and ap.commander.main == Main.OFFBOARD
    assert ap.unsigned_rejected == 0
    assert s.conn.mav.signing.goodsig_count >= 3 and s.conn.mav.signing.badsig_count == 0


# ---------------------------------------------------------------------------- the offboard
@pytest.fixture(scope="module")
def signed_flight(tmp_path_factory):
    """step_z flown in lockstep with the key on both sides: (outcome, SITL, tlog)."""
    s = SignedSitl(KEY, STEP_Z, client=False).start()
    tlog = tmp_path_factory.mktemp("signed") / "signed.tlog"
    try:
        out = fly_mission(STEP_Z, "afxtdobc", PROFILE, FlyOptions(), s.url, tlog, signing_key=KEY)
    finally:
        s.close()
    assert not s.errors
    return out, s, tlog


@pytest.mark.slow
def test_offboard_with_the_key_flies_step_z_on_a_signed_sitl(signed_flight):
    # Given a signed lockstep SITL serving step_z and the offboard with the same key
    # When it flies the mission (runner.fly(..., signing_key=key))
    out, s, tlog = signed_flight
    # Then the flight is normal: complete, nothing refused (no signature, no setpoint), 2 m reached, landed
    # (a resend of an answer is signed anew, and a server with a live peer never repeats a tick, so
    # not even a replay is ever refused)
    assert out.completed and out.invalid_ticks == 0
    assert s.ap.unsigned_rejected == 0 and out.unsigned_rejected == 0
    assert s.ap.counters.setpoints_rejected == 0
    assert not s.ap.commander.armed and s.ap.commander.landed
    rec = flight_from_tlog(tlog)
    assert len(rec) == round(STEP_Z.duration / STEP_Z.control_dt)
    assert abs(rec.pos[-1, 2] - 2.0) < 0.05
    # and the frames it sent and received were signed
    c = read_tlog(tlog)
    assert c.stats.signed > 0.9 * len(c)


@pytest.mark.timeout(60)
def test_offboard_with_a_key_ignores_an_unsigned_autopilot(signed_sitl):
    # Given an unsigned lockstep SITL, and the offboard with a signing key listening where it sends
    s = signed_sitl(key=None, client=False)
    ep = endpoint_from_url(s.url)  # (listening before the SITL's boot heartbeat)
    s.start()
    try:
        client = OffboardClient(ep, signing_key=KEY)
        flight = OffboardFlight(HOVER, make_controller("afxtdobc", HOVER.airframe, PROFILE), client,
                                FlyOptions(connect_timeout=1.0))
        # When it tries to fly
        t0 = time.monotonic()
        with pytest.raises(FlightError, match="heartbeat"):
            flight.run()
        # Then it gives up, not before the connect timeout (exactly when: on a fake clock in
        # tests/unit/offboard/test_flight_timeouts.py): the autopilot's unsigned heartbeats were refused
        assert time.monotonic() - t0 >= 1.0
        assert client.heartbeat is None
        assert client.unsigned_rejected >= 1
    finally:
        ep.close()


@pytest.mark.slow
def test_fxt_run_with_a_signing_key_exits_zero(tmp_path):
    # Given a passphrase key file
    key = tmp_path / "key.txt"
    key.write_text("fxt fault tests passphrase\n")
    # When `fxt run missions/step_z.toml --signing-key K` flies the mission (two processes, lockstep)
    r = fxt("run", "missions/step_z.toml", "--signing-key", str(key), "--json", str(tmp_path / "m.json"), "-q",
            timeout=120)
    # Then it exits 0 and prints the metrics table, without a traceback
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    assert "afxtdobc" in r.stdout and (tmp_path / "m.json").exists()


# ------------------------------------------------------------------------------- key files
def test_a_32_byte_key_file_is_the_key_itself(tmp_path):
    # Given a file of exactly 32 bytes (including bytes that are not text)
    raw = bytes(range(200, 232))
    p = tmp_path / "raw.key"
    p.write_bytes(raw)
    # When it is loaded
    # Then the key is those bytes, as they are
    assert load_key(p) == raw


def test_a_passphrase_file_is_hashed_with_sha256(tmp_path):
    # Given a passphrase file with a trailing newline (as an editor saves it)
    p = tmp_path / "pass.key"
    p.write_text("correct horse battery staple\n")
    # When it is loaded
    # Then the key is SHA-256 of the passphrase without the surrounding whitespace (MAVProxy's rule)
    assert load_key(p) == hashlib.sha256(b"correct horse battery staple").digest()


@pytest.mark.parametrize("content", [b"", b"\n", b"   \t \n"])
def test_an_empty_key_file_is_a_clear_error(tmp_path, content):
    # Given an empty (or whitespace-only) key file
    p = tmp_path / "empty.key"
    p.write_bytes(content)
    # When it is loaded
    # Then a SigningError names the file and says it is empty
    with pytest.raises(SigningError, match="empty") as exc:
        load_key(p)
    assert str(p) in str(exc.value)


def test_a_binary_key_file_of_the_wrong_size_is_a_clear_error(tmp_path):
    # Given a 16-byte binary key file (e.g. a truncated raw key)
    p = tmp_path / "short.key"
    p.write_bytes(b"\xff\xfe" + bytes(14))
    # When it is loaded
    # Then a SigningError names the file
    with pytest.raises(SigningError) as exc:
        load_key(p)
    assert str(p) in str(exc.value)


def _sitl_with_key(key_path: Path) -> object:
    p_sitl, p_remote = free_udp_ports(2)
    return fxt("sitl", str(MISSIONS / "hover.toml"), "--port", str(p_sitl), "--remote-port", str(p_remote),
               "--no-gcs", "-q", "--duration", "0.1", "--signing-key", str(key_path), timeout=60)


def test_fxt_sitl_with_a_missing_key_file_exits_2_with_one_line(tmp_path):
    # Given a key path that does not exist
    missing = Path("/nonexistent") / "fxt-signing.key"
    # When `fxt sitl --signing-key /nonexistent/...` starts
    r = _sitl_with_key(missing)
    # Then it exits 2 with one error line naming the file, and no traceback
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = stderr_lines(r.stderr)
    assert len(lines) == 1 and str(missing) in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_fxt_sitl_with_a_binary_key_file_of_the_wrong_size_exits_2_with_one_line(tmp_path):
    # Given a 16-byte binary key file
    p = tmp_path / "short.key"
    p.write_bytes(b"\xff\xfe" + bytes(14))
    # When `fxt sitl --signing-key` is given it
    r = _sitl_with_key(p)
    # Then it exits 2 with one line naming the file
    assert r.returncode == 2, (r.returncode, r.stderr[-500:])
    lines = stderr_lines(r.stderr)
    assert len(lines) == 1 and str(p) in lines[0]


# ------------------------------------------------------------------ lockstep resend under signing
class _DropOneAnswer(MemoryPipe):
    """The offboard's end of an in-memory link to a lockstep SITL stepped in this thread. The answer
    to the tick at ``drop_us`` is lost once; a SITL that gets no answer says the tick again (its
    ``publish_tick_state`` resend, as SitlServer.run does after RESEND_S of silence)."""

    def __init__(self, drop_us: int):
        super().__init__()
        self.drop_us = drop_us
        self.dropped = False
        self.srv: SitlServer | None = None
        self._stalls = 0

    def send(self, data: bytes) -> None:
        if (not self.dropped and data[0] == 0xFD and data[7] == M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET
                and self.srv is not None and self.srv.ap.streams.last_tick_us == self.drop_us):
            self.dropped = True
            return
        super().send(data)

    def recv_all(self, limit: int = 10000) -> list[bytes]:
        if self.srv is not None:
            if self.srv.try_advance():
                self._stalls = 0
            else:
                self._stalls += 1
                if self.dropped and self._stalls % 5 == 0:
                    self.srv.ap.publish_tick_state(self.srv.sim_time)
        return super().recv_all(limit)


def _fly_dropping_one_answer(tmp_path: Path, key: bytes | None):
    src = (MISSIONS / "hover.toml").read_text()
    short = tmp_path / "hover_short.toml"
    short.write_text(src.replace("duration = 10.0", "duration = 1.0").replace("window = [0.0, 10.0]",
                                                                              "window = [0.0, 1.0]"))
    mission = load_mission(short)
    sitl_end, off_end = MemoryPipe(), _DropOneAnswer(drop_us=400_000)
    sitl_end.other, off_end.other = off_end, sitl_end
    srv = SitlServer(mission.vehicle, [("offboard", sitl_end)], lockstep=True, signing_key=key)
    off_end.srv = srv
    client = OffboardClient(off_end, signing_key=key)
    flight = OffboardFlight(mission, make_controller("afxtdobc", mission.airframe, PROFILE), client,
                            FlyOptions(link_timeout=1.0))
    srv.start()
    out = flight.run()
    return out, off_end, srv


def test_lost_lockstep_answer_is_recovered_by_the_resend_without_signing(tmp_path):
    # Given an unsigned lockstep flight whose answer to the tick at 0.4 s is lost on the link
    # When the SITL says that tick again
    out, pipe, _srv = _fly_dropping_one_answer(tmp_path, None)
    # Then the offboard's resend answers it and the flight completes
    assert pipe.dropped and out.completed


def test_lost_lockstep_answer_is_recovered_by_the_resend_with_signing(tmp_path):
    # Given the same flight with signing on both sides
    # When the SITL says the tick again
    out, pipe, srv = _fly_dropping_one_answer(tmp_path, KEY)
    # Then the offboard's resend (signed anew) answers it
    assert pipe.dropped and out.completed
    assert srv.ap.unsigned_rejected == 0
