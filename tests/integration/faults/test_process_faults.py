"""Process faults with the real command-line processes on loopback: ``fxt sitl ... --lockstep`` and
``fxt fly ... --tlog T`` as two subprocesses, watched by a ground-station-like pymavlink client on the
SITL's GCS link (fault_helpers.GcsMonitor, sysid 255).

(a) SIGKILL of the offboard mid-flight: the SITL declares its lockstep peer dead after
    SIM_LS_TIMEOUT (2 s wall), free-runs, and COM_OF_LOSS_T (1 s simulated) later enters the
    offboard-loss failsafe: Hold (AUTO.LOITER, COM_OBL_RC_ACT = 5), system_status CRITICAL; the
    vehicle stays put; a new offboard process takes over (OFFBOARD again, already armed).
(b) The same with COM_OBL_RC_ACT = 4 (set by the GCS client through PARAM_SET, INT32 byte-wise):
    AUTO.LAND, descent, disarm after landing.
(c) SIGKILL of the SITL mid-flight: the offboard gives up after its 3 s link timeout with a one-line
    message and no traceback.
(d) In both SIGKILL cases the tlog written so far is readable, keeps everything its writer had
    flushed before the kill, and ``fxt replay`` summarizes it.

Timing: a failsafe can never come before its timeouts (a wall-clock lower bound); how long after
them it comes is checked in simulated time, from the time stamps the GCS sees around the failsafe
heartbeat (the exact clock-time rules are in tests/unit/sitl/test_server_pacing.py, on a fake
clock). Wall-clock deadlines here are hang guards only.

The mission is hover with a 30 s duration (a temporary copy), so the kills land well inside it.
Processes are ended by their own handles (SIGINT, then SIGKILL) whatever happens.
"""

from __future__ import annotations

import itertools
import math
import signal
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.px4 import SIM_EPOCH_US, AutoSub, Main, custom_mode, decode_param_value
from fxt_offboard.mavlink.tlog import read_tlog
from fxt_offboard.mavlink.transport import free_udp_ports

from fault_helpers import MISSIONS, GcsMonitor, fxt, fxt_time_s, fxt_times_s, popen_fxt, stderr_lines, stop_process

pytestmark = pytest.mark.slow  # three rigs of two processes each, seconds of flight each

HOLD = custom_mode(Main.AUTO, AutoSub.LOITER)  # 0x03040000
LAND = custom_mode(Main.AUTO, AutoSub.LAND)  # 0x06040000
OFFBOARD = custom_mode(Main.OFFBOARD, 0)
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED
SIM_LS_TIMEOUT = 2.0  # s wall (parameter default)
COM_OF_LOSS_T = 1.0  # s simulated (parameter default)
CONTROL_DT = 0.004
EARLY = 0.1  # s: how much before t_kill the offboard may have sent its last answer (its last tick's compute)
HANG_S = 60.0  # s: a hang guard for waits that take seconds (never reached unless something is broken)
KILL_AFTER_SIM_S = 2.0  # the offboard's tlog must show this much flight before a kill
KILL_PHASE_S = 0.4  # ... and the kill comes this long after a flush of its tlog was seen (not at a flush)


def _mission(tmp: Path, duration: float = 30.0) -> Path:
    p = tmp / f"hover{duration:g}.toml"
    p.write_text((MISSIONS / "hover.toml").read_text().replace("duration = 10.0", f"duration = {duration}"))
    return p


@dataclass
class Rig:
    """A lockstep SITL process with a GCS link watched by a GcsMonitor, and offboard processes."""

    tmp: Path
    mission: Path
    ports: tuple[int, int, int, int]  # SITL offboard port, offboard port, SITL GCS port, GCS client port
    gcs: GcsMonitor
    sitl: object
    offboards: list = field(default_factory=list)

    @classmethod
    def start(cls, tmp: Path) -> Rig:
        p, q, g, h = free_udp_ports(4)
        gcs = GcsMonitor(h)  # listening before the SITL's first datagrams
        mission = _mission(tmp)
        sitl = popen_fxt("sitl", str(mission), "--lockstep", "--port", str(p), "--remote-port", str(q),
                         "--gcs-port", str(g), "--gcs-remote-port", str(h), "--log-dir", str(tmp / "logs"),
                         log_path=tmp / "sitl")
        rig = cls(tmp, mission, (p, q, g, h), gcs, sitl)
        assert gcs.wait_for("HEARTBEAT", lambda m: True, HANG_S) is not None, "no heartbeat from `fxt sitl`"
        return rig

    def fly(self, name: str, mission: Path | None = None) -> tuple[object, Path]:
        tlog = self.tmp / f"{name}.tlog"
        off = popen_fxt("fly", str(mission or self.mission), "--connect", f"udpin:127.0.0.1:{self.ports[1]}",
                        "--tlog", str(tlog), "-q", log_path=self.tmp / name)
        self.offboards.append(off)
        return off, tlog

    def wait_flying(self, off, tlog: Path, sim_s: float = KILL_AFTER_SIM_S, timeout: float = HANG_S) -> float:
        """Until the offboard's tlog shows ``sim_s`` of flight (FXT arrays on disk); returns that time."""
        end = time.monotonic() + timeout
        while (t := fxt_time_s(tlog)) < sim_s:
            assert off.poll() is None, f"the offboard exited early ({off.returncode})"
            assert time.monotonic() < end, "the flight did not get going"
            time.sleep(0.05)
        return t

    @staticmethod
    def wait_flush(tlog: Path, timeout: float = 20.0) -> float:  # (a hang guard: it flushes every 0.5 s)
        """Until the tlog grows (the writer flushed); returns when that was seen (within ~2 ms)."""
        size = tlog.stat().st_size
        end = time.monotonic() + timeout
        while tlog.stat().st_size == size:
            assert time.monotonic() < end, "the tlog stopped growing"
            time.sleep(0.002)
        return time.monotonic()

    def close(self) -> None:
        for off in self.offboards:
            stop_process(off)
        stop_process(self.sitl)
        self.gcs.close()


def _offboard_armed(m) -> bool:
    return m.custom_mode == OFFBOARD and bool(m.base_mode & ARMED)


def _kill_sim_s(gcs: GcsMonitor, t_kill: float) -> float:
    """Simulated time of the tick the SITL was waiting on at the kill: the ODOMETRY it repeats (every
    RESEND_S while paused, SIM_LS_TIMEOUT long) is the most frequent time stamp the GCS saw since then
    (whatever the GCS's own delays: every other tick is sent once)."""
    odo = Counter(m.time_usec for _, m in gcs.of("ODOMETRY", since=t_kill))
    return odo.most_common(1)[0][0] * 1e-6


def _sim_around(gcs: GcsMonitor, msg) -> tuple[float, float]:
    """Simulated times [s] of the ODOMETRY the GCS saw just before and just after ``msg`` (one link,
    so in the SITL's sending order): ``msg`` was sent between those two ticks."""
    with gcs.lock:
        msgs = [m for _, m in gcs.msgs]
    i = next(k for k, m in enumerate(msgs) if m is msg)
    before = [m.time_usec for m in msgs[:i] if m.get_type() == "ODOMETRY"]
    after = [m.time_usec for m in msgs[i + 1:] if m.get_type() == "ODOMETRY"]
    return (before[-1] * 1e-6 if before else -math.inf), (after[0] * 1e-6 if after else math.inf)


def _wall_at_sim(gcs: GcsMonitor, sim_s: float) -> float:
    """Wall time (monotonic) at which the GCS saw the tick at ``sim_s`` (the first ODOMETRY at or after it)."""
    for t, m in gcs.of("ODOMETRY"):
        if m.time_usec * 1e-6 >= sim_s - 1e-9:
            return t
    return math.nan


def _last_tlog_sim_s(tlog: Path) -> tuple[object, float]:
    c = read_tlog(tlog)
    return c, float(c.timestamps.max()) - SIM_EPOCH_US * 1e-6


# ------------------------------------------------------------------- (a) offboard killed: Hold
@dataclass
class OffboardKill:
    flying_before: bool
    t_kill: float
    kill_sim_s: float
    failsafe: tuple | None
    pos_before: object
    pos_after: list
    tlog: Path
    flushed_s: float = math.nan  # the newest tick of the offboard's tlog on disk just before the kill
    takeover: tuple | None = None
    takeover_rc: int | None = None
    takeover_out: str = ""
    disarmed: tuple | None = None
    param_echo: object = None
    gcs: GcsMonitor | None = None


def _kill_offboard_scenario(tmp: Path, land: bool) -> OffboardKill:
    rig = Rig.start(tmp)
    try:
        gcs = rig.gcs
        echo = None
        if land:
            echo = gcs.set_param_int("COM_OBL_RC_ACT", 4)
        off, tlog = rig.fly("killed")
        rig.wait_flying(off, tlog)
        flying = gcs.wait_for("HEARTBEAT", _offboard_armed, HANG_S) is not None
        t_flush = rig.wait_flush(tlog)
        while time.monotonic() < t_flush + KILL_PHASE_S:
            time.sleep(0.002)
        flushed = fxt_time_s(tlog)
        off.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        off.wait(timeout=HANG_S)
        want = LAND if land else HOLD
        fs = gcs.wait_for("HEARTBEAT", lambda m: m.system_status == M.MAV_STATE_CRITICAL, HANG_S, since=t_kill)
        lpos = gcs.of("LOCAL_POSITION_NED")
        before = [m for t, m in lpos if t < t_kill][-1]
        res = OffboardKill(flying, t_kill, math.nan, fs, before, [], tlog, param_echo=echo, gcs=gcs,
                           flushed_s=flushed)
        if fs is None or fs[1].custom_mode != want:
            return res
        res.kill_sim_s = _kill_sim_s(gcs, t_kill)
        if land:
            res.disarmed = gcs.wait_for("HEARTBEAT", lambda m: not m.base_mode & ARMED, HANG_S, since=fs[0])
            res.pos_after = [(t, m) for t, m in gcs.of("LOCAL_POSITION_NED", since=t_kill)]
            return res
        # watch the hold for a second of real (= simulated, free-running) time
        end = fs[0] + 1.0
        while time.monotonic() < end:
            time.sleep(0.05)
        # then a new offboard process takes over, with a mission so long (an hour) that it is certainly
        # still flying when it is interrupted below, however slow the machine (lockstep runs several
        # times faster than real time: the 30 s mission could end before a loaded test reacts)
        off2, tlog2 = rig.fly("takeover", mission=_mission(tmp, duration=3600.0))
        t2 = time.monotonic()
        res.takeover = gcs.wait_for("HEARTBEAT", lambda m: _offboard_armed(m) and
                                    m.system_status == M.MAV_STATE_ACTIVE, HANG_S, since=t2)
        res.pos_after = [(t, m) for t, m in gcs.of("LOCAL_POSITION_NED", since=t_kill)
                         if res.takeover is None or t <= res.takeover[0]]
        if res.takeover is not None:  # let it fly a little (past its arming handshake) before Ctrl-C
            end = time.monotonic() + HANG_S
            while (lambda a, b: b - a)(*fxt_times_s(tlog2)) < 0.5 and time.monotonic() < end:
                time.sleep(0.05)
        off2.send_signal(signal.SIGINT)  # it lands, then exits 130
        res.takeover_rc = off2.wait(timeout=HANG_S)
        res.takeover_out = (tmp / "takeover.out").read_text()
        return res
    finally:
        rig.close()


@pytest.fixture(scope="module")
def hold_kill(tmp_path_factory) -> OffboardKill:
    return _kill_offboard_scenario(tmp_path_factory.mktemp("hold"), land=False)


@pytest.fixture(scope="module")
def land_kill(tmp_path_factory) -> OffboardKill:
    return _kill_offboard_scenario(tmp_path_factory.mktemp("land"), land=True)


def test_killed_offboard_triggers_hold_failsafe_in_time(hold_kill):
    # Given step-free hover flown by `fxt fly` against `fxt sitl --lockstep`, in OFFBOARD and armed
    k = hold_kill
    assert k.flying_before
    # When the offboard process is SIGKILLed
    # Then the GCS sees AUTO.LOITER (Hold) with system_status CRITICAL, still armed
    assert k.failsafe is not None, "no CRITICAL heartbeat after the kill"
    _t, hb = k.failsafe
    assert hb.custom_mode == HOLD and hb.base_mode & ARMED
    _assert_failsafe_timing(k)


def _assert_failsafe_timing(k: OffboardKill) -> None:
    """Not before SIM_LS_TIMEOUT (wall) + COM_OF_LOSS_T (simulated, free-running in real time) after the
    kill, and COM_OF_LOSS_T of simulated time after the last answered tick."""
    t, hb = k.failsafe
    latency = t - k.t_kill
    before, after = _sim_around(k.gcs, hb)
    print(f"\nfailsafe {latency:.3f} s (wall) after SIGKILL of the offboard; sent between simulated "
          f"t = {before:.3f} and {after:.3f} s, the SITL waited on t = {k.kill_sim_s:.3f} s at the kill")
    assert latency >= SIM_LS_TIMEOUT + COM_OF_LOSS_T - EARLY
    # the last answer was to the tick before kill_sim_s (or a resend of it, stamped kill_sim_s): the
    # failsafe goes out in the tick starting COM_OF_LOSS_T later, between two ticks' ODOMETRY
    assert before <= k.kill_sim_s + COM_OF_LOSS_T + 2 * CONTROL_DT
    assert after >= k.kill_sim_s + COM_OF_LOSS_T - 2 * CONTROL_DT


def test_vehicle_holds_its_position_after_the_kill(hold_kill):
    # Given the killed offboard and the Hold failsafe
    k = hold_kill
    assert k.failsafe is not None and k.pos_after
    # Then every LOCAL_POSITION_NED from the kill until the new offboard took over is within 1 m of the
    # last position before the kill
    b = k.pos_before
    dev = max(math.dist((m.x, m.y, m.z), (b.x, b.y, b.z)) for _, m in k.pos_after)
    print(f"\nmax deviation after the kill {dev:.2e} m")
    assert dev < 1.0


def test_new_offboard_process_takes_over_after_the_failsafe(hold_kill):
    # Given the vehicle in the Hold failsafe after its offboard was killed
    k = hold_kill
    assert k.failsafe is not None and k.failsafe[1].custom_mode == HOLD
    # When a new `fxt fly` starts on the same port
    # Then it streams, gets OFFBOARD (the vehicle is still armed) and the SITL shows OFFBOARD, ACTIVE again
    assert k.takeover is not None, "no OFFBOARD heartbeat after the new offboard started"
    # and, interrupted, it lands and exits 130 saying so
    assert k.takeover_rc == 130, k.takeover_out
    assert "interrupted; landed" in k.takeover_out


# -------------------------------------------------------------------- (b) offboard killed: Land
def test_param_set_of_com_obl_rc_act_uses_px4_int32_encoding(land_kill):
    # Given the GCS client wrote COM_OBL_RC_ACT = 4 (INT32, byte-wise) before the flight
    pv = land_kill.param_echo
    # Then the SITL echoed it as INT32 with the value 4
    assert pv is not None and pv.param_type == M.MAV_PARAM_TYPE_INT32
    assert decode_param_value(pv.param_value, pv.param_type) == 4


def test_killed_offboard_with_land_action_lands_and_disarms(land_kill):
    # Given COM_OBL_RC_ACT = 4 and the offboard SIGKILLed mid-flight
    k = land_kill
    # Then the failsafe is AUTO.LAND (CRITICAL), with the same timing
    assert k.failsafe is not None
    t, hb = k.failsafe
    assert hb.custom_mode == LAND and hb.base_mode & ARMED
    _assert_failsafe_timing(k)
    # and the vehicle descends to the floor (NED z from -1 m to 0) and disarms after landing
    assert k.disarmed is not None, "not disarmed after the failsafe"
    zs = [m.z for t_, m in k.pos_after if t <= t_ <= k.disarmed[0]]
    assert zs[0] < -0.9 and zs[-1] > -0.05
    assert all(b >= a - 0.02 for a, b in itertools.pairwise(zs))  # going down (NED z grows), never back up
    print(f"disarmed {k.disarmed[0] - k.t_kill:.2f} s after the kill")


# ----------------------------------------------------------------------- (c) SITL killed
@dataclass
class SitlKill:
    t_kill: float
    rc: int | None
    t_exit: float
    stderr: str
    stdout: str
    tlog: Path
    last_gcs_sim_s: float


@pytest.fixture(scope="module")
def sitl_kill(tmp_path_factory) -> SitlKill:
    tmp = tmp_path_factory.mktemp("sitlkill")
    rig = Rig.start(tmp)
    try:
        off, tlog = rig.fly("orphan")
        rig.wait_flying(off, tlog)
        assert rig.gcs.wait_for("HEARTBEAT", _offboard_armed, HANG_S) is not None
        rig.sitl.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        rig.sitl.wait(timeout=HANG_S)
        try:
            rc = off.wait(timeout=HANG_S)
        except Exception:  # noqa: BLE001 -- a process that did not exit, reported as rc None
            rc = None
        t_exit = time.monotonic()
        # every tick the GCS saw was published by the SITL before it died (so after the offboard's
        # answer to the tick before it)
        odo = [m.time_usec for _, m in rig.gcs.of("ODOMETRY")]
        return SitlKill(t_kill, rc, t_exit, (tmp / "orphan.err").read_text(), (tmp / "orphan.out").read_text(),
                        tlog, max(odo) * 1e-6)
    finally:
        rig.close()


def test_killed_sitl_makes_the_offboard_exit_with_one_line(sitl_kill):
    # Given a flight in progress
    k = sitl_kill
    # When the SITL process is SIGKILLed
    # Then the offboard exits non-zero, not before its 3 s link timeout (the hang guard is HANG_S)
    assert k.rc is not None and k.rc != 0
    dt = k.t_exit - k.t_kill
    print(f"\noffboard exited {dt:.2f} s after SIGKILL of the SITL (rc {k.rc})")
    assert dt >= 3.0 - EARLY
    # with one error line about the autopilot (besides where the tlog was kept), and no traceback
    assert "Traceback" not in k.stderr
    lines = stderr_lines(k.stderr)
    errors = [ln for ln in lines if not ln.startswith("tlog kept:")]
    assert len(errors) == 1, k.stderr
    assert errors[0].startswith("fxt fly:") and "autopilot" in errors[0]


# -------------------------------------------------------------------- (d) tlogs after SIGKILL
def test_tlog_of_the_killed_offboard_is_readable_up_to_the_kill(hold_kill):
    # Given the tlog the SIGKILLed offboard left behind (lockstep: stamped with simulated time)
    k = hold_kill
    c, last = _last_tlog_sim_s(k.tlog)
    # Then it reads (frames, no damage: every flush writes whole entries)
    assert len(c) > 1000 and c.stats.frames_ok > 0
    assert c.stats.bytes_skipped == 0 and c.stats.truncated_tail == 0
    # and it keeps everything its writer had flushed before the kill (data handed to the OS survives a
    # SIGKILL), and nothing after the tick the SITL was waiting on. (How much is lost is the writer's
    # flush window: its policy is checked on a fake clock in tests/unit/mavlink/test_tlog.py; the wall
    # time lost here depends on the machine's load and is only printed.)
    lost_sim = k.kill_sim_s - last
    lost_wall = k.t_kill - _wall_at_sim(k.gcs, last)
    print(f"\nSIGKILL data loss: {lost_sim:.3f} s simulated, about {lost_wall:.3f} s wall (last entry at "
          f"t = {last:.3f} s, flushed before the kill t = {k.flushed_s:.3f} s, killed at t = {k.kill_sim_s:.3f} s)")
    assert k.flushed_s >= KILL_AFTER_SIM_S
    assert fxt_time_s(k.tlog) >= k.flushed_s
    assert last <= k.kill_sim_s + 1e-6


def test_tlog_of_the_offboard_whose_sitl_was_killed_is_complete(sitl_kill):
    # Given the tlog of the offboard that lost its SITL (closed by the offboard on its way out)
    k = sitl_kill
    c, last = _last_tlog_sim_s(k.tlog)
    # Then it is clean and reaches the last tick the SITL published: the offboard had received the
    # tick before it (the SITL publishes a tick only once the previous one is answered)
    assert len(c) > 1000 and c.stats.clean
    print(f"\nSITL killed after t = {k.last_gcs_sim_s:.3f} s; tlog ends at t = {last:.3f} s")
    assert last >= k.last_gcs_sim_s - CONTROL_DT - 1e-6
    assert fxt_time_s(k.tlog) >= k.last_gcs_sim_s - CONTROL_DT - 1e-6


@pytest.mark.parametrize("case", ["offboard killed", "sitl killed"])
def test_fxt_replay_summarizes_a_tlog_left_by_a_sigkill(case, request):
    # Given the tlog left behind by a SIGKILL (of the offboard, or of the SITL)
    tlog = (request.getfixturevalue("hold_kill") if case == "offboard killed"
            else request.getfixturevalue("sitl_kill")).tlog
    # When `fxt replay T` reads it
    r = fxt("replay", str(tlog), timeout=60)
    # Then it exits 0 and prints the summary and the flight's metrics, without a traceback
    assert r.returncode == 0, r.stderr[-1000:]
    assert "Traceback" not in r.stderr
    assert f"tlog {tlog}" in r.stdout and "fxt flight log: controller=afxtdobc" in r.stdout
    assert "afxtdobc" in r.stdout.split("Flight modes", 1)[-1]
