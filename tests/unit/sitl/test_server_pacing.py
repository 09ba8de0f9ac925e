"""How the SITL server (sitl/autopilot/server.py) paces simulated time, on a fake clock: a SitlServer
with ``clock=FakeClock()`` over an in-memory link waits by advancing that clock, so every timing rule
is checked exactly, whatever the machine's load (the same rules over real UDP sockets are in
tests/integration/test_server.py, without timing assertions).

* real time at a real-time rate: simulated time = rate x clock time, tick by tick;
* lockstep, nobody answering: no tick, a HEARTBEAT and the t = 0 state once per clock second;
* lockstep, a peer that answered and went silent: free-running after SIM_LS_TIMEOUT of clock time,
  the offboard-loss failsafe COM_OF_LOSS_T of simulated time after the last answer, lockstep again
  when answers resume.

The client side runs inside ``run(until=...)``, which the server calls after every wait and tick."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.base.clock import FakeClock
from fxt_offboard.mavlink.px4 import AutoSub, Main, custom_mode
from fxt_offboard.mavlink.transport import MemoryPipe
from fxt_offboard.mission import load_mission
from sitl.autopilot.parameters import ParamStore
from sitl.autopilot.server import SitlServer

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
HOVER = load_mission(MISSIONS / "hover.toml")
DT = HOVER.control_dt  # 4 ms
HOVER_CTRL = HOVER.airframe.hover_omega / HOVER.airframe.omega_max
HOLD = custom_mode(Main.AUTO, AutoSub.LOITER)
OFFBOARD = custom_mode(Main.OFFBOARD, 0)
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED

pytestmark = pytest.mark.timeout(60)


class StampedPipe(MemoryPipe):
    """The server's end of the link: every datagram it sends is kept with the clock time and the
    simulated time at which it was sent."""

    def __init__(self, clock: FakeClock):
        super().__init__()
        self.clock = clock
        self.sim = lambda: 0.0
        self.log: list[tuple[float, float, bytes]] = []

    def send(self, data: bytes) -> None:
        super().send(data)
        self.log.append((self.clock.now(), self.sim(), bytes(data)))


class Rig:
    """A SitlServer on a fake clock and a pymavlink client (sysid 255) on the other end of its link."""

    def __init__(self, lockstep: bool, rate: float = 1.0, params: dict | None = None):
        self.clock = FakeClock()
        self.srv_end = StampedPipe(self.clock)
        self.client_end = MemoryPipe()
        self.srv_end.other, self.client_end.other = self.client_end, self.srv_end
        self.srv = SitlServer(HOVER.vehicle, [("offboard", self.srv_end)], lockstep=lockstep, realtime_rate=rate,
                              clock=self.clock, params=ParamStore(params) if params else None)
        self.srv_end.sim = lambda: self.srv.sim_time
        self.enc = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self._parsed = 0
        self.msgs: list[tuple[float, float, object]] = []  # (clock, simulated time, message) as sent

    def read(self) -> list:
        """Messages sent since the last read (the client's inbox is drained too)."""
        self.client_end.recv_all()
        new = []
        for t, sim, data in self.srv_end.log[self._parsed:]:
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    new.append((t, sim, m))
        self._parsed = len(self.srv_end.log)
        self.msgs += new
        return [m for _, _, m in new]

    def of(self, type_: str) -> list[tuple[float, float, object]]:
        return [(t, sim, m) for t, sim, m in self.msgs if m.get_type() == type_]

    def send(self, msg) -> None:
        self.client_end.send(msg.pack(self.enc))
        self.enc.seq = (self.enc.seq + 1) % 256

    def answer(self, time_usec: int) -> None:
        self.send(self.enc.set_actuator_control_target_encode(time_usec, 0, 1, 1, [HOVER_CTRL] * 4 + [0.0] * 4))

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.enc.command_long_encode(1, 1, cmd, 0, *p))


# ------------------------------------------------------------------------------------ real time
@pytest.mark.parametrize("rate", [10.0, 1.0, 0.5])
def test_realtime_rate_runs_simulated_time_rate_times_faster_than_the_clock(rate):
    # Given a real-time SITL at this real-time rate (--speed) on a fake clock
    r = Rig(lockstep=False, rate=rate)
    samples: list[tuple[float, float]] = []
    # When it serves 250 ticks (1 s of simulated time), sampled after every tick
    r.srv.run(until=lambda: samples.append((r.clock.now(), r.srv.sim_time)), max_sim_time=250 * DT)
    # Then it ticked 250 times and the clock shows simulated time / rate (1 s at --speed 1, 0.1 s at 10)
    assert r.srv.stats.ticks == 250 and r.srv.sim_time == pytest.approx(1.0)
    assert r.clock.now() == pytest.approx(1.0 / rate, abs=DT / rate)
    # and tick by tick: no tick before it is due, none later than one control period of clock time
    assert len(samples) >= 250
    for clock_t, sim_t in samples:
        assert sim_t / rate - 1e-9 <= clock_t <= sim_t / rate + DT / rate, (clock_t, sim_t)
    # and SIM_SPEED says the rate; the streams carry simulated time (ODOMETRY up to the last tick)
    assert r.srv.ap.params["SIM_SPEED"] == pytest.approx(rate)
    r.read()
    odo = [m.time_usec for _, _, m in r.of("ODOMETRY")]
    assert odo == sorted(odo) and 0 < odo[-1] <= 250 * DT * 1e6 + 1


# ------------------------------------------------------------------------------------- lockstep
def test_paused_lockstep_heartbeats_once_per_clock_second_and_never_ticks():
    # Given a lockstep SITL nobody answers (SIM_LS_TIMEOUT 0.05 s: it must not matter before a first answer)
    r = Rig(lockstep=True, params={"SIM_LS_TIMEOUT": 0.05})
    # When 5.5 s of clock time pass
    r.srv.run(until=lambda: r.clock.now() >= 5.5)
    r.read()
    # Then no tick ran, and it never declared a peer dead
    assert r.srv.stats.ticks == 0 and r.srv.sim_time == 0.0
    assert r.srv.stats.peer_timeouts == 0 and not r.srv.free_running
    # and HEARTBEATs came at boot (the boot one and the 1 Hz stream's first), then once per clock second
    # (each a whole second after the last, late by at most one 20 ms wait), each with the t = 0 state
    hb = [t for t, _, _ in r.of("HEARTBEAT")]
    assert hb[:2] == [0.0, 0.0] and len(hb) == 2 + 5
    gaps = [b - a for a, b in itertools.pairwise(hb[1:])]
    assert all(1.0 <= g <= 1.0 + 0.02 + 1e-9 for g in gaps), gaps
    odo = r.of("ODOMETRY")
    assert len(odo) == 1 + 5 and {m.time_usec for _, _, m in odo} == {0}


class SilentPeer:
    """The client's side, called after every wait and tick: answers ticks, switches to OFFBOARD and
    arms, answers ``answers`` ticks in all, then goes silent; with ``resume`` it answers again once
    the server free-runs. Stops the run ``after_hold_s`` of clock time after the Hold failsafe, or 50
    ticks after lockstep resumed."""

    def __init__(self, rig: Rig, answers: int = 60, resume: bool = False, after_hold_s: float = 0.5):
        self.r = rig
        self.answers = answers
        self.resume = resume
        self.after_hold_s = after_hold_s
        self.answered: list[int] = []
        self.last_tick: int | None = None
        self.silent_at: tuple[float, int] | None = None  # (clock, simulated time of the unanswered tick [us])
        self.free_at: tuple[float, float] | None = None  # (clock, simulated time) when it free-ran
        self.resumed_at: tuple[float, float] | None = None
        self.hold_at: float | None = None

    def __call__(self) -> bool:
        r, srv = self.r, self.r.srv
        for m in r.read():
            if m.get_type() == "ODOMETRY":
                self.last_tick = m.time_usec if self.last_tick is None else max(self.last_tick, m.time_usec)
        now = r.clock.now()
        if srv.free_running and self.free_at is None:
            self.free_at = (now, srv.sim_time)
        if self.free_at is not None and not srv.free_running and self.resumed_at is None:
            self.resumed_at = (now, srv.sim_time)
        if srv.ap.commander.failsafe and self.hold_at is None:
            self.hold_at = now
        answering = len(self.answered) < self.answers or (self.resume and self.free_at is not None)
        if self.last_tick is not None and (not self.answered or self.last_tick > self.answered[-1]):
            if answering:
                self.answered.append(self.last_tick)
                r.answer(self.last_tick)
                if len(self.answered) == 10:
                    r.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.OFFBOARD, 0)
                elif len(self.answered) == 20:
                    r.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            elif self.silent_at is None:
                self.silent_at = (now, self.last_tick)
        if self.resumed_at is not None:  # (lockstep answered at once: the clock stands still, count ticks)
            return srv.sim_time >= self.resumed_at[1] + 50 * DT
        if self.hold_at is not None:
            return now >= self.hold_at + self.after_hold_s
        return now > 30.0  # (a hang guard: the assertions below then say what did not happen)


def test_silent_peer_free_runs_after_sim_ls_timeout_then_fails_over_to_hold_after_com_of_loss_t():
    # Given a lockstep SITL with its default timeouts (SIM_LS_TIMEOUT 2 s of clock time, COM_OF_LOSS_T
    # 1 s of simulated time) whose client answered 60 ticks, in OFFBOARD and armed, then went silent
    r = Rig(lockstep=True, params={"SIM_LS_TIMEOUT": 2.0, "COM_OF_LOSS_T": 1.0})
    peer = SilentPeer(r)
    # When the server runs on
    r.srv.run(until=peer)
    # Then the client had flown in OFFBOARD, armed, and went silent at the tick after its last answer
    assert peer.silent_at is not None and peer.silent_at[1] == peer.answered[-1] + int(DT * 1e6)
    t_silent, tick_us = peer.silent_at
    # and the server waited exactly SIM_LS_TIMEOUT of clock time (+ at most one 2 ms poll) before
    # free-running, without advancing simulated time while it waited
    assert r.srv.stats.peer_timeouts == 1 and peer.free_at is not None
    t_free, sim_free = peer.free_at
    assert 2.0 < t_free - t_silent <= 2.0 + 0.002 + 1e-6
    assert sim_free == pytest.approx(tick_us * 1e-6)
    # and the failsafe came COM_OF_LOSS_T of simulated time after the last answer, in real time from
    # the free-run on: Hold, still armed, with a CRITICAL heartbeat and a STATUSTEXT
    hbs = r.of("HEARTBEAT")
    flying = [i for i, (_, _, m) in enumerate(hbs) if m.custom_mode == OFFBOARD and m.base_mode & ARMED]
    assert flying, "never armed in OFFBOARD"
    hold = [h for h in hbs[flying[0]:] if h[2].custom_mode == HOLD]
    assert hold, "no heartbeat in Hold after the flight in OFFBOARD"
    t_hold, sim_hold, hb = hold[0]
    assert sim_hold == pytest.approx(peer.answered[-1] * 1e-6 + 1.0, abs=1.5 * DT)
    # (the tick that starts at sim_hold runs when its end, sim_hold + DT, is due on the clock)
    assert t_hold - t_free == pytest.approx(sim_hold + DT - sim_free, abs=1e-9)
    assert t_hold - t_silent == pytest.approx(2.0 + 1.0, abs=2 * DT + 0.002)
    assert hb.system_status == M.MAV_STATE_CRITICAL and hb.base_mode & ARMED
    texts = [m.text for _, _, m in r.of("STATUSTEXT")]
    assert any("offboard lost" in t.lower() for t in texts), texts
    assert r.srv.ap.commander.failsafe and r.srv.ap.commander.armed


def test_silent_peer_that_answers_again_gets_lockstep_back():
    # Given a lockstep SITL (SIM_LS_TIMEOUT 0.2 s) whose client answered 30 ticks, went silent and so
    # made it free-run
    r = Rig(lockstep=True, params={"SIM_LS_TIMEOUT": 0.2, "COM_OF_LOSS_T": 1.0})
    peer = SilentPeer(r, answers=30, resume=True)
    # When the client answers the current tick again
    r.srv.run(until=peer)
    # Then the server is back in lockstep at once (the first free-running tick it answered), with no
    # second timeout and no failsafe (answers resumed within COM_OF_LOSS_T)
    assert peer.free_at is not None and peer.resumed_at is not None
    assert peer.resumed_at[1] - peer.free_at[1] <= 2 * DT + 1e-9
    assert not r.srv.free_running and r.srv.stats.peer_timeouts == 1
    assert not r.srv.ap.commander.failsafe
    # and, answered, it goes on tick by tick while the clock stands still (lockstep: no waiting)
    assert r.srv.sim_time == pytest.approx(peer.resumed_at[1] + 50 * DT)
    assert r.clock.now() == peer.resumed_at[0]
