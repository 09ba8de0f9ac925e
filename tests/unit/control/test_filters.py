"""Command filter (3.4)/(3.49), attitude prefilter (docs/design.md §5) and Q-filter (docs/design.md §7.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fxt_offboard.control.filters import AttitudePrefilter, FxtCommandFilter, LowPass3
from fxt_offboard.control.sig import sig

A, B = 0.6, 5.0 / 3.0
DT = 1e-3


def _rhs(y: float, sigma: float) -> float:
    return -(sig(y, A) + sig(y, B)) / sigma


# ------------------------------------------------------------------------------------------ FxT command filter
def test_first_output_equals_target():
    # Given a fresh filter
    f = FxtCommandFilter((0.1, 0.1, 0.1))
    # When it is stepped once / Then x_d(0) = x*(0) and the rate is zero
    out, rate = f.step((1.5, -2.0, 0.3), DT)
    assert out == (1.5, -2.0, 0.3)
    assert rate == (0.0, 0.0, 0.0)


def test_reset_reinitializes_on_next_target():
    # Given a filter that has tracked something
    f = FxtCommandFilter((0.1, 0.1, 0.1))
    f.step((1.0, 1.0, 1.0), DT)
    f.step((0.0, 0.0, 0.0), DT)
    # When reset / Then the next output is the next target again
    f.reset()
    assert f.step((5.0, 6.0, 7.0), DT)[0] == (5.0, 6.0, 7.0)


@pytest.mark.parametrize("clamp", [True, False])
def test_rate_output_is_the_filters_own_rhs(clamp):
    # Given a filter initialized at (1, 2, 3) with per-axis sigma, then a new target
    sig3 = (0.1, 0.05, 0.2)
    f = FxtCommandFilter(sig3, clamp=clamp)
    f.step((1.0, 2.0, 3.0), DT)
    target = (0.0, 0.5, 2.9)
    x = np.array([1.0, 2.0, 3.0])
    for _ in range(50):
        # When stepped
        out, rate = f.step(target, DT)
        # Then the output is the state, the rate is -(1/sigma)[sig^a(y) + sig^b(y)] of y = x_d - x*,
        # and the state advances by dt * rate (explicit Euler)
        np.testing.assert_allclose(out, x, rtol=1e-13)
        y = x - np.array(target)
        np.testing.assert_allclose(rate, [_rhs(yi, si) for yi, si in zip(y, sig3)], rtol=1e-12, atol=1e-300)
        x = x + DT * np.array(rate)


@pytest.mark.parametrize("start", [1.0, -3.0, 0.02, 40.0])
def test_converges_to_constant_target_without_overshoot(start):
    # Given a clamped filter started at `start` and a constant target 0.25
    f = FxtCommandFilter((0.1, 0.0125, 0.025))
    f.step((start,) * 3, DT)
    target = 0.25
    side = math.copysign(1.0, start - target)
    outs = []
    # When stepped for 2 s
    for _ in range(2000):
        outs.append(f.step((target,) * 3, DT)[0])
    outs = np.array(outs)
    # Then it approaches monotonically, never crosses the target, and ends on it
    err = (outs - target) * side
    assert np.all(err >= 0.0)
    assert np.all(np.diff(err, axis=0) <= 1e-15)
    np.testing.assert_allclose(outs[-1], target, atol=1e-12)


def test_fixed_time_convergence_independent_of_start():
    # Given starts 1e-2 .. 1e3 away from the target (sigma = 0.1)
    times = []
    for start in (1e-2, 1.0, 1e2, 1e3):
        f = FxtCommandFilter((0.1, 0.1, 0.1))
        f.step((start, 0.0, 0.0), DT)
        k = 0
        # When run until within 1e-6 of the target
        while abs(f.step((0.0, 0.0, 0.0), DT)[0][0]) > 1e-6:
            k += 1
        times.append(k * DT)
    # Then the convergence time is bounded uniformly (the fixed-time property): below 1/sigma-scaled ~ 1 s
    assert max(times) < 1.0
    assert times[-1] < 2 * times[1]


def test_euler_and_clamp_identical_away_from_zero():
    # Given a clamped and a plain-Euler filter from the same start
    fc = FxtCommandFilter((0.1, 0.1, 0.1), clamp=True)
    fe = FxtCommandFilter((0.1, 0.1, 0.1), clamp=False)
    for f in (fc, fe):
        f.step((2.0, -1.0, 0.5), DT)
    # When stepped toward 0 while |y| stays well away from 0 (the clamp |y|/dt inactive)
    n = 0
    while True:
        oc, rc = fc.step((0.0, 0.0, 0.0), DT)
        oe, re = fe.step((0.0, 0.0, 0.0), DT)
        if min(abs(v) for v in oc) < 1e-4:
            break
        n += 1
        # Then both discretizations are identical
        assert oc == oe and rc == re
    assert n > 100


def test_plain_euler_chatters_clamp_does_not():
    # Given both discretizations converging to 0 from 1 (sigma = 0.1, dt = 1 ms)
    res = {}
    for clamp in (True, False):
        f = FxtCommandFilter((0.1, 0.1, 0.1), clamp=clamp)
        f.step((1.0, 1.0, 1.0), DT)
        res[clamp] = np.array([f.step((0.0, 0.0, 0.0), DT)[0][0] for _ in range(3000)])
    # When the tail is inspected
    # Then plain Euler ends in the period-2 cycle of amplitude (dt/(2 sigma))^(1/(1-a)) (docs/design.md §11), the
    # clamp at 0
    tail = res[False][-10:]
    assert np.all(np.sign(tail[1:]) == -np.sign(tail[:-1]))
    np.testing.assert_allclose(np.abs(tail), (DT / (2 * 0.1)) ** (1 / (1 - A)), rtol=1e-3)
    assert np.all(res[True][-100:] == 0.0)


def test_plain_euler_super_linear_instability_is_removed_by_clamp():
    # Given a big jump (|y| = 1e3) beyond the plain-Euler stability limit (2 sigma/(b dt))^(1/(b-1)) at dt = 10 ms
    dt, sigma = 1e-2, 0.0125
    assert (2 * sigma / (B * dt)) ** (1 / (B - 1)) < 1e3
    fc = FxtCommandFilter((sigma,) * 3, clamp=True)
    fe = FxtCommandFilter((sigma,) * 3, clamp=False)
    for f in (fc, fe):
        f.step((1e3, 0.0, 0.0), dt)
    # When stepped toward 0
    oc = [fc.step((0.0, 0.0, 0.0), dt)[0][0] for _ in range(5)]
    oe = [fe.step((0.0, 0.0, 0.0), dt)[0][0] for _ in range(3)]
    # Then plain Euler overshoots wildly, the clamp lands on the target
    assert abs(oe[-1]) > 1e3
    assert oc[-1] == 0.0 and all(v >= 0.0 for v in oc)


def test_command_filter_rejects_bad_sigma():
    # Given sigma <= 0 or the wrong length / When building / Then ValueError
    for bad in ((0.1, 0.1), (0.1, 0.0, 0.1), (-1.0, 0.1, 0.1)):
        with pytest.raises(ValueError):
            FxtCommandFilter(bad)


# ------------------------------------------------------------------------------------------ prefilter
def test_prefilter_first_output_is_command_with_zero_rate():
    # Given a fresh prefilter / When stepped once / Then eta_f = eta_c(0), eta_f_dot = 0
    p = AttitudePrefilter(20.0)
    assert p.step((0.1, -0.2, 0.3), DT) == ((0.1, -0.2, 0.3), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("dt", [1e-3, 4e-3])
def test_prefilter_is_critically_damped(dt):
    # Given a prefilter at rest at 0 and a step command (1, -0.5, 0.3) rad
    p = AttitudePrefilter(20.0)
    p.step((0.0, 0.0, 0.0), dt)
    cmd = np.array([1.0, -0.5, 0.3])
    n = int(round(1.0 / dt))
    outs = np.array([p.step(tuple(cmd), dt)[0] for _ in range(n)])
    # When the response is inspected
    frac = outs / cmd
    # Then it never overshoots, rises monotonically, and is at steady state (< 0.2 %) after 0.5 s
    assert np.all(frac <= 1.0)
    assert np.all(np.diff(frac, axis=0) >= -1e-15)
    assert np.all(np.abs(1.0 - frac[int(round(0.5 / dt))]) < 2e-3)
    # And it follows (1 - (1 + w t) e^(-w t)) of a critically damped 2nd-order system
    t = 0.1
    k = int(round(t / dt))
    w = 20.0
    assert frac[k, 0] == pytest.approx(1 - (1 + w * t) * math.exp(-w * t), abs=0.02)


def test_prefilter_rate_is_its_derivative():
    # Given a prefilter following a step
    p = AttitudePrefilter(20.0)
    p.step((0.0, 0.0, 0.0), DT)
    outs = [p.step((1.0, 1.0, 1.0), DT) for _ in range(300)]
    eta = np.array([o[0] for o in outs])
    rate = np.array([o[1] for o in outs])
    # When eta_f is differenced / Then it equals the eta_f_dot output (semi-implicit Euler)
    np.testing.assert_allclose(np.diff(eta[:, 0]) / DT, rate[1:, 0], rtol=1e-9, atol=1e-9)


def test_prefilter_wraps_yaw_across_pi():
    # Given a prefilter at yaw 3.0 rad and a command of -3.0 rad (0.28 rad away across +-pi)
    p = AttitudePrefilter(20.0)
    p.step((0.0, 0.0, 3.0), DT)
    outs = np.array([p.step((0.0, 0.0, -3.0), DT)[0][2] for _ in range(1000)])
    rates = np.array([p.step((0.0, 0.0, -3.0), DT)[1][2] for _ in range(10)])
    # When the yaw output is inspected
    # Then it takes the short way through pi (never near 0), stays in (-pi, pi], and ends at -3.0
    assert np.all(np.abs(outs) > 2.9)
    assert np.all((outs > -math.pi) & (outs <= math.pi))
    assert outs[-1] == pytest.approx(-3.0, abs=1e-3)
    assert np.any(outs > 3.1) and np.any(outs < -3.1)
    np.testing.assert_allclose(rates, 0.0, atol=1e-2)


def test_prefilter_disabled():
    # Given w_f = 0 / When stepped / Then eta_d = eta_c and eta_d_dot = 0 (the paper as printed)
    p = AttitudePrefilter(0.0)
    p.step((0.0, 0.0, 0.0), DT)
    assert p.step((0.3, 0.2, 0.1), DT) == ((0.3, 0.2, 0.1), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        AttitudePrefilter(-1.0)


# ------------------------------------------------------------------------------------------ Q-filter
def test_lowpass_exact_first_order_step_response():
    # Given a Q-filter with tau = 0.5 s at rest
    lp = LowPass3(0.5)
    # When fed a unit step for 0.5 s at 4 ms
    outs = [lp.step((1.0, -2.0, 0.0), 4e-3) for _ in range(125)]
    # Then it is exactly 1 - e^(-t/tau) per axis
    np.testing.assert_allclose(outs[-1], (1 - math.exp(-1.0), -2 * (1 - math.exp(-1.0)), 0.0), rtol=1e-12)
    # And tau = 0 passes through
    assert LowPass3(0.0).step((1.0, 2.0, 3.0), 4e-3) == (1.0, 2.0, 3.0)
