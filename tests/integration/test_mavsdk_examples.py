"""MAVSDK-Python's own example programs (``mavsdk_examples/``, copied unchanged) against
``fxt sitl --realtime``, run as a user runs them: ``python3 EXAMPLE.py``, with only the import of the
gRPC package, the connection URL and the gRPC port substituted. Those that end by themselves must end with exit
status 0 and the vehicle having done what the example intends; an example that needs hardware the
SITL lacks (calibration) must fail fast and cleanly instead of hanging.

Each example starts its own mavsdk_server, on a free gRPC port instead of MAVSDK's default one
(another mavsdk_server on the machine may hold the default, and the example would then fly that
server's vehicle), and talks MAVLink on 127.0.0.1 only. Every run
has a deadline, after which the example's whole process group (it and its mavsdk_server) is ended.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from px4_rigs import LOOPBACK, ROOT, Sitl, _mavsdk_module, free_tcp_port, tail

pytestmark = [pytest.mark.third_party, pytest.mark.slow]

EXAMPLES = Path(__file__).resolve().parent / "mavsdk_examples"
UPSTREAM_URL = "udpin://0.0.0.0:14540"


def _prepared(name: str, module: str, port: int, workdir: Path) -> Path:
    """The example with its two substitutions (the gRPC package's import, the connection URL)."""
    return _prepared_from(EXAMPLES / f"{name}.py", module, port, workdir)


def _prepared_from(source: Path, module: str, port: int, workdir: Path) -> Path:
    src = source.read_text()
    src, n_import = re.subn(r"(?m)^from mavsdk(?=[. ])", f"from {module}", src)
    assert n_import >= 1 and src.count(UPSTREAM_URL) == 1 and src.count("System()") == 1, \
        f"{source.name} no longer looks as expected"
    src = src.replace(UPSTREAM_URL, f"udpin://{LOOPBACK}:{port}")
    src = src.replace("System()", f"System(port={free_tcp_port()})")
    path = workdir / source.name
    path.write_text(src)
    return path


def _run(script: Path, cwd: Path, timeout: float, until: str | None = None) -> tuple[int | None, str, float]:
    """(exit status, output, wall seconds); a run past its deadline is ended and fails the test.

    With ``until``, the run is over once that text is in its output: MAVSDK-Python 4.0.5 does not
    exit after an example's uncaught exception (its non-daemon thread that reads mavsdk_server's
    output waits for a server that only its atexit hook stops), so the example is given 3 s to
    exit and then ended; the exit status is then None.
    """
    out = cwd / f"{script.stem}.out"
    t0 = time.monotonic()
    rc = None
    with open(out, "wb") as f:
        p = subprocess.Popen([sys.executable, str(script)], cwd=cwd, stdout=f, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            deadline = t0 + timeout
            while rc is None and time.monotonic() < deadline:
                rc = p.poll()
                if rc is None and until is not None and until in out.read_text(errors="replace"):
                    try:
                        rc = p.wait(3.0)
                    except subprocess.TimeoutExpired:
                        break
                time.sleep(0.1)
            if rc is None and (until is None or until not in out.read_text(errors="replace")):
                pytest.fail(f"{script.name} did not end within {timeout:g} s:\n{tail(out)}")
        finally:
            with contextlib.suppress(ProcessLookupError):  # the example and its mavsdk_server, if either is still there
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return rc, out.read_text(errors="replace"), time.monotonic() - t0


@pytest.fixture
def sitl(tmp_path):
    module, _ = _mavsdk_module()
    s = Sitl(tmp_path, mission=None, gcs=True, duration=600.0)
    try:
        yield s, module
    finally:
        s.stop()


def _fence_count(sitl: Sitl) -> int:
    """The fence the SITL holds, downloaded over its GCS link with pymavlink (MISSION_TYPE_FENCE)."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(f"udpin:{LOOPBACK}:{sitl.gcs_remote_port}", source_system=255)
    try:
        assert m.wait_heartbeat(timeout=10) is not None
        m.mav.mission_request_list_send(1, 1, mavutil.mavlink.MAV_MISSION_TYPE_FENCE)
        msg = m.recv_match(type="MISSION_COUNT", blocking=True, timeout=10)
        assert msg is not None and msg.mission_type == mavutil.mavlink.MAV_MISSION_TYPE_FENCE
        return msg.count
    finally:
        m.close()


def test_geofence_uploads_the_fence_around_home(sitl, tmp_path):
    s, module = sitl
    # As shipped, the example sends an empty circle (radius 0) beside its polygon, which MAVSDK 4.0.5
    # refuses itself, before any MAVLink leaves it (INVALID_ARGUMENT; the SITL sees no MISSION_COUNT)
    rc, out, _ = _run(_prepared("geofence", module, s.remote_port, tmp_path), tmp_path, 60,
                      until="GeofenceError")
    assert "INVALID_ARGUMENT" in out and rc != 0, out
    assert _fence_count(s) == 0
    # With the real circle the example carries commented out (10 m around a corner), it uploads
    src = (EXAMPLES / "geofence.py").read_text()
    zero = "circle = Circle(Point(0, 0), 0, FenceType.INCLUSION)"
    assert src.count(zero) == 1 and src.count("# circle = Circle(p1, 10.0, FenceType.INCLUSION)") == 1
    fixed = tmp_path / "fixed"
    fixed.mkdir()
    (fixed / "geofence.py").write_text(src.replace(zero, "circle = Circle(p1, 10.0, FenceType.INCLUSION)"))
    script = _prepared_from(fixed / "geofence.py", module, s.remote_port, fixed)
    rc, out, _ = _run(script, fixed, 60)
    assert rc == 0, f"{out}\n--- sitl ---\n{tail(s.log)}"
    assert "Geofence uploaded!" in out
    assert _fence_count(s) == 5  # the polygon's four vertices and the circle


def test_calibration_fails_fast_and_cleanly(sitl, tmp_path):
    s, module = sitl
    rc, out, wall = _run(_prepared("calibration", module, s.remote_port, tmp_path), tmp_path, 60,
                         until="CalibrationError")
    # the SITL refuses calibration at once (its simulated sensors need none): MAVSDK raises
    assert rc != 0 and "CalibrationError" in out and "COMMAND_DENIED" in out, out
    assert "Gyroscope calibration finished" not in out, out
    assert wall < 30
    s.check_alive()


def _flight_log(tmp_path: Path) -> Path:
    """A flight log of the SITL's: a 2 s hover flown by ``fxt run`` (lockstep), its ULog next to the tlog."""
    text = (ROOT / "missions" / "hover.toml").read_text()
    text = re.sub(r"(?m)^duration\s*=\s*[0-9.]+", "duration = 2.0", text)
    text = re.sub(r"(?m)^window\s*=\s*\[[^\]]*\]", "window = [0.0, 2.0]", text)
    mission = tmp_path / "hover_short.toml"
    mission.write_text(text)
    r = subprocess.run([sys.executable, "-m", "fxt_offboard.cli", "run", str(mission), "-q", "--tlog",
                        str(tmp_path / "flight.tlog")], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr[-3000:]
    return tmp_path / "flight.ulg"


def test_logfile_download_fetches_the_flight_log_byte_for_byte(tmp_path):
    module, _ = _mavsdk_module()
    pyulog = pytest.importorskip("pyulog")
    ulg = _flight_log(tmp_path)
    sd = tmp_path / "sd"  # the SITL's log folder, holding that flight as an SD card would
    (sd / "2025-06-15").mkdir(parents=True)
    stored = sd / "2025-06-15" / "15_06_40.ulg"
    stored.write_bytes(ulg.read_bytes())
    s = Sitl(tmp_path, mission=None, gcs=False, duration=600.0, log_dir=sd)
    try:
        work = tmp_path / "download"
        work.mkdir()
        rc, out, _ = _run(_prepared("logfile_download", module, s.remote_port, tmp_path), work, 120)
        assert rc == 0, f"{out}\n--- sitl ---\n{tail(s.log)}"
    finally:
        s.stop()
    assert "Log 0 from 2025-06-15T15:06:40Z" in out  # the progress lines are MAVSDK's, the bytes the check
    (got,) = work.glob("log-*.ulog")
    assert got.name == "log-2025-06-15T15-06-40Z.ulog"
    assert got.read_bytes() == stored.read_bytes()
    u = pyulog.ULog(str(got))
    assert not u.file_corruption and "vehicle_local_position" in {d.name for d in u.data_list}


def test_do_orbit_takes_off_orbits_and_returns(sitl, tmp_path):
    s, module = sitl
    rc, out, _ = _run(_prepared("do_orbit", module, s.remote_port, tmp_path), tmp_path, 150)
    assert rc == 0, f"{out}\n--- sitl ---\n{tail(s.log)}"
    events = tail(s.log, 100_000)
    for what in ("armed", "mode AUTO.TAKEOFF", "mode POSCTL", "mode AUTO.RTL"):
        assert what in events, f"no '{what}' in the SITL's events:\n{events}"
    assert events.index("mode AUTO.TAKEOFF") < events.index("mode POSCTL") < events.index("mode AUTO.RTL")
