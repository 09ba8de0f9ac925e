"""Stalls of the real processes on loopback: ``fxt sitl --realtime`` hovering under ``fxt fly
--realtime``, each stopped with SIGSTOP and resumed with SIGCONT in turn, watched by a ground-station
client on the SITL's GCS link (fault_helpers.GcsMonitor). The fake-clock tests of the same guards are
in test_attacks_flight.py; this one shows them end to end (docs/faults.md, "Attacks and takeovers").

(a) The offboard stopped for 0.4 s: it skips the ticks it missed (no catch-up run back to back) and
    flies on; the vehicle stays within 0.5 m of its hover.
(b) The SITL stopped for 3 s: it drops the lost 3 s (simulated time goes on from where it stopped,
    not replayed with the rotor command it had), reports the stall, and the vehicle stays within
    0.5 m of its hover; the offboard, its state frozen for longer than its 1 s bound, gives up in one
    line and the autopilot's offboard-loss failsafe holds the vehicle.

Wall-clock waits are hang guards and the stall lengths; what is asserted is positions, simulated
time stamps, counts and the processes' own reports.
"""

from __future__ import annotations

import re
import signal
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.px4 import Main, decode_custom_mode
from fxt_offboard.mavlink.transport import free_udp_ports

from fault_helpers import MISSIONS, GcsMonitor, popen_fxt, stderr_lines, stop_process

pytestmark = [pytest.mark.slow, pytest.mark.timeout(60)]

HANG_S = 20.0  # a hang guard for waits that take seconds
BOUND_M = 0.5  # the vehicle's allowed excursion from its hover
OFFBOARD_STALL_S = 0.4  # below the offboard-loss failsafe's COM_OF_LOSS_T (1 s)
SITL_STALL_S = 3.0


def _offboard_flying(m) -> bool:
    return bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) and decode_custom_mode(m.custom_mode)[0] == Main.OFFBOARD


def _up_m(gcs: GcsMonitor, since: float, until: float = float("inf")) -> list[float]:
    """The altitudes [m, up] the GCS saw between two wall times."""
    return [-m.z for t, m in gcs.of("LOCAL_POSITION_NED", since) if t <= until]


def _sim_s(gcs: GcsMonitor, since: float, until: float = float("inf")) -> list[float]:
    return [m.time_boot_ms / 1e3 for t, m in gcs.of("LOCAL_POSITION_NED", since) if t <= until]


def _stall(proc, seconds: float) -> tuple[float, float]:
    """SIGSTOP, ``seconds``, SIGCONT; returns the wall times of both signals."""
    t_stop = time.monotonic()
    proc.send_signal(signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        proc.send_signal(signal.SIGCONT)
    return t_stop, time.monotonic()


@pytest.fixture()
def rig(tmp_path: Path):
    p, q, g, h = free_udp_ports(4)
    gcs = GcsMonitor(h)
    mission = tmp_path / "hover30.toml"
    mission.write_text((MISSIONS / "hover.toml").read_text().replace("duration = 10.0", "duration = 30.0"))
    sitl = popen_fxt("sitl", str(mission), "--realtime", "--port", str(p), "--remote-port", str(q), "--gcs-port",
                     str(g), "--gcs-remote-port", str(h), "--no-log", log_path=tmp_path / "sitl")
    procs = [sitl]
    try:
        assert gcs.wait_for("HEARTBEAT", lambda m: True, HANG_S) is not None, "no heartbeat from `fxt sitl`"
        off = popen_fxt("fly", str(mission), "--realtime", "--connect", f"udpin:127.0.0.1:{q}", "-q",
                        "--tlog", str(tmp_path / "fly.tlog"),
                        log_path=tmp_path / "fly")
        procs.append(off)
        yield sitl, off, gcs, tmp_path
    finally:
        for proc in reversed(procs):
            proc.send_signal(signal.SIGCONT)  # (never left stopped, whatever failed)
            stop_process(proc)
        gcs.close()


def test_stalled_offboard_then_stalled_sitl_drop_the_lost_time_and_the_hover_holds(rig):
    sitl, off, gcs, tmp = rig
    # Given the vehicle hovering at 1 m under the real-time offboard, for 1 s
    got = gcs.wait_for("HEARTBEAT", _offboard_flying, HANG_S)
    assert got is not None, "the offboard never took the vehicle"
    time.sleep(1.0)
    hover = _up_m(gcs, got[0])
    assert hover and max(abs(z - 1.0) for z in hover) < BOUND_M
    # When the offboard is stopped for 0.4 s and then flies on for 1.5 s
    _, t_cont = _stall(off, OFFBOARD_STALL_S)
    time.sleep(1.5)
    # Then it is still flying, it skipped the ticks it missed instead of running them back to back
    # (at least half of the stall's 100 ticks of 4 ms), and the hover held throughout
    assert off.poll() is None, (tmp / "fly.err").read_text()
    assert gcs.wait_for("HEARTBEAT", _offboard_flying, 1.0, t_cont) is not None
    skips = [int(n) for n in re.findall(r"(\d+) ticks skipped, no catch-up", (tmp / "fly.err").read_text())]
    assert skips and max(skips) >= 50
    after_off = _up_m(gcs, got[0])
    assert max(abs(z - 1.0) for z in after_off) < BOUND_M

    # When the SITL is stopped for 3 s and then serves on for 2.5 s
    t_stop, t_cont = _stall(sitl, SITL_STALL_S)
    time.sleep(2.5)
    # Then simulated time went on from where it stopped: across the 3 s gap it advanced by less than
    # 0.5 s (a replay would have run the 3 s at once, with the rotor command it had; measured: 32 ms)
    before, after = _sim_s(gcs, t_stop - 1.0, t_stop), _sim_s(gcs, t_cont)
    assert before and after
    assert after[0] - before[-1] < 0.5
    # and the vehicle neither climbed nor fell: within 0.5 m of its hover all along after the stall
    alts = _up_m(gcs, t_cont)
    assert len(alts) > 10 and max(abs(z - 1.0) for z in alts) < BOUND_M
    # and the offboard, its state frozen past its bound, gave up in one line (the failsafe holds)
    off.wait(timeout=HANG_S)
    err = stderr_lines((tmp / "fly.err").read_text())
    assert off.returncode == 1 and "Traceback" not in "\n".join(err)
    assert any("giving up" in ln for ln in err)
    # and the SITL reported the stall as it happened and in its summary when stopped (a starved CPU
    # on a loaded machine may add stalls of its own, each more than 0.1 s)
    stop_process(sitl)
    # (a line over 100 columns continues on lines indented four more)
    lags = [float(x) for x in re.findall(r"real-time loop ([\d.]+) s behind its clock \(stalled\)",
                                         (tmp / "sitl.err").read_text().replace("\n    ", " "))]
    assert lags and max(lags) >= SITL_STALL_S - 0.5
    summary = re.search(r"(\d+) stalls \(([\d.]+) s dropped, not replayed\)",
                        (tmp / "sitl.out").read_text().replace("\n    ", " "))
    assert summary and int(summary[1]) == len(lags)
    assert float(summary[2]) == pytest.approx(sum(lags), abs=0.01 * len(lags))
