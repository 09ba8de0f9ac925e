"""Log tools PX4 users run on our logs: pymavlink's ``mavsummarize.py`` and ``mavflighttime.py`` on a
tlog of ``fxt fly`` (distance and time in air from GPS_RAW_INT), pyulog's ``ulog_info`` and
``ulog2csv`` on the SITL's flight log of the same flight; and ``fxt replay``'s own track from
GLOBAL_POSITION_INT against the autopilot's LOCAL_POSITION_NED. The flight: a 20 m dash along x and back,
fast enough (over 3 m/s) for mavflighttime's in-air rule. Skipped where a tool is not installed."""

from __future__ import annotations

import csv
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxt_offboard.analysis.replay_plots import local_from_global
from fxt_offboard.mavlink.tlog import read_tlog

from px4_rigs import ROOT

pytestmark = [pytest.mark.third_party, pytest.mark.slow]

DASH = """
[mission]
name = "dash"
duration = 16.0
plant_rate_hz = 1000.0
control_rate_hz = 250.0
airframe = "paper_quad"

[initial]
pos_enu = [0.0, 0.0, 2.0]

[[reference.step]]
t = 0.0
pos_enu = [0.0, 0.0, 2.0]
yaw_deg = 0.0

[[reference.step]]
t = 1.0
pos_enu = [20.0, 0.0, 2.0]
yaw_deg = 0.0

[[reference.step]]
t = 8.0
pos_enu = [0.0, 0.0, 2.0]
yaw_deg = 0.0

[metrics]
t_from = 0.0
window = [0.0, 16.0]
"""


def _tool(name: str) -> list[str]:
    exe = shutil.which(name)
    if exe is None:
        pytest.skip(f"{name} is not installed")
    return [exe] if not exe.endswith(".py") else [sys.executable, exe]


@pytest.fixture(scope="module")
def dash(tmp_path_factory) -> tuple[Path, Path]:
    """(tlog, ulog) of the dash flown by ``fxt run`` (lockstep)."""
    tmp = tmp_path_factory.mktemp("dash")
    mission = tmp / "dash.toml"
    mission.write_text(DASH)
    tlog = tmp / "dash.tlog"
    r = subprocess.run([sys.executable, "-m", "fxt_offboard.cli", "run", str(mission), "-q", "--tlog", str(tlog)],
                       cwd=ROOT, capture_output=True, text=True, timeout=150, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return tlog, tmp / "dash.ulg"


def _truth(tlog: Path) -> tuple[float, float]:
    """Path length [m] of the autopilot's LOCAL_POSITION_NED and the time [s] its horizontal speed
    is above 3 m/s."""
    a = read_tlog(tlog).arrays("LOCAL_POSITION_NED", sysid=1, compid=1)
    xy = np.stack([a["x"], a["y"]], axis=1).astype(np.float64)
    dist = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
    t = a["time_boot_ms"].astype(np.float64) * 1e-3
    fast = np.hypot(a["vx"], a["vy"]) > 3.0
    return dist, float(np.sum(np.diff(t)[fast[:-1]]))


def _run(tool: list[str], *args: str) -> str:
    r = subprocess.run([*tool, *args], capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


def test_mavsummarize_reports_the_distance_flown(dash):
    tlog, _ = dash
    out = _run(_tool("mavsummarize.py"), str(tlog))
    dist, _ = _truth(tlog)
    assert dist > 38.0  # 20 m out and back
    m = re.search(r"Total distance : ([0-9.]+)m", out)
    assert m, out
    assert float(m.group(1)) == pytest.approx(dist, rel=0.05)
    assert "Log started at about" in out and "Warning: No GPS data" not in out


def test_mavflighttime_reports_the_time_in_air_and_the_distance(dash):
    tlog, _ = dash
    out = _run(_tool("mavflighttime.py"), str(tlog))
    dist, fast_s = _truth(tlog)
    assert fast_s > 2.0
    m = re.search(r"Total time in air: (\d+):(\d\d)", out)
    d = re.search(r"Total distance travelled: ([0-9.]+) meters", out)
    assert m and d, out
    assert int(m.group(1)) * 60 + int(m.group(2)) == pytest.approx(fast_s, abs=1.5)  # whole seconds, 5 Hz GPS
    assert float(d.group(1)) == pytest.approx(dist, rel=0.05)


def test_pyulog_reads_the_sitls_flight_log(dash, tmp_path):
    tlog, ulog = dash
    info = _run(_tool("ulog_info"), str(ulog))
    assert "SW Version: v1.14.0" in info and "sys_name: PX4" in info
    for topic in ("vehicle_local_position", "vehicle_attitude", "vehicle_rates_setpoint", "actuator_outputs",
                  "vehicle_status"):
        assert re.search(rf"^\s*{topic} \(0, \d+\)\s+\d+", info, re.M), topic
    _run(_tool("ulog2csv"), "-o", str(tmp_path), str(ulog))
    (lp,) = tmp_path.glob("*_vehicle_local_position_0.csv")
    rows = list(csv.DictReader(lp.open()))
    x = [float(r["x"]) for r in rows]  # NED: the dash along ENU x (east) is along y
    y = [float(r["y"]) for r in rows]
    # the flight log saw what the telemetry saw (10 Hz here, 30 Hz there)
    a = read_tlog(tlog).arrays("LOCAL_POSITION_NED", sysid=1, compid=1)
    assert max(y) == pytest.approx(float(a["y"].max()), abs=0.2) and max(y) > 15.0
    assert max(abs(v) for v in x) < 0.5
    assert all(math.isfinite(float(r["z"])) for r in rows)


def test_the_replayed_global_track_lands_on_the_sitls_local_position(dash):
    # Given the dash's GLOBAL_POSITION_INT (5 Hz) and LOCAL_POSITION_NED (30 Hz) from the autopilot
    tlog, _ = dash
    c = read_tlog(tlog)
    g = c.arrays("GLOBAL_POSITION_INT", sysid=1, compid=1)
    lp = c.arrays("LOCAL_POSITION_NED", sysid=1, compid=1)
    t, ig, il = np.intersect1d(g["time_boot_ms"], lp["time_boot_ms"], return_indices=True)
    assert len(t) > 50 and t[0] == g["time_boot_ms"][0]  # every fix has its local position
    # When the replay turns the fixes into metres from the first fix
    north, east = local_from_global(g["lat"], g["lon"])
    # Then they are where the local position says, to the fixes' resolution (1e-7 deg, truncated:
    # 1.1 cm north, 0.75 cm east here): the same Earth model both ways (WGS-84's radius would put
    # the far end of the dash 3.5 cm off)
    x = lp["x"][il].astype(np.float64) - float(lp["x"][il[0]])
    y = lp["y"][il].astype(np.float64) - float(lp["y"][il[0]])
    assert float(np.max(y)) > 20.0
    assert np.max(np.abs(north[ig] - x)) < 0.0112 + 1e-3
    assert np.max(np.abs(east[ig] - y)) < 0.0076 + 1e-3
