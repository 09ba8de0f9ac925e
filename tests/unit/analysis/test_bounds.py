"""The airframe's minimum step time (fxt_offboard/analysis/bounds.py) against hand-derived cases,
and the raw-error settling of a step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fxt_offboard.analysis.bounds import airframe_thrust_limits, max_acceleration, min_step_time, raw_step
from fxt_offboard.base.airframe import load_airframe

AF = load_airframe("paper_quad")
M, G = AF.mass, AF.gravity
T_MAX = AF.thrust_max
A = T_MAX / M  # the most thrust acceleration


def test_thrust_limits_from_the_hover_speed_match_the_airframe():
    lo, hi = airframe_thrust_limits(M, G, AF.hover_omega, AF.omega_min, AF.omega_max)
    assert hi == pytest.approx(T_MAX, rel=1e-12) and lo == pytest.approx(4 * AF.thrust_coeff * AF.omega_min ** 2)


def test_a_climb_accelerates_with_the_spare_thrust_and_brakes_with_gravity():
    assert max_acceleration((0, 0, 1), M, G, 0.0, T_MAX) == pytest.approx(A - G)
    assert max_acceleration((0, 0, -1), M, G, 0.0, T_MAX) == pytest.approx(G)
    # with a least thrust, a descent gains less than free fall
    assert max_acceleration((0, 0, -1), M, G, 0.2 * M * G, T_MAX) == pytest.approx(0.8 * G)


def test_a_level_step_tilts_the_whole_thrust_and_holds_the_height():
    assert max_acceleration((1, 0, 0), M, G, 0.0, T_MAX) == pytest.approx(math.sqrt(A * A - G * G))


@pytest.mark.parametrize("d", [0.1, 1.0, 30.0])
def test_rest_to_rest_times_are_bang_bang(d):
    up = min_step_time((0, 0, d), M, G, 0.0, T_MAX)
    a1, a2 = A - G, G
    assert up == pytest.approx(math.sqrt(2 * d * (a1 + a2) / (a1 * a2)))
    # a climb and the same descent differ only in which phase is which: the same time
    assert min_step_time((0, 0, -d), M, G, 0.0, T_MAX) == pytest.approx(up)
    side = min_step_time((d, 0, 0), M, G, 0.0, T_MAX)
    assert side == pytest.approx(2 * math.sqrt(d / math.sqrt(A * A - G * G)))
    assert min_step_time((4 * d, 0, 0), M, G, 0.0, T_MAX) == pytest.approx(2 * side)  # t ~ sqrt(d)


def test_no_step_has_no_bound():
    assert min_step_time((0, 0, 0), M, G, 0.0, T_MAX) is None


def test_raw_settling_is_the_last_exit_from_the_band_without_smoothing():
    t = np.arange(0, 5, 0.01)
    target = np.array([1.0, 0.0, 0.0])
    pos = np.zeros((len(t), 3))
    pos[:, 0] = np.where(t < 2.0, t / 2.0, 1.0)
    pos[(t >= 2.5) & (t < 2.6), 0] = 1.06  # a late 6 % excursion
    ts, settled, over = raw_step(t, pos, target, target, 0.0, 0.05)
    assert settled and ts == pytest.approx(2.6) and over == pytest.approx(6.0)
    pos[-1, 0] = 0.5  # out of the band at the end: not settled
    _, settled, _ = raw_step(t, pos, target, target, 0.0, 0.05)
    assert not settled
    pos[-1, 0] = 1.0
    pos[(t >= 4.2) & (t < 4.3), 0] = 1.1  # back in the band for less than HOLD_S before the end: not settled
    ts, settled, _ = raw_step(t, pos, target, target, 0.0, 0.05)
    assert not settled and ts == pytest.approx(t[-1])


def test_a_tilt_limit_caps_a_level_step_at_g_tan_tilt_and_leaves_a_climb_alone():
    assert max_acceleration((1, 0, 0), M, G, 0.0, T_MAX, tilt_max=0.6) == pytest.approx(G * math.tan(0.6))
    assert max_acceleration((0, 0, 1), M, G, 0.0, T_MAX, tilt_max=0.6) == pytest.approx(A - G)
    assert min_step_time((30, 0, 0), M, G, 0.0, T_MAX, 0.6) == pytest.approx(2 * math.sqrt(30 / (G * math.tan(0.6))))
    # a diagonal climb: the tilt limit binds on the way up, the same along -u
    u = np.array([1.0, 0.0, 1.0]) / math.sqrt(2)
    a = max_acceleration(u, M, G, 0.0, T_MAX, tilt_max=0.6)
    f = a * u + np.array([0, 0, G])
    assert math.atan2(math.hypot(f[0], f[1]), f[2]) == pytest.approx(0.6) or np.linalg.norm(f) == pytest.approx(A)
