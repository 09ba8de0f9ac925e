"""Third-party MAVLink clients against ``fxt sitl`` (docs/mavlink.md: "third-party MAVLink tools
(pymavlink, MAVProxy, MAVSDK) treat the SITL as an autopilot").

Each group runs only where its client is installed and skips cleanly elsewhere (the default CI
installs none of MAVSDK or MAVProxy); where it runs, every test asserts (no xfail: a regression,
e.g. INT32 parameters sent C-cast instead of byte-wise, fails):

* MAVSDK: ``pip install mavsdk-grpc`` (its Python API as ``mavsdk_grpc``, with a bundled
  ``mavsdk_server``; the older gRPC package ``mavsdk<4`` works the same way). The test starts
  ``mavsdk_server -p PORT udpin://127.0.0.1:PORT`` itself and connects with
  ``System(mavsdk_server_address=..., port=...)``.
* MAVProxy: ``pip install MAVProxy`` (``mavproxy.py`` on the GCS link, commands through its stdin).
* pymavlink's ``mavlogdump.py`` on a tlog written by ``fxt fly --tlog``.

Everything runs on 127.0.0.1 with free ports (bound to port 0 first), every wait has a deadline,
and every process started here is ended in teardown. Note: mavsdk_server 4.0.5 has no option for
its gRPC bind address and listens on 0.0.0.0; only loopback traffic is ever sent to it.
"""

from __future__ import annotations

import asyncio
import csv
import io
import math
import re
import shutil
import struct
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from px4_rigs import (  # the shared rigs of the third-party tests
    HOVER,
    LOOPBACK,
    ROOT,
    START_S,
    MavproxySession,
    MavsdkRig,
    Sitl,
    _first,
    _until,
    tail,
)

# every test here runs a third-party client, and each group's rig (a SITL process and the client's)
# takes seconds to start
pytestmark = [pytest.mark.third_party, pytest.mark.slow]


@pytest.fixture(scope="module")
def mavsdk_rig(tmp_path_factory) -> Iterator[MavsdkRig]:
    rig = MavsdkRig(tmp_path_factory.mktemp("mavsdk"))
    try:
        yield rig
    finally:
        rig.stop()


def test_mavsdk_connects_and_reports_health_ok(mavsdk_rig):
    async def scenario(drone, mod):
        st = await _until(drone.core.connection_state(), lambda s: s.is_connected, 10)
        assert st.is_connected
        ver = await asyncio.wait_for(drone.info.get_version(), 10)  # AUTOPILOT_VERSION, asked at connect
        assert (ver.flight_sw_major, ver.flight_sw_minor) == (1, 14)
        h = await _until(drone.telemetry.health(), lambda h: h.is_armable, 10)
        assert h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
        assert h.is_local_position_ok and h.is_home_position_ok
        mode = await _first(drone.telemetry.flight_mode(), 5)
        assert mode == mod.telemetry.FlightMode.HOLD
        assert await _first(drone.telemetry.armed(), 5) is False
        assert await _first(drone.telemetry.landed_state(), 5) == mod.telemetry.LandedState.IN_AIR
        pv = await _first(drone.telemetry.position_velocity_ned(), 5)
        assert pv.position.down_m == pytest.approx(-1.0, abs=0.05)  # the launch hold at 1 m
        e = await _first(drone.telemetry.attitude_euler(), 5)
        assert e.yaw_deg == pytest.approx(90.0, abs=1.0)  # paper yaw 0 (ENU +x = east) is NED yaw 90 deg

    mavsdk_rig.run(scenario)


def test_mavsdk_reads_parameters(mavsdk_rig):
    async def scenario(drone, mod):
        await _until(drone.core.connection_state(), lambda s: s.is_connected, 10)
        assert await asyncio.wait_for(drone.param.get_param_float("COM_OF_LOSS_T"), 10) == pytest.approx(1.0)
        await asyncio.wait_for(drone.param.set_param_float("MPC_LAND_SPEED", 0.8), 10)
        assert await asyncio.wait_for(drone.param.get_param_float("MPC_LAND_SPEED"), 10) == pytest.approx(0.8)
        await asyncio.wait_for(drone.param.set_param_float("MPC_LAND_SPEED", 0.7), 10)
        return await asyncio.wait_for(drone.param.get_param_int("COM_OBL_RC_ACT"), 10)

    value = mavsdk_rig.run(scenario)
    # INT32 parameters go out byte-wise (the int32's bytes in the float field), as PX4 sends them and
    # MAVSDK decodes them; a C cast (float(5)) would read back as 5.0's bits, 1084227584
    c_cast_5 = struct.unpack("<i", struct.pack("<f", 5.0))[0]
    assert value != c_cast_5, "INT32 parameter sent C-cast (float(value)) instead of byte-wise"
    assert value == 5


def test_mavsdk_arms_and_climbs_in_offboard_attitude_rate(mavsdk_rig):
    async def scenario(drone, mod):
        tel, off = mod.telemetry, mod.offboard
        await _until(drone.core.connection_state(), lambda s: s.is_connected, 10)
        await _until(drone.telemetry.health(), lambda h: h.is_armable, 10)
        await asyncio.wait_for(drone.action.arm(), 10)
        await _until(drone.telemetry.armed(), bool, 5)
        # MAVSDK needs a setpoint before start(). thrust is T / T_max (docs/mavlink.md): hover is
        # m g / T_max = 0.468 * 9.81 / 11.92 = 0.385 for paper_quad (0.62 = hover_omega / omega_max is
        # the rotor-speed ratio, not the thrust), so 0.62 and 0.7 both climb (about 6 and 8 m/s^2)
        await drone.offboard.set_attitude_rate(off.AttitudeRate(0.0, 0.0, 0.0, 0.62))
        await asyncio.wait_for(drone.offboard.start(), 10)
        assert await drone.offboard.is_active()
        await drone.offboard.set_attitude_rate(off.AttitudeRate(0.0, 0.0, 0.0, 0.7))
        p0 = await _first(drone.telemetry.position_velocity_ned(), 5)
        await _until(drone.telemetry.flight_mode(), lambda m: m == tel.FlightMode.OFFBOARD, 5)
        p1 = await _until(drone.telemetry.position_velocity_ned(),
                          lambda pv: pv.position.down_m < p0.position.down_m - 1.0, 5)
        assert p1.velocity.down_m_s < -1.0  # climbing (NED down velocity negative)
        assert abs(p1.position.north_m) < 0.1 and abs(p1.position.east_m) < 0.1  # level: straight up
        await asyncio.wait_for(drone.offboard.stop(), 10)
        await _until(drone.telemetry.flight_mode(), lambda m: m == tel.FlightMode.HOLD, 5)
        await asyncio.wait_for(drone.action.land(), 10)
        await _until(drone.telemetry.flight_mode(), lambda m: m == tel.FlightMode.LAND, 5)
        # Hold brakes the climb first; then the descent at MPC_LAND_SPEED (0.7 m/s)
        await _until(drone.telemetry.position_velocity_ned(), lambda pv: pv.velocity.down_m_s > 0.5, 15)

    mavsdk_rig.run(scenario, timeout=55.0)


# ---------------------------------------------------------------------------------------- MAVProxy
@pytest.fixture(scope="module")
def mavproxy(tmp_path_factory) -> Iterator[MavproxySession]:
    try:
        import MAVProxy  # noqa: F401 -- imported only to see whether it is installed
    except ImportError:
        pytest.skip("MAVProxy (pip install MAVProxy) is not installed")
    exe = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
    if not Path(exe).is_file():
        pytest.skip("mavproxy.py is not on PATH")
    s = MavproxySession(tmp_path_factory.mktemp("mavproxy"), exe)
    try:
        s.expect(r"Detected vehicle 1:1", START_S)
        yield s
    finally:
        s.stop()


def test_mavproxy_detects_the_px4_quad_and_its_mode(mavproxy):
    mavproxy.expect(r"online system 1", 10)
    mavproxy.expect(r"Mode LOITER", 10)  # PX4 Hold (AUTO.LOITER), decoded from custom_mode
    mark = mavproxy.send("status HEARTBEAT")
    hb = mavproxy.expect(r"HEARTBEAT \{type : (\d+), autopilot : (\d+), base_mode : (\d+), custom_mode : (\d+)",
                         10, mark)
    assert (int(hb[1]), int(hb[2])) == (2, 12)  # MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4
    assert int(hb[4]) == 0x03040000  # AUTO.LOITER
    mark = mavproxy.send("mode")  # no argument: the PX4 mode list (pymavlink's px4_map)
    mavproxy.expect(r"Available modes:.*OFFBOARD", 10, mark)


def test_mavproxy_downloads_the_parameters(mavproxy):
    # MAVProxy tries MAVLink FTP first (the SITL has none: "FTP: request timed out"), then PARAM_REQUEST_LIST
    n = int(mavproxy.expect(r"Received (\d+) parameters", 30)[1])
    assert n >= 19
    mark = mavproxy.send("param show COM_OF_LOSS_T")
    mavproxy.expect(r"COM_OF_LOSS_T\s+1\.0\b", 10, mark)
    mark = mavproxy.send("param show MPC_LAND_SPEED")
    mavproxy.expect(r"MPC_LAND_SPEED\s+0\.69999", 10, mark)


def test_mavproxy_mode_arm_and_land(mavproxy):
    # MAVProxy 1.8's "mode NAME" passes pymavlink's PX4 mode tuple where a float goes ("required argument
    # is not a float"), a client bug; MAV_CMD_DO_SET_MODE by hand works
    mark = mavproxy.send("long DO_SET_MODE 1 6 0")  # OFFBOARD without setpoints
    mavproxy.expect(r"DO_SET_MODE: TEMPORARILY_REJECTED", 10, mark)
    mark = mavproxy.send("long DO_SET_MODE 1 1 0")  # MANUAL: no manual control input
    mavproxy.expect(r"DO_SET_MODE: DENIED", 10, mark)
    mark = mavproxy.send("arm throttle")
    mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", 10, mark)
    mavproxy.expect(r"ARMED", 10, mark)
    mark = mavproxy.send("long NAV_LAND")
    mavproxy.expect(r"NAV_LAND: ACCEPTED", 10, mark)
    mavproxy.expect(r"Mode LAND", 10, mark)
    # 1 m at MPC_LAND_SPEED 0.7 m/s, then COM_DISARM_LAND 2 s on the ground
    mavproxy.expect(r"DISARMED", 15, mark)


def test_mavproxy_reports_no_fence_breach(mavproxy):
    # MAVProxy's fence module starts 'healthy' and says 'fence breach' as soon as SYS_STATUS shows the
    # MAV_SYS_STATUS_GEOFENCE health bit clear; the SITL has no fence, so it reports it healthy
    mavproxy.expect(r"Mode LOITER", 10)
    # (a SYS_STATUS MAVProxy has shown was also handed to its fence module: they read each message in turn)
    mark = mavproxy.send("status SYS_STATUS")
    st = mavproxy.expect(r"SYS_STATUS \{onboard_control_sensors_present : (\d+), onboard_control_sensors_enabled : "
                         r"(\d+), onboard_control_sensors_health : (\d+)", 10, mark)
    geofence = 1 << 20  # MAV_SYS_STATUS_GEOFENCE
    assert int(st[1]) & geofence and int(st[2]) & geofence and int(st[3]) & geofence, st[0]
    assert "fence breach" not in mavproxy.text.lower(), mavproxy.text[-2000:]


def test_mavproxy_shows_integer_parameters(mavproxy):
    mavproxy.expect(r"Received (\d+) parameters", 30)
    mark = mavproxy.send("param show COM_OBL_RC_ACT")
    m = mavproxy.expect(r"COM_OBL_RC_ACT\s+(-?\d+)", 10, mark)
    # MAVProxy decodes a PX4's INT32 PARAM_VALUE byte-wise, as PX4 sends it; a C-cast 5 (5.0) would
    # show 5.0's bits, 1084227584
    assert int(m[1]) != 1084227584, "INT32 parameter sent C-cast (float(value)) instead of byte-wise"
    assert int(m[1]) == 5


# ------------------------------------------------------------------------------ pymavlink mavlogdump
def _is_python_script(path: Path) -> bool:
    """A Python file (not a shell shim such as pyenv's, which ``python3 FILE`` cannot run)."""
    try:
        with path.open("rb") as fh:
            first = fh.readline(200)
    except OSError:
        return False
    return not first.startswith(b"#!") or b"python" in first


def _mavlogdump() -> list[str]:
    pymavlink = pytest.importorskip("pymavlink")
    cands = [Path(sys.executable).with_name("mavlogdump.py"),
             Path(pymavlink.__file__).parent / "tools" / "mavlogdump.py"]
    if w := shutil.which("mavlogdump.py"):
        cands.append(Path(w))
    for c in cands:
        if c.is_file() and _is_python_script(c):
            return [sys.executable, str(c)]
    pytest.skip("mavlogdump.py (pymavlink's tool) is not installed")


def _short_hover(tmp_path: Path) -> Path:
    """hover.toml cut to 2 s (the tlog only needs a few ticks); hover.toml itself if its text changed."""
    text = HOVER.read_text()
    short, n1 = re.subn(r"(?m)^duration\s*=\s*[0-9.]+", "duration = 2.0", text)
    short, n2 = re.subn(r"(?m)^window\s*=\s*\[[^\]]*\]", "window = [0.0, 2.0]", short)
    if n1 != 1 or n2 != 1:
        return HOVER
    path = tmp_path / "hover_short.toml"
    path.write_text(short)
    return path


@pytest.fixture(scope="module")
def fly_tlog(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("tlog")
    mission = _short_hover(tmp)
    sitl = Sitl(tmp, mission=mission, realtime=False, gcs=False)  # lockstep, the default
    tlog = tmp / "fly.tlog"
    try:
        try:
            r = subprocess.run([sys.executable, "-m", "fxt_offboard.cli", "fly", str(mission), "-q",
                                "--connect", f"udpin:{LOOPBACK}:{sitl.remote_port}", "--tlog", str(tlog)],
                               cwd=ROOT, capture_output=True, text=True, timeout=50, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired as exc:
            pytest.fail(f"fxt fly did not finish in 50 s: {exc.stdout!r} {exc.stderr!r}\n{tail(sitl.log)}")
        assert r.returncode == 0, f"fxt fly failed:\n{r.stdout}\n{r.stderr}\n--- sitl ---\n{tail(sitl.log)}"
    finally:
        sitl.stop()
    assert tlog.stat().st_size > 0
    return tlog


def _dump(tool: list[str], *args: str) -> str:
    r = subprocess.run([*tool, *args], capture_output=True, text=True, timeout=50, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, f"mavlogdump.py {' '.join(args)} failed:\n{r.stderr[-3000:]}"
    return r.stdout


def test_mavlogdump_reads_our_tlog_as_csv(fly_tlog):
    tool = _mavlogdump()
    rows = list(csv.reader(io.StringIO(_dump(tool, "--types", "ATTITUDE", "--format", "csv", str(fly_tlog)))))
    head, data = rows[0], [r for r in rows[1:] if r]
    assert head[:5] == ["timestamp", "ATTITUDE.time_boot_ms", "ATTITUDE.roll", "ATTITUDE.pitch", "ATTITUDE.yaw"]
    assert len(data) > 100  # ATTITUDE at 100 Hz for a few seconds
    t_boot = [int(r[1]) for r in data]
    assert t_boot == sorted(t_boot)
    stamps = [float(r[0]) for r in data]
    assert stamps == sorted(stamps) and stamps[0] > 1e9  # tlog stamps: UNIX epoch seconds
    roll, pitch, yaw = (float(data[0][i]) for i in (2, 3, 4))
    assert abs(roll) < 0.05 and abs(pitch) < 0.05  # a hover start
    assert yaw == pytest.approx(math.pi / 2, abs=0.05)  # paper yaw 0 is NED yaw +90 deg

    rows = list(csv.reader(io.StringIO(_dump(tool, "--types", "LOCAL_POSITION_NED", "--format", "csv",
                                             str(fly_tlog)))))
    z = rows[0].index("LOCAL_POSITION_NED.z")
    assert float(rows[1][z]) == pytest.approx(-1.0, abs=0.05)  # 1 m up is NED z = -1


def test_mavlogdump_sees_the_flight_and_the_meta_records(fly_tlog):
    tool = _mavlogdump()
    types = set(_dump(tool, "--show-types", str(fly_tlog)).split())
    assert {"HEARTBEAT", "ATTITUDE", "ODOMETRY", "COMMAND_LONG", "COMMAND_ACK", "STATUSTEXT",
            "DEBUG_FLOAT_ARRAY", "SET_ACTUATOR_CONTROL_TARGET"} <= types
    text = _dump(tool, "--types", "STATUSTEXT", str(fly_tlog))
    assert "fxt meta controller=afxtdobc" in text and "fxt meta mission=hover" in text
    acks = _dump(tool, "--types", "COMMAND_ACK", str(fly_tlog))
    assert re.search(r"command : 400, result : 0", acks)  # the arming was accepted
