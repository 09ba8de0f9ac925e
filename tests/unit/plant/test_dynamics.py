"""SITL truth model (fxt_offboard.plant.dynamics, docs/design.md §1 and §2): hover, signs, gyroscopics, RK4 accuracy,
limits."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fxt_offboard.base.airframe import Airframe, load_airframe
from fxt_offboard.base.config import ConfigError, from_table
from fxt_offboard.base.rotations import euler_zyx_from_quat, matrix_from_quat, quat_from_euler_zyx
from fxt_offboard.plant.disturbances import Composite, Constant, paper_force, paper_moment
from fxt_offboard.plant.dynamics import (
    N_STATES,
    OMEGA,
    POS,
    QUAT,
    ROTOR,
    VEL,
    QuadrotorPlant,
)

AF = load_airframe("paper_quad")
OM_H = AF.hover_omega
J0 = np.array(AF.inertia)
E3 = np.array([0.0, 0.0, 1.0])


def _plant(**kw) -> QuadrotorPlant:
    return QuadrotorPlant(AF, **kw)


def _run(plant: QuadrotorPlant, x, u, h: float, n: int, t0: float = 0.0):
    return plant.advance(t0, x, u, h, n)


# ------------------------------------------------------------------------------------------ hover
def test_hover_rotor_speed_is_620_6_rad_s():
    # Given the paper airframe (docs/design.md §2.1)
    # When the hover speed sqrt(m g / (4 rho)) is computed
    om = AF.hover_omega
    # Then it is 620.6 rad/s and four rotors at that speed carry the weight exactly
    assert om == pytest.approx(620.6, abs=0.05)
    assert 4.0 * AF.thrust_coeff * om**2 == pytest.approx(AF.mass * AF.gravity, rel=1e-14)


def test_hover_has_zero_derivatives():
    # Given a level state at rest with the rotors at hover speed
    plant = _plant(inertia_scale=1.3)
    x = plant.initial_state((1.0, -2.0, 3.0), euler=(0.0, 0.0, 0.7))
    # When the derivatives are evaluated with the hover command
    xd = plant.derivatives(0.0, x, (OM_H,) * 4)
    # Then every derivative (velocity, acceleration, attitude and rate change) vanishes
    assert len(xd) == N_STATES
    np.testing.assert_allclose(xd, 0.0, atol=1e-12)


@pytest.mark.parametrize("motor_lag", [0.0, 0.02])
def test_zero_in_zero_out_hover_state_stays_put(motor_lag):
    # Given a hovering plant (J = 1.3 J0), no disturbance, at a non-trivial place and heading
    plant = _plant(inertia_scale=1.3, motor_lag=motor_lag)
    x0 = plant.initial_state((1.0, 2.0, 3.0), euler=(0.0, 0.0, 0.7))
    # When the hover command is held for 1 s at 1 ms
    x = _run(plant, x0, (OM_H,) * 4, 1e-3, 1000)
    # Then nothing moves
    np.testing.assert_allclose(x[POS], x0[POS], atol=1e-9)
    np.testing.assert_allclose(x[VEL], 0.0, atol=1e-9)
    np.testing.assert_allclose(x[QUAT], x0[QUAT], atol=1e-12)
    np.testing.assert_allclose(x[OMEGA], 0.0, atol=1e-12)
    np.testing.assert_allclose(x[ROTOR], OM_H, rtol=1e-12)


# ------------------------------------------------------------------------------ signs (docs/design.md §1 item 5)
def _differential(axis: str, d: float) -> tuple[float, float, float, float]:
    """Rotor speeds whose *squares* differ by +-2 h d from hover: a pure torque on one axis, T = m g."""
    h2 = OM_H * OM_H
    up, dn = math.sqrt(h2 + 2.0 * OM_H * d), math.sqrt(h2 - 2.0 * OM_H * d)
    h = OM_H
    if axis == "roll":  # rotor 4 (+y_b) faster than rotor 2 (-y_b)
        return (h, dn, h, up)
    if axis == "pitch":  # rotor 3 (-x_b) faster than rotor 1 (+x_b)
        return (dn, h, up, h)
    # yaw: clockwise rotors 1, 3 faster than counter-clockwise 2, 4
    return (up, dn, up, dn)


@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_rotor_differential_gives_positive_torque_on_its_axis_only(axis):
    # Given a rotor-speed differential for one axis
    plant = _plant()
    u = _differential(axis, 5.0)
    # When the mixer (2.3)/(2.5) is applied
    _, tx, ty, tz = plant.thrust_torque(u)
    tau = {"roll": tx, "pitch": ty, "yaw": tz}
    # Then only that axis' torque is non-zero, and it is positive; the thrust is the hover thrust
    assert tau[axis] > 1e-4
    for other, v in tau.items():
        if other != axis:
            assert v == pytest.approx(0.0, abs=1e-12)
    assert plant.thrust_torque(u)[0] == pytest.approx(AF.mass * AF.gravity, rel=1e-12)


@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_torque_sign_to_angle_sign(axis):
    # Given a hovering plant and a positive torque on one axis made by rotor differentials
    plant = _plant(inertia_scale=1.3)
    x0 = plant.initial_state((0.0, 0.0, 1.0))
    u = _differential(axis, 5.0)
    # When it is held for 0.3 s
    x = _run(plant, x0, u, 1e-3, 300)
    phi, theta, psi = euler_zyx_from_quat(x[QUAT])
    vx, vy, _ = x[VEL]
    # Then (docs/design.md §1 item 5) + tau_phi => phi up, v_y down; + tau_theta => theta up, v_x up;
    # + tau_psi => psi up
    # (the other axes only see the tiny gyroscopic / Coriolis coupling)
    if axis == "roll":
        assert phi > 0.01 and vy < -1e-3
        assert abs(theta) < 1e-4 * phi and abs(psi) < 1e-4 * phi and abs(vx) < 1e-4 * abs(vy)
    elif axis == "pitch":
        assert theta > 0.01 and vx > 1e-3
        assert abs(phi) < 1e-4 * theta and abs(psi) < 1e-4 * theta and abs(vy) < 1e-4 * vx
    else:
        assert psi > 1e-3
        assert abs(phi) < 1e-9 and abs(theta) < 1e-9


# ------------------------------------------------------------------------------------------ gyroscopics
def _rigid_reference(plant: QuadrotorPlant, x, u, rotor_inertia: float) -> np.ndarray:
    """J^-1 (tau - w x J w - Jr Om_r (w x e3)) written with numpy."""
    J = np.array(plant.inertia)
    w = np.array(x[OMEGA])
    _, tx, ty, tz = plant.thrust_torque(u)
    om_r = -u[0] + u[1] - u[2] + u[3]
    return (np.array([tx, ty, tz]) - np.cross(w, J * w) - rotor_inertia * om_r * np.cross(w, E3)) / J


def test_gyroscopic_term_matches_formula_and_sign():
    # Given a plant with J = 1.3 J0, body rates with w x e3 != 0 and a non-zero signed rotor sum Om_r
    plant = _plant(inertia_scale=1.3)
    no_gyro = QuadrotorPlant(dataclasses.replace(AF, rotor_inertia=0.0), inertia_scale=1.3)
    x = plant.initial_state(euler=(0.1, -0.2, 0.3), omega_flu=(0.7, -1.1, 0.4))
    u = (600.0, 650.0, 610.0, 660.0)  # Om_r = -600 + 650 - 610 + 660 = +100 rad/s
    om_r = -u[0] + u[1] - u[2] + u[3]
    assert om_r == pytest.approx(100.0)
    # When the derivatives are evaluated with and without rotor inertia
    wd = np.array(plant.derivatives(0.0, x, u)[OMEGA])
    wd0 = np.array(no_gyro.derivatives(0.0, x, u)[OMEGA])
    # Then the body-rate derivative is J^-1 (tau - w x Jw - Jr Om_r (w x e3))
    np.testing.assert_allclose(wd, _rigid_reference(plant, x, u, AF.rotor_inertia), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(wd0, _rigid_reference(plant, x, u, 0.0), rtol=1e-12, atol=1e-12)
    # And the gyroscopic part alone is -Jr Om_r (q, -p, 0) / J: with q < 0, p > 0 it pushes p up and q up
    p, q, _ = x[OMEGA]
    J = np.array(plant.inertia)
    expected = -AF.rotor_inertia * om_r * np.array([q, -p, 0.0]) / J
    np.testing.assert_allclose(wd - wd0, expected, rtol=1e-9, atol=1e-15)
    assert (wd - wd0)[0] > 0.0 and (wd - wd0)[1] > 0.0 and (wd - wd0)[2] == 0.0


def test_translational_and_kinematic_derivatives_match_formula():
    # Given a tilted, rotating state and an uneven rotor command, plus a constant force/moment disturbance
    from fxt_offboard.plant.disturbances import Constant

    dist = Composite([Constant("force", (0.3, -0.2, 0.1)), Constant("moment", (1e-3, -2e-3, 5e-4))])
    plant = _plant(inertia_scale=1.3, disturbance=dist)
    x = plant.initial_state((1, 2, 3), (0.4, -0.5, 0.6), (0.2, -0.1, 1.0), (0.5, 0.3, -0.2))
    u = (640.0, 600.0, 630.0, 610.0)
    # When the derivatives are evaluated
    xd = np.array(plant.derivatives(0.0, x, u))
    # Then xi' = v, v' = (T R e3 + F_d)/m - g e3, q' = q (x) (0, w)/2, J w' = tau + tau_d - w x Jw - gyro
    R = np.array(matrix_from_quat(x[QUAT]))
    T, tx, ty, tz = plant.thrust_torque(u)
    np.testing.assert_allclose(xd[POS], x[VEL], rtol=1e-15)
    acc = (T * R[:, 2] + np.array([0.3, -0.2, 0.1])) / AF.mass - AF.gravity * E3
    np.testing.assert_allclose(xd[VEL], acc, rtol=1e-12, atol=1e-12)
    qw, qx, qy, qz = x[QUAT]
    p, q, r = x[OMEGA]
    qd = 0.5 * np.array([-qx * p - qy * q - qz * r, qw * p + qy * r - qz * q,
                         qw * q - qx * r + qz * p, qw * r + qx * q - qy * p])
    np.testing.assert_allclose(xd[QUAT], qd, rtol=1e-12, atol=1e-15)
    J = np.array(plant.inertia)
    w = np.array(x[OMEGA])
    om_r = -u[0] + u[1] - u[2] + u[3]
    wdot = (np.array([tx, ty, tz]) + np.array([1e-3, -2e-3, 5e-4]) - np.cross(w, J * w)
            - AF.rotor_inertia * om_r * np.cross(w, E3)) / J
    np.testing.assert_allclose(xd[OMEGA], wdot, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------------------------------ RK4 accuracy
def _disturbed_plant(motor_lag: float) -> QuadrotorPlant:
    # smooth, time-varying disturbances (absolute-time sinusoids on from t = 0): exercises the RK4 stage times
    dist = Composite([paper_force(t_on=0.0), paper_moment(AF.inertia, t_on=0.0)])
    return QuadrotorPlant(AF, inertia_scale=1.3, motor_lag=motor_lag, disturbance=dist)


def _input_sequence(seed: int = 7, n_seg: int = 20) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return OM_H + rng.uniform(-30.0, 30.0, size=(n_seg, 4))


@pytest.mark.parametrize("motor_lag", [0.0, 0.02])
@pytest.mark.parametrize("api", ["advance", "step"])
def test_rk4_matches_solve_ivp(motor_lag, api):
    # Given a random piecewise-constant rotor sequence (20 segments of 50 ms) and a tilted, spinning start
    plant = _disturbed_plant(motor_lag)
    x0 = plant.initial_state((0.1, -0.2, 1.0), (0.3, 0.1, -0.2), (0.2, -0.15, 0.5), (0.3, -0.2, 0.1))
    h, n_per = 1e-3, 50
    x = list(x0)
    ref = np.array(x0)
    # When the plant integrates each segment by RK4 at 1 ms, and solve_ivp (DOP853, tight tolerances) does too
    for k, u in enumerate(_input_sequence()):
        u = tuple(float(v) for v in u)
        ts = k * n_per * h
        if api == "advance":
            x = plant.advance(ts, x, u, h, n_per)
        else:
            for j in range(n_per):
                x = plant.step(ts + j * h, x, u, h)
        sol = solve_ivp(lambda tt, yy, u=u: plant.derivatives(tt, yy, u), (ts, ts + n_per * h), ref,
                        method="DOP853", rtol=1e-10, atol=1e-12)
        assert sol.success
        ref = sol.y[:, -1]
    x = np.array(x)
    # Then position, velocity, attitude and rates agree to ~1e-9 after 1 s (quaternion: step() renormalizes,
    # the exact flow preserves the norm, so compare the normalized quaternions and the Euler angles)
    assert np.abs(x[POS] - x0[POS]).max() > 0.1  # the test actually moved
    np.testing.assert_allclose(x[POS], ref[POS], atol=1e-8)
    np.testing.assert_allclose(x[VEL], ref[VEL], atol=1e-8)
    qref = ref[QUAT] / np.linalg.norm(ref[QUAT])
    np.testing.assert_allclose(x[QUAT], qref, atol=1e-9)
    np.testing.assert_allclose(euler_zyx_from_quat(x[QUAT]), euler_zyx_from_quat(qref), atol=1e-9)
    np.testing.assert_allclose(x[OMEGA], ref[OMEGA], atol=1e-8)
    if motor_lag > 0.0:
        np.testing.assert_allclose(x[ROTOR], ref[ROTOR], rtol=1e-9)


@pytest.mark.parametrize("motor_lag", [0.0, 0.02])
def test_advance_equals_n_steps(motor_lag):
    # Given a disturbed plant and a tilted start
    plant = _disturbed_plant(motor_lag)
    x0 = plant.initial_state((0, 0, 1), (0.1, 0.2, 0.3), (0.3, 0.2, -2.0), (1.0, -0.5, 0.2))
    u = (650.0, 600.0, 630.0, 590.0)
    t0, h, n = 3.7, 2e-3, 37
    # When advancing n steps at once and stepping n times
    xa = plant.advance(t0, x0, u, h, n)
    xs = list(x0)
    for k in range(n):
        xs = plant.step(t0 + k * h, xs, u, h)
    # Then the results agree to rounding
    np.testing.assert_allclose(xa, xs, rtol=1e-13, atol=1e-13)


def test_advance_with_zero_steps_returns_state_with_command():
    # Given any state
    plant = _plant()
    x0 = plant.initial_state((1, 2, 3))
    # When advancing zero steps
    x = plant.advance(0.0, x0, (OM_H,) * 4, 1e-3, 0)
    # Then the rigid-body part is unchanged
    np.testing.assert_array_equal(x[:13], x0[:13])


@pytest.mark.parametrize("motor_lag", [0.0, 0.02])
def test_quaternion_stays_unit(motor_lag):
    # Given a fast tumbling body and a coarse step
    plant = _plant(inertia_scale=(1.0, 1.3, 0.7), motor_lag=motor_lag)
    x = plant.initial_state(euler=(0.4, -0.3, 2.0), omega_flu=(8.0, -6.0, 5.0))
    norms = []
    # When integrating 2 s at 5 ms, one step at a time
    for k in range(400):
        x = plant.step(k * 5e-3, x, (700.0, 550.0, 640.0, 600.0), 5e-3)
        norms.append(math.sqrt(sum(v * v for v in x[QUAT])))
    # Then the quaternion is unit at every step
    np.testing.assert_allclose(norms, 1.0, atol=1e-14)


# ------------------------------------------------------------------------------------------ limits / errors
def test_rotor_limits_clip_commands():
    # Given commands below omega_min and above omega_max
    plant = _plant()
    x0 = plant.initial_state((0, 0, 1))
    u = (-50.0, 2000.0, 500.0, 1000.0)
    # When clipped, stepped and differentiated
    clipped = plant.clip_command(u)
    x = plant.step(0.0, x0, u, 1e-3)
    # Then the plant sees the clipped command, in [omega_min, omega_max]
    assert clipped == (AF.omega_min, AF.omega_max, 500.0, 1000.0)
    assert tuple(x[ROTOR]) == clipped
    assert plant.derivatives(0.0, x0, u) == plant.derivatives(0.0, x0, clipped)
    np.testing.assert_array_equal(plant.step(0.0, x0, u, 1e-3), plant.step(0.0, x0, clipped, 1e-3))


def test_rotor_limits_clip_commands_with_motor_lag():
    # Given a lagged plant commanded far above omega_max for a long time
    plant = _plant(motor_lag=0.02)
    x = plant.initial_state((0, 0, 1))
    # When the command is held for 0.5 s (25 time constants)
    x = plant.advance(0.0, x, (5000.0,) * 4, 1e-3, 500)
    # Then the rotors settle at omega_max, never above
    np.testing.assert_allclose(x[ROTOR], AF.omega_max, rtol=1e-9)
    assert max(x[ROTOR]) <= AF.omega_max


@pytest.mark.parametrize("bad", [math.nan])
@pytest.mark.parametrize("method", ["clip", "step", "advance", "derivatives"])
def test_nan_rotor_command_raises(method, bad):
    # Given a rotor command with a NaN entry
    plant = _plant()
    x = plant.initial_state((0, 0, 1))
    u = (OM_H, bad, OM_H, OM_H)
    # When it is handed to the plant / Then ValueError
    with pytest.raises(ValueError):
        if method == "clip":
            plant.clip_command(u)
        elif method == "step":
            plant.step(0.0, x, u, 1e-3)
        elif method == "advance":
            plant.advance(0.0, x, u, 1e-3, 3)
        else:
            plant.derivatives(0.0, x, u)


@pytest.mark.parametrize("bad", [math.inf, -math.inf])
def test_infinite_rotor_command_raises(bad):
    # Given a rotor command with an infinite entry
    plant = _plant()
    x = plant.initial_state((0, 0, 1))
    # When it is stepped / Then ValueError (non-finite is an error, like NaN)
    with pytest.raises(ValueError):
        plant.step(0.0, x, (OM_H, bad, OM_H, OM_H), 1e-3)


def test_wrong_length_rotor_command_raises():
    # Given a command with 3 values / When clipped / Then ValueError
    with pytest.raises(ValueError):
        _plant().clip_command((OM_H,) * 3)


@pytest.mark.parametrize("kw", [{"inertia_scale": 0.0}, {"inertia_scale": -1.0}, {"inertia_scale": math.nan},
                                {"inertia_scale": (1.0, 1.0)}, {"motor_lag": -0.01}, {"motor_lag": math.inf}])
def test_invalid_plant_parameters_raise(kw):
    # Given an invalid inertia scale or motor lag / When building the plant / Then ValueError
    with pytest.raises(ValueError):
        _plant(**kw)


def test_initial_state_rejects_non_finite():
    # Given a NaN position / When building a state / Then ValueError
    with pytest.raises(ValueError):
        _plant().initial_state((math.nan, 0.0, 0.0))


# ------------------------------------------------------------------------------------------ inertia, motor lag
@pytest.mark.parametrize("k_j", [0.7, 1.3, (1.0, 1.3, 0.7)])
def test_inertia_scale_divides_angular_acceleration(k_j):
    # Given the nominal plant and one with J = kJ J0, at rest (no Coriolis), rotors making a torque on all axes
    nominal = _plant()
    scaled = _plant(inertia_scale=k_j)
    u = (610.0, 600.0, 640.0, 650.0)
    x = nominal.initial_state((0, 0, 1))
    # When the angular accelerations are compared
    a0 = np.array(nominal.derivatives(0.0, x, u)[OMEGA])
    a1 = np.array(scaled.derivatives(0.0, x, u)[OMEGA])
    # Then each axis is divided by its kJ, and the translational part is unchanged
    k = np.broadcast_to(np.asarray(k_j, float), (3,))
    assert np.all(np.abs(a0) > 1e-3)
    np.testing.assert_allclose(a1, a0 / k, rtol=1e-13)
    np.testing.assert_allclose(scaled.inertia, J0 * k, rtol=1e-15)
    np.testing.assert_array_equal(nominal.derivatives(0.0, x, u)[:6], scaled.derivatives(0.0, x, u)[:6])


@pytest.mark.parametrize("k_m", [0.8, 1.25])
def test_mass_scale_divides_the_thrust_acceleration_only(k_m):
    # Given the nominal plant and one with m = kM m0, level, rotors above hover (thrust T)
    nominal, heavy = _plant(), _plant(mass_scale=k_m)
    u = (OM_H + 50.0,) * 4
    x = nominal.initial_state((0, 0, 1))
    thrust = nominal.thrust_torque(u)[0]
    # When the vertical accelerations are compared
    az0, az1 = nominal.derivatives(0.0, x, u)[5], heavy.derivatives(0.0, x, u)[5]
    # Then each is T/m - g with its own mass, and the rotational part is unchanged
    assert az0 == pytest.approx(thrust / AF.mass - AF.gravity, rel=1e-14)
    assert az1 == pytest.approx(thrust / (k_m * AF.mass) - AF.gravity, rel=1e-14)
    assert heavy.mass == pytest.approx(k_m * AF.mass, rel=1e-15)
    np.testing.assert_array_equal(nominal.derivatives(0.0, x, u)[6:], heavy.derivatives(0.0, x, u)[6:])


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_bad_mass_scale_is_refused(bad):
    with pytest.raises(ValueError, match="mass_scale"):
        _plant(mass_scale=bad)


def test_motor_lag_first_order_response():
    # Given rotors at hover with a 20 ms lag and a +100 rad/s step command
    tau = 0.02
    plant = _plant(motor_lag=tau)
    x = plant.initial_state((0, 0, 10))
    cmd = (OM_H + 100.0,) * 4
    # When the command is held for one time constant, then for three
    x1 = plant.advance(0.0, x, cmd, 1e-4, 200)
    x3 = plant.advance(0.02, x1, cmd, 1e-4, 400)
    # Then the rotor speed has covered 63.2 % (1 - e^-1), then 95.0 % (1 - e^-3) of the step
    frac1 = (np.array(x1[ROTOR]) - OM_H) / 100.0
    frac3 = (np.array(x3[ROTOR]) - OM_H) / 100.0
    np.testing.assert_allclose(frac1, 1.0 - math.exp(-1.0), atol=1e-9)
    np.testing.assert_allclose(frac3, 1.0 - math.exp(-3.0), atol=1e-9)
    assert frac1[0] == pytest.approx(0.632, abs=5e-4)


def test_motor_lag_zero_means_ideal_rotors():
    # Given an ideal-rotor plant / When stepped once with a new command / Then the rotors follow immediately
    plant = _plant()
    x = plant.step(0.0, plant.initial_state((0, 0, 1)), (700.0, 600.0, 650.0, 610.0), 1e-3)
    assert tuple(x[ROTOR]) == (700.0, 600.0, 650.0, 610.0)


# ------------------------------------------------------------------------------------------ frames
@pytest.mark.parametrize("eta", [(0.0, 0.0, 0.0), (0.3, -0.2, 1.0), (-1.2, 1.1, -3.0), (0.5, 0.4, 3.1)])
def test_quaternion_matches_zyx_rotation_of_eq_2_1(eta):
    # Given ZYX Euler angles
    phi, theta, psi = eta
    # When converted to a quaternion, to its rotation matrix and back
    q = quat_from_euler_zyx(*eta)
    R = np.array(matrix_from_quat(q))
    # Then R = Rz(psi) Ry(theta) Rx(phi) (2.1) and the round trip is exact to rounding
    c, s = math.cos, math.sin
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    np.testing.assert_allclose(R, rz @ ry @ rx, atol=1e-14)
    assert sum(v * v for v in q) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(euler_zyx_from_quat(q), eta, atol=1e-12)


# ------------------------------------------------------------------------------ linear body drag
def test_linear_drag_rk4_matches_solve_ivp():
    # Given an airframe with anisotropic linear body drag, moving and rotating
    af = dataclasses.replace(AF, linear_drag=(0.2, 0.3, 0.5))
    plant = QuadrotorPlant(af)
    x0 = plant.initial_state((0.0, 0.0, 1.0), (3.0, -1.0, 0.5), (0.1, -0.05, 0.3), (0.2, 0.1, -0.3))
    u = [OM_H * 1.01, OM_H * 0.99, OM_H, OM_H * 1.02]
    # When RK4 at 1 kHz and an adaptive reference integrate 1 s
    x = list(x0)
    for k in range(1000):
        x = plant.advance(k * 1e-3, x, u, 1e-3, 1)
    ref = solve_ivp(lambda t, y: plant.derivatives(t, y, u), (0.0, 1.0), x0, rtol=1e-11, atol=1e-12)
    # Then they agree to 1e-9
    assert np.max(np.abs(np.array(x[:13]) - ref.y[:13, -1])) < 1e-9


def test_linear_drag_gives_terminal_velocity_force_over_drag():
    # Given a level vehicle at hover thrust, body drag 0.5 N/(m/s) in x, pushed by a constant 1 N east
    af = dataclasses.replace(AF, linear_drag=(0.5, 0.5, 0.5))
    plant = QuadrotorPlant(af, disturbance=Constant("force", (1.0, 0.0, 0.0)))
    x = plant.initial_state((0.0, 0.0, 10.0))
    # When it coasts for 20 s (time constant m / D = 0.94 s)
    for k in range(20):
        x = plant.advance(float(k), x, [OM_H] * 4, 1e-3, 1000)
    # Then it drifts at F / D = 2 m/s, and the drag is zero at rest (no drag: the paper's airframe)
    assert x[3] == pytest.approx(2.0, rel=1e-6)
    assert not QuadrotorPlant(AF).has_drag


def test_negative_drag_is_refused():
    with pytest.raises(ConfigError, match="linear_drag"):
        from_table(Airframe, {**dataclasses.asdict(AF), "linear_drag": [0.1, -0.1, 0.0]}, "af.toml")
