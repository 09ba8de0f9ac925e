"""MAVSDK and MAVProxy doing what PX4 users do, against ``fxt sitl --realtime`` on its default vehicle
(missions/px4_sitl.toml: the PX4-like quadrotor on the ground at home), docs/mavlink.md. Each MAVSDK
scenario does what one of MAVSDK-Python's example programs does (takeoff_and_land, the offboard_*
family, goto, do_orbit, return-to-launch, mission, mission_raw, mission_import, geofence,
logfile_download, calibration, all_params, firmware_version), written here against MAVSDK's API, and
checks that the vehicle did what the example intends; each ends landed and disarmed. MAVProxy
downloads the parameters (no MAVLink FTP wait: the SITL NAKs at once) and round-trips a mission
with ``wp load`` / ``wp list`` that the SITL then flies in AUTO.MISSION.

The SITL runs at twice real time (``--speed 2``, like PX4_SIM_SPEED_FACTOR); MAVSDK's own timeouts
are wall-clock and generous. Skipped where MAVSDK or MAVProxy is not installed.
"""

from __future__ import annotations

import asyncio
import json
import math
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from px4_rigs import START_S, MavproxySession, MavsdkRig, _first, _until

pytestmark = [pytest.mark.third_party, pytest.mark.slow]

SPEED = 2.0
HOME = (47.397742, 8.545594)
M_PER_DEG_LAT = 111_195.0


def north_east_m(lat: float, lon: float) -> tuple[float, float]:
    return ((lat - HOME[0]) * M_PER_DEG_LAT, (lon - HOME[1]) * M_PER_DEG_LAT * math.cos(math.radians(HOME[0])))


def latlon(north: float, east: float) -> tuple[float, float]:
    return (HOME[0] + north / M_PER_DEG_LAT, HOME[1] + east / (M_PER_DEG_LAT * math.cos(math.radians(HOME[0]))))


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Iterator[MavsdkRig]:
    r = MavsdkRig(tmp_path_factory.mktemp("px4-clients"), mission=None, speed=SPEED, duration=3000.0)
    try:
        yield r
    finally:
        r.stop()


async def _ready(drone):
    await _until(drone.core.connection_state(), lambda s: s.is_connected, 20)
    await _until(drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 20)


async def _landed_and_disarmed(drone, timeout: float = 60.0):
    await _until(drone.telemetry.in_air(), lambda a: not a, timeout)
    await _until(drone.telemetry.armed(), lambda a: not a, timeout)


async def _altitude(drone) -> float:
    return (await _first(drone.telemetry.position())).relative_altitude_m


def test_firmware_version_and_all_params_look_like_px4(rig):
    async def scenario(drone, mod):
        await _ready(drone)
        ver = await asyncio.wait_for(drone.info.get_version(), 10)
        params = await asyncio.wait_for(drone.param.get_all_params(), 30)
        return ver, {p.name: p.value for p in params.float_params}, {p.name: p.value for p in params.int_params}

    ver, floats, ints = rig.run(scenario)
    assert (ver.flight_sw_major, ver.flight_sw_minor) == (1, 14)
    # the parameters copied PX4 scripts set, with PX4's meaning and defaults
    assert floats["MC_ROLLRATE_P"] == pytest.approx(0.15) and floats["MC_YAWRATE_P"] == pytest.approx(0.2)
    assert floats["MPC_XY_VEL_MAX"] == pytest.approx(12.0) and floats["MPC_THR_HOVER"] == pytest.approx(0.574)
    assert ints["NAV_RCL_ACT"] == 2 and ints["COM_OBL_RC_ACT"] == 5 and len(floats) + len(ints) >= 80


def test_takeoff_and_land(rig):
    async def scenario(drone, mod):
        await _ready(drone)
        await drone.action.arm()
        await drone.action.takeoff()
        await _until(drone.telemetry.position(), lambda p: p.relative_altitude_m > 2.3, 30)
        assert await _first(drone.telemetry.in_air())
        await drone.action.land()
        await _landed_and_disarmed(drone)
        return await _first(drone.telemetry.position())

    p = rig.run(scenario, timeout=120)
    assert math.hypot(*north_east_m(p.latitude_deg, p.longitude_deg)) < 0.5  # landed where it took off


def test_offboard_velocity_body_turns_climbs_and_flies_its_nose(rig):
    async def scenario(drone, mod):
        off = mod.offboard
        await _ready(drone)
        await drone.action.arm()
        await drone.offboard.set_velocity_body(off.VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
        await drone.offboard.start()  # refused in PX4's face before: BODY_NED was not taken
        h0 = (await _first(drone.telemetry.heading())).heading_deg
        await drone.offboard.set_velocity_body(off.VelocityBodyYawspeed(0.0, 0.0, -1.0, 60.0))
        await asyncio.sleep(3.0 / SPEED)  # 3 s of flight: 180 deg clockwise, 3 m up
        h1 = (await _first(drone.telemetry.heading())).heading_deg
        alt = await _altitude(drone)
        await drone.offboard.set_velocity_body(off.VelocityBodyYawspeed(2.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(4.0 / SPEED)
        v = await _first(drone.telemetry.velocity_ned())
        h2 = (await _first(drone.telemetry.heading())).heading_deg
        await drone.offboard.stop()
        await drone.action.land()
        await _landed_and_disarmed(drone)
        return h0, h1, alt, v, h2

    h0, h1, alt, v, h2 = rig.run(scenario, timeout=150)
    assert (h1 - h0) % 360.0 == pytest.approx(180.0, abs=25.0)
    assert alt == pytest.approx(3.0, abs=1.0)
    # forward is along the (new) heading, at 2 m/s
    assert abs((h2 - h1 + 180.0) % 360.0 - 180.0) < 30.0  # (the turn's momentum carries it on a little)
    assert v.north_m_s == pytest.approx(2.0 * math.cos(math.radians(h2)), abs=0.3)
    assert v.east_m_s == pytest.approx(2.0 * math.sin(math.radians(h2)), abs=0.3)


def test_offboard_attitude_at_60_percent_thrust_stays_near_the_ground(rig):
    async def scenario(drone, mod):
        off = mod.offboard
        await _ready(drone)
        await drone.action.arm()
        await drone.offboard.set_attitude(off.Attitude(0.0, 0.0, 0.0, 0.0))
        await drone.offboard.start()
        await drone.offboard.set_attitude(off.Attitude(0.0, 0.0, 0.0, 0.7))
        await asyncio.sleep(2.0 / SPEED)
        await drone.offboard.set_attitude(off.Attitude(0.0, 0.0, 0.0, 0.6))
        await asyncio.sleep(2.0 / SPEED)
        alt, v = await _altitude(drone), await _first(drone.telemetry.velocity_ned())
        await drone.offboard.stop()
        await drone.action.land()
        await _landed_and_disarmed(drone, 90)
        return alt, v

    alt, v = rig.run(scenario, timeout=150)
    assert 1.0 < alt < 20.0 and -v.down_m_s < 6.0  # drag and a PX4-like hover thrust: no 38 m/s climb


def test_goto_orbit_and_return_to_launch(rig):
    async def scenario(drone, mod):
        await _ready(drone)
        home_amsl = (await _first(drone.telemetry.home())).absolute_altitude_m
        await drone.action.arm()
        await drone.action.takeoff()
        await _until(drone.telemetry.position(), lambda p: p.relative_altitude_m > 2.3, 30)
        lat, lon = latlon(20.0, 0.0)
        await drone.action.goto_location(lat, lon, home_amsl + 10.0, 0.0)  # DO_REPOSITION
        p = await _until(drone.telemetry.position(),
                         lambda p: math.hypot(*(a - b for a, b in zip(north_east_m(p.latitude_deg, p.longitude_deg),
                                                                    (20.0, 0.0)))) < 0.5
                         and abs(p.relative_altitude_m - 10.0) < 0.5, 60)
        lat, lon = latlon(30.0, 0.0)
        await drone.action.do_orbit(radius_m=10.0, velocity_ms=2.0,
                                    yaw_behavior=mod.action.OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER,
                                    latitude_deg=lat, longitude_deg=lon, absolute_altitude_m=home_amsl + 10.0)
        await asyncio.sleep(20.0 / SPEED)
        radii = []
        for _ in range(10):
            q = await _first(drone.telemetry.position())
            n, e = north_east_m(q.latitude_deg, q.longitude_deg)
            radii.append(math.hypot(n - 30.0, e))
            await asyncio.sleep(0.5 / SPEED)
        await drone.action.return_to_launch()
        await _landed_and_disarmed(drone, 120)
        end = await _first(drone.telemetry.position())
        return p, radii, end, await _first(drone.telemetry.home())

    _p, radii, end, home = rig.run(scenario, timeout=300)
    assert all(r == pytest.approx(10.0, abs=1.0) for r in radii)
    n, e = north_east_m(end.latitude_deg, end.longitude_deg)
    hn, he = north_east_m(home.latitude_deg, home.longitude_deg)
    assert math.hypot(n - hn, e - he) < 1.0  # back home (set where it was armed, as PX4 does)


def test_mission_with_return_after_it_flies_and_lands_home(rig):
    async def scenario(drone, mod):
        ms = mod.mission
        await _ready(drone)
        items = []
        for n, e in ((15.0, 0.0), (15.0, 15.0), (0.0, 15.0)):
            lat, lon = latlon(n, e)
            items.append(ms.MissionItem(lat, lon, 8.0, 5.0, True, math.nan, math.nan, ms.MissionItem.CameraAction.NONE,
                                        math.nan, math.nan, 1.0, math.nan, math.nan,
                                        ms.MissionItem.VehicleAction.NONE))
        await drone.mission.set_return_to_launch_after_mission(True)
        await drone.mission.upload_mission(ms.MissionPlan(items))
        await drone.action.arm()
        await drone.mission.start_mission()
        prog = await _until(drone.mission.mission_progress(), lambda m: m.current == m.total, 120)
        await _landed_and_disarmed(drone, 120)
        return prog, await _first(drone.telemetry.position()), await _first(drone.telemetry.home())

    prog, end, home = rig.run(scenario, timeout=300)
    assert prog.total == 3
    n, e = north_east_m(end.latitude_deg, end.longitude_deg)
    hn, he = north_east_m(home.latitude_deg, home.longitude_deg)
    assert math.hypot(n - hn, e - he) < 1.0


def test_mission_raw_and_a_qgc_plan_upload_download_and_fly(rig, tmp_path):
    plan = tmp_path / "square.plan"
    wps = [latlon(10.0, 0.0), latlon(10.0, 10.0)]
    items = [{"autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3, "type": "SimpleItem",
              "params": [0, 0, 0, None, HOME[0], HOME[1], 6]}]
    items += [{"autoContinue": True, "command": 16, "doJumpId": i + 2, "frame": 3, "type": "SimpleItem",
               "params": [0, 1, 0, None, la, lo, 6]} for i, (la, lo) in enumerate(wps)]
    items.append({"autoContinue": True, "command": 21, "doJumpId": 4, "frame": 3, "type": "SimpleItem",
                  "params": [0, 0, 0, None, wps[-1][0], wps[-1][1], 0]})
    plan.write_text(json.dumps({
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [[HOME[0], HOME[1] + 1e-4, 0]], "version": 2},
        "mission": {"cruiseSpeed": 15, "firmwareType": 12, "hoverSpeed": 5, "items": items,
                    "plannedHomePosition": [HOME[0], HOME[1], 488], "vehicleType": 2, "version": 2}}))

    async def scenario(drone, mod):
        await _ready(drone)
        out = await drone.mission_raw.import_qgroundcontrol_mission(str(plan))
        await drone.mission_raw.upload_mission(out.mission_items)
        await drone.mission_raw.upload_rally_points(out.rally_items)
        back = await drone.mission_raw.download_mission()
        await drone.action.arm()
        await drone.mission.start_mission()
        await _until(drone.telemetry.in_air(), lambda a: a, 30)
        await _landed_and_disarmed(drone, 120)
        return out, back, await _first(drone.telemetry.position())

    out, back, end = rig.run(scenario, timeout=240)
    assert [i.command for i in back] == [22, 16, 16, 21] and len(out.rally_items) == 1
    assert [(i.x, i.y) for i in back] == [(i.x, i.y) for i in out.mission_items]
    n, e = north_east_m(end.latitude_deg, end.longitude_deg)
    assert math.hypot(n - 10.0, e - 10.0) < 1.0  # landed on the NAV_LAND item


def test_geofence_upload_and_the_services_the_sitl_lacks_answer_at_once(rig):
    # the flights this module flew before are in the SITL's log folder (one ULog per armed flight)
    flights = len(list(rig.sitl.log_dir.rglob("*.ulg")))

    async def scenario(drone, mod):
        await _ready(drone)
        gf = mod.geofence
        pts = [gf.Point(*latlon(n, e)) for n, e in ((-10, -10), (10, -10), (10, 10), (-10, 10))]
        await asyncio.wait_for(drone.geofence.upload_geofence(gf.GeofenceData([gf.Polygon(pts, gf.FenceType.INCLUSION)],
                                                                                 [])), 15)
        if flights == 0:  # no flight yet: an empty list, at once
            with pytest.raises(mod.log_files.LogFilesError, match="NO_LOGFILES"):
                await asyncio.wait_for(drone.log_files.get_entries(), 10)
        else:  # the finished flights, at once
            assert len(await asyncio.wait_for(drone.log_files.get_entries(), 10)) == flights

        async def calibrate():
            async for _ in drone.calibration.calibrate_gyro():
                pass
        with pytest.raises(mod.calibration.CalibrationError, match="COMMAND_DENIED"):
            await asyncio.wait_for(calibrate(), 15)

    rig.run(scenario, timeout=60)


# ------------------------------------------------------------------------------------------ MAVProxy
@pytest.fixture(scope="module")
def mavproxy(tmp_path_factory) -> Iterator[MavproxySession]:
    try:
        import MAVProxy  # noqa: F401 -- imported only to see whether it is installed
    except ImportError:
        pytest.skip("MAVProxy (pip install MAVProxy) is not installed")
    exe = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
    if not Path(exe).is_file():
        pytest.skip("mavproxy.py is not on PATH")
    s = MavproxySession(tmp_path_factory.mktemp("mavproxy-px4"), exe, mission=None, speed=SPEED)
    try:
        s.expect(r"Detected vehicle 1:1", START_S)
        yield s
    finally:
        s.stop()


def test_mavproxy_downloads_every_parameter_without_an_ftp_wait(mavproxy):
    n = int(mavproxy.expect(r"Received (\d+) parameters", 30)[1])
    assert n >= 80
    assert "timed out" not in mavproxy.text  # the FTP NAK came at once: no "FTP: request timed out"
    mark = mavproxy.send("param show MPC_THR_HOVER")
    mavproxy.expect(r"MPC_THR_HOVER\s+0\.57", 10, mark)


def test_mavproxy_wp_load_and_list_round_trip_then_the_sitl_flies_it(mavproxy, tmp_path):
    wps = tmp_path / "mission.txt"
    a, b = latlon(8.0, 0.0), latlon(8.0, 8.0)
    lines = ["QGC WPL 110",
             f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]:.7f}\t{HOME[1]:.7f}\t488.0\t1",
             f"1\t0\t3\t22\t0\t0\t0\t0\t{HOME[0]:.7f}\t{HOME[1]:.7f}\t5.0\t1",
             f"2\t0\t3\t16\t0\t1\t0\t0\t{a[0]:.7f}\t{a[1]:.7f}\t5.0\t1",
             f"3\t0\t3\t16\t0\t1\t0\t0\t{b[0]:.7f}\t{b[1]:.7f}\t5.0\t1",
             "4\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1"]
    wps.write_text("\n".join(lines) + "\n")
    mark = mavproxy.send(f"wp load {wps}")
    mavproxy.expect(r"Sent all \d+ waypoints|Loaded \d+ waypoints", 20, mark)
    mark = mavproxy.send("wp list")
    mavproxy.expect(r"Requesting \d+ waypoints", 20, mark)
    # the items came back as sent: takeoff, two waypoints with acceptance radius 1 m, return
    mavproxy.expect(r"22 3 [\d.]+ [\d.]+ 5\.0+ .*\n.*16 3 [\d.]+ [\d.]+ 5\.0+ p1=0\.0 p2=1\.0.*\n"
                    r".*16 3 [\d.]+ [\d.]+ 5\.0+ p1=0\.0 p2=1\.0.*\n.*20 3 ", 20, mark)
    mark = mavproxy.send("arm throttle")
    mavproxy.expect(r"ARMED", 10, mark)
    mark = mavproxy.send("long DO_SET_MODE 1 4 4")  # AUTO.MISSION
    mavproxy.expect(r"DO_SET_MODE: ACCEPTED", 10, mark)
    mavproxy.expect(r"Mode MISSION|Mode AUTO", 10, mark)
    mavproxy.expect(r"Mode RTL", 90, mark)
    mavproxy.expect(r"DISARMED", 90, mark)
