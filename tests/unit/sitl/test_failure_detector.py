"""The SITL's failure detector as PX4's (FailureDetector.cpp, failsafe.cpp): an attitude beyond
FD_FAIL_R / FD_FAIL_P for the trigger time is a lockdown right after arming and a flight termination
later (unless CBRK_FLIGHTTERM is engaged, PX4's default), and only in modes that control attitude."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.base.px4_failure import Hysteresis
from fxt_offboard.mavlink.px4 import Main
from sitl.autopilot.failure_detector import LOCKDOWN_TEXT, TERMINATE_TEXT

from sitl_bench import ATT_Q_MASK, HOVER_CTRL, Bench, of_type, whole_texts

LEVEL = (1.0, 0.0, 0.0, 0.0)
ROLL_80 = (math.cos(math.radians(40.0)), math.sin(math.radians(40.0)), 0.0, 0.0)  # FRD -> NED, roll 80 deg
HOVER_THRUST = HOVER_CTRL ** 2  # normalized collective thrust that holds the vehicle


def _attitude(b: Bench, q) -> None:
    b.rates(q=q, thrust=HOVER_THRUST, mask=ATT_Q_MASK | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)


def _armed_in_offboard(params: dict) -> Bench:
    b = Bench(params)
    _attitude(b, LEVEL)
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    b.gcs.recv()
    return b


def _texts(msgs) -> list[str]:
    return whole_texts(of_type(msgs, "STATUSTEXT"))


def _fly(b: Bench, q, seconds: float) -> list:
    return b.tick(int(round(seconds / b.dt)), feed=lambda: _attitude(b, q))


def test_hysteresis_turns_true_after_the_delay_and_false_at_once():
    h = Hysteresis()
    assert not h.update(True, 0.0, 0.3) and not h.update(True, 0.29, 0.3)
    assert h.update(True, 0.3, 0.3)
    assert not h.update(False, 0.31, 0.3)
    assert not h.update(True, 0.32, 0.3) and h.update(True, 0.62, 0.3)


def test_an_attitude_failure_in_flight_terminates_when_the_breaker_is_off():
    # Given an armed vehicle in OFFBOARD attitude, past the lockdown window, termination enabled
    b = _armed_in_offboard({"CBRK_FLIGHTTERM": 0})
    _fly(b, LEVEL, 4.2)
    z0 = b.vehicle.pos[2]
    # When the attitude setpoint asks for 80 deg of roll
    out = _fly(b, ROLL_80, 1.5)
    # Then PX4's text, the termination state in HEARTBEAT, rotors off, and the vehicle falls
    texts = _texts(out)
    assert TERMINATE_TEXT in texts, texts
    c = b.ap.commander
    assert c.terminated and b.heartbeat().system_status == M.MAV_STATE_FLIGHT_TERMINATION
    _fly(b, LEVEL, 1.0)
    assert max(b.vehicle.rotor) == 0.0 and b.vehicle.on_ground and z0 > 0.5  # rotors off: it fell
    # and nothing brings the motors back: a mode change is refused
    assert b.set_mode(Main.AUTO, 4) == M.MAV_RESULT_DENIED


def test_the_failure_fires_within_the_trigger_time_of_the_tilt_passing_the_limit():
    b = _armed_in_offboard({"CBRK_FLIGHTTERM": 0})
    _fly(b, LEVEL, 4.2)
    t_past = None
    for _ in range(int(1.5 / b.dt)):
        _fly(b, ROLL_80, b.dt)
        roll = abs(math.degrees(b.vehicle.euler[0]))
        if t_past is None and roll > 60.0:
            t_past = b.now
        if b.ap.commander.terminated:
            break
    assert t_past is not None and b.ap.commander.terminated
    assert 0.3 - 1e-9 <= b.now - t_past <= 0.3 + 2 * b.dt


def test_an_attitude_failure_right_after_arming_is_a_lockdown():
    b = _armed_in_offboard({"CBRK_FLIGHTTERM": 0})
    out = _fly(b, ROLL_80, 1.5)
    assert LOCKDOWN_TEXT in _texts(out)
    assert not b.ap.commander.armed and not b.ap.commander.terminated


def test_with_the_breaker_engaged_as_px4_ships_an_attitude_failure_in_flight_does_nothing():
    b = _armed_in_offboard({})
    _fly(b, LEVEL, 4.2)
    out = _fly(b, ROLL_80, 1.5)
    c = b.ap.commander
    assert c.armed and not c.terminated and c.main == Main.OFFBOARD
    assert any("CBRK_FLIGHTTERM engaged" in t for t in _texts(out))


@pytest.mark.parametrize("kind", ["rates", "motors"])
def test_px4_does_not_watch_the_attitude_of_a_rates_or_motors_offboard(kind):
    # Given termination enabled and an offboard that owns the attitude (rates or motors), hovering
    b = Bench({"CBRK_FLIGHTTERM": 0})
    hover = (lambda: b.rates((0.0, 0.0, 0.0), HOVER_THRUST)) if kind == "rates" else b.motors
    flip = (lambda: b.rates((8.0, 0.0, 0.0), HOVER_THRUST)) if kind == "rates" else \
        (lambda: b.motors((0.8, 0.6, 0.6, 0.8)))
    hover()
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED and b.arm() == M.MAV_RESULT_ACCEPTED
    b.tick(int(4.2 / b.dt), feed=hover)
    # When it flips the vehicle: beyond 60 deg for longer than the trigger time
    past = 0
    for _ in range(int(1.2 / b.dt)):
        b.tick(1, feed=flip)
        past += max(abs(b.vehicle.euler[0]), abs(b.vehicle.euler[1])) > math.radians(60.0)
    assert past * b.dt > 0.35
    # Then PX4's failure detector stays out of it (flag_control_attitude_enabled is false)
    assert not b.ap.commander.terminated and not b.ap.commander.fd.critical and b.ap.commander.armed


def test_do_flighttermination_terminates_an_armed_vehicle_and_is_denied_on_a_disarmed_one():
    b = Bench()
    assert b.ack(M.MAV_CMD_DO_FLIGHTTERMINATION, 1.0).result == M.MAV_RESULT_DENIED
    b = _armed_in_offboard({})
    _fly(b, LEVEL, 1.0)
    assert b.ack(M.MAV_CMD_DO_FLIGHTTERMINATION, 0.0).result == M.MAV_RESULT_DENIED
    assert b.ack(M.MAV_CMD_DO_FLIGHTTERMINATION, 1.0).result == M.MAV_RESULT_ACCEPTED
    assert b.ap.commander.terminated and b.heartbeat().system_status == M.MAV_STATE_FLIGHT_TERMINATION
