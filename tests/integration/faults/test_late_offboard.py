"""An offboard that connects to a real-time autopilot booted long before (a PX4 on the bench for
minutes, a SITL left running): the mission starts at the first state it receives, not at the
autopilot's boot, so the whole mission is flown and scored (docs/faults.md, "Process faults").
Before, mission time was the autopilot's time since boot: past the mission's duration the offboard
armed, landed at once, printed "mission complete" and exited 0 having flown nothing.

Wall-clock waits are hang guards and the autopilot's age; what is asserted is the flight's record:
its ticks, its altitude and the mission time of its first tick.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog
from fxt_offboard.mavlink.transport import free_udp_ports

from fault_helpers import MISSIONS, GcsMonitor, popen_fxt, stop_process

pytestmark = [pytest.mark.slow, pytest.mark.integration, pytest.mark.timeout(120)]

HANG_S = 30.0


def test_an_autopilot_booted_longer_ago_than_the_mission_lasts_has_the_whole_mission_flown(tmp_path: Path):
    # Given a real-time SITL whose clock is past the 10 s the step_z mission lasts (and past the
    # offboard's 10 s slack) before the offboard connects
    p, q, g, h = free_udp_ports(4)
    gcs = GcsMonitor(h)
    sitl = popen_fxt("sitl", str(MISSIONS / "step_z.toml"), "--realtime", "--port", str(p), "--remote-port",
                     str(q), "--gcs-port", str(g), "--gcs-remote-port", str(h), "--no-log", log_path=tmp_path / "sitl")
    try:
        old = gcs.wait_for("LOCAL_POSITION_NED", lambda m: m.time_boot_ms > 12_000, HANG_S)
        assert old is not None, "the SITL's clock never passed 12 s"
        # When the real-time offboard flies the mission against it
        fly = subprocess.run([sys.executable, "-m", "fxt_offboard.cli", "fly", str(MISSIONS / "step_z.toml"),
                              "--realtime", "--connect", f"udpin:127.0.0.1:{q}", "--tlog", str(tmp_path / "fly.tlog")],
                             capture_output=True, text=True, timeout=90)
    finally:
        stop_process(sitl)
        gcs.close()
    # Then it says the mission starts now, flies it to the end and exits 0
    assert fly.returncode == 0, fly.stderr
    assert "the mission starts now" in " ".join(fly.stderr.split())
    flight = flight_from_tlog(tmp_path / "fly.tlog")
    t, up = flight.t, flight.pos[:, 2]
    # its record starts at mission time 0 (not at the autopilot's 12 s) and covers the 10 s mission,
    assert 0.0 <= t[0] < 1.0 and t[-1] > 9.0
    # and the vehicle climbed from its 1 m hover to the 2 m step and held it
    late = (t > 6.0) & (t < 10.0)
    assert np.all(np.abs(up[late] - 2.0) < 0.1), up[late]
