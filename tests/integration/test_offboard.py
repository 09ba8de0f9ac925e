"""The offboard process (fxt_offboard/offboard.py) flying the bundled SITL over real loopback UDP:
the SITL runs lockstep in a daemon thread, the offboard flight runs in the test thread (through
fxt_offboard.offboard.flight.fly_mission, or built from OffboardClient / OffboardFlight the same way). The tlog it
writes is checked with our reader (flight_from_tlog) and with pymavlink's own tools."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymavlink
import pytest
from pymavlink import mavutil

from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog
from fxt_offboard.control.controllers import make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.px4 import AutoSub, Main
from fxt_offboard.mavlink.tlog import TlogWriter
from fxt_offboard.mavlink.transport import MemoryPipe, UdpEndpoint, endpoint_from_url, free_udp_ports
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.client import OffboardClient
from fxt_offboard.offboard.flight import FlightError, FlightOutcome, FlyOptions, OffboardFlight, fly_mission
from sitl.autopilot.server import SitlServer

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
STEP_Z = load_mission(MISSIONS / "step_z.toml")  # hover at 1 m, step to 2 m at t = 1 s, 10 s
PROFILE = load_profile("recommended")


@dataclass
class Flown:
    outcome: FlightOutcome
    tlog: Path
    armed: bool
    on_ground: bool
    landed: bool
    mode: tuple[int, int]
    final_pos: tuple[float, float, float]
    rejected: int
    wall_s: float


def _fly(tlog: Path, output: str, via_runner: bool = False) -> Flown:
    """One lockstep flight of step_z: SITL thread + offboard in this thread; the SITL is stopped after."""
    p_sitl, p_off = free_udp_ports(2)
    url = f"udpin:127.0.0.1:{p_off}"
    srv = SitlServer(STEP_Z.vehicle, [("offboard", UdpEndpoint(("127.0.0.1", p_sitl), ("127.0.0.1", p_off)))],
                     lockstep=True)
    th = threading.Thread(target=srv.run, daemon=True, name="sitl")
    opts = FlyOptions(output=output)
    t0 = time.perf_counter()
    try:
        if via_runner:
            th.start()  # (its boot heartbeat may be lost: the paused SITL repeats it every wall second)
            out = fly_mission(STEP_Z, "afxtdobc", PROFILE, opts, url, tlog)
        else:
            ep = endpoint_from_url(url)  # listen before the SITL's first datagram
            writer = TlogWriter(tlog)
            try:
                th.start()
                client = OffboardClient(ep, tlog=writer)
                out = OffboardFlight(STEP_Z, make_controller("afxtdobc", STEP_Z.airframe, PROFILE), client, opts).run()
            finally:
                writer.close()
                ep.close()
        wall = time.perf_counter() - t0
        v = srv.vehicle
        cmdr = srv.ap.commander
        return Flown(out, tlog, cmdr.armed, v.on_ground, cmdr.landed, (cmdr.main, cmdr.sub), v.pos,
                     srv.ap.counters.setpoints_rejected, wall)
    finally:
        srv.stop()
        th.join(timeout=5)
        srv.close()
        assert not th.is_alive()


class Flights:
    """Flights shared by the tests of this module, flown once each on first use."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.done: dict[tuple[str, int], Flown] = {}

    def get(self, output: str, run: int = 0) -> Flown:
        key = (output, run)
        if key not in self.done:
            self.done[key] = _fly(self.folder / f"{output}-{run}.tlog", output, via_runner=(output == "rates"))
        return self.done[key]


@pytest.fixture(scope="module")
def flights(tmp_path_factory) -> Flights:
    return Flights(tmp_path_factory.mktemp("flights"))


# ----------------------------------------------------------------------------------- flying
@pytest.mark.slow
@pytest.mark.parametrize("output", ["motors", "rates"])
def test_step_z_is_flown_to_2_m_then_landed_and_disarmed(flights, output):
    # Given the SITL (lockstep) serving step_z and the afxtdobc offboard with this output
    # When the mission is flown over MAVLink
    f = flights.get(output)
    # Then the flight completes without invalid ticks or rejected setpoints
    assert f.outcome.completed and f.outcome.invalid_ticks == 0
    assert f.rejected == 0
    # and the record (from the tlog) covers the mission, holds 1 m before the step and reaches 2 m
    rec = flight_from_tlog(f.tlog)
    n_ticks = round(STEP_Z.duration / STEP_Z.control_dt)
    assert len(rec) == n_ticks
    assert rec.t[0] == 0.0 and rec.t[-1] == pytest.approx(STEP_Z.duration - STEP_Z.control_dt)
    before = rec.pos[(rec.t > 0.5) & (rec.t < 1.0)]
    assert np.all(np.abs(before[:, 2] - 1.0) < 0.02)
    assert abs(rec.pos[-1, 2] - 2.0) < 0.05, "final z before landing"
    assert np.all(np.abs(rec.pos[:, :2]) < 0.05)  # x and y stay put
    assert (rec.meta.controller, rec.meta.mission, rec.meta.extra["output"]) == ("afxtdobc", "step_z", output)
    # and afterwards the vehicle landed, disarmed itself and is back in Hold on the floor
    assert not f.armed
    assert f.on_ground and f.landed
    assert f.final_pos[2] == pytest.approx(0.0, abs=1e-9)
    assert f.mode == (Main.AUTO, AutoSub.LOITER)


# fxt_offboard/offboard.py OffboardFlight.tick sends the tick's answer (the setpoint) first and only then,
# from _advance_phase, the mode/arm command, in a separate datagram. A lockstep SITL that reads the
# answer before the command has landed advances first and handles the command one tick later, so
# the arming tick (the end of the launch hold) depends on wall-clock timing: about half of the real
# two-thread runs arm at 44 ms, the others at 48 ms, and the trajectories then differ (by float32
# ulps). The deterministic reproducer is test_lockstep_flight_does_not_depend_on_when_the_sitl_reads.


@pytest.mark.slow
def test_two_lockstep_runs_give_bit_identical_trajectories(flights):
    # Given two separate lockstep flights of step_z with the same controller and output
    a = flight_from_tlog(flights.get("motors", 0).tlog)
    b = flight_from_tlog(flights.get("motors", 1).tlog)
    # When their records are compared
    # Then positions, attitudes and rotor commands are exactly equal, tick by tick
    assert a.pos.shape == b.pos.shape
    assert np.array_equal(a.t, b.t)
    assert np.array_equal(a.pos, b.pos)
    assert np.array_equal(a.euler, b.euler)
    assert np.array_equal(a.rotor_cmd, b.rotor_cmd)


class _SteppedPipe(MemoryPipe):
    """The offboard's end of an in-memory link to a lockstep SITL stepped in this very thread.

    ``eager``: the SITL reads every datagram the moment it lands (and may advance on the answer
    before the next datagram of the same tick exists); otherwise it reads whatever the offboard sent
    when the offboard next waits for a state. Both are orders a real two-process run can produce.
    """

    def __init__(self, eager: bool):
        super().__init__()
        self.eager = eager
        self.srv: SitlServer | None = None

    def send(self, data: bytes) -> None:
        super().send(data)
        if self.eager and self.srv is not None:
            self.srv.try_advance()

    def recv_all(self, limit: int = 10000) -> list[bytes]:
        if self.srv is not None:
            self.srv.try_advance()
        return super().recv_all(limit)


def _stepped_flight(eager: bool, ticks: int = 400) -> tuple[list, list, list]:
    """The first ``ticks`` lockstep ticks of step_z (arming, then the 1 m step at 1 s), single-threaded.
    Returns the ODOMETRY states seen, the final plant state, and the simulated time of arming."""
    sitl_end, off_end = MemoryPipe(), _SteppedPipe(eager)
    sitl_end.other, off_end.other = off_end, sitl_end
    srv = SitlServer(STEP_Z.vehicle, [("offboard", sitl_end)], lockstep=True)
    off_end.srv = srv
    client = OffboardClient(off_end)
    flight = OffboardFlight(STEP_Z, make_controller("afxtdobc", STEP_Z.airframe, PROFILE), client, FlyOptions())
    srv.start()
    flight.connect()
    seen, last = [], None
    while flight.ticks < ticks:
        client.poll()
        odo = client.odometry
        if odo is not None and odo.time_usec != last:
            last = odo.time_usec
            seen.append((odo.time_usec, odo.x, odo.y, odo.z, *odo.q))
            flight.tick(odo)
    assert flight.phase.value == "fly" and srv.ap.commander.armed
    return seen, list(srv.vehicle.x), srv.ap.commander.t_arm


def test_lockstep_flight_is_reproducible_for_the_same_datagram_order():
    # Given the same lockstep flight twice, with the SITL reading datagrams in the same order
    # When both fly the first 1.6 s of step_z (arming and the step included)
    a = _stepped_flight(eager=False)
    b = _stepped_flight(eager=False)
    # Then every state, the final plant state and the arming time are bit-identical
    assert a[0] == b[0]
    assert a[1] == b[1]
    assert a[2] == b[2]
    assert a[0][-1][3] < -1.5  # (and the step to 2 m is under way: NED z)


def test_lockstep_flight_does_not_depend_on_when_the_sitl_reads():
    # Given the same lockstep flight with a SITL that reads after the offboard finished its tick, and
    # one that reads each datagram as it lands (both possible between two real processes)
    lazy = _stepped_flight(eager=False)
    eager = _stepped_flight(eager=True)
    # When their commands and trajectories are compared
    # Then lockstep makes them identical (docs/mavlink.md: "a run is deterministic")
    assert lazy[2] == eager[2], f"armed at t = {lazy[2]} s vs {eager[2]} s"
    assert lazy[0] == eager[0]


# -------------------------------------------------------------------------------------- tlog
@pytest.mark.slow
def test_tlog_is_readable_by_pymavlink(flights):
    # Given the tlog of a flight
    path = flights.get("motors").tlog
    # When pymavlink opens it as a log and reads every message
    log = mavutil.mavlink_connection(str(path))
    counts: dict[str, int] = {}
    t_prev = 0.0
    monotonic = True
    while (m := log.recv_match()) is not None:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        monotonic &= m._timestamp >= t_prev - 1e-6
        t_prev = m._timestamp
    log.close()
    # Then it finds the autopilot's ATTITUDE stream, the tick ODOMETRY and our own frames, in time order
    assert counts.get("ATTITUDE", 0) > 0
    assert counts.get("ODOMETRY", 0) >= round(STEP_Z.duration / STEP_Z.control_dt)
    assert counts.get("SET_ACTUATOR_CONTROL_TARGET", 0) > 0
    assert counts.get("DEBUG_FLOAT_ARRAY", 0) > 0
    assert counts.get("STATUSTEXT", 0) > 0
    assert monotonic


def _mavlogdump() -> Path | None:
    """pymavlink's mavlogdump.py as a Python file (not a shell shim, e.g. pyenv's)."""
    cands = [Path(sys.executable).with_name("mavlogdump.py"),
             Path(pymavlink.__file__).parent / "tools" / "mavlogdump.py"]
    w = shutil.which("mavlogdump.py")
    if w:
        cands.append(Path(w))
    for c in cands:
        try:
            with c.open("rb") as fh:
                head = fh.read(200)
        except OSError:
            continue
        if not head.startswith(b"#!") or b"python" in head.split(b"\n", 1)[0]:
            return c
    return None


@pytest.mark.third_party
@pytest.mark.slow
def test_tlog_is_readable_by_mavlogdump_as_csv(flights):
    # Given the tlog of a flight and pymavlink's mavlogdump.py
    tool = _mavlogdump()
    if tool is None:
        pytest.skip("mavlogdump.py not found")
    path = flights.get("motors").tlog
    # When ATTITUDE is dumped as CSV
    r = subprocess.run([sys.executable, str(tool), "--types", "ATTITUDE", "--format", "csv", str(path)],
                       capture_output=True, text=True, timeout=60)
    # Then it prints a CSV header and one row per ATTITUDE message, with finite angles
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
    header = lines[0].split(",")
    assert header[0] == "timestamp" and "ATTITUDE.roll" in header and "ATTITUDE.yaw" in header
    rows = [ln.split(",") for ln in lines[1:]]
    assert len(rows) > 100
    assert all(len(r_) == len(header) for r_ in rows)
    yaw = np.array([float(r_[header.index("ATTITUDE.yaw")]) for r_ in rows])
    assert np.allclose(yaw, np.pi / 2, atol=0.01)  # step_z faces east: NED yaw +90 deg


# ------------------------------------------------------------------------------------ failures
@pytest.mark.timeout(60)
def test_flying_with_no_autopilot_raises_after_the_connect_timeout(tmp_path):
    # Given nobody serving MAVLink on a free loopback port
    (port,) = free_udp_ports(1)
    opts = FlyOptions(connect_timeout=0.5)
    tlog = tmp_path / "none.tlog"
    # When the offboard tries to fly there
    t0 = time.monotonic()
    with pytest.raises(FlightError, match="heartbeat"):
        fly_mission(STEP_Z, "afxtdobc", PROFILE, opts, f"udpin:127.0.0.1:{port}", tlog)
    # Then it gives up, not before the connect timeout (exactly when: on a fake clock in
    # tests/unit/offboard/test_flight_timeouts.py; the hang guard is the test's timeout), and the tlog
    # is kept (closed, empty)
    assert time.monotonic() - t0 >= 0.5
    assert tlog.exists()


@pytest.mark.timeout(60)
def test_flying_with_a_lockstep_sitl_that_stops_answering_raises_link_lost(tmp_path):
    # Given a lockstep SITL that is stopped shortly after the flight started
    p_sitl, p_off = free_udp_ports(2)
    srv = SitlServer(STEP_Z.vehicle, [("offboard", UdpEndpoint(("127.0.0.1", p_sitl), ("127.0.0.1", p_off)))],
                     lockstep=True)
    srv_sim_limit = 0.2  # s of simulated time, then run() returns (the SITL "dies")
    ep = endpoint_from_url(f"udpin:127.0.0.1:{p_off}")
    th = threading.Thread(target=srv.run, kwargs={"max_sim_time": srv_sim_limit}, daemon=True)
    th.start()
    try:
        client = OffboardClient(ep)
        flight = OffboardFlight(STEP_Z, make_controller("afxtdobc", STEP_Z.airframe, PROFILE), client,
                                FlyOptions(link_timeout=0.5))
        # When the offboard flies and the autopilot goes silent
        with pytest.raises(FlightError, match="silent"):
            flight.run()
        # Then it reports the lost link, not before link_timeout of silence (exactly when: on a fake
        # clock in tests/unit/offboard/test_flight_timeouts.py), having flown up to the SITL's end
        assert client.clock.now() - client.odometry_wall >= 0.5
        assert flight.ticks >= round(srv_sim_limit / STEP_Z.control_dt)
    finally:
        srv.stop()
        th.join(timeout=5)
        srv.close()
        ep.close()
