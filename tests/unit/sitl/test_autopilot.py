"""The SITL's PX4 face (sitl/autopilot.py) at unit level: an Autopilot over the bundled vehicle, its
links made of in-memory datagram pipes, everything it sends decoded with pymavlink's own parser.
No sockets and no clocks: simulated time is passed in, ticks are stepped by hand exactly as
SitlServer._tick does (command -> vehicle step -> publish -> after_step).

The contract is docs/mavlink.md (and /work/shared/MAVLINK.md)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.px4 import (
    AutoSub,
    Main,
    custom_mode,
    decode_custom_mode,
    decode_param_value,
    encode_param_value,
)
from sitl.autopilot.autopilot import FORCE_DISARM_MAGIC, Autopilot
from sitl.autopilot.parameters import PARAM_SPECS, ParamStore
from sitl.autopilot.server import build_vehicle

from sitl_bench import (
    ATT_Q_MASK,
    ATT_RATES_MASK,
    AUTO_FLAGS,
    GCS,
    HOLD,
    HOVER,
    HOVER_CTRL,
    LAND,
    OFFBOARD,
    Bench,
    Peer,
    of_type,
    whole_texts,
)


@pytest.fixture
def bench() -> Bench:
    return Bench()


# ------------------------------------------------------------------------------------- identity
def test_boot_heartbeat_identifies_a_px4_quadrotor_in_hold_standby():
    # Given a freshly booted autopilot with a listening peer (before any tick)
    v = build_vehicle(HOVER.vehicle)
    ap = Autopilot(v, HOVER.control_dt, ParamStore())
    peer = Peer(ap, "gcs", *GCS)
    # When it sends its boot heartbeat
    ap.heartbeat(0.0)
    (hb,) = of_type(peer.recv(), "HEARTBEAT")
    # Then it is sysid 1 / compid 1, a PX4 quadrotor, in AUTO.LOITER (0x03040000), disarmed, STANDBY
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.custom_mode == 0x03040000
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.base_mode == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | AUTO_FLAGS  # AUTO adds 0x1c
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_STANDBY


def test_heartbeat_is_mavlink2_and_sent_at_one_hz_of_simulated_time(bench):
    # Given a booted autopilot
    # When 2 s of simulated time pass (500 ticks of 4 ms)
    msgs = bench.tick(500)
    hbs = of_type(msgs, "HEARTBEAT")
    # Then it sent one HEARTBEAT per simulated second, as MAVLink 2 frames
    assert len(hbs) == 2
    assert all(m.get_msgbuf()[0] == 0xFD for m in hbs)


def test_mode_change_is_announced_by_an_immediate_heartbeat(bench):
    # Given the autopilot in Hold
    # When a ground station switches it to AUTO.LAND
    msgs = bench.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.AUTO, AutoSub.LAND)
    # Then a heartbeat showing AUTO.LAND goes out at once, before the acknowledgement
    types = [m.get_type() for m in msgs]
    assert "HEARTBEAT" in types and types.index("HEARTBEAT") < types.index("COMMAND_ACK")
    assert of_type(msgs, "HEARTBEAT")[0].custom_mode == LAND


# ---------------------------------------------------------------------------------- commands/acks
COMMANDS = [
    ("arm", M.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), M.MAV_RESULT_ACCEPTED),
    ("disarm when disarmed", M.MAV_CMD_COMPONENT_ARM_DISARM, (0.0,), M.MAV_RESULT_ACCEPTED),
    ("set mode hold", M.MAV_CMD_DO_SET_MODE, (1, Main.AUTO, AutoSub.LOITER), M.MAV_RESULT_ACCEPTED),
    ("set mode without custom flag", M.MAV_CMD_DO_SET_MODE, (0, Main.AUTO, AutoSub.LOITER),
     M.MAV_RESULT_UNSUPPORTED),
    ("takeoff", M.MAV_CMD_NAV_TAKEOFF, (), M.MAV_RESULT_ACCEPTED),
    ("land", M.MAV_CMD_NAV_LAND, (), M.MAV_RESULT_ACCEPTED),
    ("rtl", M.MAV_CMD_NAV_RETURN_TO_LAUNCH, (), M.MAV_RESULT_ACCEPTED),
    ("set interval", M.MAV_CMD_SET_MESSAGE_INTERVAL, (M.MAVLINK_MSG_ID_ATTITUDE, 1e5), M.MAV_RESULT_ACCEPTED),
    ("get interval", M.MAV_CMD_GET_MESSAGE_INTERVAL, (M.MAVLINK_MSG_ID_ATTITUDE,), M.MAV_RESULT_ACCEPTED),
    ("request version", M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,), M.MAV_RESULT_ACCEPTED),
    ("request home", M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_HOME_POSITION,), M.MAV_RESULT_ACCEPTED),
    ("request unknown message", M.MAV_CMD_REQUEST_MESSAGE, (60000,), M.MAV_RESULT_UNSUPPORTED),
    ("capabilities", M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,), M.MAV_RESULT_ACCEPTED),
    ("mission start (no mission)", M.MAV_CMD_DO_SET_MODE, (1, Main.AUTO, AutoSub.MISSION), M.MAV_RESULT_FAILED),
    ("unknown: DO_SET_SERVO", M.MAV_CMD_DO_SET_SERVO, (1, 1500), M.MAV_RESULT_UNSUPPORTED),
    ("unknown: user command", 31000, (), M.MAV_RESULT_UNSUPPORTED),
    ("arm with NaN", M.MAV_CMD_COMPONENT_ARM_DISARM, (math.nan,), M.MAV_RESULT_DENIED),
]


@pytest.mark.parametrize(("name", "cmd", "params", "result"), COMMANDS, ids=[c[0] for c in COMMANDS])
def test_every_command_gets_one_ack_addressed_to_the_requester(bench, name, cmd, params, result):
    # Given a booted autopilot and a ground station (255/190) on its link
    # When the station sends a COMMAND_LONG
    ack = bench.ack(cmd, *params)
    # Then exactly one COMMAND_ACK comes back from 1/1, for that command, addressed to 255/190
    assert (ack.get_srcSystem(), ack.get_srcComponent()) == (1, 1)
    assert (ack.target_system, ack.target_component) == GCS
    assert ack.result == result, name


def test_command_int_is_acknowledged_like_command_long(bench):
    # Given a booted autopilot
    # When a station sends NAV_LAND and an unknown command as COMMAND_INT
    for cmd, want in ((M.MAV_CMD_NAV_LAND, M.MAV_RESULT_ACCEPTED), (M.MAV_CMD_DO_SET_SERVO, M.MAV_RESULT_UNSUPPORTED)):
        bench.send(bench.gcs.enc.command_int_encode(1, 1, M.MAV_FRAME_GLOBAL, cmd, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        (ack,) = of_type(bench.gcs.recv(), "COMMAND_ACK")
        # Then each gets its COMMAND_ACK addressed to the sender
        assert (ack.command, ack.result) == (cmd, want)
        assert (ack.target_system, ack.target_component) == GCS
    assert bench.ap.commander.sub == AutoSub.LAND


def test_ack_goes_only_to_the_link_that_asked(bench):
    # Given a second peer (an onboard computer, 1/191) on its own link
    onboard = Peer(bench.ap, "offboard", 1, 191)
    # When the onboard computer sends an unknown command
    ack = bench.ack(M.MAV_CMD_DO_SET_SERVO, 1, 1500, peer=onboard)
    # Then it receives the ack addressed to 1/191, and the ground station receives none
    assert (ack.target_system, ack.target_component) == (1, 191)
    assert of_type(bench.gcs.recv(), "COMMAND_ACK") == []


def test_target_component_zero_is_accepted(bench):
    # Given a booted autopilot
    # When a command is addressed to system 1, component 0 (broadcast within the system)
    msgs = bench.command(M.MAV_CMD_DO_SET_SERVO, target=(1, 0))
    # Then it is handled and acknowledged
    assert len(of_type(msgs, "COMMAND_ACK")) == 1


@pytest.mark.parametrize("target", [(2, 1), (2, 0), (1, 50)], ids=["other system", "other system bcast",
                                                                     "other component"])
def test_commands_for_another_target_are_ignored_without_ack(bench, target):
    # Given a booted autopilot in Hold
    before = bench.ap.counters.foreign_ignored
    # When a command (switch to LAND) is addressed to someone else
    msgs = bench.command(M.MAV_CMD_DO_SET_MODE, 1, Main.AUTO, AutoSub.LAND, target=target)
    # Then nothing is acknowledged, nothing changes, and it is counted as foreign
    assert of_type(msgs, "COMMAND_ACK") == []
    assert (bench.ap.commander.main, bench.ap.commander.sub) == (Main.AUTO, AutoSub.LOITER)
    assert bench.ap.counters.foreign_ignored == before + 1


@pytest.mark.parametrize(("sysid", "obeyed"), [(255, True), (245, True), (1, True), (42, False)],
                         ids=["QGC/MAVProxy 255", "MAVSDK 245", "companion 1", "stranger 42"])
def test_only_allowed_system_ids_are_obeyed(bench, sysid, obeyed):
    # Given a peer with this system id on its own link
    peer = Peer(bench.ap, "other", sysid, 190)
    # When it asks to switch to AUTO.LAND
    msgs = bench.command(M.MAV_CMD_DO_SET_MODE, 1, Main.AUTO, AutoSub.LAND, peer=peer)
    # Then allowed systems are acknowledged and obeyed; others are ignored (no ack) and counted
    assert len(of_type(msgs, "COMMAND_ACK")) == (1 if obeyed else 0)
    assert (bench.ap.commander.sub == AutoSub.LAND) == obeyed
    assert bench.ap.counters.stranger_ignored == (0 if obeyed else 1)


def test_setpoints_for_another_system_are_not_proof_of_life(bench):
    # Given a booted autopilot
    # When a hover setpoint addressed to system 2 arrives, then OFFBOARD is requested
    bench.motors(target=(2, 1))
    # Then the setpoint was ignored and OFFBOARD is refused
    assert bench.ap.intake.sp is None
    assert bench.set_mode(Main.OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_set_mode_message_for_another_system_is_ignored(bench):
    # Given a booted autopilot in Hold
    # When a SET_MODE message asks system 2 to land, then one asks system 1
    bench.send(bench.gcs.enc.set_mode_encode(2, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LAND))
    assert bench.ap.commander.sub == AutoSub.LOITER
    bench.send(bench.gcs.enc.set_mode_encode(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LAND))
    # Then only the second one switches the mode (same logic as DO_SET_MODE)
    assert (bench.ap.commander.main, bench.ap.commander.sub) == (Main.AUTO, AutoSub.LAND)


# --------------------------------------------------------------------------------- modes, arming
def test_offboard_refused_without_setpoints_and_accepted_with_one(bench):
    # Given a booted autopilot that has never seen a setpoint
    # When OFFBOARD is requested
    # Then it is temporarily rejected (PX4: stream first) with a STATUSTEXT
    assert bench.set_mode(Main.OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert (bench.ap.commander.main, bench.ap.commander.sub) == (Main.AUTO, AutoSub.LOITER)
    # When one hover setpoint arrives first
    bench.motors()
    msgs = bench.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.OFFBOARD, 0)
    # Then OFFBOARD is accepted and the next heartbeat shows it, with PX4's auto, guided and
    # stabilize flags (what mavsummarize counts as autonomous time)
    assert of_type(msgs, "COMMAND_ACK")[0].result == M.MAV_RESULT_ACCEPTED
    hb = of_type(msgs, "HEARTBEAT")[-1]
    assert hb.custom_mode == OFFBOARD == 0x00060000
    assert hb.base_mode == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | AUTO_FLAGS


@pytest.mark.parametrize("kind", ["motors", "rates", "attitude", "position"])
def test_each_setpoint_kind_is_offboard_proof_of_life(bench, kind):
    # Given a booted autopilot
    # When one setpoint of each kind arrives
    if kind == "motors":
        bench.motors()
    elif kind == "rates":
        bench.rates()
    elif kind == "attitude":
        bench.rates(q=(math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)),
                    mask=ATT_Q_MASK | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
    else:
        mask = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE |
                M.POSITION_TARGET_TYPEMASK_VZ_IGNORE | M.POSITION_TARGET_TYPEMASK_AX_IGNORE |
                M.POSITION_TARGET_TYPEMASK_AY_IGNORE | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE |
                M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        bench.send(bench.gcs.enc.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask,
                                                                      0, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0))
    # Then it is accepted and OFFBOARD may be entered
    assert bench.ap.counters.setpoints == 1
    assert bench.ap.intake.sp.kind == kind
    assert bench.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize(("ticks", "result"), [(50, M.MAV_RESULT_ACCEPTED), (75, M.MAV_RESULT_TEMPORARILY_REJECTED)],
                         ids=["0.2 s: still live", "0.3 s: stale"])
def test_offboard_needs_a_setpoint_within_com_of_loss_t(ticks, result):
    # Given COM_OF_LOSS_T = 0.2 s and one setpoint at t = 0
    b = Bench({"COM_OF_LOSS_T": 0.2})
    b.motors()
    # When OFFBOARD is requested 0.2 s (at the limit) or 0.3 s later
    b.tick(ticks)
    # Then the setpoint counts as live only up to COM_OF_LOSS_T
    assert b.set_mode(Main.OFFBOARD) == result


def test_arming_in_hold_is_accepted_and_shown_in_the_heartbeat(bench):
    # Given a disarmed autopilot in Hold
    # When arming is requested
    msgs = bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    # Then it is accepted, a heartbeat shows SAFETY_ARMED and ACTIVE at once
    assert of_type(msgs, "COMMAND_ACK")[0].result == M.MAV_RESULT_ACCEPTED
    hb = of_type(msgs, "HEARTBEAT")[-1]
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_ACTIVE
    assert bench.ap.commander.armed and not bench.vehicle.held


def test_arming_refused_in_auto_land(bench):
    # Given the autopilot switched to AUTO.LAND while disarmed (always accepted)
    assert bench.set_mode(Main.AUTO, AutoSub.LAND) == M.MAV_RESULT_ACCEPTED
    # When arming is requested
    res = bench.arm()
    # Then it is denied and the vehicle stays disarmed
    assert res == M.MAV_RESULT_DENIED
    assert not bench.ap.commander.armed


def test_arming_refused_in_offboard_without_live_setpoints(bench):
    # Given OFFBOARD entered with a setpoint at t = 0, then 1.5 s of silence (> COM_OF_LOSS_T)
    bench.motors()
    assert bench.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    bench.k = round(1.5 / bench.dt)  # time passes without ticks (no failsafe evaluation yet)
    # When arming is requested
    # Then it is denied
    assert bench.arm() == M.MAV_RESULT_DENIED
    assert not bench.ap.commander.armed
    # When a fresh setpoint arrives
    bench.motors()
    # Then arming is accepted
    assert bench.arm() == M.MAV_RESULT_ACCEPTED


def test_disarm_in_the_air_needs_the_force_value(bench):
    # Given the vehicle armed in Hold and flying (launch hold released) for 0.5 s at 1 m
    assert bench.arm() == M.MAV_RESULT_ACCEPTED
    bench.tick(125)
    assert not bench.vehicle.on_ground and bench.vehicle.pos[2] > 0.8
    # When a plain disarm is requested
    # Then it is denied (not landed)
    assert bench.ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0).result == M.MAV_RESULT_DENIED
    assert bench.ap.commander.armed
    # When disarm is forced with 21196 in param2
    res = bench.ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM_MAGIC).result
    # Then it is accepted and the rotors stop
    assert res == M.MAV_RESULT_ACCEPTED
    assert not bench.ap.commander.armed
    bench.tick(1)
    assert bench.vehicle.rotor == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("main", [Main.MANUAL, Main.ALTCTL, Main.POSCTL, Main.ACRO, Main.STABILIZED],
                         ids=lambda m: m.name)
def test_manual_modes_are_denied(bench, main):
    # Given a booted autopilot (no manual control input exists)
    # When a manual mode is requested
    # Then it is denied and the mode stays Hold
    assert bench.set_mode(main) == M.MAV_RESULT_DENIED
    assert (bench.ap.commander.main, bench.ap.commander.sub) == (Main.AUTO, AutoSub.LOITER)


def test_auto_mission_fails_and_mission_list_is_empty(bench):
    # Given a booted autopilot
    # When AUTO.MISSION is requested
    # Then it FAILS (there is no mission)
    assert bench.set_mode(Main.AUTO, AutoSub.MISSION) == M.MAV_RESULT_FAILED
    # When the mission list is requested (as QGroundControl does on connect)
    bench.send(bench.gcs.enc.mission_request_list_encode(1, 1, 0))
    (count,) = of_type(bench.gcs.recv(), "MISSION_COUNT")
    # Then MISSION_COUNT 0 comes back addressed to the requester
    assert count.count == 0
    assert (count.target_system, count.target_component) == GCS


def test_takeoff_from_hold_climbs_to_mis_takeoff_alt_above_home_then_holds():
    # Given the vehicle armed in Hold at 1 m above home (the floor below it), MIS_TAKEOFF_ALT = 1.5 m
    b = Bench({"MIS_TAKEOFF_ALT": 1.5})
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    # When AUTO.TAKEOFF is requested and 4 s pass
    assert b.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    b.tick(1000)
    # Then it climbed to 1.5 m above home (PX4: MIS_TAKEOFF_ALT is relative to home) and went back to Hold
    assert (b.ap.commander.main, b.ap.commander.sub) == (Main.AUTO, AutoSub.LOITER)
    assert b.vehicle.pos[2] == pytest.approx(1.5, abs=0.1)


def _on_the_floor():
    return dataclasses.replace(HOVER, initial=dataclasses.replace(HOVER.initial, pos_enu=(0.0, 0.0, 0.0)))


def test_on_the_floor_the_landed_state_is_on_ground_and_disarm_needs_no_force():
    # Given a vehicle starting on the floor (z = 0), armed in Hold
    b = Bench(mission=_on_the_floor())
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    msgs = b.tick(60)
    # Then EXTENDED_SYS_STATE says ON_GROUND
    assert of_type(msgs, "EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    # When a plain disarm is requested
    # Then it is accepted (landed)
    assert b.ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0).result == M.MAV_RESULT_ACCEPTED
    assert not b.ap.commander.armed


def test_auto_disarm_without_takeoff_after_com_disarm_prflt():
    # Given a vehicle on the floor, COM_DISARM_PRFLT = 1 s, armed at t = 0
    b = Bench({"COM_DISARM_PRFLT": 1.0}, mission=_on_the_floor())
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    # When 0.9 s pass it is still armed; after 1.1 s it is not
    b.tick(225)
    assert b.ap.commander.armed
    msgs = b.tick(50)
    # Then it disarmed by itself, said so, and announced it in a heartbeat
    assert not b.ap.commander.armed
    assert any("no takeoff" in t.text for t in of_type(msgs, "STATUSTEXT"))
    assert any(not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED for h in of_type(msgs, "HEARTBEAT"))


def test_takeoff_from_the_floor_then_land_auto_disarms_after_com_disarm_land():
    # Given a vehicle on the floor armed in Hold, MIS_TAKEOFF_ALT = 1 m, COM_DISARM_LAND = 0.5 s
    b = Bench({"MIS_TAKEOFF_ALT": 1.0, "COM_DISARM_LAND": 0.5}, mission=_on_the_floor())
    b.arm()
    # When AUTO.TAKEOFF is requested and 5 s pass
    assert b.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    msgs = b.tick(1250)
    # Then it climbed to 1 m, reported TAKEOFF then IN_AIR, and holds there
    states = [m.landed_state for m in of_type(msgs, "EXTENDED_SYS_STATE")]
    assert M.MAV_LANDED_STATE_TAKEOFF in states and states[-1] == M.MAV_LANDED_STATE_IN_AIR
    assert b.vehicle.pos[2] == pytest.approx(1.0, abs=0.1)
    assert (b.ap.commander.main, b.ap.commander.sub) == (Main.AUTO, AutoSub.LOITER)
    # When NAV_LAND is commanded and 5 s pass (1 m at 0.7 m/s, the land detector's 1.67 s, then 0.5 s)
    assert b.ack(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    msgs = b.tick(1250)
    # Then it reported LANDING, touched down and disarmed itself, back in Hold
    assert M.MAV_LANDED_STATE_LANDING in [m.landed_state for m in of_type(msgs, "EXTENDED_SYS_STATE")]
    assert b.vehicle.on_ground and not b.ap.commander.armed
    assert any("landed" in t.text for t in of_type(msgs, "STATUSTEXT"))
    assert (b.ap.commander.main, b.ap.commander.sub) == (Main.AUTO, AutoSub.LOITER)


# ------------------------------------------------------------------------------------ parameters
def test_param_request_list_returns_every_parameter_with_index_and_count(bench):
    # Given a booted autopilot
    # When the whole parameter list is requested and 0.5 s pass (it streams: tests/unit/sitl/test_param_stream.py)
    bench.send(bench.gcs.enc.param_request_list_encode(1, 1))
    values = of_type(bench.gcs.recv() + bench.tick(125), "PARAM_VALUE")
    # Then every parameter comes once, in order, with its index, the total count, its type and value
    # (PX4's default, or the airframe's where its file sets one)
    n = len(PARAM_SPECS)
    assert len(values) == n
    assert sorted(v.param_index for v in values) == list(range(n))
    assert {v.param_count for v in values} == {n}
    by_name = {v.param_id: v for v in values}
    for i, s in enumerate(PARAM_SPECS):
        v = by_name[s.name]
        assert v.param_index == i
        assert v.param_type == s.mav_type
        if s.name != "SIM_SPEED" and s.name != "SIM_LOCKSTEP":
            # (integers travel byte-wise, as PX4 sends them)
            assert decode_param_value(v.param_value, v.param_type) == pytest.approx(bench.ap.params[s.name], rel=1e-6)
            if s.name not in ("MPC_THR_HOVER",) and not s.name.startswith(("MC_", "MPC_")):
                assert bench.ap.params[s.name] == pytest.approx(s.default)


def test_param_request_read_by_name_and_by_index(bench):
    # Given a booted autopilot
    # When COM_OF_LOSS_T is read by name, then index 1 is read
    bench.send(bench.gcs.enc.param_request_read_encode(1, 1, b"COM_OF_LOSS_T", -1))
    bench.send(bench.gcs.enc.param_request_read_encode(1, 1, b"", 1))
    a, b = of_type(bench.gcs.recv(), "PARAM_VALUE")
    # Then both come back with their index
    assert (a.param_id, a.param_value, a.param_index) == ("COM_OF_LOSS_T", 1.0, 0)
    assert (b.param_id, b.param_index) == (PARAM_SPECS[1].name, 1)


def _param_set(bench, name: str, value: float, ptype=M.MAV_PARAM_TYPE_REAL32):
    # a client encodes integers byte-wise, as for PX4 (a non-integer float has no such encoding: sent as is)
    wire = encode_param_value(value, ptype) if ptype == M.MAV_PARAM_TYPE_INT32 and float(value).is_integer() else value
    bench.send(bench.gcs.enc.param_set_encode(1, 1, name.encode(), wire, ptype))
    msgs = bench.gcs.recv()
    return of_type(msgs, "PARAM_VALUE"), of_type(msgs, "STATUSTEXT")


def test_param_set_in_range_is_stored_and_echoed(bench):
    # Given a booted autopilot
    # When COM_OF_LOSS_T is set to 0.5 and COM_OBL_RC_ACT (int) to 4
    (pv,), texts = _param_set(bench, "COM_OF_LOSS_T", 0.5)
    (pv2,), _ = _param_set(bench, "COM_OBL_RC_ACT", 4, M.MAV_PARAM_TYPE_INT32)
    # Then both are stored and echoed in PARAM_VALUE, without a warning
    assert pv.param_value == 0.5 and bench.ap.params["COM_OF_LOSS_T"] == 0.5
    assert decode_param_value(pv2.param_value, pv2.param_type) == 4.0 and pv2.param_type == M.MAV_PARAM_TYPE_INT32
    assert bench.ap.params["COM_OBL_RC_ACT"] == 4
    assert texts == []


@pytest.mark.parametrize(("name", "value", "ptype", "why"), [
    ("COM_OF_LOSS_T", 100.0, M.MAV_PARAM_TYPE_REAL32, "out of range (max 60)"),
    ("COM_OF_LOSS_T", -1.0, M.MAV_PARAM_TYPE_REAL32, "out of range (min 0)"),
    ("COM_OF_LOSS_T", math.nan, M.MAV_PARAM_TYPE_REAL32, "not finite"),
    ("COM_OF_LOSS_T", 0.5, M.MAV_PARAM_TYPE_INT32, "wrong type"),
    ("COM_OBL_RC_ACT", 4.0, M.MAV_PARAM_TYPE_REAL32, "wrong type"),
    ("COM_OBL_RC_ACT", 4.5, M.MAV_PARAM_TYPE_INT32, "not an integer"),
    ("COM_OBL_RC_ACT", 6, M.MAV_PARAM_TYPE_INT32, "not one of the choices"),
    ("SIM_SPEED", 5.0, M.MAV_PARAM_TYPE_REAL32, "read-only"),
    ("SIM_LOCKSTEP", 1, M.MAV_PARAM_TYPE_INT32, "read-only"),
])
def test_refused_param_set_keeps_and_echoes_the_old_value(bench, name, value, ptype, why):
    # Given a booted autopilot
    old = bench.ap.params[name]
    # When a bad write arrives
    values, texts = _param_set(bench, name, value, ptype)
    # Then the value is unchanged, the unchanged value is echoed, and a STATUSTEXT says why
    assert bench.ap.params[name] == old, why
    assert len(values) == 1 and decode_param_value(values[0].param_value, values[0].param_type) == pytest.approx(old)
    texts = whole_texts(texts)
    assert len(texts) == 1 and "rejected" in texts[0].lower()


def test_param_set_of_unknown_name_answers_only_a_statustext(bench):
    # Given a booted autopilot
    # When an unknown parameter is written
    values, texts = _param_set(bench, "NO_SUCH_PARAM", 1.0)
    # Then no PARAM_VALUE comes back (nothing to echo), only a warning
    assert values == [] and len(whole_texts(texts)) == 1


def test_rate_gain_parameter_reaches_the_rate_loop(bench):
    # Given the default roll-rate P gain
    # When MC_ROLLRATE_P is set to 0.25 and MC_ROLLRATE_K to 0.5
    (pv,), _ = _param_set(bench, "MC_ROLLRATE_P", 0.25)
    _param_set(bench, "MC_ROLLRATE_K", 0.5)
    # Then the vehicle's rate controller uses K x P (PX4's normalized form)
    assert pv.param_value == 0.25
    assert bench.vehicle.rate_ctrl.gains.p[0] == pytest.approx(0.125)


# ---------------------------------------------------------------------------------- telemetry
def _count(msgs, t: str) -> int:
    return len(of_type(msgs, t))


def test_set_message_interval_changes_a_stream_rate_in_simulated_time(bench):
    # Given the default ATTITUDE rate (100 Hz): about 100 in 1 s of ticks
    assert 99 <= _count(bench.tick(250), "ATTITUDE") <= 101
    # When ATTITUDE is set to 10 Hz (100000 us)
    assert bench.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100000).result == M.MAV_RESULT_ACCEPTED
    # Then 1 s of ticks carries about 10, and GET_MESSAGE_INTERVAL reports 100000 us
    assert 9 <= _count(bench.tick(250), "ATTITUDE") <= 11
    msgs = bench.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    (iv,) = of_type(msgs, "MESSAGE_INTERVAL")
    assert (iv.message_id, iv.interval_us) == (M.MAVLINK_MSG_ID_ATTITUDE, 100000)
    # When the interval is set to -1
    bench.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)
    # Then the stream stops
    assert _count(bench.tick(250), "ATTITUDE") == 0
    # When it is set to 0 (default)
    bench.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0)
    # Then the default 100 Hz is back
    assert 99 <= _count(bench.tick(250), "ATTITUDE") <= 101


def test_set_message_interval_starts_an_on_request_stream(bench):
    # Given ACTUATOR_OUTPUT_STATUS, which is only sent on request by default
    assert _count(bench.tick(50), "ACTUATOR_OUTPUT_STATUS") == 0
    # When it is given a 20 ms interval
    bench.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, 20000)
    # Then 1 s of ticks carries 50, each with the four rotor speeds in rad/s
    msgs = of_type(bench.tick(250), "ACTUATOR_OUTPUT_STATUS")
    assert 49 <= len(msgs) <= 51
    assert msgs[-1].active == 4
    assert msgs[-1].actuator[0] == pytest.approx(HOVER.airframe.hover_omega, rel=1e-6)  # launch hold: hover


def test_default_streams_run_at_px4_onboard_rates(bench):
    # Given a booted autopilot
    # When 2 s of simulated time pass
    msgs = bench.tick(500)
    # Then the streams come at docs/mavlink.md's rates (count over 2 s)
    for t, hz in (("ATTITUDE", 100), ("ATTITUDE_QUATERNION", 50), ("LOCAL_POSITION_NED", 30), ("ODOMETRY", 30),
                  ("HIGHRES_IMU", 50), ("SYS_STATUS", 5), ("EXTENDED_SYS_STATE", 5), ("TIMESYNC", 10),
                  ("ATTITUDE_TARGET", 10), ("SERVO_OUTPUT_RAW", 10), ("GLOBAL_POSITION_INT", 5)):
        n = _count(msgs, t)
        assert abs(n - 2 * hz) <= 2, (t, n)


def test_request_message_answers_autopilot_version(bench):
    # Given a booted autopilot
    # When AUTOPILOT_VERSION (148) is requested (MAVSDK and QGroundControl do it on connect)
    msgs = bench.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    # Then it comes back with the ack, reporting PX4 1.14.0 and MAVLink 2 capability
    (ver,) = of_type(msgs, "AUTOPILOT_VERSION")
    assert ver.flight_sw_version >> 8 == (1 << 16) | (14 << 8) | 0
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert of_type(msgs, "COMMAND_ACK")[0].result == M.MAV_RESULT_ACCEPTED


def test_autopilot_version_only_goes_to_the_requester():
    # Given a ground station and an onboard computer on two links
    b = Bench()
    onboard = Peer(b.ap, "offboard", 1, 191)
    # When the ground station asks for AUTOPILOT_VERSION via REQUEST_AUTOPILOT_CAPABILITIES
    msgs = b.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    # Then the ground station gets it and the onboard link does not
    assert len(of_type(msgs, "AUTOPILOT_VERSION")) == 1
    assert of_type(onboard.recv(), "AUTOPILOT_VERSION") == []


def test_request_message_answers_home_position(bench):
    # Given a booted autopilot
    # When HOME_POSITION (242) is requested
    msgs = bench.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    (home,) = of_type(msgs, "HOME_POSITION")
    # Then it is PX4 SITL's default home (47.397742 N, 8.545594 E), on the ground below the start point
    assert home.latitude == pytest.approx(473977420, abs=20)
    assert home.longitude == pytest.approx(85455940, abs=20)
    assert (home.x, home.y, home.z) == pytest.approx((0.0, 0.0, 0.0))


def test_timesync_request_is_answered_with_ts1_echoed(bench):
    # Given the autopilot at t = 0.5 s
    bench.tick(125)
    # When a TIMESYNC request (tc1 = 0) arrives
    bench.send(bench.gcs.enc.timesync_encode(0, 123456789))
    (ts,) = of_type(bench.gcs.recv(), "TIMESYNC")
    # Then the answer echoes ts1 and carries the simulated time in ns
    assert ts.ts1 == 123456789
    assert ts.tc1 == 500_000_000


def test_timesync_answers_are_not_answered_again(bench):
    # Given a booted autopilot
    # When a TIMESYNC answer (tc1 != 0) arrives
    bench.send(bench.gcs.enc.timesync_encode(42, 7))
    # Then nothing comes back (no ping-pong)
    assert of_type(bench.gcs.recv(), "TIMESYNC") == []


def test_odometry_describes_the_vehicle_in_ned_frd(bench):
    # Given the vehicle held at ENU (0, 0, 1), yaw 0 (facing east)
    bench.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ODOMETRY, 4000)
    # When a tick's ODOMETRY goes out
    odo = of_type(bench.tick(1), "ODOMETRY")[-1]
    # Then position is NED (z = -1), frames LOCAL_NED / BODY_FRD, q is a 90 deg yaw, covariances NaN
    assert (odo.x, odo.y, odo.z) == pytest.approx((0.0, 0.0, -1.0))
    assert (odo.frame_id, odo.child_frame_id) == (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD)
    assert odo.q == pytest.approx([math.sqrt(0.5), 0, 0, math.sqrt(0.5)])
    assert math.isnan(odo.pose_covariance[0]) and math.isnan(odo.velocity_covariance[0])
    assert odo.time_usec == 4000


def test_sys_status_reports_healthy_sensors_and_prearm_check(bench):
    # Given a booted autopilot
    # When SYS_STATUS goes out
    st_ = of_type(bench.tick(60), "SYS_STATUS")[-1]
    # Then gyro/accel/mag/GPS are present, enabled, healthy and the pre-arm check passes
    bits = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG |
            M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK)
    for f in ("onboard_control_sensors_present", "onboard_control_sensors_enabled",
              "onboard_control_sensors_health"):
        assert getattr(st_, f) & bits == bits, f


# ---------------------------------------------------------------------------- setpoint validation
def _offboard_flying() -> Bench:
    """Armed in OFFBOARD on one accepted hover setpoint."""
    b = Bench()
    b.motors()
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    b.gcs.recv()
    return b


BAD_SETPOINTS = {
    "motors NaN": lambda b: b.motors((HOVER_CTRL, math.nan, HOVER_CTRL, HOVER_CTRL)),
    "motors inf": lambda b: b.motors((math.inf, HOVER_CTRL, HOVER_CTRL, HOVER_CTRL)),
    "motors above 1": lambda b: b.motors((1.5, HOVER_CTRL, HOVER_CTRL, HOVER_CTRL)),
    "motors below 0": lambda b: b.motors((HOVER_CTRL, HOVER_CTRL, -0.1, HOVER_CTRL)),
    "thrust above 1": lambda b: b.rates(thrust=1.2),
    "thrust below 0": lambda b: b.rates(thrust=-0.01),
    "thrust NaN": lambda b: b.rates(thrust=math.nan),
    "rate NaN": lambda b: b.rates(rates=(math.nan, 0.0, 0.0)),
    "rate beyond 50 rad/s": lambda b: b.rates(rates=(0.0, 60.0, 0.0)),
    "quaternion not unit": lambda b: b.rates(q=(2.0, 0.0, 0.0, 0.0), mask=ATT_Q_MASK),
    "quaternion zero": lambda b: b.rates(q=(0.0, 0.0, 0.0, 0.0), mask=ATT_Q_MASK),
    "quaternion NaN": lambda b: b.rates(q=(math.nan, 0.0, 0.0, 0.0), mask=ATT_Q_MASK),
    "no thrust": lambda b: b.rates(mask=ATT_RATES_MASK | M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE),
}


@pytest.mark.parametrize("name", list(BAD_SETPOINTS))
def test_invalid_setpoint_is_rejected_counted_and_never_applied(name):
    # Given the vehicle flying OFFBOARD on a valid hover setpoint
    b = _offboard_flying()
    good = b.ap.intake.sp
    rejected0 = b.ap.counters.setpoints_rejected
    # When an invalid setpoint arrives
    BAD_SETPOINTS[name](b)
    # Then it is counted as rejected, with a warning, and the valid setpoint stays in charge
    assert b.ap.counters.setpoints_rejected == rejected0 + 1
    assert b.ap.intake.sp is good
    texts = of_type(b.gcs.recv(), "STATUSTEXT")
    assert texts and "rejected" in texts[0].text.lower()
    b.tick(1)
    assert b.vehicle.rotor == pytest.approx((HOVER.airframe.hover_omega,) * 4)


@pytest.mark.parametrize("name", list(BAD_SETPOINTS))
def test_invalid_setpoint_is_not_proof_of_life(name):
    # Given a booted autopilot that never saw a valid setpoint
    b = Bench()
    # When only an invalid setpoint arrives
    BAD_SETPOINTS[name](b)
    # Then OFFBOARD stays refused
    assert b.ap.intake.sp is None
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED


_SHARED = Bench()
unit = st.floats(0.0, 1.0)
anything = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(anything, min_size=4, max_size=4))
def test_rotor_commands_are_accepted_exactly_when_all_four_are_finite_in_unit_range(controls):
    # Given an autopilot (state is irrelevant to validation)
    b = _SHARED
    ok0, bad0 = b.ap.counters.setpoints, b.ap.counters.setpoints_rejected
    # When any four rotor commands arrive
    b.motors(controls)
    b.gcs.recv()
    # Then they are accepted iff every one is finite and within [0, 1] (float32 on the wire)
    valid = all(math.isfinite(c) and 0.0 <= c <= 1.0 for c in controls)
    assert b.ap.counters.setpoints == ok0 + valid
    assert b.ap.counters.setpoints_rejected == bad0 + (not valid)
    if valid:
        want = tuple(c * HOVER.airframe.omega_max for c in controls)
        assert b.ap.intake.sp.command.omega == pytest.approx(want, rel=1e-6)


# ------------------------------------------------------------------------------- offboard loss
@pytest.mark.parametrize(("act", "sub", "name"), [(5, AutoSub.LOITER, "Hold"), (4, AutoSub.LAND, "Land")])
def test_offboard_loss_fails_over_after_com_of_loss_t(act, sub, name):
    # Given the vehicle flying OFFBOARD (COM_OBL_RC_ACT = act) on a setpoint sent at t = 0
    b = Bench({"COM_OBL_RC_ACT": act})
    b.motors()
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    # When no further setpoint arrives for COM_OF_LOSS_T (1 s) of simulated time
    b.tick(round(1.0 / b.dt) + 1)  # ticks starting at t = 0 .. 1.0 s
    # Then the autopilot is still in OFFBOARD exactly at the limit
    assert b.ap.commander.main == Main.OFFBOARD
    # When one more tick passes
    msgs = b.tick(1)
    # Then it switched to the configured action, announced by a heartbeat at once, and says why
    assert (b.ap.commander.main, b.ap.commander.sub) == (Main.AUTO, sub)
    hbs = of_type(msgs, "HEARTBEAT")
    assert hbs and hbs[-1].custom_mode == custom_mode(Main.AUTO, sub)
    texts = [t for t in of_type(msgs, "STATUSTEXT") if "offboard" in t.text.lower()]
    assert texts and texts[0].severity == M.MAV_SEVERITY_CRITICAL and name in texts[0].text
    # and within the next second the heartbeat flags CRITICAL and SYS_STATUS drops the pre-arm check
    later = b.tick(250)
    hb = of_type(later, "HEARTBEAT")[-1]
    assert hb.custom_mode == custom_mode(Main.AUTO, sub)
    assert hb.system_status == M.MAV_STATE_CRITICAL
    sys_st = of_type(later, "SYS_STATUS")
    assert sys_st and not sys_st[-1].onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    # and the vehicle is still armed and in the air, under the autopilot's own control: holding
    # 1 m (Hold) or descending at about MPC_LAND_SPEED (Land)
    assert b.ap.commander.armed and not b.vehicle.on_ground
    if sub == AutoSub.LOITER:
        assert b.vehicle.pos[2] == pytest.approx(1.0, abs=0.1)
    else:
        assert b.vehicle.vel[2] == pytest.approx(-b.ap.params["MPC_LAND_SPEED"], abs=0.15)


def test_failsafe_mode_change_heartbeat_already_flags_critical():
    # Given the vehicle flying OFFBOARD on a setpoint sent at t = 0
    b = Bench()
    b.motors()
    b.set_mode(Main.OFFBOARD)
    b.arm()
    # When the offboard-loss failsafe switches to Hold
    msgs = b.tick(round(1.0 / b.dt) + 2)
    hb = next(h for h in of_type(msgs, "HEARTBEAT") if h.custom_mode == HOLD)
    # Then the heartbeat sent at once for that mode change already says CRITICAL (docs/mavlink.md:
    # a heartbeat at once on every mode change; system_status CRITICAL in failsafe)
    assert hb.system_status == M.MAV_STATE_CRITICAL


def test_offboard_loss_hold_keeps_the_position():
    # Given OFFBOARD lost with the Hold action
    b = Bench()
    b.motors()
    b.set_mode(Main.OFFBOARD)
    b.arm()
    b.tick(260)
    assert (b.ap.commander.main, b.ap.commander.sub) == (Main.AUTO, AutoSub.LOITER)
    # When 3 s pass in Hold
    b.tick(750)
    # Then the vehicle holds near where it was (1 m up, centred)
    x, y, z = b.vehicle.pos
    assert abs(x) < 0.1 and abs(y) < 0.1 and abs(z - 1.0) < 0.1


def test_offboard_loss_land_lands_and_auto_disarms():
    # Given OFFBOARD lost with the Land action
    b = Bench({"COM_OBL_RC_ACT": 4})
    b.motors()
    b.set_mode(Main.OFFBOARD)
    b.arm()
    b.tick(260)
    assert b.ap.commander.sub == AutoSub.LAND
    # When enough time passes to descend 1 m at 0.7 m/s, detect the landing (1.67 s) and wait COM_DISARM_LAND (2 s)
    msgs = b.tick(round(6.5 / b.dt))
    # Then it landed, disarmed, and reports ON_GROUND, Hold and no failsafe
    assert b.vehicle.on_ground and not b.ap.commander.armed
    ext = of_type(msgs, "EXTENDED_SYS_STATE")[-1]
    assert ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    hb = b.heartbeat()
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_STANDBY


def test_landing_after_a_hold_failsafe_clears_it_and_allows_arming_again():
    # Given OFFBOARD lost with the Hold action (failsafe, CRITICAL)
    b = Bench({"COM_DISARM_LAND": 0.5})
    b.motors()
    b.set_mode(Main.OFFBOARD)
    b.arm()
    b.tick(260)
    assert b.ap.commander.failsafe and b.ap.commander.armed
    # When the ground station lands it and it auto-disarms
    assert b.ack(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    b.tick(round(4.5 / b.dt))
    # Then the failsafe is over: STANDBY, and arming is possible again
    assert not b.ap.commander.armed and not b.ap.commander.failsafe
    assert b.heartbeat().system_status == M.MAV_STATE_STANDBY
    assert b.arm() == M.MAV_RESULT_ACCEPTED


def test_new_offboard_process_takes_over_after_a_failsafe():
    # Given OFFBOARD lost (Hold, CRITICAL)
    b = Bench()
    b.motors()
    b.set_mode(Main.OFFBOARD)
    b.arm()
    b.tick(260)
    assert b.ap.commander.failsafe
    # When a new offboard process streams a setpoint and requests OFFBOARD again
    b.motors()
    res = b.set_mode(Main.OFFBOARD)
    # Then it is accepted, the failsafe is cleared and the heartbeat shows ACTIVE in OFFBOARD
    assert res == M.MAV_RESULT_ACCEPTED
    hb = b.heartbeat()
    assert hb.custom_mode == OFFBOARD and hb.system_status == M.MAV_STATE_ACTIVE


def test_new_offboard_process_with_its_own_time_base_takes_over():
    # Given a real-time autopilot flying OFFBOARD on setpoints stamped with the client's own clock
    # (time_usec since the client booted, as real-time clients do: here ~5000 s)
    b = Bench()
    t_a = 5_000_000_000
    b.motors(time_usec=t_a)
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    b.tick(50, feed=lambda: b.motors(time_usec=t_a + b.k * 4000))
    # When that process dies and a restarted one streams valid setpoints stamped from its own boot
    b.tick(300, feed=lambda: b.motors(controls=(0.63,) * 4, time_usec=1000 + b.k * 4000))
    # Then every one is accepted (docs/mavlink.md: every accepted setpoint is proof of life; a new
    # offboard process takes over by streaming setpoints): no failsafe, the new commands are flown
    assert b.ap.counters.setpoints_stale == 0
    assert b.ap.commander.main == Main.OFFBOARD and not b.ap.commander.failsafe
    assert b.ap.intake.sp.command.omega == pytest.approx((0.63 * HOVER.airframe.omega_max,) * 4, rel=1e-6)


def test_answer_overtaken_on_the_link_is_dropped_as_stale():
    # Given OFFBOARD flying on an answer to the state of t = 40 ms
    b = Bench()
    b.motors(time_usec=40_000)
    b.set_mode(Main.OFFBOARD)
    good = b.ap.intake.sp
    # When an answer to an older state (t = 36 ms, with other commands) arrives after it
    b.motors(controls=(0.7,) * 4, time_usec=36_000)
    # Then it is counted stale and the newer setpoint stays in charge
    assert b.ap.counters.setpoints_stale == 1
    assert b.ap.intake.sp is good


def test_attitude_path_yaw_rate_beyond_50_rad_s_is_rejected():
    # Given OFFBOARD flying on a valid setpoint
    b = _offboard_flying()
    good = b.ap.intake.sp
    # When an attitude setpoint (unit q, roll/pitch rates ignored) carries a 1e30 rad/s yaw rate
    b.rates(rates=(0.0, 0.0, 1e30), q=(math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)), thrust=0.52, mask=ATT_Q_MASK)
    # Then it is rejected like any rate beyond 50 rad/s (docs/mavlink.md: |rate| <= 50 rad/s)
    assert b.ap.counters.setpoints_rejected == 1
    assert b.ap.intake.sp is good


def test_setpoints_keep_offboard_alive_indefinitely():
    # Given the vehicle flying OFFBOARD
    b = _offboard_flying()
    # When a hover setpoint arrives every tick for 3 s
    b.tick(750, feed=b.motors)
    # Then no failsafe happened and it hovers at 1 m
    assert b.ap.commander.main == Main.OFFBOARD and not b.ap.commander.failsafe
    assert b.vehicle.pos[2] == pytest.approx(1.0, abs=0.05)


def test_lockstep_echo_marks_the_tick_answered():
    # Given a lockstep autopilot that published tick t = 0
    b = Bench(lockstep=True)
    b.ap.publish(0.0, tick_state=True)
    assert b.ap.streams.last_tick_us == 0 and b.ap.intake.answered_tick_us is None
    # When a motors setpoint echoing 0 arrives
    b.motors(time_usec=0)
    # Then the tick is answered
    assert b.ap.intake.answered_tick_us == b.ap.streams.last_tick_us == 0
    # When the next tick (4 ms) is published and a late duplicate of the old answer arrives
    b.ap.publish(0.004, tick_state=True)
    b.motors(time_usec=0)
    # Then the new tick is not answered by it
    assert b.ap.intake.answered_tick_us != b.ap.streams.last_tick_us == 4000
    # When the echo of 4000 us arrives
    b.motors(time_usec=4000)
    # Then it is answered
    assert b.ap.intake.answered_tick_us == b.ap.streams.last_tick_us == 4000
    assert b.ap.params["SIM_LOCKSTEP"] == 1


def test_lockstep_echo_in_attitude_target_uses_milliseconds():
    # Given a lockstep autopilot that published tick t = 8 ms
    b = Bench(lockstep=True)
    b.ap.publish(0.008, tick_state=True)
    # When SET_ATTITUDE_TARGET with time_boot_ms = 8 arrives
    b.send(b.gcs.enc.set_attitude_target_encode(8, 1, 1, ATT_RATES_MASK, [1, 0, 0, 0], 0, 0, 0, 0.5))
    # Then it answers the 8000 us tick
    assert b.ap.intake.answered_tick_us == b.ap.streams.last_tick_us == 8000


def test_decode_custom_mode_of_heartbeat_matches_autopilot_state(bench):
    # Given the autopilot switched to AUTO.RTL
    bench.set_mode(Main.AUTO, AutoSub.RTL)
    # When its heartbeat is decoded
    hb = bench.heartbeat()
    # Then main/sub are AUTO/RTL
    assert decode_custom_mode(hb.custom_mode) == (Main.AUTO, AutoSub.RTL)
