"""The SITL's PX4 face on the PX4-like airframe (missions/px4_sitl.toml, docs/mavlink.md): landing in
place and the land detector, offboard setpoints in every frame PX4 takes, the commands of PX4's
navigator, the mission protocol and AUTO.MISSION, the quick answers for absent services, and the
telemetry log tools need. In process, on the bench of sitl_bench.py (simulated time, no sockets)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.px4 import Main
from fxt_offboard.mission import load_mission
from sitl.autopilot import geo

from sitl_bench import MISSIONS, Bench, of_type, whole_texts

PX4 = load_mission(MISSIONS / "px4_sitl.toml")
POS_ONLY = 0b100111111000  # x, y, z and yaw given (MAVSDK's set_position_ned: velocity, acceleration, yaw rate ignored)
VEL_ONLY = 0b110111000111
YAWRATE_VEL = 0b010111000111  # velocity + yaw rate (MAVSDK's set_velocity_body)


def flying(alt_ned: float = -5.0, **params) -> Bench:
    """Armed in OFFBOARD, holding (0, 0, alt_ned) NED."""
    b = Bench(params, mission=PX4)
    b.offboard_target = (0.0, 0.0, alt_ned)
    for _ in range(5):
        b.feed_offboard()
        b.tick(1)
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    b.tick(round(8.0 / b.dt), feed=b.feed_offboard)
    return b


def _local_ned(b: Bench, frame: int, mask: int, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0),
               yaw: float = 0.0, yaw_rate: float = 0.0):
    b.send(b.gcs.enc.set_position_target_local_ned_encode(int(b.now * 1e3), 1, 1, frame, mask, *pos, *vel, *acc, yaw,
                                                          yaw_rate))


def ned(b: Bench):
    x, y, z = b.vehicle.pos
    return (y, x, -z)


# ------------------------------------------------------------------------------ landing in place
@pytest.mark.slow
def test_nav_land_after_offboard_at_5_0_minus_5_lands_within_half_a_metre_of_5_0():
    # Given the vehicle flown in OFFBOARD to (5, 0, -5) NED
    b = flying()
    b.offboard_target = (5.0, 0.0, -5.0)
    b.tick(round(8.0 / b.dt), feed=b.feed_offboard)
    assert ned(b) == pytest.approx((5.0, 0.0, -5.0), abs=0.1)
    # When MAV_CMD_NAV_LAND is sent (the offboard setpoints stop)
    assert b.ack(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    msgs = b.tick(round(12.0 / b.dt))
    # Then it lands where it was (PX4 lands in place), is detected landed and disarms itself
    n, e, d = ned(b)
    assert math.hypot(n - 5.0, e) < 0.5
    assert d == pytest.approx(0.0, abs=1e-6) and not b.ap.commander.armed
    assert "Disarmed (landed)" in whole_texts(of_type(msgs, "STATUSTEXT"))


@pytest.mark.slow
def test_land_detector_reports_on_ground_under_a_z_0_position_setpoint():
    # Given the vehicle flying at 5 m in OFFBOARD, When the setpoint goes to z = 0 for 10 s
    b = flying(COM_DISARM_LAND=-1.0)
    b.offboard_target = (0.0, 0.0, 0.0)
    msgs = b.tick(round(10.0 / b.dt), feed=b.feed_offboard)
    # Then it came down and the land detector says ON_GROUND (idle thrust until a climb is asked)
    states = [m.landed_state for m in of_type(msgs, "EXTENDED_SYS_STATE")]
    assert states[0] == M.MAV_LANDED_STATE_IN_AIR and states[-1] == M.MAV_LANDED_STATE_ON_GROUND
    assert b.ap.commander.landed and b.vehicle.thrust_now < 0.1 * b.vehicle.thrust_max
    # When the setpoint asks for 3 m again, Then it takes off and is in the air
    b.offboard_target = (0.0, 0.0, -3.0)
    msgs = b.tick(round(6.0 / b.dt), feed=b.feed_offboard)
    assert of_type(msgs, "EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_IN_AIR
    assert ned(b)[2] == pytest.approx(-3.0, abs=0.2)


# ------------------------------------------------------------------------------ offboard setpoints
@pytest.mark.slow
def test_velocity_body_with_yaw_rate_turns_and_flies_forward_along_the_heading():
    # Given the vehicle hovering at 5 m facing north (NED yaw 0)
    b = flying()
    assert b.vehicle.euler[2] == pytest.approx(math.pi / 2, abs=0.05)  # ENU yaw 90 deg = north

    # When MAVSDK's set_velocity_body(forward 2 m/s, yaw rate 0) streams in BODY_NED for 4 s
    def fwd():
        _local_ned(b, M.MAV_FRAME_BODY_NED, YAWRATE_VEL, vel=(2.0, 0.0, 0.0))
    b.tick(round(4.0 / b.dt), feed=fwd)
    # Then it flies north (its nose) at 2 m/s
    assert b.vehicle.vel[1] == pytest.approx(2.0, abs=0.15) and abs(b.vehicle.vel[0]) < 0.15

    # When a yaw rate of 30 deg/s (NED, clockwise) is given instead for 3 s
    def turn():
        _local_ned(b, M.MAV_FRAME_BODY_NED, YAWRATE_VEL, yaw_rate=math.radians(30.0))
    yaw0 = b.vehicle.euler[2]
    b.tick(round(3.0 / b.dt), feed=turn)
    # Then it turned clockwise (ENU yaw decreasing) by about 90 deg
    turned = math.degrees((yaw0 - b.vehicle.euler[2]) % (2 * math.pi))
    assert turned == pytest.approx(90.0, abs=12.0)
    # When it flies "forward" again, Then forward is now east
    b.tick(round(4.0 / b.dt), feed=fwd)
    assert b.vehicle.vel[0] == pytest.approx(2.0, abs=0.3) and abs(b.vehicle.vel[1]) < 0.3


def test_local_offset_and_body_offset_positions_are_relative_to_the_vehicle():
    # Given the vehicle hovering at (0, 0, -5) NED facing north
    b = flying()
    # When a LOCAL_OFFSET_NED position (3, 0, 0) arrives once, Then it flies 3 m north
    x, y, z = b.vehicle.pos
    _local_ned(b, M.MAV_FRAME_LOCAL_OFFSET_NED, POS_ONLY, pos=(3.0, 0.0, 0.0), yaw=0.0)
    assert b.ap.intake.sp.command.pos_sp == pytest.approx((x, y + 3.0, z), abs=1e-6)
    # When a BODY_OFFSET_NED position (0, 2, 0) arrives (2 m to the right of a north-facing vehicle)
    _local_ned(b, M.MAV_FRAME_BODY_OFFSET_NED, POS_ONLY, pos=(0.0, 2.0, 0.0), yaw=0.0)
    # Then the target is 2 m east of where it is
    assert b.ap.intake.sp.command.pos_sp == pytest.approx((x + 2.0, y, z), abs=0.05)


def test_global_int_target_in_relative_altitude_is_flown():
    # Given the vehicle hovering at 5 m
    b = flying()
    lat, lon = geo.global_from_ne(4.0, -3.0)

    # When SET_POSITION_TARGET_GLOBAL_INT asks for 4 m north, 3 m west, 6 m above home
    def g():
        b.send(b.gcs.enc.set_position_target_global_int_encode(int(b.now * 1e3), 1, 1,
                                                               M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POS_ONLY,
                                                               int(lat * 1e7), int(lon * 1e7), 6.0, 0, 0, 0, 0, 0, 0,
                                                               0.0, 0.0))
    b.tick(round(8.0 / b.dt), feed=g)
    # Then it is there
    assert ned(b) == pytest.approx((4.0, -3.0, -6.0), abs=0.1)


def test_a_companion_that_sets_force_with_the_acceleration_ignored_is_flown_as_on_px4():
    # Given a PX4-style companion's position target, type_mask 0x0FF8: velocity, acceleration, yaw and
    # yaw rate ignored, FORCE_SET set (PX4 refuses the bit only with an acceleration in use)
    b = Bench(mission=PX4)

    def target():
        _local_ned(b, M.MAV_FRAME_LOCAL_NED, 0x0FF8, pos=(2.0, 1.0, -3.0))
    target()
    # When OFFBOARD is asked for and the vehicle armed while the targets stream for 10 s
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED and b.arm() == M.MAV_RESULT_ACCEPTED
    b.tick(round(10.0 / b.dt), feed=target)
    # Then it flew there
    assert ned(b) == pytest.approx((2.0, 1.0, -3.0), abs=0.15)


@pytest.mark.parametrize(("frame", "mask", "why"), [
    (M.MAV_FRAME_LOCAL_NED, 0b110111111001, "x and y"),  # y and z without x
    (M.MAV_FRAME_LOCAL_NED, 0b110111111111, "no position, velocity or acceleration"),
    # (FORCE_SET with the acceleration in use: PX4's "force not supported")
    (M.MAV_FRAME_LOCAL_NED, 0b101000111000 | M.POSITION_TARGET_TYPEMASK_FORCE_SET, "force"),
    (M.MAV_FRAME_GLOBAL_INT, POS_ONLY, "frame"),
    (M.MAV_FRAME_LOCAL_ENU, POS_ONLY, "frame"),
])
def test_position_targets_px4_refuses_are_rejected_and_announced(frame, mask, why):
    # Given a booted autopilot
    b = Bench(mission=PX4)
    # When a position target PX4 would not take arrives
    _local_ned(b, frame, mask, pos=(1.0, 1.0, -1.0))
    # Then it is not accepted (no offboard proof of life) and a STATUSTEXT says why
    assert b.ap.intake.sp is None
    assert any(why in t for t in whole_texts(of_type(b.gcs.recv(), "STATUSTEXT")))


def test_attitude_offboard_at_60_percent_thrust_climbs_gently_on_the_px4_airframe():
    # Given the PX4-like airframe (hover thrust 0.574, vertical drag 0.6 N/(m/s)) armed on the ground
    b = Bench(mission=PX4)
    q = (1.0, 0.0, 0.0, 0.0)

    def att():
        b.send(b.gcs.enc.set_attitude_target_encode(int(b.now * 1e3), 1, 1, 0b00000111, list(q), 0, 0, 0, 0.6))
    att()
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED and b.arm() == M.MAV_RESULT_ACCEPTED
    # When "hover at 60 % thrust" (MAVSDK's offboard_attitude) is flown for 8 s
    b.tick(round(8.0 / b.dt), feed=att)
    # Then it climbs towards the terminal rate (0.6 T_max - m g) / 0.6 = 1.5 m/s, not away at 38 m/s
    v_term = (0.6 * b.vehicle.thrust_max - PX4.airframe.mass * PX4.airframe.gravity) / 0.6
    assert 0.5 * v_term < b.vehicle.vel[2] < 1.05 * v_term
    assert b.vehicle.pos[2] < 15.0
