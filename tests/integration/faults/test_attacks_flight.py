"""Attacks and takeovers during a flight: a spoofer at the offboard's port, a ground station that
switches to Hold (in flight and while landing), stalls of either process, a full disk under the
tlog, and out-of-range safety parameters. Lockstep flights of step_z with the SITL in a daemon thread
on loopback UDP; stalls on a fake clock (docs/faults.md, "Attacks and takeovers")."""

from __future__ import annotations

import argparse
import shutil
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog
from fxt_offboard.base.clock import FakeClock
from fxt_offboard.cli import run as run_cli
from fxt_offboard.control.controllers import make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.px4 import SIM_EPOCH_US, AutoSub, Main, encode_param_value
from fxt_offboard.mavlink.tlog import TlogWriter, read_tlog
from fxt_offboard.mavlink.transport import MemoryPipe, UdpEndpoint, endpoint_from_url, free_udp_ports
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.client import OffboardClient
from fxt_offboard.offboard.flight import FlightError, FlyOptions, OffboardFlight, fly_mission
from fxt_offboard.offboard.pilot import TAKEN_OVER_EXIT
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.server import SitlServer, build_vehicle

from fault_helpers import MISSIONS

STEP_Z = load_mission(MISSIONS / "step_z.toml")
HOVER = load_mission(MISSIONS / "hover.toml")
PROFILE = load_profile("recommended")
LOITER = (Main.AUTO, AutoSub.LOITER)

pytestmark = pytest.mark.timeout(120)


class Rig:
    """A lockstep SITL with an offboard and a GCS link on loopback, served by a daemon thread."""

    def __init__(self, mission=STEP_Z):
        self.p_sitl, self.p_off, self.p_gcs, self.p_gcs_remote = free_udp_ports(4)
        eps = [("offboard", UdpEndpoint(("127.0.0.1", self.p_sitl), ("127.0.0.1", self.p_off))),
               ("gcs", UdpEndpoint(("127.0.0.1", self.p_gcs), ("127.0.0.1", self.p_gcs_remote)))]
        self.srv = SitlServer(mission.vehicle, eps, lockstep=True)
        self.gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs.bind(("127.0.0.1", self.p_gcs_remote))
        self.gcs_enc = M.MAVLink(None, 255, 190)
        self.thread = threading.Thread(target=self.srv.run, daemon=True, name="sitl")

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.p_off}"

    def __enter__(self) -> Rig:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.srv.stop()
        self.thread.join(timeout=5)
        self.srv.close()
        self.gcs.close()

    def gcs_hold_when(self, pred) -> threading.Thread:
        """A GCS thread that switches to Hold (AUTO.LOITER) once ``pred(server)`` holds."""
        def go() -> None:
            end = time.monotonic() + 60
            while not pred(self.srv) and time.monotonic() < end:
                time.sleep(0.001)
            msg = self.gcs_enc.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                   Main.AUTO, AutoSub.LOITER, 0, 0, 0, 0)
            self.gcs.sendto(bytes(msg.pack(self.gcs_enc)), ("127.0.0.1", self.p_gcs))
        th = threading.Thread(target=go, daemon=True)
        th.start()
        return th


def _fly(rig: Rig, tlog: Path, **opts):
    ep = endpoint_from_url(rig.url)
    try:
        with TlogWriter(tlog) as w:
            client = OffboardClient(ep, tlog=w)
            flight = OffboardFlight(STEP_Z, make_controller("afxtdobc", STEP_Z.airframe, PROFILE), client,
                                    FlyOptions(**opts))
            return flight.run(), client, ep.strangers
    finally:
        ep.close()


def _commands_sent_after(tlog: Path, t_s: float) -> list[int]:
    """MAV_CMD of every COMMAND_LONG the offboard (1/191) logged at or after simulated time ``t_s``."""
    a = read_tlog(tlog).arrays("COMMAND_LONG", sysid=1, compid=191)
    t = (a["_time_us"] - SIM_EPOCH_US) * 1e-6  # lockstep tlogs are stamped with simulated time
    return [int(c) for c, ti in zip(a["command"], t) if ti >= t_s]


# ----------------------------------------------------------------------------- spoofed state
@pytest.mark.slow
def test_a_spoofer_at_the_offboards_port_moves_nothing(tmp_path):
    # Given a lockstep flight of step_z, and a second local process that sends HEARTBEAT and ODOMETRY
    # as 1/1 to the offboard's port, each stamped 10 ms ahead of the real stream and 430 m up
    tlog = tmp_path / "spoofed.tlog"
    stop = threading.Event()
    with Rig() as rig:
        def spoof() -> None:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            enc = M.MAVLink(None, 1, 1)
            while rig.srv.sim_time < 0.5 and not stop.is_set():  # it joins a live link (the first talker
                time.sleep(0.001)  # is adopted, by design)
            while not stop.is_set():
                t_us = int(rig.srv.sim_time * 1e6) + 10_000
                for msg in (enc.heartbeat_encode(2, 12, 0, 0, 0), enc.odometry_encode(
                        t_us, 1, 12, 0.0, 0.0, -431.0, [1, 0, 0, 0], 0, 0, -5.0, 0, 0, 0, [0.0] * 21, [0.0] * 21)):
                    s.sendto(bytes(msg.pack(enc)), ("127.0.0.1", rig.p_off))
                time.sleep(0.0005)
            s.close()
        th = threading.Thread(target=spoof, daemon=True)
        th.start()
        try:
            # When the mission is flown
            out, _client, strangers = _fly(rig, tlog)
        finally:
            stop.set()
            th.join(timeout=5)
    # Then it completed; every spoofed datagram was dropped at the link as a stranger's
    assert out.completed and strangers > 100, (out, strangers)
    # and the vehicle stayed within 0.5 m of its reference once the 1 m step had settled (t >= 3 s)
    flog = flight_from_tlog(tlog)
    late = flog.t >= 3.0
    err = np.abs(flog.pos[late] - flog.pos_ref[late]).max()
    assert err < 0.5, err


# ----------------------------------------------------------------------------- the pilot takes over
def _let_the_sitl_fly_on(rig, sim_s: float, wall_timeout_s: float = 30.0) -> None:
    """Wait until the SITL has flown ``sim_s`` more of simulated time (its lockstep waits for the
    offboard that let go, then free-runs), so what is checked next has had time to change."""
    t0, deadline = rig.srv.sim_time, time.monotonic() + wall_timeout_s
    while rig.srv.sim_time < t0 + sim_s:
        assert time.monotonic() < deadline, "the SITL stopped flying"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def hold_in_flight(tmp_path_factory):
    """step_z flown while a GCS switches to Hold at t = 4 s of simulated time."""
    tlog = tmp_path_factory.mktemp("takeover") / "held.tlog"
    with Rig() as rig:
        rig.gcs_hold_when(lambda srv: srv.sim_time >= 4.0)
        out, _client, _ = _fly(rig, tlog)
        t_out = rig.srv.sim_time
        _let_the_sitl_fly_on(rig, 1.0)  # Hold must stand while the vehicle flies on without the offboard
        mode = (rig.srv.ap.commander.main, rig.srv.ap.commander.sub)
        armed = rig.srv.ap.commander.armed
    return out, tlog, t_out, mode, armed


@pytest.mark.slow
def test_a_gcs_hold_in_flight_stands_and_the_offboard_lets_go(hold_in_flight):
    out, tlog, _t_out, mode, armed = hold_in_flight
    # Then the flight ended as taken over, naming the new mode, before the mission's end
    assert not out.completed and out.taken_over and "AUTO.LOITER" in out.reason, out
    assert 4.0 <= out.t_end < 5.0
    # and Hold stands (the vehicle armed in AUTO.LOITER), with no LAND or mode request from the offboard
    assert mode == LOITER and armed
    assert _commands_sent_after(tlog, 4.0) == []


@pytest.mark.slow
def test_a_gcs_hold_while_landing_is_not_undone(tmp_path):
    # Given step_z flown to its end, and a GCS that switches to Hold 1 s into the landing
    tlog = tmp_path / "land-held.tlog"
    with Rig() as rig:
        rig.gcs_hold_when(lambda srv: srv.sim_time >= STEP_Z.duration + 1.0)
        out, _, _ = _fly(rig, tlog)
        _let_the_sitl_fly_on(rig, 1.0)
        mode = (rig.srv.ap.commander.main, rig.srv.ap.commander.sub)
    # Then the offboard let go instead of sending LAND again, and Hold stands
    assert out.taken_over and not out.completed, out
    assert mode == LOITER
    assert M.MAV_CMD_NAV_LAND not in _commands_sent_after(tlog, STEP_Z.duration + 0.5)


@pytest.mark.slow
def test_fxt_run_does_not_score_a_taken_over_flight_as_complete(hold_in_flight, tmp_path, monkeypatch, capsys):
    # Given fxt run, whose offboard process exits TAKEN_OVER_EXIT with the tlog of the held flight
    src = hold_in_flight[1]

    def fake_run_both(mission_path, controller, profile, output, tlog, **kw):
        shutil.copy(src, tlog)
        return run_cli.RunResult(TAKEN_OVER_EXIT, tlog, 1.0, 0)

    monkeypatch.setattr(run_cli, "run_both", fake_run_both)
    args = argparse.Namespace(mission="step_z", controller="afxtdobc", profile="recommended", output="motors",
                              realtime=False, speed=1.0, quiet=True, signing_key=None, link_loss=0.0,
                              link_delay_ms=0.0, link_jitter_ms=0.0, link_duplicate=0.0, link_seed=1,
                              no_delay_comp=False, px4_only=False, on_loss="hold", json=tmp_path / "m.json",
                              tlog=tmp_path / "r.tlog", wide=False)
    # When it scores the flight
    rc = run_cli.run(args)
    # Then it exits TAKEN_OVER_EXIT, the table marks the flight incomplete and the JSON flags it
    out, err = capsys.readouterr()
    assert rc == TAKEN_OVER_EXIT
    assert "(incomplete)" in out and "taken from the offboard" in err
    import json
    run = json.loads((tmp_path / "m.json").read_text())["controllers"]["afxtdobc"]["run"]
    assert run["completed"] is False and run["taken_over"] is True


# ----------------------------------------------------------------------------- stalls
def test_a_stalled_realtime_sitl_drops_the_lost_time_instead_of_replaying_it():
    # Given a real-time SITL on a fake clock
    clock = FakeClock()
    a, _b = MemoryPipe.pair()
    srv = SitlServer(HOVER.vehicle, [("offboard", a)], lockstep=False, clock=clock)
    stalled: list[int] = []

    def stall_once() -> bool:  # (called between ticks)
        if srv.sim_time >= 0.2 - 1e-9 and not stalled:
            stalled.append(srv.stats.ticks)
            clock.advance(5.0)  # the process was stopped for 5 s (SIGSTOP)
        return False

    # When it is stopped for 5 s at 0.2 s of simulated time and then serves on to 0.3 s
    srv.run(until=stall_once, max_sim_time=0.3)
    # Then the 5 s were dropped and counted, not replayed: 25 more ticks, paced by the clock again
    assert srv.stats.stalls == 1 and srv.stats.lost_wall_s == pytest.approx(5.0, abs=0.01)
    assert srv.stats.ticks - stalled[0] == 25
    assert clock.now() == pytest.approx(5.0 + 0.3, abs=0.01)


def test_the_realtime_sitl_ticks_on_time_behind_a_slow_receive_queue():
    # Given a real-time SITL on a fake clock whose every datagram takes 1 ms to handle (a flood of
    # signed frames through pymavlink's parser), and 600 datagrams waiting on its link
    clock = FakeClock()
    a, b = MemoryPipe.pair()
    srv = SitlServer(HOVER.vehicle, [("gcs", a)], lockstep=False, clock=clock)
    handled = []
    receive = srv.ap.receive

    def slow_receive(link, data, now, wall=None):
        clock.advance(0.001)
        handled.append(clock.now())
        receive(link, data, now, wall)

    srv.ap.receive = slow_receive
    enc = M.MAVLink(None, 255, 190)
    for _ in range(600):
        b.send(bytes(enc.heartbeat_encode(6, 8, 0, 0, 0).pack(enc)))
    ticks: list[tuple[float, float]] = []
    # When it serves 1 s of simulated time
    srv.run(until=lambda: ticks.append((clock.now(), srv.sim_time)) and False, max_sim_time=1.0)
    # Then every tick came when due (within one datagram's handling), none was dropped as a stall,
    # and the queue was worked off between the ticks
    assert srv.stats.stalls == 0 and srv.stats.ticks == 250
    late = max(c - t for c, t in ticks if t > 0)
    assert late <= 0.001 + 1e-9, late
    assert len(handled) == 600 and handled[-1] < 1.0


def _rt_flight(clock: FakeClock, **opts) -> tuple[OffboardFlight, MemoryPipe]:
    a, b = MemoryPipe.pair()
    client = OffboardClient(b, clock=clock)
    flight = OffboardFlight(STEP_Z, make_controller("afxtdobc", STEP_Z.airframe, PROFILE), client,
                            FlyOptions(lockstep=False, **opts))
    return flight, a


def test_the_offboard_holds_on_a_stale_state_then_gives_up():
    # Given a real-time offboard whose last state came at t = 0 and whose last setpoint is known
    clock = FakeClock()
    flight, peer = _rt_flight(clock)
    flight.client.odometry, flight.client.odometry_wall = object(), 0.0
    flight._last_setpoint = lambda: b"\xfdheld"
    # Then a state 50 ms old is acted on; one 0.5 s old is held (the last setpoint sent again, no step)
    assert not flight._stale(0.05)
    assert flight._stale(0.5) and flight.guard.stale_holds == 1 and peer.inbox.pop() == b"\xfdheld"
    # and one older than state_timeout_s ends the flight cleanly
    with pytest.raises(FlightError, match="old"):
        flight._stale(1.5)


def test_the_offboard_skips_ticks_missed_in_its_own_stall():
    # Given a real-time offboard loop at tick k = 10 (4 ms period) that wakes 5 s late
    flight, _ = _rt_flight(FakeClock())
    dt = STEP_Z.control_dt
    # Then it goes on from the present tick instead of running 1,250 ticks back to back
    k = flight.guard.skip_missed(now=11 * dt + 5.0, t0=0.0, k=10, dt=dt)
    assert k + 1 == int((11 * dt + 5.0) / dt) and flight.guard.skipped_ticks == k - 10
    assert flight.guard.skip_missed(now=k * dt + dt * 1.5, t0=0.0, k=k, dt=dt) == k  # on time: nothing skipped


# ----------------------------------------------------------------------------- a full disk
def test_a_tlog_on_a_full_disk_stops_logging_without_raising():
    # Given a tlog writer on /dev/full that stops on a write error
    w = TlogWriter("/dev/full", flush_interval_s=0.01, disable_on_error=True, background=False)
    frame = bytes(M.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(M.MAVLink(None, 1, 1)))
    # When frames are written and flushed
    for _ in range(100):
        w.write(frame)
    w.flush()
    w.close()
    # Then nothing raised, and the error says why (by default the same write raises)
    assert w.error is not None and "space" in (w.error.strerror or "")
    strict = TlogWriter("/dev/full", background=False)
    strict.write(frame)
    with pytest.raises(OSError):
        strict.close()


@pytest.mark.slow
def test_a_full_disk_does_not_end_the_flight():
    # Given a lockstep SITL, and the offboard's tlog on /dev/full
    with Rig() as rig:
        # When step_z is flown
        out = fly_mission(STEP_Z, "afxtdobc", PROFILE, FlyOptions(), rig.url, Path("/dev/full"))
    # Then the flight completed, and the outcome says the tlog could not be written
    assert out.completed and out.tlog_error is not None and "space" in out.tlog_error


# ----------------------------------------------------------------------------- safety parameters
@pytest.mark.parametrize("name, value, kept", [
    ("COM_OF_LOSS_T", 61.0, 1.0), ("COM_OF_LOSS_T", -1.0, 1.0), ("COM_OF_LOSS_T", float("nan"), 1.0),
    ("COM_OBL_RC_ACT", 8, 5), ("COM_OBL_RC_ACT", -1, 5), ("COM_DISARM_LAND", 21.0, 2.0),
    ("COM_DISARM_PRFLT", 25.0, 10.0),
])
def test_out_of_range_safety_parameters_are_refused_and_the_value_kept(name, value, kept):
    # Given an autopilot and a GCS
    ap = Autopilot(build_vehicle(HOVER.vehicle), HOVER.control_dt)
    a, _b = MemoryPipe.pair()
    link = ap.add_link("gcs", a.send)
    enc = M.MAVLink(None, 255, 190)
    ptype = ap.params.spec(name).mav_type
    # When it writes a value outside PX4's range
    ap.receive(link, bytes(enc.param_set_encode(1, 1, name.encode(), encode_param_value(value, ptype),
                                                ptype).pack(enc)), 0.0)
    # Then the write is refused and the value kept
    assert ap.params[name] == kept


# ----------------------------------------------------------------------------- fxt fly's exit status
@pytest.mark.parametrize("outcome, status, words", [
    ({"completed": False, "reason": "taken over: left OFFBOARD for AUTO.LOITER (a pilot or a ground station)",
      "taken_over": True}, TAKEN_OVER_EXIT, "AUTO.LOITER"),
    ({"completed": True, "reason": "mission complete", "tlog_error": "No space left on device; 4096 bytes kept"}, 2,
     "No space left on device"),
])
def test_fxt_fly_says_in_one_line_why_it_let_go_or_lost_its_log(outcome, status, words, tmp_path, monkeypatch,
                                                                 capsys):
    # Given fxt fly, whose flight ends taken over, or with a tlog it could no longer write
    from fxt_offboard.cli import fly as fly_cli
    from fxt_offboard.cli.main import main
    from fxt_offboard.offboard.flight import FlightOutcome

    monkeypatch.setattr(fly_cli, "fly_mission", lambda *a, **k: FlightOutcome(ticks=10, t_end=4.0, **outcome))
    # When it runs
    rc = main(["fly", "step_z", "--connect", f"udpin:127.0.0.1:{free_udp_ports(1)[0]}", "--no-metrics", "-q"])
    # Then it exits with that status and one line naming why
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == status and len(err) == 1 and words in err[0] and err[0].startswith("fxt fly:"), (rc, err)
    assert len(err[0]) <= 100, err[0]
