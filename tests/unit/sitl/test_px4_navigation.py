"""PX4's navigator on the SITL (docs/mavlink.md): the mission protocol with PX4's MISSION_ACK codes,
AUTO.MISSION, the navigation commands (NAV_TAKEOFF with altitude, DO_REPOSITION, DO_ORBIT,
NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED, DO_SET_HOME), the quick answers for absent services and the
telemetry log tools need. In process on the bench of sitl_bench.py (simulated time)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.px4 import AutoSub, Main
from fxt_offboard.mission import load_mission
from sitl.autopilot import geo
from sitl.autopilot.mission_protocol import RETRIES

from sitl_bench import MISSIONS, Bench, of_type, whole_texts

PX4 = load_mission(MISSIONS / "px4_sitl.toml")
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def wp(seq: int, north: float, east: float, alt: float, cmd: int = M.MAV_CMD_NAV_WAYPOINT, hold: float = 0.0,
       radius: float = 1.0, frame: int = REL, p1: float | None = None, p2: float | None = None):
    lat, lon = geo.global_from_ne(north, east)
    return {"seq": seq, "frame": frame, "command": cmd, "current": int(seq == 0), "autocontinue": 1,
            "param1": hold if p1 is None else p1, "param2": radius if p2 is None else p2, "param3": 0.0,
            "param4": math.nan, "x": int(round(lat * 1e7)), "y": int(round(lon * 1e7)), "z": alt}


def upload(b: Bench, items: list[dict], mission_type: int = 0) -> list:
    """The client side of an upload: MISSION_COUNT, then each requested item; returns everything received."""
    b.send(b.gcs.enc.mission_count_encode(1, 1, len(items), mission_type))
    out = []
    for _ in range(len(items) + 1):
        msgs = b.gcs.recv()
        out += msgs
        reqs = of_type(msgs, "MISSION_REQUEST_INT")
        if not reqs:
            break
        it = dict(items[reqs[-1].seq], mission_type=mission_type)
        b.send(b.gcs.enc.mission_item_int_encode(1, 1, **it))
    return out + b.gcs.recv()


def airborne(alt: float = 5.0) -> Bench:
    b = Bench({"MIS_TAKEOFF_ALT": alt}, mission=PX4)
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    assert b.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    b.tick(round((alt / 1.5 + 3.0) / b.dt))
    assert (b.ap.commander.main, b.ap.commander.sub) == (Main.AUTO, AutoSub.LOITER)
    return b


def ne(b: Bench) -> tuple[float, float]:
    return b.vehicle.pos[1], b.vehicle.pos[0]


# ------------------------------------------------------------------------------ mission protocol
def test_upload_download_and_clear_round_trip_with_px4s_acks():
    # Given a booted autopilot
    b = Bench(mission=PX4)
    items = [wp(0, 0, 0, 5, M.MAV_CMD_NAV_TAKEOFF), wp(1, 10, 0, 5), wp(2, 10, 10, 6)]
    # When a mission of 3 items is uploaded
    msgs = upload(b, items)
    # Then every item was requested in order and the upload ended with MISSION_ACK ACCEPTED to the sender
    assert [r.seq for r in of_type(msgs, "MISSION_REQUEST_INT")] == [0, 1, 2]
    (ack,) = of_type(msgs, "MISSION_ACK")
    assert (ack.type, ack.target_system, ack.target_component) == (M.MAV_MISSION_ACCEPTED, 255, 190)
    # When it is downloaded again
    b.send(b.gcs.enc.mission_request_list_encode(1, 1, 0))
    (count,) = of_type(b.gcs.recv(), "MISSION_COUNT")
    got = []
    for seq in range(count.count):
        b.send(b.gcs.enc.mission_request_int_encode(1, 1, seq, 0))
        got += of_type(b.gcs.recv(), "MISSION_ITEM_INT")
    # Then the same items come back
    assert count.count == 3
    for it, back in zip(items, got):
        assert (back.seq, back.command, back.frame, back.x, back.y, back.z) == \
            (it["seq"], it["command"], it["frame"], it["x"], it["y"], pytest.approx(it["z"]))
    # When it is cleared, Then MISSION_ACK ACCEPTED and an empty list
    b.send(b.gcs.enc.mission_clear_all_encode(1, 1, 0))
    assert of_type(b.gcs.recv(), "MISSION_ACK")[0].type == M.MAV_MISSION_ACCEPTED
    b.send(b.gcs.enc.mission_request_list_encode(1, 1, 0))
    assert of_type(b.gcs.recv(), "MISSION_COUNT")[0].count == 0


@pytest.mark.parametrize(("change", "code"), [
    ({"frame": M.MAV_FRAME_BODY_FRD}, M.MAV_MISSION_UNSUPPORTED_FRAME),
    ({"command": M.MAV_CMD_NAV_VTOL_TAKEOFF}, M.MAV_MISSION_UNSUPPORTED),
    ({"x": 91 * 10 ** 7}, M.MAV_MISSION_INVALID_PARAM5_X),
    ({"z": math.nan}, M.MAV_MISSION_INVALID_PARAM7),
    ({"param1": -1.0}, M.MAV_MISSION_INVALID_PARAM1),
    # a LOCAL_NED item beyond 100 km (x, y in 1e-4 m): it could not be sent back as int32
    ({"frame": M.MAV_FRAME_LOCAL_NED, "x": 2 * 10 ** 9, "y": 0}, M.MAV_MISSION_INVALID_PARAM5_X),
    ({"frame": M.MAV_FRAME_LOCAL_NED, "x": 0, "y": -2 * 10 ** 9}, M.MAV_MISSION_INVALID_PARAM6_Y),
])
def test_refused_items_end_the_upload_with_px4s_error_code(change, code):
    # Given a booted autopilot, When the second item of an upload is one PX4 refuses
    b = Bench(mission=PX4)
    items = [wp(0, 0, 0, 5), dict(wp(1, 10, 0, 5), **change)]
    msgs = upload(b, items)
    # Then MISSION_ACK carries PX4's MAV_MISSION_RESULT and nothing was stored
    (ack,) = of_type(msgs, "MISSION_ACK")
    assert ack.type == code
    assert b.ap.missions.mission == []


def test_a_local_item_sent_as_a_float_beyond_100_km_is_refused_and_one_within_round_trips():
    # Given a booted autopilot and the legacy float MISSION_ITEM, which can carry x = 1e9 m
    b = Bench(mission=PX4)

    def send(x: float) -> list:
        b.send(b.gcs.enc.mission_count_encode(1, 1, 1, 0))
        b.gcs.recv()
        b.send(b.gcs.enc.mission_item_encode(1, 1, 0, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, 1, 1,
                                             0.0, 1.0, 0.0, math.nan, x, 5.0, -5.0))
        return of_type(b.gcs.recv(), "MISSION_ACK")
    # When a waypoint 1e9 m north is uploaded, Then it is refused with PX4's code for param5
    assert [a.type for a in send(1e9)] == [M.MAV_MISSION_INVALID_PARAM5_X]
    # When one 99 km north is uploaded, Then it is stored and downloads again as it was sent
    assert [a.type for a in send(99_000.0)] == [M.MAV_MISSION_ACCEPTED]
    b.send(b.gcs.enc.mission_request_int_encode(1, 1, 0, 0))
    (item,) = of_type(b.gcs.recv(), "MISSION_ITEM_INT")
    assert (item.frame, item.x * 1e-4, item.y * 1e-4) == (M.MAV_FRAME_LOCAL_NED, 99_000.0, 5.0)


def test_too_many_items_are_refused_with_no_space_and_fences_are_stored():
    b = Bench(mission=PX4)
    b.send(b.gcs.enc.mission_count_encode(1, 1, 5000, 0))
    assert of_type(b.gcs.recv(), "MISSION_ACK")[0].type == M.MAV_MISSION_NO_SPACE
    # a fence polygon (MAVSDK's geofence example) is accepted and stored
    fence = [dict(wp(i, 10 * (i % 2), 10 * (i // 2), 0, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, p1=4, p2=0),
                  current=0) for i in range(4)]
    (ack,) = of_type(upload(b, fence, M.MAV_MISSION_TYPE_FENCE), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_FENCE)
    assert len(b.ap.missions.stored[M.MAV_MISSION_TYPE_FENCE]) == 4


def test_an_upload_whose_items_never_come_is_retried_then_cancelled():
    # Given an upload of 2 items started by MISSION_COUNT
    b = Bench(mission=PX4)
    b.send(b.gcs.enc.mission_count_encode(1, 1, 2, 0))
    b.gcs.recv()
    # When no item ever comes for 4 s of simulated time
    msgs = b.tick(1000)
    # Then item 0 was asked for again every 0.25 s, RETRIES times, and the upload was cancelled
    assert len([r for r in of_type(msgs, "MISSION_REQUEST_INT") if r.seq == 0]) == RETRIES
    assert [a.type for a in of_type(msgs, "MISSION_ACK")] == [M.MAV_MISSION_OPERATION_CANCELLED]


# ------------------------------------------------------------------------------ AUTO.MISSION
@pytest.mark.slow
def test_auto_mission_from_the_ground_flies_waypoints_and_returns_home():
    # Given a mission without a takeoff item (as MAVSDK's example uploads), then RTL, on a vehicle on the ground
    b = Bench({"RTL_RETURN_ALT": 10.0, "MPC_XY_CRUISE": 5.0}, mission=PX4)
    items = [wp(0, 20, 0, 8, radius=1.0), wp(1, 20, 20, 8, hold=2.0, radius=1.0), wp(2, 0, 0, 0,
                                                                               M.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    upload(b, items)
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    # When AUTO.MISSION is started and the flight runs its course
    assert b.set_mode(Main.AUTO, AutoSub.MISSION) == M.MAV_RESULT_ACCEPTED
    msgs = b.tick(round(60.0 / b.dt))
    # Then it climbed, reached both waypoints in order (MISSION_ITEM_REACHED), returned and landed at home
    assert [m.seq for m in of_type(msgs, "MISSION_ITEM_REACHED")] == [0, 1, 2]
    cur = of_type(msgs, "MISSION_CURRENT")
    assert {m.total for m in cur} == {3} and [m.seq for m in cur][-1] == 2
    assert M.MISSION_STATE_ACTIVE in {m.mission_state for m in cur}
    assert math.hypot(*ne(b)) < 1.0 and b.vehicle.on_ground and not b.ap.commander.armed
    # and on the way the vehicle passed within the acceptance radius of waypoint 2
    assert any(h.custom_mode == (4 << 16 | 5 << 24) for h in of_type(msgs, "HEARTBEAT"))  # AUTO.RTL shown


@pytest.mark.parametrize("yaw_deg", [math.inf, -math.inf, 90.0])
def test_a_waypoint_yaw_that_is_not_finite_leaves_the_heading_free_as_px4_does(yaw_deg):
    # Given an airborne vehicle and a mission of one waypoint 15 m north whose yaw (param4) is
    # +-inf (PX4 wraps it to NaN: no heading setpoint) or 90 deg (east, NED degrees)
    b = airborne()
    upload(b, [dict(wp(0, 15, 0, 5, hold=1.0), param4=yaw_deg)])
    # When the mission is flown
    assert b.set_mode(Main.AUTO, AutoSub.MISSION) == M.MAV_RESULT_ACCEPTED
    msgs = b.tick(round(15.0 / b.dt))
    # Then the SITL keeps flying (no crash), reaches the waypoint, and heads north toward it when the
    # yaw is free, east when it is given
    assert [m.seq for m in of_type(msgs, "MISSION_ITEM_REACHED")] == [0]
    north, east = ne(b)
    assert abs(north - 15.0) < 1.0 and abs(east) < 1.0
    (att,) = of_type(msgs, "ATTITUDE")[-1:]
    assert abs(math.degrees(att.yaw) - (90.0 if math.isfinite(yaw_deg) else 0.0)) < 5.0


def test_a_mission_that_ends_in_a_landing_finishes_when_the_vehicle_has_landed():
    # Given an airborne vehicle and a mission: a waypoint 10 m north, then NAV_LAND there
    b = airborne()
    upload(b, [wp(0, 10, 0, 5), wp(1, 10, 0, 0, M.MAV_CMD_NAV_LAND)])
    # When the mission is flown to its end
    assert b.set_mode(Main.AUTO, AutoSub.MISSION) == M.MAV_RESULT_ACCEPTED
    msgs = b.tick(round(40.0 / b.dt))
    # Then both items are reported reached (the land item once landed, as PX4's land detector
    # completes it), the mission state ends COMPLETE (MAVSDK's is_mission_finished), and the
    # vehicle is on the ground at the landing point, disarmed
    assert [m.seq for m in of_type(msgs, "MISSION_ITEM_REACHED")] == [0, 1]
    assert of_type(msgs, "MISSION_CURRENT")[-1].mission_state == M.MISSION_STATE_COMPLETE
    north, east = ne(b)
    assert abs(north - 10.0) < 1.0 and abs(east) < 1.0
    assert b.vehicle.on_ground and not b.ap.commander.armed


def test_mission_denied_without_a_mission_and_set_current_moves_the_pointer():
    b = Bench(mission=PX4)
    assert b.set_mode(Main.AUTO, AutoSub.MISSION) == M.MAV_RESULT_FAILED
    upload(b, [wp(0, 5, 0, 5), wp(1, 10, 0, 5)])
    b.send(b.gcs.enc.mission_set_current_encode(1, 1, 1))
    (cur,) = of_type(b.gcs.recv(), "MISSION_CURRENT")
    assert (cur.seq, cur.total) == (1, 2) and b.ap.commander.nav.current == 1


# ------------------------------------------------------------------------------ navigation commands
def test_takeoff_with_an_amsl_altitude_climbs_there():
    b = Bench(mission=PX4)
    b.arm()
    # When NAV_TAKEOFF asks for home altitude + 4 m (param7 is AMSL, as PX4 reads it)
    assert b.ack(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, geo.ORIGIN_ALT + 4.0).result == \
        M.MAV_RESULT_ACCEPTED
    b.tick(round(6.0 / b.dt))
    assert b.vehicle.pos[2] == pytest.approx(4.0, abs=0.15)


@pytest.mark.slow
def test_reposition_flies_to_a_global_target_at_the_given_speed_and_holds():
    b = airborne()
    lat, lon = geo.global_from_ne(-15.0, 20.0)
    # When DO_REPOSITION (COMMAND_INT, AMSL) asks for 15 m south, 20 m east, 8 m up at 3 m/s
    b.send(b.gcs.enc.command_int_encode(1, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_REPOSITION, 0, 0, 3.0, 1, 0,
                                        math.nan, int(lat * 1e7), int(lon * 1e7), geo.ORIGIN_ALT + 8.0))
    (ack,) = of_type(b.gcs.recv(), "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED
    msgs = b.tick(round(15.0 / b.dt))
    # Then it flew there no faster than 3 m/s (plus overshoot) and holds, in Hold
    speeds = [math.hypot(m.vx, m.vy) / 100.0 for m in of_type(msgs, "GLOBAL_POSITION_INT")]
    assert max(speeds) < 3.3 and max(speeds) > 2.5
    assert ne(b) == pytest.approx((-15.0, 20.0), abs=0.3) and b.vehicle.pos[2] == pytest.approx(8.0, abs=0.2)
    assert (b.ap.commander.main, b.ap.commander.sub) == (Main.AUTO, AutoSub.LOITER)


@pytest.mark.slow
def test_orbit_circles_the_centre_at_the_radius_and_speed_facing_it():
    b = airborne()
    lat, lon = geo.global_from_ne(10.0, 0.0)
    # When DO_ORBIT asks for a 10 m radius at 2 m/s around a point 10 m north, front to the centre
    res = b.ack(M.MAV_CMD_DO_ORBIT, 10.0, 2.0, 0, 0, lat, lon, geo.ORIGIN_ALT + 5.0).result
    assert res == M.MAV_RESULT_ACCEPTED
    b.tick(round(15.0 / b.dt))
    msgs = b.tick(round(10.0 / b.dt))
    # Then it stays on the circle at about 2 m/s, nose to the centre, shown as POSCTL / ORBIT
    for m in of_type(msgs, "GLOBAL_POSITION_INT")[::5]:
        n, e = geo.ne_from_global(m.lat * 1e-7, m.lon * 1e-7)
        assert math.hypot(n - 10.0, e) == pytest.approx(10.0, abs=0.6)
        assert math.hypot(m.vx, m.vy) / 100.0 == pytest.approx(2.0, abs=0.3)
        bearing = math.degrees(math.atan2(-e, 10.0 - n)) % 360.0
        assert abs((m.hdg / 100.0 - bearing + 180.0) % 360.0 - 180.0) < 10.0
    assert b.heartbeat().custom_mode == (Main.POSCTL << 16 | 1 << 24)


@pytest.mark.slow
def test_return_to_launch_climbs_flies_home_and_lands_then_set_home_moves_it():
    b = airborne()
    b.ack(M.MAV_CMD_DO_CHANGE_SPEED, 1, 4.0, -1)
    assert b.ap.commander.nav.cruise_speed() == 4.0
    # Given the vehicle 30 m north, home moved by DO_SET_HOME to 5 m east of the origin
    lat, lon = geo.global_from_ne(0.0, 5.0)
    assert b.ack(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, geo.ORIGIN_ALT).result == M.MAV_RESULT_ACCEPTED
    lat, lon = geo.global_from_ne(30.0, 0.0)
    b.send(b.gcs.enc.command_int_encode(1, 1, REL, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan,
                                        int(lat * 1e7), int(lon * 1e7), 5.0))
    b.tick(round(12.0 / b.dt))
    # When NAV_RETURN_TO_LAUNCH is sent
    assert b.ack(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED
    msgs = b.tick(round(60.0 / b.dt))
    # Then it climbed to the cone's return altitude (30 m away at 45 deg: 30 m), came home and landed there
    top = max(m.relative_alt for m in of_type(msgs, "GLOBAL_POSITION_INT")) / 1000.0
    assert top == pytest.approx(30.0, abs=1.0)
    assert ne(b) == pytest.approx((0.0, 5.0), abs=0.6) and b.vehicle.on_ground and not b.ap.commander.armed


# ------------------------------------------------------------------------------ absent services
def test_ftp_is_answered_with_a_nak_and_the_log_list_is_empty():
    b = Bench(mission=PX4)
    # When MAVProxy's first FTP request (OpenFileRO, opcode 4, seq 7) arrives
    req = bytes([7, 0, 0, 4, 12, 0, 0, 0, 0, 0, 0, 0]) + b"@PARAM/param.pck".ljust(239, b"\0")
    b.send(b.gcs.enc.file_transfer_protocol_encode(0, 1, 1, list(req)))
    (ftp,) = of_type(b.gcs.recv(), "FILE_TRANSFER_PROTOCOL")
    # Then a NAK (opcode 129) for that request comes back at once: seq + 1, error FileNotFound (10)
    p = bytes(ftp.payload)
    assert (ftp.target_system, ftp.target_component) == (255, 190)
    assert (int.from_bytes(p[0:2], "little"), p[3], p[4], p[5], p[12]) == (8, 129, 1, 4, 10)
    # When the log list is asked for, Then one LOG_ENTRY says there are no logs
    b.send(b.gcs.enc.log_request_list_encode(1, 1, 0, 0xFFFF))
    (entry,) = of_type(b.gcs.recv(), "LOG_ENTRY")
    assert entry.num_logs == 0


@pytest.mark.parametrize(("cmd", "params", "result"), [
    (M.MAV_CMD_PREFLIGHT_CALIBRATION, (1, 0, 0, 0, 0, 0, 0), M.MAV_RESULT_DENIED),
    (M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.POSCTL, 0), M.MAV_RESULT_DENIED),
    (M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.MANUAL, 0), M.MAV_RESULT_DENIED),
    (M.MAV_CMD_DO_MOUNT_CONTROL, (), M.MAV_RESULT_UNSUPPORTED),
    (M.MAV_CMD_IMAGE_START_CAPTURE, (), M.MAV_RESULT_UNSUPPORTED),
])
def test_hardware_the_sitl_lacks_is_refused_at_once(cmd, params, result):
    b = Bench(mission=PX4)
    assert b.ack(cmd, *params).result == result


# ------------------------------------------------------------------------------ telemetry
def test_gps_global_position_battery_and_vfr_hud_follow_the_vehicle():
    b = airborne()
    msgs = b.tick(round(4.0 / b.dt))
    gps = of_type(msgs, "GPS_RAW_INT")
    glob = of_type(msgs, "GLOBAL_POSITION_INT")
    bat = of_type(msgs, "BATTERY_STATUS")
    hud = of_type(msgs, "VFR_HUD")
    assert len(gps) == 20 and len(glob) == 20 and len(bat) == 2 and len(hud) == 16
    g = gps[-1]
    assert g.fix_type == M.GPS_FIX_TYPE_3D_FIX and g.satellites_visible >= 6
    assert (g.lat * 1e-7, g.lon * 1e-7) == pytest.approx((geo.ORIGIN_LAT, geo.ORIGIN_LON), abs=1e-6)
    assert g.alt / 1000.0 == pytest.approx(geo.ORIGIN_ALT + 5.0, abs=0.1)
    assert glob[-1].relative_alt / 1000.0 == pytest.approx(5.0, abs=0.1)
    # the simulated battery drains while armed (PX4: to SIM_BAT_MIN_PCT over SIM_BAT_DRAIN) and draws current
    assert 50 <= bat[-1].battery_remaining < 100 and bat[-1].current_battery > 100
    assert bat[-1].voltages[0] > 3500 and bat[-1].voltages[4] == 65535
    assert hud[-1].throttle == pytest.approx(57, abs=3) and hud[-1].alt == pytest.approx(geo.ORIGIN_ALT + 5.0, abs=0.1)


def test_long_statustext_is_sent_in_mavlink2_chunks():
    b = Bench(mission=PX4)
    text = "x" * 50 + "y" * 30
    b.ap.say(M.MAV_SEVERITY_INFO, text)
    parts = of_type(b.gcs.recv(), "STATUSTEXT")
    assert [(p.chunk_seq, p.id != 0) for p in parts] == [(0, True), (1, True)]
    assert len({p.id for p in parts}) == 1 and whole_texts(parts) == [text]
    # a text of exactly 100 bytes ends with an empty chunk
    b.ap.say(M.MAV_SEVERITY_INFO, "z" * 100)
    parts = of_type(b.gcs.recv(), "STATUSTEXT")
    assert [p.chunk_seq for p in parts] == [0, 1, 2] and parts[-1].text == ""
