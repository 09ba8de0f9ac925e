"""Autopilot position and attitude loops (sitl.autopilot.position_control, PX4 mc_pos_control + mc_att_control):
gains, geometry, the attitude law, and the closed loop QuadrotorPlant (J = 1.3 J0) + Allocator +
RateController at 1 kHz + PositionController (with its AttitudeController) at 250 Hz."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fxt_offboard.base.airframe import load_airframe
from fxt_offboard.base.config import ConfigError, from_table, to_table
from fxt_offboard.base.rotations import euler_zyx_from_quat, quat_from_euler_zyx
from fxt_offboard.control.allocation import Allocator
from fxt_offboard.plant.disturbances import Constant
from fxt_offboard.plant.dynamics import OMEGA, POS, QUAT, VEL, QuadrotorPlant
from sitl.autopilot.attitude_control import AttitudeController, AttitudeGains, attitude_from_thrust_yaw, tilt_angle
from sitl.autopilot.parameters import rate_controller_for
from sitl.autopilot.position_control import PositionController, PositionGains, land_setpoint, takeoff_setpoint

AF = load_airframe("paper_quad")
MG = AF.mass * AF.gravity
DT = 1e-3  # plant and rate loop
DIV = 4  # position + attitude loop at 250 Hz
HOME = (0.0, 0.0, 1.0)


class Flight:
    """Logged closed-loop run: time, states (n, 17), commanded tilt and the final controller."""

    def __init__(self, t, x, tilt_sp, ctrl):
        self.t = t
        self.x = x
        self.tilt_sp = tilt_sp
        self.ctrl = ctrl

    @property
    def pos(self):
        return self.x[:, POS]

    @property
    def vel(self):
        return self.x[:, VEL]

    @property
    def tilt(self):
        q = self.x[:, QUAT]
        return np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0))

    @property
    def yaw(self):
        q = self.x[:, QUAT]
        return np.arctan2(2.0 * (q[:, 1] * q[:, 2] + q[:, 0] * q[:, 3]), 1.0 - 2.0 * (q[:, 2] ** 2 + q[:, 3] ** 2))

    def settling_time(self, axis: int, target: float, band: float) -> float:
        out = np.nonzero(np.abs(self.pos[:, axis] - target) > band)[0]
        return 0.0 if out.size == 0 else float(self.t[out[-1]])


def _fly(pos_sp, seconds: float, *, vel_sp=None, yaw_sp: float | None = 0.0, start=HOME, euler0=(0.0, 0.0, 0.0),
         pos_gains: PositionGains | None = None, disturbance=None, **step_kw) -> Flight:
    plant = QuadrotorPlant(AF, inertia_scale=1.3, disturbance=disturbance)
    alloc = Allocator(AF.arm_length, AF.thrust_coeff, AF.drag_coeff, AF.omega_min, AF.omega_max)
    rc = rate_controller_for(AF)
    pc = PositionController(pos_gains or PositionGains(), AttitudeGains(), AF.mass, AF.gravity, AF.thrust_max)
    x = plant.initial_state(start, euler=euler0)
    n = round(seconds / DT)
    log = np.empty((n, len(x)))
    tilt_sp = np.full((n + DIV - 1) // DIV, np.nan)
    sat = False
    for k in range(n):
        if k % DIV == 0:
            thrust, rate_sp, q_sp = pc.step(pos_sp, vel_sp, yaw_sp, x[POS], x[VEL], x[QUAT], DIV * DT, **step_kw)
            tilt_sp[k // DIV] = tilt_angle(q_sp)
        tau = rc.step(rate_sp, x[OMEGA], DT, saturated=sat)
        om, _, _, sat = alloc.allocate(thrust, *tau)
        x = plant.advance(k * DT, x, om, DT, 1)
        log[k] = x
    return Flight(np.arange(1, n + 1) * DT, log, tilt_sp, pc)


# ------------------------------------------------------------------------------------------ gains
def test_default_gains_are_px4s_and_round_trip_through_tables():
    # Given the defaults
    pg, ag = PositionGains(), AttitudeGains()
    # When written to tables and loaded strictly
    # Then they come back unchanged and hold PX4's default values
    assert from_table(PositionGains, to_table(pg)) == pg
    assert from_table(AttitudeGains, to_table(ag)) == ag
    assert (pg.pos_p, pg.vel_p, pg.vel_i, pg.vel_d) == ((0.95, 1.0), (1.8, 4.0), (0.4, 2.0), (0.2, 0.0))
    assert (pg.vel_max_xy, pg.vel_max_up, pg.vel_max_down) == (5.0, 3.0, 1.0)
    assert pg.tilt_max == pytest.approx(math.radians(45.0))
    assert ag.p == (6.5, 6.5, 2.8) and ag.yaw_weight == 0.4


@pytest.mark.parametrize("cls, change", [
    (PositionGains, {"pos_p": (-0.1, 1.0)}),
    (PositionGains, {"vel_i": (0.4,)}),
    (PositionGains, {"tilt_max": math.pi / 2}),
    (PositionGains, {"vel_max_down": 0.0}),
    (PositionGains, {"thrust_max": 0.4}),  # below thrust_min
    (AttitudeGains, {"yaw_weight": 0.0}),
    (AttitudeGains, {"rate_max": (1.0, 1.0, float("nan"))}),
])
def test_out_of_range_gains_are_rejected(cls, change):
    # Given valid gains, When one field is out of range, Then construction fails
    with pytest.raises(ValueError):
        dataclasses.replace(cls(), **change)


def test_out_of_range_gains_from_a_table_raise_config_error():
    # Given a table with a tilt limit of 100 degrees
    table = to_table(PositionGains())
    table["tilt_max"] = math.radians(100.0)
    # When loaded, Then the strict loader names the key
    with pytest.raises(ConfigError, match="tilt_max"):
        from_table(PositionGains, table, "gains.toml")


def test_controller_rejects_an_airframe_that_cannot_hover():
    # Given / When / Then: a thrust limit below m g is an error
    with pytest.raises(ValueError, match="lift"):
        PositionController(PositionGains(), AttitudeGains(), AF.mass, AF.gravity, 0.9 * MG)


# ------------------------------------------------------------------------------------------ geometry
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0, math.pi])
def test_level_thrust_axis_with_yaw_gives_the_yaw_rotation(yaw):
    # Given a vertical thrust vector and a heading
    # When the attitude setpoint is built (ControlMath::bodyzToAttitude)
    q = attitude_from_thrust_yaw((0.0, 0.0, 5.0), yaw)
    # Then it is the pure yaw rotation
    assert euler_zyx_from_quat(q) == pytest.approx((0.0, 0.0, math.atan2(math.sin(yaw), math.cos(yaw))), abs=1e-12)


def test_tilted_thrust_axis_is_reproduced_with_the_heading_kept():
    # Given a thrust vector tilted towards +x and +y, heading 30 deg
    f = np.array([1.0, -0.5, 3.0])
    # When the attitude is built
    q = attitude_from_thrust_yaw(f, math.radians(30.0))
    # Then its body z is the thrust direction and its body x lies in the heading's vertical plane
    w, x, y, z = q
    bz = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    bx = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
    np.testing.assert_allclose(bz, f / np.linalg.norm(f), atol=1e-12)
    assert math.atan2(bx[1], bx[0]) == pytest.approx(math.radians(30.0), abs=1e-12)


# ------------------------------------------------------------------------------------------ attitude law
def test_attitude_at_setpoint_gives_zero_rates():
    # Given the attitude controller and an attitude equal to its setpoint
    ac = AttitudeController(AttitudeGains())
    q = quat_from_euler_zyx(0.2, -0.1, 1.0)
    # When stepped, Then the rate setpoint is zero
    assert ac.step(q, q) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_small_errors_give_p_times_error_with_correct_signs():
    # Given level attitude and small setpoints in roll, pitch and yaw
    ac = AttitudeController(AttitudeGains())
    level = (1.0, 0.0, 0.0, 0.0)
    # When stepped with +0.05 rad roll, +0.05 rad pitch, +0.05 rad yaw setpoints
    r = ac.step(quat_from_euler_zyx(0.05, 0.0, 0.0), level)
    p = ac.step(quat_from_euler_zyx(0.0, 0.05, 0.0), level)
    y = ac.step(quat_from_euler_zyx(0.0, 0.0, 0.05), level)
    # Then the rate setpoint is P times the error on that axis only, positive (FLU right-handed);
    # the yaw weight is compensated, so small yaw errors see the full MC_YAW_P
    assert r == pytest.approx((6.5 * 0.05, 0.0, 0.0), rel=1e-3, abs=1e-12)
    assert p == pytest.approx((0.0, 6.5 * 0.05, 0.0), rel=1e-3, abs=1e-12)
    assert y == pytest.approx((0.0, 0.0, 2.8 * 0.05), rel=1e-3, abs=1e-12)


def test_tilt_is_prioritized_over_yaw_and_rates_are_limited():
    # Given a setpoint with a 0.3 rad roll and a 1.5 rad yaw error
    g = AttitudeGains()
    ac = AttitudeController(g)
    # When stepped from level
    r = ac.step(quat_from_euler_zyx(0.3, 0.0, 1.5), (1.0, 0.0, 0.0, 0.0))
    # Then the yaw rate is clamped to its limit and the tilt error is not shrunk by the yaw error
    assert r[2] == pytest.approx(g.rate_max[2])
    assert math.hypot(r[0], r[1]) == pytest.approx(6.5 * 2.0 * math.sin(0.15), rel=1e-6)
    # And a huge roll error is clamped to the roll-rate limit
    assert ac.step(quat_from_euler_zyx(2.5, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))[0] == pytest.approx(g.rate_max[0])


def test_yaw_rate_feed_forward_is_about_the_inertial_z_axis():
    # Given the attitude at its setpoint, rolled by 0.3 rad
    ac = AttitudeController(AttitudeGains())
    q = quat_from_euler_zyx(0.3, 0.0, 0.0)
    # When 0.5 rad/s yaw rate is fed forward
    r = ac.step(q, q, yaw_rate_ff=0.5)
    # Then the body rates are ENU z expressed in the body frame times 0.5
    assert r == pytest.approx((0.0, 0.5 * math.sin(0.3), 0.5 * math.cos(0.3)), abs=1e-12)


def test_upside_down_setpoint_is_handled():
    # Given a setpoint rolled by pi (thrust axes antiparallel)
    ac = AttitudeController(AttitudeGains())
    # When stepped from level, Then the command is a finite maximum-rate roll (or pitch)
    r = ac.step(quat_from_euler_zyx(math.pi, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    assert all(math.isfinite(v) for v in r)
    assert max(abs(r[0]), abs(r[1])) == pytest.approx(AttitudeGains().rate_max[0])


# ------------------------------------------------------------------------------------------ helpers
def test_land_and_takeoff_setpoints():
    # Given / When the helpers are called
    ps, vs = land_setpoint((1.0, 2.0), 0.7)
    pt, vt = takeoff_setpoint((1.0, 2.0), 3.0)
    # Then land holds x, y and descends; takeoff targets the altitude
    assert ps[:2] == (1.0, 2.0) and math.isnan(ps[2]) and vs == (0.0, 0.0, -0.7)
    assert pt == (1.0, 2.0, 3.0) and vt is None
    with pytest.raises(ValueError):
        land_setpoint((0.0, 0.0), 0.0)


def test_controller_step_at_hover_is_exact():
    # Given a fresh position controller and the vehicle level at rest on its setpoint
    pc = PositionController(PositionGains(), AttitudeGains(), AF.mass, AF.gravity, AF.thrust_max)
    # When stepped
    thrust, rate_sp, q_sp = pc.step(HOME, None, 0.0, HOME, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 4e-3)
    # Then it commands m g, no rates and the level attitude
    assert thrust == pytest.approx(MG, rel=1e-12)
    assert rate_sp == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert q_sp == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-12)


# ------------------------------------------------------------------------------------------ closed loop
def test_zero_in_zero_out_hover_holds_exactly():
    # Given the full stack hovering on its setpoint
    # When flown for 2 s
    f = _fly(HOME, 2.0)
    # Then nothing moves
    assert np.max(np.abs(f.pos - np.array(HOME))) < 1e-9
    assert np.max(f.tilt) < 1e-9


def test_loiter_recovers_from_a_0_3_m_offset_within_5_s():
    # Given the vehicle 0.3 m off its loiter point on every axis
    f = _fly(HOME, 8.0, start=(0.3, -0.3, 0.7))
    err = np.linalg.norm(f.pos - np.array(HOME), axis=1)
    # When flown, Then it is within 3 cm after 5 s and stays there (measured: within 3 cm from 3.7 s,
    # <= 1.8 cm after 5 s, 0.2 cm at 8 s)
    assert np.max(err[f.t >= 5.0]) < 0.03
    assert err[-1] < 0.01
    # and the horizontal overshoot stays below 25 % of the offset (measured 13 %)
    assert np.max(f.pos[:, 0]) < 0.3 and np.min(f.pos[:, 0]) > -0.3 * 0.25


@pytest.mark.parametrize("axis, t_settle, overshoot", [(0, 4.5, 0.18), (1, 4.5, 0.18), (2, 3.0, 0.03)])
def test_one_metre_position_step_converges_with_bounded_overshoot(axis, t_settle, overshoot):
    # Given the vehicle hovering at (0, 0, 1)
    sp = list(HOME)
    sp[axis] += 1.0
    # When the position setpoint steps by 1 m on one axis
    f = _fly(tuple(sp), 8.0)
    y = f.pos[:, axis]
    # Then it settles within 5 cm in time and the overshoot is bounded
    # (measured: x/y 13.4 % overshoot, 5 cm settling 3.87 s; z no overshoot, 2.23 s)
    assert f.settling_time(axis, sp[axis], 0.05) < t_settle
    assert np.max(y) - sp[axis] < overshoot
    assert abs(y[-1] - sp[axis]) < 0.01
    # the other axes stay put
    others = [i for i in range(3) if i != axis]
    assert np.max(np.abs(f.pos[:, others] - np.array(HOME)[others])) < 0.02
    # and the vehicle moved in the commanded direction from the start
    assert y[1000] > HOME[axis] + 0.05


def test_landing_descends_at_the_commanded_speed():
    # Given the vehicle hovering at 5 m and the AUTO.LAND setpoint at 0.7 m/s
    pos_sp, vel_sp = land_setpoint((0.0, 0.0), 0.7)
    # When flown for 4 s
    f = _fly(pos_sp, 4.0, vel_sp=vel_sp, start=(0.0, 0.0, 5.0))
    vz = f.vel[:, 2]
    # Then it reaches 0.7 m/s within ~1 s and holds it within 10 % (within 10 % from 0.45 s; the
    # velocity PI overshoots and its tail decays slowly: measured -0.714 .. -0.758 m/s after 1 s)
    after = f.t >= 1.0
    assert np.all(np.abs(vz[after] + 0.7) < 0.07)
    mean_rate = -(f.pos[-1, 2] - f.pos[f.t == 1.0][0, 2]) / 3.0
    assert mean_rate == pytest.approx(0.7, rel=0.1)
    # and x, y are held
    assert np.max(np.abs(f.pos[:, :2])) < 1e-6


def test_takeoff_climbs_at_the_takeoff_speed_to_the_altitude():
    # Given the vehicle on the ground and the AUTO.TAKEOFF setpoint to 3 m at 1.5 m/s
    pos_sp, vel_sp = takeoff_setpoint((0.0, 0.0), 3.0)
    # When flown for 8 s
    f = _fly(pos_sp, 8.0, vel_sp=vel_sp, start=(0.0, 0.0, 0.0), speed_up=1.5)
    # Then the climb rate tops out near 1.5 m/s, there is no overshoot and it reaches 3 m
    # (measured: 2.95 m at 4.8 s, 2.988 m at 8 s)
    assert np.max(f.vel[:, 2]) < 1.5 * 1.15  # measured 1.62 m/s (velocity PI overshoot)
    assert np.max(f.pos[:, 2]) < 3.0
    assert f.pos[-1, 2] == pytest.approx(3.0, abs=0.05)


def test_yaw_setpoint_of_90_deg_converges():
    # Given the vehicle hovering with heading 0
    # When the yaw setpoint is 90 deg
    f = _fly(HOME, 5.0, yaw_sp=math.pi / 2)
    # Then the heading turns at most at the yaw-rate limit and reaches 90 deg within 1 deg by 3 s
    # (measured: 89.43 deg at 2 s, 89.92 deg at 3 s), without overshoot, holding position
    rate_max = AttitudeGains().rate_max[2]
    assert np.max(np.abs(f.x[:, OMEGA][:, 2])) < rate_max * 1.05
    assert np.all(np.abs(f.yaw[f.t >= 3.0] - math.pi / 2) < math.radians(1.0))
    assert np.max(f.yaw) < math.pi / 2 + math.radians(0.5)
    assert np.max(np.abs(f.pos - np.array(HOME))) < 0.01


def test_tilt_never_exceeds_the_limit_on_a_long_move():
    # Given a 25 deg tilt limit and a 20 m diagonal move (saturates speed and tilt)
    limit = math.radians(25.0)
    gains = dataclasses.replace(PositionGains(), tilt_max=limit)
    # When flown for 10 s
    f = _fly((20.0, -10.0, 1.0), 10.0, pos_gains=gains)
    # Then the commanded tilt rides the limit, the vehicle never exceeds it by more than 0.5 deg,
    # the horizontal speed respects its 5 m/s limit (+10 %), and the altitude holds within 10 cm
    assert np.max(f.tilt_sp) == pytest.approx(limit, abs=1e-9)
    assert np.max(f.tilt) < limit + math.radians(0.5)
    assert np.max(np.hypot(f.vel[:, 0], f.vel[:, 1])) < 5.5
    assert np.max(np.abs(f.pos[:, 2] - 1.0)) < 0.1
    assert np.linalg.norm(f.pos[-1] - np.array((20.0, -10.0, 1.0))) < 0.5


def test_default_tilt_limit_holds_on_a_long_move():
    # Given the default 45 deg limit
    # When a 20 m move is flown
    f = _fly((20.0, 0.0, 1.0), 6.0)
    # Then the tilt stays below 45 deg (measured max ~35 deg: the 5 m/s speed limit caps the demand)
    assert np.max(f.tilt) < math.radians(45.0)
    assert np.max(f.tilt_sp) <= math.radians(45.0) + 1e-12


def test_wind_force_is_rejected_by_the_velocity_integrator():
    # Given a constant 0.5 N wind force along +x on the hovering vehicle
    f = _fly(HOME, 15.0, disturbance=Constant("force", (0.5, 0.0, 0.0)))
    # When flown, Then the deviation is bounded and removed by the integrator
    # (measured: 0.54 m peak, 0.03 m left at 15 s)
    assert np.max(np.abs(f.pos[:, 0])) < 0.6
    assert abs(f.pos[-1, 0]) < 0.05
    assert f.ctrl.vel_integral[0] == pytest.approx(-0.5 / AF.mass, rel=0.1)


def test_attitude_thrust_path_tracks_an_attitude_setpoint():
    # Given the SET_ATTITUDE_TARGET path: AttitudeController + RateController, thrust passed through
    plant = QuadrotorPlant(AF, inertia_scale=1.3)
    alloc = Allocator(AF.arm_length, AF.thrust_coeff, AF.drag_coeff, AF.omega_min, AF.omega_max)
    rc = rate_controller_for(AF)
    ac = AttitudeController(AttitudeGains())
    x = plant.initial_state((0.0, 0.0, 10.0))
    target = (math.radians(20.0), math.radians(-10.0), math.radians(30.0))
    q_sp = quat_from_euler_zyx(*target)
    z_sp = _body_z(q_sp)
    sat = False
    axis_err, att_err = [], []
    # When a 20 deg roll, -10 deg pitch, 30 deg yaw setpoint is held for 2 s
    for k in range(2000):
        if k % DIV == 0:
            rate_sp = ac.step(q_sp, x[QUAT])
        tau = rc.step(rate_sp, x[OMEGA], DT, saturated=sat)
        om, _, _, sat = alloc.allocate(MG / (math.cos(target[0]) * math.cos(target[1])), *tau)
        x = plant.advance(k * DT, x, om, DT, 1)
        axis_err.append(math.acos(min(1.0, float(np.dot(_body_z(x[QUAT]), z_sp)))))
        att_err.append(2.0 * math.acos(min(1.0, abs(float(np.dot(x[QUAT], q_sp))))))
    axis_err, att_err = np.array(axis_err), np.array(att_err)
    # Then the thrust axis (tilt first) is within 1 deg of its setpoint after 0.5 s and overshoots by
    # less than 2 deg, and the whole attitude (yaw last) is within 1 deg at 2 s
    # (measured: thrust axis within 1 deg at 0.37 s, attitude error 0.11 deg at 2 s)
    assert np.all(axis_err[500:] < math.radians(1.0))
    assert np.all(axis_err[np.argmax(axis_err < math.radians(1.0)):] < math.radians(2.0))
    assert att_err[-1] < math.radians(1.0)


def _body_z(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
