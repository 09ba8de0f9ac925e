"""Euler kinematics and (3.41) (fxt_offboard.control.geometry, docs/design.md §1, §4, §6, deviations D8/D9)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fxt_offboard.base.airframe import load_airframe
from fxt_offboard.base.rotations import (
    angle_trig,
    euler_zyx_from_quat,
    matrix_from_quat,
    quat_from_euler_zyx,
    thrust_axis,
    w_dot_mul,
    w_inv_mul,
    w_mul,
    wrap_pi,
)
from fxt_offboard.control.geometry import (
    coriolis_n,
    thrust_attitude,
)
from fxt_offboard.plant.disturbances import Constant
from fxt_offboard.plant.dynamics import OMEGA, QUAT, QuadrotorPlant

AF = load_airframe("paper_quad")
J0 = AF.inertia
M, G = AF.mass, AF.gravity
FZ_MIN, TILT_MAX = 0.3 * G, 0.6

angle = st.floats(min_value=-1.4, max_value=1.4)
yaw = st.floats(min_value=-math.pi, max_value=math.pi)
vec = st.tuples(*[st.floats(min_value=-10.0, max_value=10.0)] * 3)


def _W(eta) -> np.ndarray:
    tr = angle_trig(eta[0], eta[1])
    return np.array([w_mul(tr, tuple(e)) for e in np.eye(3)]).T


def test_w_matrix_is_the_design_matrix():
    # Given an attitude / When W is assembled column by column / Then it is the W of docs/design.md §1 item 3
    phi, th = 0.3, -0.4
    c, s = math.cos, math.sin
    expected = [[1, 0, -s(th)], [0, c(phi), s(phi) * c(th)], [0, -s(phi), c(phi) * c(th)]]
    np.testing.assert_allclose(_W((phi, th, 0.0)), expected, atol=1e-15)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])  # (no wall-clock limits)
@given(angle, angle, vec)
def test_w_inv_of_w_is_identity(phi, theta, v):
    # Given an attitude with |theta| < pi/2 and any vector
    tr = angle_trig(phi, theta)
    # When mapped by W then W^-1 (and the other way round)
    back = w_inv_mul(tr, w_mul(tr, v))
    fwd = w_mul(tr, w_inv_mul(tr, v))
    # Then the vector is recovered
    np.testing.assert_allclose(back, v, atol=1e-9 * (1 + np.abs(v).max()) / math.cos(theta) ** 2)
    np.testing.assert_allclose(fwd, v, atol=1e-9 * (1 + np.abs(v).max()) / math.cos(theta) ** 2)


def _eta(t: float) -> np.ndarray:
    return np.array([0.5 * math.sin(1.3 * t) + 0.1, 0.6 * math.cos(0.7 * t) - 0.2, 2.0 * math.sin(0.5 * t)])


def _eta_dot(t: float) -> np.ndarray:
    return np.array([0.65 * math.cos(1.3 * t), -0.42 * math.sin(0.7 * t), math.cos(0.5 * t)])


@pytest.mark.parametrize("t", [0.0, 0.4, 1.7, 3.3, 5.0])
def test_w_dot_matches_finite_differences_along_a_trajectory(t):
    # Given a smooth attitude trajectory eta(t) and a fixed vector v
    v = (0.3, -1.2, 0.7)
    h = 1e-5
    # When W(eta(t)) v is differentiated by central differences
    fd = (_W(_eta(t + h)) @ v - _W(_eta(t - h)) @ v) / (2 * h)
    eta, eta_d = _eta(t), _eta_dot(t)
    # Then it equals W_dot(eta, eta_dot) v
    np.testing.assert_allclose(w_dot_mul(angle_trig(eta[0], eta[1]), eta_d[0], eta_d[1], v), fd, atol=1e-8)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])  # (no wall-clock limits)
@given(angle, angle, yaw)
def test_thrust_axis_is_r_e3_of_the_plant(phi, theta, psi):
    # Given ZYX angles / When the thrust axis is computed here and by the plant's quaternion
    r = np.array(matrix_from_quat(quat_from_euler_zyx(phi, theta, psi)))
    # Then both give the third column of R (2.1)
    np.testing.assert_allclose(thrust_axis(angle_trig(phi, theta), psi), r[:, 2], atol=1e-14)


def test_w_maps_euler_rates_to_the_plant_body_rates():
    # Given a spinning, tilted plant state
    plant = QuadrotorPlant(AF)
    x = plant.initial_state(euler=(0.4, -0.3, 1.0), omega_flu=(0.8, -0.5, 1.2))
    # When the Euler angles are differentiated numerically along the quaternion kinematics
    h = 1e-6
    qd = plant.derivatives(0.0, x, (AF.hover_omega,) * 4)[QUAT]
    qp = [a + h * b for a, b in zip(x[QUAT], qd)]
    qm = [a - h * b for a, b in zip(x[QUAT], qd)]
    eta_dot_fd = (np.array(euler_zyx_from_quat(qp)) - np.array(euler_zyx_from_quat(qm))) / (2 * h)
    # Then eta_dot = W^-1 w_b
    np.testing.assert_allclose(w_inv_mul(angle_trig(0.4, -0.3), x[OMEGA]), eta_dot_fd, atol=1e-7)


# ------------------------------------------------------------------------------------------ docs/design.md §6 identity
@pytest.mark.parametrize("seed", range(8))
def test_normalized_euler_model_identity(seed):
    # Given random eta, w_b, tau_b and the plant at J = J0 with no gyroscopic torque (equal rotor speeds,
    # the body torque applied as a constant moment)
    rng = np.random.default_rng(seed)
    eta = (rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0))
    w_b = tuple(rng.uniform(-3.0, 3.0, 3))
    tau_b = tuple(rng.uniform(-0.05, 0.05, 3))
    plant = QuadrotorPlant(AF, inertia_scale=1.0, disturbance=Constant("moment", tau_b))
    x = plant.initial_state(euler=eta, omega_flu=w_b)
    # When eta_dd is computed from the plant's body-rate derivative: eta_dd = W^-1 (w_dot - W_dot eta_dot)
    w_dot = plant.derivatives(0.0, x, (AF.hover_omega,) * 4)[OMEGA]
    tr = angle_trig(eta[0], eta[1])
    eta_dot = w_inv_mul(tr, w_b)
    wd = w_dot_mul(tr, eta_dot[0], eta_dot[1], eta_dot)
    eta_dd = w_inv_mul(tr, (w_dot[0] - wd[0], w_dot[1] - wd[1], w_dot[2] - wd[2]))
    # Then it equals tau_n - Cn with tau_n = W^-1 J0^-1 tau_b
    tau_n = w_inv_mul(tr, tuple(t / j for t, j in zip(tau_b, J0)))
    cn = coriolis_n(tr, eta_dot, w_b, J0)
    np.testing.assert_allclose(eta_dd, np.array(tau_n) - np.array(cn), rtol=1e-10, atol=1e-10)
    # And tau_b = J0 (W tau_n) inverts it (docs/design.md §6.4)
    np.testing.assert_allclose(np.array(J0) * np.array(w_mul(tr, tau_n)), tau_b, rtol=1e-10, atol=1e-14)


def test_normalized_euler_model_identity_by_finite_differences_of_the_flight():
    # Given the J = J0, no-gyro plant with a body torque, integrated by RK4
    tau_b = (0.01, -0.02, 0.004)
    plant = QuadrotorPlant(AF, disturbance=Constant("moment", tau_b))
    x0 = plant.initial_state(euler=(0.3, -0.2, 0.5), omega_flu=(1.0, 0.5, -0.8))
    h = 1e-3
    u = (AF.hover_omega,) * 4
    # When the Euler angles are differentiated twice numerically along the trajectory
    xm = plant.advance(0.0, x0, u, -h, 1)
    xp = plant.advance(0.0, x0, u, h, 1)
    em, e0, ep = (np.array(euler_zyx_from_quat(s[QUAT])) for s in (xm, x0, xp))
    eta_dd_fd = (ep - 2 * e0 + em) / h**2
    # Then eta_dd = tau_n - Cn
    tr = angle_trig(0.3, -0.2)
    w_b = tuple(x0[OMEGA])
    eta_dot = w_inv_mul(tr, w_b)
    tau_n = np.array(w_inv_mul(tr, tuple(t / j for t, j in zip(tau_b, J0))))
    np.testing.assert_allclose(eta_dd_fd, tau_n - np.array(coriolis_n(tr, eta_dot, w_b, J0)), atol=1e-4)


def test_coriolis_vanishes_at_rest():
    # Given zero rates / When Cn is computed / Then 0
    assert coriolis_n(angle_trig(0.3, 0.2), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), J0) == (0.0, 0.0, 0.0)


# ------------------------------------------------------------------------------------------ (3.41)
@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])  # (no wall-clock limits)
@given(st.floats(min_value=2.0, max_value=10.0), st.floats(min_value=-0.4, max_value=0.4),
       st.floats(min_value=-0.4, max_value=0.4), yaw)
def test_thrust_attitude_inverts_r_e3(T, phi, theta, psi):
    # Given (T, phi, theta, psi) with moderate tilt and u = (T/m) R e3 - g e3 (3.25)
    r3 = thrust_axis(angle_trig(phi, theta), psi)
    u = (T / M * r3[0], T / M * r3[1], T / M * r3[2] - G)
    # When (3.41) is applied with psi_r = psi
    T_d, phi_d, theta_d, limited = thrust_attitude(u, psi, M, G, FZ_MIN, TILT_MAX)
    # Then T, phi and theta are recovered, and no limit was active
    assert not limited
    assert T_d == pytest.approx(T, rel=1e-12)
    assert phi_d == pytest.approx(phi, abs=1e-12)
    assert theta_d == pytest.approx(theta, abs=1e-12)
    # And the paper's asin form of theta_d (3.41) agrees
    c, s = math.cos(psi), math.sin(psi)
    assert math.asin(M * (u[0] * c + u[1] * s) / (T_d * math.cos(phi_d))) == pytest.approx(theta, abs=1e-9)


def test_thrust_attitude_hover():
    # Given u = 0 / When (3.41) / Then T = m g, level attitude
    T, phi, theta, limited = thrust_attitude((0.0, 0.0, 0.0), 0.7, M, G, FZ_MIN, TILT_MAX)
    assert pytest.approx(M * G) == T and phi == 0.0 and theta == 0.0 and not limited


@pytest.mark.parametrize("uz", [-G, -2 * G, -100.0])
def test_thrust_attitude_fz_min(uz):
    # Given a virtual acceleration asking for less than 0.3 g vertical specific force
    u = (0.0, 0.0, uz)
    # When (3.41) with limits / Then f_z is raised to f_z_min (T = m f_z_min, level) and flagged
    T, phi, theta, limited = thrust_attitude(u, 0.0, M, G, FZ_MIN, TILT_MAX)
    assert limited
    assert pytest.approx(M * FZ_MIN, rel=1e-12) == T
    assert phi == 0.0 and theta == 0.0


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])  # (no wall-clock limits)
@given(st.floats(min_value=-1e6, max_value=1e6), st.floats(min_value=-1e6, max_value=1e6),
       st.floats(min_value=-1e6, max_value=1e6), yaw)
def test_thrust_attitude_respects_limits(ux, uy, uz, psi):
    # Given any finite virtual acceleration
    # When (3.41) with limits
    T, phi, theta, _limited = thrust_attitude((ux, uy, uz), psi, M, G, FZ_MIN, TILT_MAX)
    # Then the tilt (angle of R e3 from the vertical) never exceeds tilt_max and f_z >= f_z_min
    tilt = math.acos(max(-1.0, min(1.0, math.cos(phi) * math.cos(theta))))
    assert tilt <= TILT_MAX + 1e-9
    fz = T / M * math.cos(phi) * math.cos(theta)
    assert fz >= FZ_MIN * (1 - 1e-9)
    assert math.isfinite(T) and T > 0.0


def test_thrust_attitude_tilt_limit_keeps_direction():
    # Given a large lateral demand along +x at psi = 0
    T, phi, theta, limited = thrust_attitude((50.0, 0.0, 0.0), 0.0, M, G, FZ_MIN, TILT_MAX)
    # When limited / Then the tilt is exactly tilt_max, pitching forward (theta > 0), vertical force m g
    assert limited
    assert theta == pytest.approx(TILT_MAX, abs=1e-12) and phi == pytest.approx(0.0, abs=1e-12)
    assert T * math.cos(theta) == pytest.approx(M * G, rel=1e-12)
    # And a +y demand rolls negative (docs/design.md §1 item 5: phi > 0 accelerates toward -y)
    _, phi_y, theta_y, _ = thrust_attitude((0.0, 2.0, 0.0), 0.0, M, G, FZ_MIN, TILT_MAX)
    assert phi_y < 0.0 and theta_y == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("a, expected", [(0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi),
                                         (3 * math.pi / 2, -math.pi / 2), (-3 * math.pi / 2, math.pi / 2),
                                         (7.0, 7.0 - 2 * math.pi), (0.5, 0.5)])
def test_wrap_pi(a, expected):
    # Given an angle / When wrapped / Then in (-pi, pi]
    assert wrap_pi(a) == pytest.approx(expected, abs=1e-12)
    assert -math.pi < wrap_pi(a) <= math.pi
