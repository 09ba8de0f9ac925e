"""The SITL server (sitl/autopilot/server.py) over real UDP sockets on 127.0.0.1, talked to the way a newcomer
would: a stock pymavlink ``mavutil`` connection (wait_heartbeat, recv_match, *_send). Both clocks:
real time (with a speed factor) and lockstep (simulated time advances only when the offboard echoes
the tick's ODOMETRY.time_usec), including the lockstep peer timeout and its offboard-loss failover.

Servers run in daemon threads (``run()``), or are stepped from the test thread with ``start()`` +
``try_advance()`` for deterministic lockstep checks. Every wait is a poll loop with a deadline, and
the deadlines are hang guards only: nothing here asserts a wall-clock rate or latency (the pacing
rules are checked on a fake clock in tests/unit/sitl/test_server_pacing.py)."""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.px4 import AutoSub, Main, custom_mode, decode_param_value
from fxt_offboard.mavlink.transport import UdpEndpoint, free_udp_ports
from fxt_offboard.mission import load_mission
from sitl.autopilot.parameters import PARAM_SPECS, ParamStore
from sitl.autopilot.server import SitlServer

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
HOVER = load_mission(MISSIONS / "hover.toml")
DT_US = int(round(HOVER.control_dt * 1e6))  # 4000 us
HOVER_CTRL = HOVER.airframe.hover_omega / HOVER.airframe.omega_max  # 0.6206
HOLD = custom_mode(Main.AUTO, AutoSub.LOITER)
OFFBOARD = custom_mode(Main.OFFBOARD, 0)


class Served:
    """A SITL server on loopback UDP and a newcomer's pymavlink client bound where it sends."""

    def __init__(self, lockstep: bool, speed: float = 1.0, params: dict | None = None, thread: bool = True):
        p_sitl, p_client = free_udp_ports(2)
        # the client listens first, so the server's very first datagrams (boot heartbeat) arrive
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{p_client}", source_system=255)
        self.ep = UdpEndpoint(("127.0.0.1", p_sitl), ("127.0.0.1", p_client))
        self.srv = SitlServer(HOVER.vehicle, [("offboard", self.ep)], lockstep=lockstep, realtime_rate=speed,
                              params=ParamStore(params) if params else None)
        self.errors: list[BaseException] = []
        self.thread = None
        if thread:
            self.thread = threading.Thread(target=self._run, daemon=True, name="sitl")
            self.thread.start()

    def _run(self) -> None:
        try:
            self.srv.run()
        except BaseException as exc:  # noqa: BLE001 -- kept for the test to report, whatever it is
            self.errors.append(exc)

    @property
    def alive(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    def close(self) -> None:
        self.srv.stop()
        if self.thread is not None:
            self.thread.join(timeout=5)
        self.srv.close()
        self.conn.close()

    # --- newcomer-style helpers
    def recv(self, type_, timeout: float = 10.0):  # (a hang guard: returns as soon as one arrives)
        return self.conn.recv_match(type=type_, blocking=True, timeout=timeout)

    def answer(self, time_usec: int, controls=(HOVER_CTRL,) * 4) -> None:
        self.conn.mav.set_actuator_control_target_send(time_usec, 0, 1, 1, list(controls) + [0.0] * 4)

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)


@pytest.fixture
def serve() -> Iterator:
    made: list[Served] = []

    def make(**kw) -> Served:
        s = Served(**kw)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()
        assert not s.thread or not s.thread.is_alive(), "server thread did not stop"
        assert not s.errors, f"server thread raised {s.errors!r}"


def _collect_n(conn, types, n: int, timeout: float = 30.0) -> list:
    """The next ``n`` messages of ``types`` (fewer only if ``timeout`` s of wall time pass: a hang guard)."""
    out = []
    end = time.monotonic() + timeout
    while len(out) < n and (rem := end - time.monotonic()) > 0:
        m = conn.recv_match(type=types, blocking=True, timeout=min(rem, 0.5))
        if m is not None:
            out.append(m)
    return out


def _collect(conn, types, seconds: float) -> list:
    """Every message of ``types`` arriving within ``seconds`` of wall time."""
    out = []
    end = time.monotonic() + seconds
    while (rem := end - time.monotonic()) > 0:
        m = conn.recv_match(type=types, blocking=True, timeout=min(rem, 0.1))
        if m is not None:
            out.append(m)
    return out


# --------------------------------------------------------------------------- newcomer, real time
def test_newcomer_client_connects_and_reads_telemetry_and_parameters(serve):
    # Given a real-time SITL on loopback and a plain pymavlink udpin client on its remote port
    s = serve(lockstep=False)
    conn = s.conn
    # When the client waits for a heartbeat
    hb = conn.wait_heartbeat(timeout=20)
    # Then it sees a PX4 quadrotor autopilot (1/1) in Hold
    assert hb is not None
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert (hb.type, hb.autopilot, hb.custom_mode) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, HOLD)
    # and the standard telemetry streams arrive
    att = s.recv("ATTITUDE")
    odo = s.recv("ODOMETRY")
    sys_st = s.recv("SYS_STATUS")
    ext = s.recv("EXTENDED_SYS_STATE")
    assert None not in (att, odo, sys_st, ext)
    assert odo.z == pytest.approx(-1.0, abs=1e-6)  # 1 m up, NED
    assert (odo.frame_id, odo.child_frame_id) == (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD)
    assert sys_st.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    # When it downloads the parameter list
    conn.mav.param_request_list_send(1, 1)
    params: dict[str, object] = {}
    end = time.monotonic() + 30
    while time.monotonic() < end and len(params) < len(PARAM_SPECS):
        pv = s.recv("PARAM_VALUE", timeout=0.5)
        if pv is not None:
            params[pv.param_id] = pv
    # Then every parameter arrives, with the count and the documented defaults
    assert set(params) == {p.name for p in PARAM_SPECS}
    assert {pv.param_count for pv in params.values()} == {len(PARAM_SPECS)}
    assert params["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)
    assert decode_param_value(params["SIM_LOCKSTEP"].param_value, params["SIM_LOCKSTEP"].param_type) == 0
    # When it sets a parameter
    conn.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 0.5, M.MAV_PARAM_TYPE_REAL32)
    pv = s.recv("PARAM_VALUE")
    # Then the new value is echoed
    assert (pv.param_id, pv.param_value) == ("COM_OF_LOSS_T", 0.5)


def test_newcomer_commands_are_acknowledged_over_udp(serve):
    # Given a real-time SITL and a client that saw its heartbeat
    s = serve(lockstep=False)
    assert s.conn.wait_heartbeat(timeout=20) is not None
    # When the client asks for ATTITUDE at 10 Hz, then switches to AUTO.LAND
    s.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100000)
    ack1 = s.recv("COMMAND_ACK")
    s.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.AUTO, AutoSub.LAND)
    seen = []
    end = time.monotonic() + 10
    while time.monotonic() < end and not any(m.get_type() == "COMMAND_ACK" for m in seen):
        m = s.conn.recv_match(type=["COMMAND_ACK", "HEARTBEAT"], blocking=True, timeout=0.2)
        if m is not None:
            seen.append(m)
    # Then both are accepted, addressed to the client (255), and a heartbeat shows the mode at once
    ack2 = seen[-1]
    assert (ack1.command, ack1.result) == (M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_RESULT_ACCEPTED)
    assert (ack2.get_type(), ack2.command, ack2.result) == ("COMMAND_ACK", M.MAV_CMD_DO_SET_MODE,
                                                            M.MAV_RESULT_ACCEPTED)
    assert ack1.target_system == ack2.target_system == 255
    hbs = [m for m in seen if m.get_type() == "HEARTBEAT"]
    assert hbs and hbs[-1].custom_mode == custom_mode(Main.AUTO, AutoSub.LAND)
    # and the ATTITUDE stream slowed to 10 Hz: consecutive time_boot_ms (simulated time, whatever the
    # machine's load) are 100 ms apart (the first one after the ack may still be on the old schedule)
    att = _collect_n(s.conn, "ATTITUDE", 6)
    gaps = [b.time_boot_ms - a.time_boot_ms for a, b in itertools.pairwise(att[1:])]
    assert len(gaps) == 4 and all(99 <= g <= 101 for g in gaps), gaps


def test_autopilot_version_request_is_answered_and_the_server_survives(serve):
    # Given a real-time SITL and a client that saw its heartbeat
    s = serve(lockstep=False)
    assert s.conn.wait_heartbeat(timeout=20) is not None
    # When the client requests AUTOPILOT_VERSION, as MAVSDK and QGroundControl do right after connecting
    s.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    ver = s.recv("AUTOPILOT_VERSION")
    # Then the version arrives and the SITL keeps serving (its streams go on: ATTITUDE at 100 Hz)
    assert ver is not None
    assert s.recv("ATTITUDE") is not None
    assert s.alive and not s.errors


def test_home_position_request_is_answered_over_udp(serve):
    # Given a real-time SITL
    s = serve(lockstep=False)
    assert s.conn.wait_heartbeat(timeout=20) is not None
    # When HOME_POSITION is requested (MAVSDK's second request on connect)
    s.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    home = s.recv("HOME_POSITION")
    # Then it is PX4 SITL's default home
    assert home is not None and home.latitude == pytest.approx(473977420, abs=20)


def test_realtime_speed_factor_is_the_sim_speed_parameter(serve):
    # Given a real-time SITL at --speed 10 (the pacing itself, simulated time = 10 x clock time, is
    # checked on a fake clock: tests/unit/sitl/test_server_pacing.py)
    s = serve(lockstep=False, speed=10.0)
    assert s.conn.wait_heartbeat(timeout=20) is not None
    # When the client reads SIM_SPEED
    s.conn.mav.param_request_read_send(1, 1, b"SIM_SPEED", -1)
    # Then it reads 10 (read-only), and the simulation is running (ODOMETRY time moves on)
    assert s.recv("PARAM_VALUE").param_value == pytest.approx(10.0)
    odos = _collect_n(s.conn, "ODOMETRY", 3)
    assert len(odos) == 3 and odos[0].time_usec < odos[1].time_usec < odos[2].time_usec


# --------------------------------------------------------------------------------------- lockstep
def test_lockstep_does_not_advance_while_the_client_only_listens(serve):
    # Given a lockstep SITL and a client that never answers a tick
    s = serve(lockstep=True)
    # When the client listens until it has seen the boot heartbeat and a repeat (the cadence, one per
    # clock second, is checked on a fake clock: tests/unit/sitl/test_server_pacing.py)
    msgs = []
    while not all(sum(m.get_type() == t for m in msgs) >= 2 for t in ("HEARTBEAT", "ODOMETRY")):
        m = s.conn.recv_match(type=["HEARTBEAT", "ODOMETRY"], blocking=True, timeout=10)
        assert m is not None, "the paused SITL went silent"
        msgs.append(m)
    odos = [m for m in msgs if m.get_type() == "ODOMETRY"]
    # Then the heartbeat keeps coming (boot + repeat) and simulated time stays at 0: every ODOMETRY is
    # the t = 0 tick (the boot state and its repeat), and no tick ran
    assert len(odos) >= 2 and {o.time_usec for o in odos} == {0}
    assert s.srv.stats.ticks == 0 and s.srv.sim_time == 0.0
    # and it is still ready to talk: a parameter read is answered at once, whatever the tick
    s.conn.mav.param_request_read_send(1, 1, b"SIM_LOCKSTEP", -1)
    pv = s.recv("PARAM_VALUE")
    assert (pv.param_id, decode_param_value(pv.param_value, pv.param_type)) == ("SIM_LOCKSTEP", 1.0)


def _advance(srv: SitlServer, timeout: float = 10.0) -> bool:
    """Poll a manually stepped server until it advances one tick (True) or ``timeout`` passes."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if srv.try_advance():
            return True
    return False


def test_lockstep_advances_exactly_one_control_period_per_echoed_answer(serve):
    # Given a lockstep SITL stepped from this thread (start + try_advance) and a pymavlink client
    s = serve(lockstep=True, thread=False)
    srv = s.srv
    srv.start()
    odo = s.recv("ODOMETRY")
    assert odo is not None and odo.time_usec == 0
    # When nothing is answered, polling does not advance it
    assert not any(srv.try_advance() for _ in range(20))
    times = [odo.time_usec]
    for k in range(1, 41):
        # When the client answers the tick, echoing its time_usec
        s.answer(odo.time_usec)
        # Then the server advances exactly one tick (and not a second one on the same answer)
        assert _advance(srv), f"tick {k} not advanced"
        assert not srv.try_advance()
        odo = s.recv("ODOMETRY")
        assert odo is not None
        times.append(odo.time_usec)
    # and each tick's ODOMETRY is exactly one control period (4 ms) after the previous one
    assert [b - a for a, b in itertools.pairwise(times)] == [DT_US] * 40
    assert srv.stats.ticks == 40
    assert srv.sim_time == 40 * HOVER.control_dt


def test_lockstep_ignores_answers_that_echo_another_tick(serve):
    # Given a lockstep SITL stepped from this thread, advanced to its second tick (t = 4 ms)
    s = serve(lockstep=True, thread=False)
    srv = s.srv
    srv.start()
    assert s.recv("ODOMETRY").time_usec == 0
    s.answer(0)
    assert _advance(srv)
    assert s.recv("ODOMETRY").time_usec == DT_US
    # When the client sends a late duplicate of its answer to t = 0
    c = srv.ap.counters
    before = c.setpoints + c.setpoints_stale
    s.answer(0)
    end = time.monotonic() + 10
    while c.setpoints + c.setpoints_stale == before and time.monotonic() < end:
        assert not srv.try_advance()
    # Then it arrived but does not answer the current tick: time stands still
    assert c.setpoints + c.setpoints_stale == before + 1
    assert not srv.try_advance() and srv.stats.ticks == 1
    # When the correct echo follows
    s.answer(DT_US)
    # Then it advances
    assert _advance(srv)
    assert srv.stats.ticks == 2


def test_lockstep_attitude_target_answers_with_milliseconds(serve):
    # Given a lockstep SITL stepped from this thread
    s = serve(lockstep=True, thread=False)
    srv = s.srv
    srv.start()
    odo = s.recv("ODOMETRY")
    for _ in range(10):
        # When the client answers with SET_ATTITUDE_TARGET, time_boot_ms = time_usec / 1000
        s.conn.mav.set_attitude_target_send(odo.time_usec // 1000, 1, 1, M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
                                            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5)
        # Then each answer advances one tick
        assert _advance(srv)
        nxt = s.recv("ODOMETRY")
        assert nxt.time_usec == odo.time_usec + DT_US
        odo = nxt
    assert srv.stats.ticks == 10


def test_lockstep_runs_as_fast_as_the_client_answers(serve):
    # Given a lockstep SITL running in its own thread
    s = serve(lockstep=True)
    # When the client answers 250 ticks (1 s of simulated time) as fast as it can
    odo = s.recv("ODOMETRY")
    last = odo.time_usec
    while last < 250 * DT_US:
        s.answer(last)
        odo = s.recv("ODOMETRY")
        assert odo is not None, f"no tick after {last} us"
        assert odo.time_usec in (last, last + DT_US)  # a paused repeat, or the next tick
        last = odo.time_usec
    # Then simulated time reached exactly 1 s, tick by tick (speed is for benchmarks/bench_mavlink.py)
    assert last == 250 * DT_US
    assert s.srv.stats.ticks == 250


def _answer_ticks(s: Served, n: int, odo) -> object:
    """Answer ``n`` ticks through the client, handling whatever else arrives; returns the last ODOMETRY."""
    for _ in range(n):
        s.answer(odo.time_usec)
        nxt = s.recv("ODOMETRY")
        assert nxt is not None
        odo = nxt
    return odo


def _request(s: Served, odo, cmd: int, *params: float):
    """Send a command while keeping the lockstep going; returns (ack, last ODOMETRY)."""
    s.command(cmd, *params)
    end = time.monotonic() + 10
    while time.monotonic() < end:
        s.answer(odo.time_usec)
        m = s.conn.recv_match(type=["ODOMETRY", "COMMAND_ACK"], blocking=True, timeout=1)
        if m is None:
            continue
        if m.get_type() == "COMMAND_ACK" and m.command == cmd:
            return m, odo
        if m.get_type() == "ODOMETRY":
            odo = m
    raise AssertionError(f"no ack for command {cmd}")


@pytest.mark.slow
def test_lockstep_peer_timeout_free_runs_and_fails_over_to_hold(serve):
    # Given a lockstep SITL with SIM_LS_TIMEOUT 1 s (wall: long enough that a client stalled by a loaded
    # machine is not taken for dead) and COM_OF_LOSS_T 0.3 s (sim); the timing itself is checked on a
    # fake clock (tests/unit/sitl/test_server_pacing.py)
    s = serve(lockstep=True, params={"SIM_LS_TIMEOUT": 1.0, "COM_OF_LOSS_T": 0.3})
    odo = s.recv("ODOMETRY")
    # and a client that answers ticks, switches to OFFBOARD and arms
    odo = _answer_ticks(s, 10, odo)
    ack, odo = _request(s, odo, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.OFFBOARD, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    ack, odo = _request(s, odo, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    odo = _answer_ticks(s, 25, odo)
    t_silent = odo.time_usec
    assert s.srv.stats.peer_timeouts == 0 and not s.srv.free_running
    # When the client goes silent (keeps listening only; the deadline is a hang guard)
    end = time.monotonic() + 30
    hold_hb = texts = None
    times = []
    while time.monotonic() < end and hold_hb is None:
        m = s.conn.recv_match(type=["HEARTBEAT", "ODOMETRY", "STATUSTEXT"], blocking=True, timeout=0.1)
        if m is None:
            continue
        if m.get_type() == "ODOMETRY":
            times.append(m.time_usec)
        elif m.get_type() == "STATUSTEXT" and "offboard" in m.text.lower():
            texts = m
        elif m.get_type() == "HEARTBEAT" and m.custom_mode == HOLD:
            hold_hb = m
    # Then after SIM_LS_TIMEOUT the server free-runs in real time (sim time moves without answers) ...
    assert s.srv.stats.peer_timeouts == 1 and s.srv.free_running
    assert times and max(times) > t_silent + 50 * DT_US
    # ... and the offboard-loss failsafe switches to Hold, with a STATUSTEXT, still armed
    assert hold_hb is not None, "no heartbeat in Hold after the peer went silent"
    assert texts is not None and texts.severity == M.MAV_SEVERITY_CRITICAL
    assert hold_hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert s.srv.ap.commander.failsafe
    hb = s.recv("HEARTBEAT", timeout=10)
    assert hb is not None and hb.custom_mode == HOLD and hb.system_status == M.MAV_STATE_CRITICAL


def test_lockstep_resumes_when_a_silent_peer_answers_again(serve):
    # Given a lockstep SITL (SIM_LS_TIMEOUT 1 s, see above) whose client answered 10 ticks, then went silent
    s = serve(lockstep=True, params={"SIM_LS_TIMEOUT": 1.0})
    odo = _answer_ticks(s, 10, s.recv("ODOMETRY"))
    end = time.monotonic() + 30  # (hang guards, here and below)
    while not s.srv.free_running and time.monotonic() < end:
        s.recv("ODOMETRY", timeout=0.1)
    assert s.srv.free_running and s.srv.stats.peer_timeouts == 1
    # When the client answers every tick's ODOMETRY again (until an answer lands within its tick: the
    # server free-runs a tick every 4 ms meanwhile)
    end = time.monotonic() + 30
    while s.srv.free_running and time.monotonic() < end:
        odo = s.recv("ODOMETRY", timeout=0.5)
        if odo is not None:
            s.answer(odo.time_usec)
    # Then the server returns to lockstep (docs/mavlink.md: "returns to lockstep when answers resume")
    assert not s.srv.free_running
    assert s.srv.stats.peer_timeouts == 1


def test_lockstep_never_times_out_before_a_peer_has_answered(serve):
    # Given a lockstep SITL with a very short SIM_LS_TIMEOUT and nobody answering
    s = serve(lockstep=True, params={"SIM_LS_TIMEOUT": 0.05})
    # When 0.5 s of wall time pass
    _collect(s.conn, "HEARTBEAT", 0.5)
    # Then it still waits for the first answer: no timeout, no free-running, no ticks
    assert s.srv.stats.peer_timeouts == 0 and not s.srv.free_running and s.srv.stats.ticks == 0
