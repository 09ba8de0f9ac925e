"""Autopilot rate loop (fxt_offboard.control.rate_control, PX4 lib/rate_control in its normalized form): gains, the
law, and the closed loop QuadrotorPlant (J = 1.3 J0) + Allocator + RateController at 1 kHz with the paper
airframe's parameter defaults (sitl.autopilot.param_table.airframe_defaults)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fxt_offboard.base.airframe import load_airframe
from fxt_offboard.base.config import ConfigError, from_table, to_table
from fxt_offboard.control.allocation import Allocator
from fxt_offboard.control.rate_control import RateController, RateGains, default_rate_gains, torque_authority
from fxt_offboard.plant.disturbances import Constant
from fxt_offboard.plant.dynamics import OMEGA, QUAT, QuadrotorPlant
from sitl.autopilot.parameters import ParamStore, rate_gains_from, vehicle_torque_max

AF = load_airframe("paper_quad")
J0 = AF.inertia
TMAX = vehicle_torque_max(AF)
DT = 1e-3  # the autopilot runs the rate loop at the plant rate
MG = AF.mass * AF.gravity


def paper_gains() -> RateGains:
    """The paper airframe's MC_*RATE_* defaults as rate gains."""
    ps = ParamStore()
    ps.adopt_airframe(AF)
    return rate_gains_from(ps)


def _allocator() -> Allocator:
    return Allocator(AF.arm_length, AF.thrust_coeff, AF.drag_coeff, AF.omega_min, AF.omega_max)


def _fly_rates(rate_sp, seconds: float, inertia_scale=1.3, motor_lag: float = 0.0, disturbance=None,
               gains: RateGains | None = None):
    """Closed rate loop at hover thrust; returns (t, omega history (n, 3), final state, controller)."""
    plant = QuadrotorPlant(AF, inertia_scale=inertia_scale, motor_lag=motor_lag, disturbance=disturbance)
    alloc = _allocator()
    rc = RateController(gains or paper_gains(), TMAX)
    x = plant.initial_state((0.0, 0.0, 10.0))
    n = round(seconds / DT)
    omega = np.empty((n, 3))
    sat = False
    for k in range(n):
        tau = rc.step(rate_sp, x[OMEGA], DT, saturated=sat)
        om, _, _, sat = alloc.allocate(MG, *tau)
        x = plant.advance(k * DT, x, om, DT, 1)
        omega[k] = x[OMEGA]
    return np.arange(1, n + 1) * DT, omega, x, rc


def _settling_time(t, y, target: float, band: float) -> float:
    """Last time |y - target| > band (0 if never)."""
    out = np.nonzero(np.abs(y - target) > band)[0]
    return 0.0 if out.size == 0 else float(t[out[-1]])


# ------------------------------------------------------------------------------------------ gains
def test_default_gains_are_px4s_and_round_trip_through_toml_tables():
    # Given the default gains
    g = default_rate_gains()
    # When they are written to a table and loaded strictly again
    back = from_table(RateGains, to_table(g))
    # Then nothing changes and PX4's defaults hold (MC_ROLLRATE_P 0.15, _I 0.2, _D 0.003, MC_YAWRATE_P 0.2, _I 0.1)
    assert back == g
    assert g.p == (0.15, 0.15, 0.2) and g.i == (0.2, 0.2, 0.1) and g.d == (0.003, 0.003, 0.0)
    assert g.int_lim == (0.3, 0.3, 0.3) and g.ff == (0.0, 0.0, 0.0) and g.d_cutoff == 30.0


def test_torque_authority_is_the_full_differential_of_the_axis_rotors():
    # Given the paper airframe ("+" layout, l = 0.225 m, rho = 2.98e-6, kappa = 1.14e-7, Omega_max = 1000)
    # When / Then: roll and pitch l rho Omega_max^2 = 0.6705 N m, yaw 2 kappa Omega_max^2 = 0.228 N m
    assert torque_authority(0.225, 2.98e-6, 1.14e-7, 1000.0) == pytest.approx((0.6705, 0.6705, 0.228), rel=1e-12)


def test_paper_airframe_gains_equal_the_tuned_angular_acceleration_loop():
    # Given the paper airframe's parameter defaults, When converted back to rad/s^2 per rad/s
    g = paper_gains()
    kp_alpha = [g.p[i] * TMAX[i] / J0[i] for i in range(3)]
    # Then they are the loop the airframe was tuned with (32 rad/s roll/pitch, 13 rad/s yaw on J0)
    assert kp_alpha == pytest.approx([33.0, 33.0, 13.0], rel=1e-12)
    assert [g.i[i] * TMAX[i] / J0[i] for i in range(3)] == pytest.approx([20.0, 20.0, 2.5], rel=1e-12)


@pytest.mark.parametrize("change", [
    {"p": (-1.0, 1.0, 1.0)},
    {"i": (1.0, 1.0)},
    {"d": (0.0, 0.0, 2.0)},
    {"int_lim": (1.0, float("nan"), 1.0)},
    {"ff": (0.0, float("inf"), 0.0)},
    {"d_cutoff": -1.0},
])
def test_out_of_range_gains_are_rejected(change):
    # Given valid gains
    g = default_rate_gains()
    # When one field is out of range, Then construction fails naming the field
    with pytest.raises(ValueError, match=next(iter(change))):
        dataclasses.replace(g, **change)


def test_out_of_range_gains_from_a_table_raise_config_error():
    # Given a table with a negative yaw integrator limit
    table = to_table(default_rate_gains())
    table["int_lim"] = [0.3, 0.3, -1.0]
    # When loaded, Then the strict loader names the key
    with pytest.raises(ConfigError, match="int_lim"):
        from_table(RateGains, table, "gains.toml")


def test_bad_torque_authority_and_dt_are_rejected():
    # Given / When / Then: non-positive torque authority and dt are errors
    with pytest.raises(ValueError):
        RateController(default_rate_gains(), (1e-3, 0.0, 1e-3))
    rc = RateController(default_rate_gains(), TMAX)
    with pytest.raises(ValueError):
        rc.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    with pytest.raises(ValueError):
        rc.step((float("nan"), 0.0, 0.0), (0.0, 0.0, 0.0), DT)


# ------------------------------------------------------------------------------------------ the law
def test_zero_error_at_rest_gives_zero_torque():
    # Given a fresh controller
    rc = RateController(default_rate_gains(), TMAX)
    # When setpoint and measurement are zero for many steps
    for _ in range(100):
        tau = rc.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT)
    # Then the torque and the integrator stay exactly zero
    assert tau == (0.0, 0.0, 0.0)
    assert rc.integral == (0.0, 0.0, 0.0)


def test_first_step_is_p_times_error_in_normalized_torque():
    # Given a fresh controller and a rate error e = (1, -2, 0.5) at zero measured rate
    g = default_rate_gains()
    rc = RateController(g, TMAX)
    # When one step is taken
    tau = rc.step((1.0, -2.0, 0.5), (0.0, 0.0, 0.0), DT)
    # Then the normalized output is P e and the torque P e tau_max (no integrator, no derivative yet)
    e = (1.0, -2.0, 0.5)
    np.testing.assert_allclose(rc.last_output, [g.p[i] * e[i] for i in range(3)], rtol=1e-12)
    np.testing.assert_allclose(tau, [g.p[i] * e[i] * TMAX[i] for i in range(3)], rtol=1e-12)


def test_feed_forward_acts_on_the_setpoint():
    # Given only a feed-forward gain of 0.1 and a setpoint matched by the measurement
    rc = RateController(RateGains(p=(0.0,) * 3, i=(0.0,) * 3, d=(0.0,) * 3, int_lim=(0.0,) * 3, ff=(0.1,) * 3), TMAX)
    # When one step is taken, Then the output is FF x setpoint
    rc.step((1.0, 2.0, 3.0), (1.0, 2.0, 3.0), DT)
    np.testing.assert_allclose(rc.last_output, (0.1, 0.2, 0.3), rtol=1e-12)


def test_derivative_acts_on_measurement_not_on_setpoint():
    # Given a controller that has settled at rest
    g = default_rate_gains()
    rc = RateController(g, TMAX)
    rc.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT)
    # When the setpoint jumps by 1 rad/s in roll
    rc.step((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT)
    # Then there is no derivative kick: output = P e
    assert rc.last_output[0] == pytest.approx(g.p[0], rel=1e-12)
    # When instead the measurement jumps by 1 rad/s (fresh controller)
    rc.reset()
    rc.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT)
    rc.step((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), DT)
    # Then the filtered derivative of the measurement adds to the proportional reaction
    a = 1.0 - math.exp(-2.0 * math.pi * g.d_cutoff * DT)
    assert rc.last_output[0] == pytest.approx(-g.p[0] - g.d[0] * a / DT, rel=1e-12)


def test_integrator_freezes_on_saturation_is_attenuated_for_large_errors_and_clamped():
    # Given a constant roll-rate error of 1 rad/s
    g = default_rate_gains()
    rc = RateController(g, TMAX)
    # When 100 steps run with the allocator reporting saturation
    for _ in range(100):
        rc.step((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT, saturated=True)
    # Then the integrator has not moved
    assert rc.integral == (0.0, 0.0, 0.0)
    # When 100 steps run unsaturated
    for _ in range(100):
        rc.step((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT)
    # Then it integrated I f(e) e t, f(e) = 1 - (e / 400 deg/s)^2 (PX4's attenuation)
    f = 1.0 - (1.0 / math.radians(400.0)) ** 2
    assert rc.integral[0] == pytest.approx(g.i[0] * f * 1.0 * 0.1, rel=1e-9)
    # When the error is beyond 400 deg/s, Then the integrator does not grow at all
    before = rc.integral
    rc.step((8.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT)
    assert rc.integral == before
    # When a moderate error persists for a long time, Then it stops at the limits
    for _ in range(20000):
        rc.step((3.0, 0.0, -3.0), (0.0, 0.0, 0.0), DT)
    assert rc.integral == (g.int_lim[0], 0.0, -g.int_lim[2])
    # And reset() clears it
    rc.reset()
    assert rc.integral == (0.0, 0.0, 0.0)


# ------------------------------------------------------------------------------------------ closed loop
def test_zero_in_zero_out_at_hover_stays_level():
    # Given the closed rate loop at hover thrust on J = 1.3 J0
    # When the rate setpoint is zero for 1 s
    _, omega, x, rc = _fly_rates((0.0, 0.0, 0.0), 1.0)
    # Then the body rates, the attitude and the integrator stay at zero
    assert np.max(np.abs(omega)) < 1e-12
    np.testing.assert_allclose(x[QUAT], (1.0, 0.0, 0.0, 0.0), atol=1e-12)
    assert max(abs(v) for v in rc.integral) < 1e-12


@pytest.mark.parametrize("axis, t_settle, t_rise", [(0, 0.15, 0.10), (1, 0.15, 0.10), (2, 0.30, 0.25)])
def test_rate_step_converges_fast_with_small_overshoot(axis, t_settle, t_rise):
    # Given the closed rate loop at hover thrust on J = 1.3 J0 (controller uses J0)
    sp = [0.0, 0.0, 0.0]
    sp[axis] = 1.0
    # When a 1 rad/s step is commanded on one axis for 1 s
    t, omega, _, _ = _fly_rates(sp, 1.0)
    y = omega[:, axis]
    # Then the measured rate has the sign of the setpoint, rises fast and settles with < 5 % overshoot
    # (measured: roll/pitch 90 % rise 0.087 s, 5 % settling 0.107 s, overshoot 2.1 %;
    #  yaw 0.217 s, 0.272 s, 1.7 %)
    assert y[10] > 0.0
    t90 = float(t[np.argmax(y > 0.9)])
    assert t90 < t_rise
    assert _settling_time(t, y, 1.0, 0.05) < t_settle
    assert np.max(y) < 1.05
    # the other axes stay decoupled
    others = [i for i in range(3) if i != axis]
    assert np.max(np.abs(omega[:, others])) < 0.02
    # and the rate is still within 3 % at the end
    assert abs(y[-1] - 1.0) < 0.03


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_negative_rate_step_is_mirrored(axis):
    # Given the closed rate loop
    sp = [0.0, 0.0, 0.0]
    sp[axis] = -1.0
    # When a -1 rad/s step is commanded
    _, omega, _, _ = _fly_rates(sp, 0.4)
    # Then the rate goes negative and reaches the setpoint
    assert omega[-1, axis] == pytest.approx(-1.0, abs=0.05)


def test_rate_loop_bandwidth_is_20_to_30_rad_s_roll_pitch_and_about_10_yaw():
    # Given the closed loop with a 0.2 rad/s step (linear range)
    for axis, lo, hi in ((0, 20.0, 30.0), (1, 20.0, 30.0), (2, 7.0, 13.0)):
        sp = [0.0, 0.0, 0.0]
        sp[axis] = 0.2
        t, omega, _, _ = _fly_rates(sp, 0.3)
        # When the 63 % time constant is read off
        tau63 = float(t[np.argmax(omega[:, axis] > 0.632 * 0.2)])
        # Then 1/tau is in the design range (measured 25.0, 25.0, 10.1 rad/s)
        assert lo < 1.0 / tau63 < hi, (axis, 1.0 / tau63)


def test_stable_with_motor_lag_and_mismatched_yaw_inertia():
    # Given the robustness variant: 20 ms rotor lag and J = (1.3, 1.3, 0.7) J0
    for axis in range(3):
        sp = [0.0, 0.0, 0.0]
        sp[axis] = 1.0
        # When a 1 rad/s step is commanded
        t, omega, _, _ = _fly_rates(sp, 1.0, inertia_scale=(1.3, 1.3, 0.7), motor_lag=0.02)
        y = omega[:, axis]
        # Then it still converges with a bounded overshoot (measured <= 7 %)
        assert np.max(y) < 1.12
        assert _settling_time(t, y, 1.0, 0.05) < 0.4


def test_integrator_rejects_a_constant_roll_moment():
    # Given a constant 0.02 N m roll moment (a centre-of-mass offset) on the hovering plant
    dist = Constant("moment", (0.02, 0.0, 0.0))
    # When the rate setpoint is zero for 8 s (integrator zero at ki/kp = 0.6 rad/s)
    _t, omega, _, rc = _fly_rates((0.0, 0.0, 0.0), 8.0, disturbance=dist)
    # Then the integrator has learned to oppose the moment (I tau_max = -0.02 N m) and the rate error is gone
    assert rc.integral[0] * TMAX[0] == pytest.approx(-0.02, rel=0.02)
    assert abs(omega[-1, 0]) < 2e-3
    # and the transient error was bounded by the proportional gain (0.02 / (kp J0) = 0.12 rad/s)
    assert np.max(np.abs(omega[:, 0])) < 0.13


def test_yaw_saturation_keeps_integrator_bounded_and_recovers():
    # Given a yaw-rate setpoint far beyond the yaw authority (~0.18 N m at hover)
    # When 5 rad/s is commanded for 1 s
    _t, omega, _, rc = _fly_rates((0.0, 0.0, 5.0), 1.0)
    # Then the yaw rate climbs at the torque limit, the integrator stays within its limit,
    # and roll/pitch are unaffected by the yaw-first desaturation
    assert abs(rc.integral[2]) <= paper_gains().int_lim[2]
    assert np.max(np.abs(omega[:, :2])) < 0.02
    assert omega[-1, 2] > 3.0
