"""Control allocation (fxt_offboard.control.allocation, docs/design.md §8): inverse mixer, yaw-first desaturation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fxt_offboard.base.airframe import load_airframe
from fxt_offboard.control.allocation import Allocator
from fxt_offboard.plant.dynamics import QuadrotorPlant

AF = load_airframe("paper_quad")
ALLOC = Allocator(AF.arm_length, AF.thrust_coeff, AF.drag_coeff, AF.omega_min, AF.omega_max)
PLANT = QuadrotorPlant(AF)
MG = AF.mass * AF.gravity
YAW_MAX_AT_HOVER = AF.drag_coeff * 4 * AF.hover_omega**2  # 0.176 N m (docs/design.md §2.1)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])  # (no wall-clock limits)
@given(st.floats(min_value=3.0, max_value=7.0), st.floats(min_value=-0.1, max_value=0.1),
       st.floats(min_value=-0.1, max_value=0.1), st.floats(min_value=-0.05, max_value=0.05))
def test_round_trip_unsaturated(T, tx, ty, tz):
    # Given a feasible thrust and torque
    # When allocated
    al = ALLOC.allocate(T, tx, ty, tz)
    # Then nothing saturates, and the applied thrust/torques equal the request
    assert not al.saturated
    assert al.thrust == pytest.approx(T, rel=1e-12)
    np.testing.assert_allclose(al.torque, (tx, ty, tz), atol=1e-12)
    # And the plant's own mixer (2.3)/(2.5) of the rotor speeds gives the same wrench
    np.testing.assert_allclose(PLANT.thrust_torque(al.omega), (T, tx, ty, tz), rtol=1e-9, atol=1e-12)


def test_hover_allocation():
    # Given the weight and no torque / When allocated / Then all four rotors at the hover speed
    al = ALLOC.allocate(MG, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(al.omega, AF.hover_omega, rtol=1e-14)
    assert not al.saturated
    assert al == (al.omega, al.thrust, al.torque, al.saturated)


@pytest.mark.parametrize("tz", [0.5, -0.5, 0.2, -0.18])
@pytest.mark.parametrize("tx, ty", [(0.0, 0.0), (0.02, -0.03), (-0.05, 0.01)])
def test_yaw_sacrificed_first(tx, ty, tz):
    # Given hover thrust, a feasible roll/pitch torque and a yaw torque beyond the ~0.176 N m authority
    # When allocated
    al = ALLOC.allocate(MG, tx, ty, tz)
    # Then thrust, roll and pitch torques are kept, the yaw torque is reduced but keeps its sign
    assert al.saturated
    assert al.thrust == pytest.approx(MG, rel=1e-12)
    assert al.torque[0] == pytest.approx(tx, abs=1e-12)
    assert al.torque[1] == pytest.approx(ty, abs=1e-12)
    assert 0.0 < math.copysign(1.0, tz) * al.torque[2] < abs(tz)
    # And the yaw torque is the largest feasible one: some rotor sits on a limit
    sq = np.square(al.omega)
    assert np.isclose(sq, AF.omega_min**2, atol=1e-6).any() or np.isclose(sq, AF.omega_max**2, rtol=1e-12).any()
    # And with no roll/pitch demand that maximum is rho_bar * 4 Om_h^2 (docs/design.md §2.1)
    if tx == ty == 0.0:
        assert abs(al.torque[2]) == pytest.approx(YAW_MAX_AT_HOVER, rel=1e-9)


def test_yaw_reduction_is_not_applied_when_feasible():
    # Given a yaw torque just inside the authority / When allocated / Then unsaturated, applied in full
    al = ALLOC.allocate(MG, 0.0, 0.0, 0.99 * YAW_MAX_AT_HOVER)
    assert not al.saturated
    assert al.torque[2] == pytest.approx(0.99 * YAW_MAX_AT_HOVER, rel=1e-12)


@pytest.mark.parametrize("T, sat_T", [(100.0, AF.thrust_max), (-5.0, 0.0), (0.0, 0.0)])
def test_thrust_saturation(T, sat_T):
    # Given a thrust outside [0, T_max] / When allocated / Then clipped, flagged, rotors at the limit
    al = ALLOC.allocate(T, 0.0, 0.0, 0.0)
    assert al.thrust == pytest.approx(sat_T, abs=1e-12)
    assert al.saturated == (T != 0.0)
    assert all(AF.omega_min <= w <= AF.omega_max for w in al.omega)


big = st.one_of(st.floats(min_value=-1e6, max_value=1e6), st.floats(min_value=-1e-6, max_value=1e-6),
                st.floats(min_value=-1e200, max_value=1e200))


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])  # (no wall-clock limits)
@given(big, big, big, big)
def test_extreme_inputs_stay_within_limits(T, tx, ty, tz):
    # Given any finite (even absurd) thrust and torques
    # When allocated
    al = ALLOC.allocate(T, tx, ty, tz)
    # Then every rotor speed is finite and inside [omega_min, omega_max], and the applied wrench is finite
    assert all(math.isfinite(w) and AF.omega_min <= w <= AF.omega_max for w in al.omega)
    assert math.isfinite(al.thrust) and all(math.isfinite(v) for v in al.torque)
    # And the applied wrench is what those speeds produce
    np.testing.assert_allclose(PLANT.thrust_torque(al.omega), (al.thrust, *al.torque), rtol=1e-9, atol=1e-9)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])  # (no wall-clock limits)
@given(st.floats(min_value=3.0, max_value=7.0), st.floats(min_value=-3.0, max_value=3.0),
       st.floats(min_value=-3.0, max_value=3.0), st.floats(min_value=-1.0, max_value=1.0))
def test_saturated_flag(T, tx, ty, tz):
    # Given any moderate request
    # When allocated
    al = ALLOC.allocate(T, tx, ty, tz)
    applied = (al.thrust, *al.torque)
    sq = np.square(al.omega)
    # Then an unflagged allocation applies the request exactly, and a flagged one has a rotor on a limit
    if not al.saturated:
        np.testing.assert_allclose(applied, (T, tx, ty, tz), rtol=1e-9, atol=1e-12)
    else:
        assert (np.isclose(sq, AF.omega_min**2, atol=1e-6).any()
                or np.isclose(sq, AF.omega_max**2, rtol=1e-12).any())
    # And an allocation that misses the request is always flagged
    if not np.allclose(applied, (T, tx, ty, tz), rtol=1e-9, atol=1e-12):
        assert al.saturated


def test_nonzero_omega_min_respected():
    # Given an allocator with idle speed 100 rad/s / When asked for zero thrust / Then rotors at idle
    a = Allocator(AF.arm_length, AF.thrust_coeff, AF.drag_coeff, 100.0, AF.omega_max)
    al = a.allocate(0.0, 0.0, 0.0, 0.3)
    np.testing.assert_allclose(al.omega, 100.0, rtol=1e-12)
    assert al.saturated


def test_nan_input_raises():
    # Given a NaN request / When allocated / Then ValueError (NaN never leaves the allocator)
    with pytest.raises(ValueError):
        ALLOC.allocate(math.nan, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        ALLOC.allocate(MG, 0.0, math.nan, 0.0)


# ------------------------------------------------------------------ airmode (MC_AIRMODE, docs/design.md §8)
AIR = Allocator(AF.arm_length, AF.thrust_coeff, AF.drag_coeff, AF.omega_min, AF.omega_max, airmode=True)
T_MAX = 4 * AF.thrust_coeff * AF.omega_max ** 2


@pytest.mark.parametrize("thrust_frac", [0.02, 0.98])
def test_airmode_keeps_the_roll_torque_that_clipping_loses_near_a_thrust_limit(thrust_frac):
    # Given a roll torque that needs a rotor below 0 (low thrust) or above its maximum (high thrust)
    T = thrust_frac * T_MAX
    tx = 0.5 * AF.arm_length * AF.thrust_coeff * AF.omega_max ** 2  # half of one rotor's range, differential
    plain, air = ALLOC.allocate(T, tx, 0.0, 0.0), AIR.allocate(T, tx, 0.0, 0.0)
    # Then clipping loses roll torque, airmode keeps all of it and moves the thrust instead
    assert plain.saturated and plain.torque[0] < 0.9 * tx
    assert air.saturated and air.torque[0] == pytest.approx(tx, rel=1e-9)
    assert (air.thrust > T) if thrust_frac < 0.5 else (air.thrust < T)
    assert all(AF.omega_min - 1e-9 <= w <= AF.omega_max + 1e-9 for w in air.omega)


def test_airmode_changes_nothing_that_fits():
    a, b = ALLOC.allocate(0.5 * T_MAX, 0.01, -0.01, 0.001), AIR.allocate(0.5 * T_MAX, 0.01, -0.01, 0.001)
    assert a == b and not b.saturated


def test_airmode_centres_a_roll_and_pitch_demand_wider_than_the_rotor_range():
    # A demand no thrust can serve: the collective goes to the middle, roll and pitch shrink alike
    big = 4.0 * AF.arm_length * AF.thrust_coeff * AF.omega_max ** 2
    a = AIR.allocate(0.05 * T_MAX, big, big, 0.0)
    assert a.saturated and a.thrust == pytest.approx(0.5 * T_MAX, rel=1e-9)
    assert a.torque[0] == pytest.approx(a.torque[1], rel=1e-9) and a.torque[0] > 0.0
