"""Disturbance models (fxt_offboard.plant.disturbances, docs/design.md §2.3 / eq. (4.1), deviations D15–D17)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fxt_offboard.base.airframe import load_airframe
from fxt_offboard.plant.disturbances import (
    ZERO6,
    Composite,
    Constant,
    NoDisturbance,
    Sinusoid,
    Step,
    paper_force,
    paper_moment,
)
from fxt_offboard.plant.kernels import disturbance_at

J0 = load_airframe("paper_quad").inertia
PI = math.pi


# ------------------------------------------------------------------------------------------ (4.1) force
def test_paper_force_jumps_on_at_15_s_with_fx_1_newton():
    # Given the (4.1) force with its default onset (absolute time, docs/design.md §2.3)
    f = paper_force()
    # When evaluated at the onset
    fx, fy, fz, mx, my, mz = f.value(15.0)
    # Then F_x = cos(60 pi + 2 pi) = 1 N, F_y = F_z = sin(60 pi) = 0, and it is a pure force
    assert fx == pytest.approx(1.0, abs=1e-12)
    assert fy == pytest.approx(0.0, abs=1e-12) and fz == pytest.approx(0.0, abs=1e-12)
    assert (mx, my, mz) == (0.0, 0.0, 0.0)
    assert f.kind == "force" and f.onset == 15.0


@pytest.mark.parametrize("t", [15.0, 15.01, 15.1, 16.3, 20.37, 33.3, 99.99])
def test_paper_force_matches_eq_4_1_and_fy_equals_fz(t):
    # Given the (4.1) force
    f = paper_force()
    # When evaluated after onset
    fx, fy, fz = f.value(t)[:3]
    # Then it is [cos(4 pi t + 2 pi), sin(4 pi t + 2 pi), sin(4 pi t)] and, the 2 pi phases being no-ops,
    # F_y == F_z (deviation D15, kept literal)
    assert fx == pytest.approx(math.cos(4 * PI * t), abs=1e-12)
    assert fy == pytest.approx(math.sin(4 * PI * t), abs=1e-12)
    assert fz == pytest.approx(math.sin(4 * PI * t), abs=1e-12)
    assert fy == pytest.approx(fz, abs=1e-12)


@pytest.mark.parametrize("t", [-1.0, 0.0, 10.0, 14.999, 15.0 - 1e-9])
def test_paper_force_is_zero_before_onset(t):
    # Given the (4.1) force / When evaluated before 15 s / Then it is exactly zero
    assert paper_force().value(t) == ZERO6


def test_paper_force_phases_and_time_base_are_parameters():
    # Given the force with the D15 phases changed to pi/2 and onset-relative time (D17)
    f = paper_force(t_on=15.0, phase_x=0.0, phase_y=PI / 2, time_base="onset")
    # When evaluated 0.1 s after onset
    fx, fy, fz = f.value(15.1)[:3]
    # Then tau = t - t_on is used and F_y differs from F_z
    tau = 0.1
    assert fx == pytest.approx(math.cos(4 * PI * tau), abs=1e-12)
    assert fy == pytest.approx(math.sin(4 * PI * tau + PI / 2), abs=1e-12)
    assert fz == pytest.approx(math.sin(4 * PI * tau), abs=1e-12)
    assert abs(fy - fz) > 0.1


def test_paper_force_and_moment_scale_amplitude_and_frequency():
    # Given the (4.1) force and moment with amplitude x2.5 and frequency x0.4 (campaign knobs)
    f = paper_force(scale=2.5, freq_scale=0.4)
    m = paper_moment(J0, scale=2.5, freq_scale=0.4)
    # When evaluated after both onsets
    t = 17.3
    fx, fy, fz = f.value(t)[:3]
    mx, my, mz = m.value(t)[3:]
    # Then each component is 2.5 x the printed one at 0.4 x the printed frequency
    w_f, w_m = 4 * PI * 0.4, PI / 3 * 0.4
    assert fx == pytest.approx(2.5 * math.cos(w_f * t + 2 * PI), abs=1e-12)
    assert fy == pytest.approx(2.5 * math.sin(w_f * t + 2 * PI), abs=1e-12)
    assert fz == pytest.approx(2.5 * math.sin(w_f * t), abs=1e-12)
    assert mx == pytest.approx(2.5 * 0.3 * J0[0] * math.sin(w_m * t), abs=1e-12)
    assert my == pytest.approx(2.5 * 0.3 * J0[1] * math.cos(w_m * t), abs=1e-12)
    assert mz == pytest.approx(2.5 * 0.5 * J0[2] * math.sin(w_m * t + PI / 3), abs=1e-12)
    # and scale = freq_scale = 1 is the paper's disturbance, bit for bit
    assert paper_force(scale=1.0, freq_scale=1.0).value(t) == paper_force().value(t)
    assert paper_moment(J0, scale=1.0, freq_scale=1.0).value(t) == paper_moment(J0).value(t)


# ------------------------------------------------------------------------------------------ (4.1) moment
def test_paper_moment_normalized_at_10_s():
    # Given the (4.1) moment in the default normalized reading (rad/s^2 applied as J0 d_eta, D16)
    m = paper_moment(J0)
    # When evaluated at the onset t = 10 s
    v = m.value(10.0)
    # Then it is J0 * (0.3 sin(10 pi/3), 0.3 cos(10 pi/3), 0.5 sin(10 pi/3 + pi/3)), a pure body moment
    a = 10 * PI / 3
    expected = (J0[0] * 0.3 * math.sin(a), J0[1] * 0.3 * math.cos(a), J0[2] * 0.5 * math.sin(a + PI / 3))
    np.testing.assert_allclose(v[3:], expected, rtol=1e-12)
    assert v[:3] == (0.0, 0.0, 0.0)
    # And the normalized value is the d_eta(10) of docs/design.md §2.3, ~ (-0.26, -0.15, -0.43)
    np.testing.assert_allclose(np.array(v[3:]) / np.array(J0), (-0.26, -0.15, -0.43), atol=5e-3)
    assert m.kind == "moment" and m.onset == 10.0


def test_paper_moment_literal_is_newton_metres():
    # Given the literal N m reading (stress option)
    m = paper_moment(J0, mode="literal")
    # When evaluated at t = 12 s
    t = 12.0
    v = m.value(t)[3:]
    # Then the (4.1) numbers are the moment itself
    w = PI / 3
    np.testing.assert_allclose(v, (0.3 * math.sin(w * t), 0.3 * math.cos(w * t), 0.5 * math.sin(w * t + PI / 3)),
                               rtol=1e-12)
    # And it is 1/J0 times the normalized one
    np.testing.assert_allclose(paper_moment(J0).value(t)[3:], np.array(v) * np.array(J0), rtol=1e-12)


def test_paper_moment_zero_before_onset_and_bad_mode_rejected():
    # Given the moment / When evaluated before 10 s / Then zero
    assert paper_moment(J0).value(9.999) == ZERO6
    # And an unknown mode is a ValueError
    with pytest.raises(ValueError):
        paper_moment(J0, mode="newton")


# ------------------------------------------------------------------------------------------ building blocks
def test_step_on_off():
    # Given a force step on [2, 5)
    s = Step("force", (1.0, -2.0, 3.0), 2.0, 5.0)
    # When evaluated around both edges / Then it is on for t_on <= t < t_off only
    assert s.value(1.999) == ZERO6
    assert s.value(2.0) == (1.0, -2.0, 3.0, 0.0, 0.0, 0.0)
    assert s.value(4.999) == (1.0, -2.0, 3.0, 0.0, 0.0, 0.0)
    assert s.value(5.0) == ZERO6
    assert s.onset == 2.0 and s.kind == "force"


def test_step_without_off_stays_on_and_moment_target():
    # Given a moment step with no t_off / When evaluated late / Then still on, in the moment slots
    s = Step("moment", (0.1, 0.2, 0.3), 1.0)
    assert s.value(1e4) == (0.0, 0.0, 0.0, 0.1, 0.2, 0.3)
    assert s.value(0.5) == ZERO6


@pytest.mark.parametrize("bad", [lambda: Step("force", (1, 0, 0), 5.0, 5.0), lambda: Step("torque", (1, 0, 0), 0.0),
                                 lambda: Constant("x", (0, 0, 0)),
                                 lambda: Sinusoid("force", (1, 1, 1), (1, 1, 1), time_base="relative")])
def test_invalid_models_raise(bad):
    # Given an invalid model definition / When built / Then ValueError
    with pytest.raises(ValueError):
        bad()


def test_composite_sums_parts():
    # Given a composite of a constant force, a moment step and the paper force
    parts = [Constant("force", (0.5, 0.0, -0.5)), Step("moment", (1e-3, 2e-3, 3e-3), 3.0), paper_force(t_on=1.0)]
    c = Composite(parts)
    # When evaluated at several times
    for t in (0.0, 1.0, 2.5, 3.0, 7.77):
        # Then it is the element-wise sum of its parts
        np.testing.assert_allclose(c.value(t), np.sum([p.value(t) for p in parts], axis=0), rtol=1e-15, atol=1e-15)
    # And onset is the earliest part's, kind 'both' when parts differ
    assert c.onset == 0.0 and c.kind == "both"
    assert Composite(parts[1:2]).kind == "moment"


def test_empty_composite_is_zero():
    # Given no parts / When evaluated / Then zero everywhere (scalar and vectorized)
    c = Composite([])
    assert c.value(3.0) == ZERO6
    assert c.values(np.array([0.0, 1.0])).shape == (2, 6)
    assert not c.values(np.array([0.0, 1.0])).any()


def _models():
    return {
        "none": NoDisturbance(),
        "constant": Constant("moment", (1e-3, -2e-3, 3e-3)),
        "step": Step("force", (1.0, 0.5, -1.0), 15.0, 20.0),
        "sin_abs": Sinusoid("force", (1.0, 2.0, 0.5), (2.0, 0.3, 5.0), (0.1, 0.2, 0.3), (0.0, 1.0, -1.0), 3.0),
        "sin_onset": Sinusoid("moment", (1.0, 2.0, 0.5), (2.0, 0.3, 5.0), t_on=3.0, time_base="onset"),
        "paper_force": paper_force(),
        "paper_moment": paper_moment(J0),
        "composite": Composite([paper_force(), paper_moment(J0), Step("force", (0.1, 0.2, 0.3), 17.0, 18.0)]),
    }


@pytest.mark.parametrize("name", list(_models()))
def test_values_vectorized_equals_value_elementwise(name):
    # Given a model and times spanning onsets and edges
    model = _models()[name]
    rng = np.random.default_rng(3)
    t = np.concatenate([rng.uniform(-1.0, 40.0, 300), [0.0, 3.0, 10.0, 15.0, 17.0, 18.0, 20.0]])
    # When evaluated vectorized and one at a time
    vec = model.values(t)
    one = np.array([model.value(float(s)) for s in t])
    # Then both agree, shape (N, 6)
    assert vec.shape == (len(t), 6)
    np.testing.assert_allclose(vec, one, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", list(_models()))
def test_the_plant_grid_gives_the_model_value_on_and_off_grid(name):
    # Given a model's table evaluated with the plant's half-step grid (0.5 ms)
    model = _models()[name]
    spacing = 5e-4
    table = model.table()
    rng = np.random.default_rng(11)
    on_grid = np.arange(28000, 32000) * spacing  # 14 s .. 16 s: across the 15 s onset
    off_grid = (np.arange(28000, 29000) + rng.uniform(0.01, 0.99, 1000)) * spacing
    jumps = rng.uniform(-2.0, 40.0, 300)
    # When queried on the grid, off it and at random
    times = [float(t) for t in np.concatenate([on_grid, off_grid, jumps])]
    got = np.array([disturbance_at(table, t, spacing) for t in times])
    # Then every value equals the model's at that time
    np.testing.assert_array_equal(got, np.array([model.value(t) for t in times]))


def test_stage_times_within_rounding_of_the_grid_are_the_grid_point():
    # Given a step switching on at 15 s and the 0.5 ms grid
    table = Step("force", (1.0, 0.0, 0.0), 15.0).table()
    # When queried at a stage time that misses 15 s by rounding only (1e-14 s), and 1 ps before the edge
    # Then the first is the grid point (on), the second a genuine earlier time (off), like the model
    assert disturbance_at(table, 15.0 - 1e-14, 5e-4)[0] == 1.0
    assert disturbance_at(table, 15.0 - 1e-12, 5e-4)[0] == 0.0
    assert disturbance_at(table, 14.99975, 5e-4) == ZERO6  # half-way, off grid


def test_a_time_computed_two_ways_gives_the_same_disturbance():
    # Given the paper's force and two ways to compute the same stage time (tick * dt + k h + h/2)
    table = paper_force().table()
    for tick in range(3750, 3800):
        a = tick * 0.004 + 3 * 0.001 + 0.0005
        b = (4 * tick + 3) * 0.001 + 0.0005
        # Then the snapped values agree exactly even where the times differ in their last bit
        assert disturbance_at(table, a, 5e-4) == disturbance_at(table, b, 5e-4)
