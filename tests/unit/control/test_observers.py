"""AFxTDO (docs/design.md §7, deviations D2–D5) and the ESOBC extended-state observer (docs/design.md §9,
deviation D14)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fxt_offboard.analysis.isolated import isolated_afxtdo as _isolated_run
from fxt_offboard.analysis.isolated import last_exit as _last_exit
from fxt_offboard.control.observers import Afxtdo, Eso, afxtdo_gains, eso_betas, settling_bound

P, Q = 3, 5
DT = 1e-3
D_STEP = 1.0 / 0.468  # 1 N on the 0.468 kg airframe = 2.14 m/s^2


# ------------------------------------------------------------------------------------------ gains
def test_afxtdo_gains_fixed_formula_matches_the_design_table():
    # Given Table 1 (kappa1 = 1.5, kappa2 = 1.2, r0 = 10, p/q = 3/5)
    # When the corrected (3.9)/(3.10) gains are computed
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q)
    # Then L1 = 0.8615, L2 = 0.8654, r1 = 0.3537, adaptive exponent q/p (D2–D4)
    assert g.l1 == pytest.approx(0.8615, abs=5e-5)
    assert g.l2 == pytest.approx(0.8654, abs=1e-4)
    assert g.r1 == pytest.approx(0.3537, abs=5e-5)
    assert g.adapt_exp == pytest.approx(Q / P)
    assert (g.r0, g.kappa1, g.eps) == (10.0, 1.5, 0.01)


def test_afxtdo_gains_paper_literal_formula():
    # Given Table 1 / When the gains are computed as printed in the paper
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q, formula="paper")
    # Then L1 = 0.8615, L2 = 0.00220, r1 = 10.42 (docs/design.md §7.2 table, `formula = "paper"` column)
    assert g.l1 == pytest.approx(0.8615, abs=5e-5)
    assert g.l2 == pytest.approx(0.00220, abs=5e-6)
    assert g.r1 == pytest.approx(10.42, abs=5e-3)


def test_afxtdo_gains_overrides_and_validation():
    # Given explicit overrides / When computed / Then they win over the formulas
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q, l1=2.0, l2=3.0, r1=4.0)
    assert (g.l1, g.l2, g.r1) == (2.0, 3.0, 4.0)
    # And p >= q (deviation D1) or an unknown formula is a ValueError
    with pytest.raises(ValueError):
        afxtdo_gains(1.5, 1.2, 10.0, 5, 3)
    with pytest.raises(ValueError):
        afxtdo_gains(1.5, 1.2, 10.0, P, Q, formula="literal")


def test_settling_bound_3_21():
    # Given Table 1 / When the (3.21) bound is evaluated
    # Then T_ob <= 5/kappa1 + 3/kappa2 = 5.83 s at rho0 -> 1, 11.7 s at rho0 = 0.5
    assert settling_bound(1.5, 1.2, P, Q) == pytest.approx(5.0 / 1.5 + 3.0 / 1.2)
    assert settling_bound(1.5, 1.2, P, Q) == pytest.approx(5.83, abs=5e-3)
    assert settling_bound(1.5, 1.2, P, Q, rho0=0.5) == pytest.approx(11.67, abs=5e-3)


# ------------------------------------------------------------------------------------------ isolated observer
def test_isolated_observer_converges_to_step_within_fixed_time_bound():
    # Given the scalar observer with Table 1 gains (model = 0) on s_dot = d, d = 2.14 m/s^2 from t = 0
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q)
    t, d_hat, d, h_hat = _isolated_run(g, lambda _t: D_STEP, 8.0)
    # When the 10 % band exit time is measured
    t10 = _last_exit(t, d_hat - d, 0.1 * D_STEP)
    # Then it is inside the fixed-time bound 5.83 s (docs/design.md §7.3; 1.17 s here) and not instantaneous
    assert 0.3 < t10 < settling_bound(1.5, 1.2, P, Q)
    assert t10 == pytest.approx(1.17, abs=0.1)
    # And the estimate settles to the disturbance (steady error ~ 0)
    assert abs(d_hat[-1] - D_STEP) < 1e-3 * D_STEP
    # And the adaptive gain h_hat never goes negative; it settles where r0 |s_tilde| balances the leakage
    assert h_hat.min() >= 0.0
    assert h_hat[-1] > 0.0 and abs(h_hat[-1] - h_hat[-1000]) < 1e-4 * h_hat[-1]


def test_isolated_observer_exact_sign_equals_tanh_smoothing():
    # Given eps = 0 (exact sign) and eps = 0.01 (tanh) / When both run the step case
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q)
    t, dh_s, d, _ = _isolated_run(dataclasses.replace(g, eps=0.01), lambda _t: D_STEP, 3.0)
    _, dh_e, _, _ = _isolated_run(dataclasses.replace(g, eps=0.0), lambda _t: D_STEP, 3.0)
    # Then the convergence is identical to 3 digits (docs/design.md §7.4)
    assert _last_exit(t, dh_s - d, 0.1 * D_STEP) == pytest.approx(_last_exit(t, dh_e - d, 0.1 * D_STEP), abs=2e-3)


def test_isolated_observer_paper_literal_gains():
    # Given the paper-literal gains (L2 = 0.0022, r1 = 10.42)
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q, formula="paper")
    # When the isolated step case runs
    t, d_hat, d, _ = _isolated_run(g, lambda _t: D_STEP, 5.0)
    # Then the adaptive law keeps h^(q/p) and the 10 % band is reached in ~1.64 s (docs/design.md §7.3, printed gains)
    assert g.adapt_exp == pytest.approx(Q / P)
    assert _last_exit(t, d_hat - d, 0.1 * D_STEP) == pytest.approx(1.64, abs=0.1)


def test_isolated_observer_cannot_follow_the_2_hz_force():
    # Given the paper's 2 Hz force per unit mass, 2.14 m/s^2 amplitude
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q)
    t, d_hat, d, h_hat = _isolated_run(g, lambda tt: D_STEP * math.sin(4 * math.pi * tt), 12.0)
    # When the steady-state error is measured (t >= 6 s)
    w = t >= 6.0
    ratio = np.sqrt(np.mean((d_hat[w] - d[w]) ** 2)) / np.sqrt(np.mean(d[w] ** 2))
    # Then it is ~88 % of the signal RMS (docs/design.md §7.3, deviation D24): the bound is meaningless here
    assert ratio == pytest.approx(0.88, abs=0.03)
    assert h_hat.min() >= 0.0


def test_isolated_observer_slow_moment_lag():
    # Given the normalized 1/6 Hz moment, 0.3 rad/s^2
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q)
    t, d_hat, d, _ = _isolated_run(g, lambda tt: 0.3 * math.sin(math.pi * tt / 3.0), 30.0)
    # When the steady-state peak error is measured / Then ~14 % of the amplitude (the isolated observer of
    # docs/design.md §7.3)
    w = t >= 12.0
    assert np.abs(d_hat[w] - d[w]).max() / 0.3 == pytest.approx(0.14, abs=0.03)


def test_afxtdo_initializes_from_first_measurement_and_resets():
    # Given a fresh observer
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q)
    ob = Afxtdo((g,) * 3)
    # When the first measurement arrives / Then s_hat = s, d_hat = 0, h_hat = 0
    assert ob.estimate((1.0, -2.0, 3.0)) == (0.0, 0.0, 0.0)
    assert ob.s_hat == [1.0, -2.0, 3.0] and ob.h_hat == [0.0, 0.0, 0.0]
    # And after updates with an unmodelled drift, reset forgets everything
    for _ in range(10):
        ob.update((1.5, -2.0, 3.0), (0.0, 0.0, 0.0), DT)
    assert ob.h_hat[0] > 0.0
    ob.reset()
    assert ob.s_hat is None and ob.h_hat == [0.0, 0.0, 0.0]
    # And update before estimate initializes too
    ob.update((4.0, 5.0, 6.0), (0.0, 0.0, 0.0), DT)
    assert ob.s_hat == [4.0, 5.0, 6.0]


def test_afxtdo_h_hat_projection_keeps_it_nonnegative_and_real():
    # Given an observer with a large h_hat and a coarse step that would drive it below 0
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q)
    ob = Afxtdo((g,) * 3)
    ob.estimate((0.0, 0.0, 0.0))
    ob.h_hat = [5.0, 5.0, 5.0]
    # When updated with s_tilde = 0 and dt = 1 s (leakage overshoots zero)
    ob.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0)
    # Then the projection clamps it at 0 (never negative, never complex from the fractional power)
    assert ob.h_hat == [0.0, 0.0, 0.0]
    ob.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0)
    assert all(isinstance(h, float) and h == 0.0 for h in ob.h_hat)


def test_afxtdo_known_model_is_not_estimated():
    # Given an observer whose model explains the measured acceleration exactly (no disturbance)
    g = afxtdo_gains(1.5, 1.2, 10.0, P, Q)
    ob = Afxtdo((g,) * 3)
    s = np.zeros(3)
    acc = np.array([1.0, -3.0, 0.5])
    # When it runs for 1 s
    for _ in range(1000):
        d_hat = ob.estimate(tuple(s))
        ob.update(tuple(s), tuple(acc), DT)
        s = s + DT * acc
    # Then the estimate stays at 0
    np.testing.assert_allclose(d_hat, 0.0, atol=1e-9)


# ------------------------------------------------------------------------------------------ ESO
def test_eso_betas_modes():
    # Given the three parametrizations (docs/design.md §9, deviation D14)
    # When computed / Then bandwidth = (3w, 3w^2, w^3), poles -2,-5,-10 = (17, 80, 100), literal = Table 1
    assert eso_betas("bandwidth", 10.0) == (30.0, 300.0, 1000.0)
    assert eso_betas("bandwidth", 40.0) == (120.0, 4800.0, 64000.0)
    assert eso_betas("poles", 10.0) == (17.0, 80.0, 100.0)
    assert eso_betas("literal", 10.0) == (2.0, 5.0, 10.0)
    with pytest.raises(ValueError):
        eso_betas("lqr", 10.0)


@pytest.mark.parametrize("mode, w, roots", [("bandwidth", 10.0, [-10.0, -10.0, -10.0]),
                                            ("bandwidth", 40.0, [-40.0, -40.0, -40.0]),
                                            ("poles", 0.0, [-10.0, -5.0, -2.0])])
def test_eso_betas_place_the_poles(mode, w, roots):
    # Given the betas / When the error polynomial s^3 + b1 s^2 + b2 s + b3 is factored / Then the poles
    b = eso_betas(mode, w)
    r = np.sort(np.roots([1.0, *b]).real)
    np.testing.assert_allclose(r, roots, rtol=1e-3)


def test_eso_literal_table_1_is_marginally_stable():
    # Given Table 1's (2, 5, 10) / When factored / Then a pair of poles on the imaginary axis (+-j 2.236, D14)
    r = np.roots([1.0, *eso_betas("literal", 0.0)])
    assert np.max(r.real) == pytest.approx(0.0, abs=1e-9)
    assert np.max(np.abs(r.imag)) == pytest.approx(math.sqrt(5.0), rel=1e-9)


def test_eso_converges_to_constant_disturbance():
    # Given a double integrator y'' = model + d with constant d per axis and the w_o = 10 ESO
    eso = Eso((eso_betas("bandwidth", 10.0),) * 3)
    d = np.array([1.5, -2.0, 0.3])
    model = np.array([0.2, 0.0, -0.1])
    y, v = np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.0, -0.2])
    # When it runs for 3 s at 1 ms
    for k in range(3000):
        d_hat = eso.estimate(tuple(y), tuple(v))
        if k == 0:
            # (initialized with z1 = y, z2 = rate, z3 = 0)
            assert d_hat == (0.0, 0.0, 0.0)
        eso.update(tuple(y), tuple(v), tuple(model), DT)
        a = model + d
        y, v = y + DT * v + 0.5 * DT * DT * a, v + DT * a
    # Then z3 has converged to d
    np.testing.assert_allclose(d_hat, d, atol=1e-6)


def test_eso_wraps_yaw_output_error():
    # Given an attitude ESO with wrapped yaw, at rest near +pi with a constant yaw disturbance
    eso = Eso((eso_betas("bandwidth", 40.0),) * 3, wrap_last=True)
    d = 0.5
    psi, r = math.pi - 0.01, 0.0
    # When the yaw crosses +-pi and keeps going
    for _ in range(2000):
        d_hat = eso.estimate((0.0, 0.0, psi), (0.0, 0.0, r))
        eso.update((0.0, 0.0, psi), (0.0, 0.0, r), (0.0, 0.0, 0.0), DT)
        psi = math.pi - (math.pi - (psi + DT * r + 0.5 * DT * DT * d)) % (2 * math.pi)
        r += DT * d
    # Then the estimate is not upset by the wrap
    assert d_hat[2] == pytest.approx(d, abs=1e-4)
    assert -math.pi < eso.z[2][0] <= math.pi
