"""The metrics of docs/design.md §13 on synthetic flight logs with analytically known answers."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from fxt_offboard.analysis.metrics import compute_metrics, moving_mean
from fxt_offboard.sim.flightlog import LOG_FIELDS, FlightLog, FlightMeta

HOVER = 400.0


def make_log(t: np.ndarray, *, extra: dict | None = None, wall_time: float | None = None,
             t_ob_bound: float | None = None, **fields: np.ndarray) -> FlightLog:
    """A FlightLog on time base ``t``: zeros everywhere, NaN observer estimates, rotors at hover,
    with the given fields overriding."""
    n = len(t)
    arrays: dict[str, np.ndarray] = {}
    for name, (cols, _) in LOG_FIELDS.items():
        shape = (n,) if cols == 0 else (n, cols)
        arrays[name] = np.zeros(shape)
    arrays["t"] = np.asarray(t, dtype=float)
    arrays["d_hat_trans"] = np.full((n, 3), np.nan)
    arrays["d_hat_rot"] = np.full((n, 3), np.nan)
    arrays["rotor_cmd"] = np.full((n, 4), HOVER)
    arrays["rotor"] = np.full((n, 4), HOVER)
    arrays.update(fields)
    meta = FlightMeta(controller="TEST", profile="R", mission="synthetic", control_dt=float(t[1] - t[0]),
                      plant_dt=float(t[1] - t[0]), mass=0.468, hover_omega=HOVER, omega_min=0.0,
                      omega_max=1000.0, t_ob_bound=t_ob_bound, wall_time=wall_time, extra=extra or {})
    return FlightLog(meta=meta, **arrays)


def windows(t_from=2.0, window=(4.0, 8.0), step_times=(), settle_band=0.02, smooth_s=0.5):
    return SimpleNamespace(t_from=t_from, window=window, step_times=tuple(step_times),
                           settle_band=settle_band, smooth_s=smooth_s)


def assert_plain_json(obj) -> None:
    """Only dict/list/str/bool/int/float/None, all floats finite."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            assert isinstance(k, str)
            assert_plain_json(v)
    elif isinstance(obj, list):
        for v in obj:
            assert_plain_json(v)
    elif isinstance(obj, float):
        assert type(obj) is float and math.isfinite(obj)
    else:
        assert obj is None or type(obj) in (str, bool, int), type(obj)


T = np.arange(0.0, 10.0 + 1e-9, 0.002)


def test_constant_error_rmse_iae_window():
    # Given a vehicle 0.1 m off on every axis and 0.1 rad off in yaw for 10 s
    pos = np.full((len(T), 3), 0.1)
    pos[:, 1] = -0.1
    euler = np.zeros((len(T), 3))
    euler[:, 2] = 0.1
    flog = make_log(T, pos=pos, euler=euler, wall_time=2.0)
    # When the metrics are computed from t >= 2 s with the window 4-8 s
    m = compute_metrics(flog, windows())
    # Then RMSE = max |e| = 0.1, IAE = 0.1 * 8 s, the mean keeps the sign
    for a in ("x", "y", "z", "yaw"):
        assert m["rmse"][a] == pytest.approx(0.1, rel=1e-12)
        assert m["rmse_window"][a] == pytest.approx(0.1, rel=1e-12)
        assert m["max_abs_window"][a] == pytest.approx(0.1, rel=1e-12)
        assert m["iae"][a] == pytest.approx(0.8, rel=1e-9)
    assert m["mean_error_window"]["y"] == pytest.approx(-0.1)
    assert m["mean_error_window"]["x"] == pytest.approx(0.1)
    # and the timing block reports 10 s simulated in 2 s of wall time
    assert m["timing"] == {"wall_time_s": 2.0, "sim_time_s": pytest.approx(10.0),
                           "real_time_factor": pytest.approx(5.0)}
    # and no observer: the whole entry is None
    assert m["observer"] is None
    assert_plain_json(m)
    json.dumps(m, allow_nan=False)


def test_window_is_half_open_at_the_step():
    # Given a zero error except for a 1 m jump that starts exactly at the window end (a reference step)
    pos_ref = np.zeros((len(T), 3))
    pos_ref[T >= 8.0, 0] = 1.0
    flog = make_log(T, pos_ref=pos_ref)
    # When the window is 4-8 s
    m = compute_metrics(flog, windows())
    # Then the sample at t = 8 s is outside it
    assert m["max_abs_window"]["x"] == 0.0
    assert m["rmse"]["x"] > 0.5


def first_order(tau: float, ts: float, size: float, t: np.ndarray) -> np.ndarray:
    return np.where(t >= ts, size * (1.0 - np.exp(-(t - ts) / tau)), 0.0)


def test_first_order_step_no_overshoot_and_analytic_settling():
    # Given an x step of +1 m and a y step of -0.5 m at 5 s, both followed by a first-order lag tau = 0.5 s
    tau, ts, w = 0.5, 5.0, 0.5
    t = np.arange(0.0, 15.0 + 1e-9, 0.001)
    pos_ref = np.zeros((len(t), 3))
    pos_ref[t >= ts, 0] = 1.0
    pos_ref[t >= ts, 1] = -0.5
    pos = np.zeros((len(t), 3))
    pos[:, 0] = first_order(tau, ts, 1.0, t)
    pos[:, 1] = first_order(tau, ts, -0.5, t)
    flog = make_log(t, pos=pos, pos_ref=pos_ref)
    # When the step metrics are computed with a 2 % band on a 0.5 s centred average
    m = compute_metrics(flog, windows(step_times=[ts]))
    step = m["steps"][0]
    assert step["t"] == ts
    # Then the size is read from the reference, the overshoot is 0
    x, y = step["axes"]["x"], step["axes"]["y"]
    assert x["size"] == pytest.approx(1.0) and y["size"] == pytest.approx(-0.5)
    assert x["overshoot_pct"] == 0.0 and y["overshoot_pct"] == 0.0
    # and the settling time is where the averaged exponential e^(-t/tau) sinh(u)/u (u = w / 2 tau)
    # reaches 2 %: tau ln(50 sinh(u)/u) = 1.9767 s, i.e. tau ln 50 = 1.9560 s plus 21 ms of smoothing
    u = w / (2 * tau)
    expected = tau * math.log(50.0 * math.sinh(u) / u)
    assert x["settling_s"] == pytest.approx(expected, abs=2e-3)
    assert y["settling_s"] == pytest.approx(expected, abs=2e-3)
    assert expected == pytest.approx(1.9767, abs=1e-4)
    assert x["settled"] is True and y["settled"] is True
    # and the axes without a step are skipped (None values)
    for a in ("z", "yaw"):
        assert step["axes"][a]["size"] == 0.0
        assert step["axes"][a]["overshoot_pct"] is None and step["axes"][a]["settling_s"] is None
        assert step["axes"][a]["settled"] is None


def test_damped_oscillation_overshoot_downward_step():
    # Given a -2 m z step at 3 s answered by an underdamped second-order system (zeta 0.3, wn 2 rad/s),
    # ref and position starting at z = 1 m
    zeta, wn, ts, size = 0.3, 2.0, 3.0, -2.0
    t = np.arange(0.0, 20.0 + 1e-9, 0.001)
    wd = wn * math.sqrt(1 - zeta**2)
    s = np.clip(t - ts, 0.0, None)
    resp = 1.0 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * s))
    pos = np.zeros((len(t), 3))
    pos_ref = np.zeros((len(t), 3))
    pos[:, 2] = 1.0 + size * resp
    pos_ref[:, 2] = np.where(t >= ts, 1.0 + size, 1.0)
    flog = make_log(t, pos=pos, pos_ref=pos_ref)
    # When the step metrics are computed
    z = compute_metrics(flog, windows(step_times=[ts]))["steps"][0]["axes"]["z"]
    # Then the overshoot is the textbook exp(-pi zeta / sqrt(1 - zeta^2)) = 37.23 %, measured downwards
    assert z["size"] == pytest.approx(-2.0)
    assert z["overshoot_pct"] == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=0.01)
    # and it does settle (the envelope 2 e^(-0.6 t)/0.95 reaches 4 cm after about 6.4 s; the average is smaller)
    assert z["settled"] is True
    assert 4.0 < z["settling_s"] < 6.6


def test_unsettled_step_reports_last_exit_and_star_flag():
    # Given a 1 m x step at 2 s after which a slow 0.1 Hz, 5 cm oscillation never lets the error into +-2 cm,
    # and a log that ends 17.5 s after the step (oscillation at its extreme), plus a second step later
    ts, f, amp = 2.0, 0.1, 0.05
    t = np.arange(0.0, ts + 17.5 + 1e-9, 0.001)
    pos_ref = np.zeros((len(t), 3))
    pos_ref[t >= ts, 0] = 1.0
    pos = pos_ref.copy()
    pos[t >= ts, 0] += amp * np.sin(2 * math.pi * f * (t[t >= ts] - ts))
    flog = make_log(t, pos=pos, pos_ref=pos_ref)
    # When the step metrics are computed
    x = compute_metrics(flog, windows(step_times=[ts]))["steps"][0]["axes"]["x"]
    # Then the step is flagged not settled and the settling time is the last exit from the band:
    # the smoothed amplitude is amp sin(pi f w)/(pi f w); last exit at phase 3 pi + asin(0.02 / that)
    a_s = amp * math.sin(math.pi * f * 0.5) / (math.pi * f * 0.5)
    expected = (3 * math.pi + math.asin(0.02 / a_s)) / (2 * math.pi * f)
    assert x["settled"] is False
    assert x["settling_s"] == pytest.approx(expected, abs=2e-3)
    assert x["overshoot_pct"] == pytest.approx(5.0, abs=1e-3)


def test_step_segments_end_at_next_step():
    # Given two x steps 0 -> 1 at 2 s and 1 -> 0 at 6 s, with ideal tracking except a 30 % overshoot bump
    t = np.arange(0.0, 10.0 + 1e-9, 0.001)
    pos_ref = np.zeros((len(t), 3))
    pos_ref[(t >= 2.0) & (t < 6.0), 0] = 1.0
    pos = pos_ref.copy()
    bump = (t >= 2.5) & (t < 2.6)
    pos[bump, 0] += 0.3
    flog = make_log(t, pos=pos, pos_ref=pos_ref)
    # When both steps are evaluated
    steps = compute_metrics(flog, windows(step_times=[6.0, 2.0]))["steps"]
    # Then they are sorted, each sees only its own segment, with the reference difference as size
    assert [s["t"] for s in steps] == [2.0, 6.0]
    assert steps[0]["axes"]["x"]["size"] == pytest.approx(1.0)
    assert steps[0]["axes"]["x"]["overshoot_pct"] == pytest.approx(30.0)
    assert steps[1]["axes"]["x"]["size"] == pytest.approx(-1.0)
    assert steps[1]["axes"]["x"]["overshoot_pct"] == 0.0
    # and a perfect track settles immediately
    assert steps[1]["axes"]["x"]["settling_s"] == pytest.approx(0.0)
    assert steps[1]["axes"]["x"]["settled"] is True


def test_step_outside_log_gives_none():
    # Given a 10 s log and a step time beyond its end
    m = compute_metrics(make_log(T), windows(step_times=[50.0]))
    # Then the step is listed with all-None axes
    assert m["steps"][0]["axes"]["x"] == {"size": None, "overshoot_pct": None, "settling_s": None, "settled": None}


def test_yaw_error_wraps_across_pi():
    # Given a yaw of pi - 0.05 against a reference of -pi + 0.05 (0.1 rad apart through +-pi)
    yaw = np.full(len(T), math.pi - 0.05)
    yaw_ref = np.full(len(T), -math.pi + 0.05)
    euler = np.zeros((len(T), 3))
    euler[:, 2] = yaw
    euler_des = np.zeros((len(T), 3))
    euler_des[:, 2] = yaw_ref
    flog = make_log(T, euler=euler, yaw_ref=yaw_ref, euler_des=euler_des)
    # When the metrics are computed
    m = compute_metrics(flog, windows())
    # Then the yaw errors are 0.1 rad, not 2 pi - 0.1, and signed (measured - reference wraps to -0.1)
    assert m["rmse"]["yaw"] == pytest.approx(0.1)
    assert m["mean_error_window"]["yaw"] == pytest.approx(-0.1)
    assert m["attitude_rmse"]["yaw"] == pytest.approx(0.1)
    assert m["attitude_rmse"]["roll"] == 0.0


def test_yaw_step_across_pi_has_wrapped_size():
    # Given a yaw reference step 3.0 -> -3.0 rad at 4 s (a +0.283 rad turn through pi), tracked by a
    # first-order lag in the wrapped angle
    t = np.arange(0.0, 12.0 + 1e-9, 0.001)
    yaw_ref = np.where(t >= 4.0, -3.0, 3.0)
    turn = 2 * math.pi - 6.0
    yaw = np.angle(np.exp(1j * (3.0 + first_order(0.4, 4.0, turn, t))))
    euler = np.zeros((len(t), 3))
    euler[:, 2] = yaw
    m = compute_metrics(make_log(t, euler=euler, yaw_ref=yaw_ref), windows(step_times=[4.0]))
    # Then the step size is the short way round and the response settles like a first-order lag
    a = m["steps"][0]["axes"]["yaw"]
    assert a["size"] == pytest.approx(turn)
    assert a["overshoot_pct"] == pytest.approx(0.0, abs=1e-9)
    u = 0.5 / (2 * 0.4)
    assert a["settling_s"] == pytest.approx(0.4 * math.log(50.0 * math.sinh(u) / u), abs=2e-3)


def test_effort_rms_rate_and_saturation():
    # Given rotor commands hover + 10 sin(2 pi t) rad/s on all rotors and the saturation flag on for
    # the first quarter of every second
    t = np.arange(0.0, 10.0, 0.001)
    cmd = HOVER + 10.0 * np.sin(2 * math.pi * t)[:, None] * np.ones(4)
    sat = ((t % 1.0) < 0.25).astype(float)
    m = compute_metrics(make_log(t, rotor_cmd=cmd, saturated=sat), windows())
    e = m["effort"]
    # Then RMS dev = 10/sqrt 2, mean |dOmega/dt| = 10 * 2 pi * 2/pi = 40 rad/s^2, clipped ticks 25 %,
    # and no rotor sample at a limit
    assert e["rotor_rms_dev"] == pytest.approx(10 / math.sqrt(2), rel=1e-3)
    assert e["mean_abs_domega_dt"] == pytest.approx(40.0, rel=1e-3)
    assert e["saturated_ticks_frac"] == pytest.approx(0.25, abs=1e-3)
    assert e["saturation_frac"] == 0.0


def test_saturation_counts_rotor_samples_at_limits():
    # Given one rotor of four pinned at omega_max for half the run and another at omega_min for a tenth
    t = np.arange(0.0, 10.0, 0.01)
    cmd = np.full((len(t), 4), HOVER)
    flog = make_log(t, rotor_cmd=cmd)
    cmd[t < 5.0, 0] = flog.meta.omega_max
    cmd[t >= 9.0, 1] = flog.meta.omega_min
    # When the effort metrics are computed
    e = compute_metrics(make_log(t, rotor_cmd=cmd), windows(t_from=0.0))["effort"]
    # Then saturation_frac is the fraction of rotor samples at a limit: (0.5 + 0.1) / 4
    assert e["saturation_frac"] == pytest.approx(0.15, abs=1e-9)


def observer_log(tau: float = 0.5, onset: float = 3.0, extra: dict | None = None) -> FlightLog:
    """A translational step disturbance (1, -2, 0) m/s^2 at ``onset`` estimated with an exponential
    lag tau; a rotational sinusoid estimated with a 10 % gain error."""
    t = np.arange(0.0, 12.0, 0.001)
    step = (t >= onset).astype(float)
    d_true = np.outer(step, [1.0, -2.0, 0.0])
    d_hat = d_true * (1.0 - np.exp(-np.clip(t - onset, 0, None) / tau))[:, None]
    rot_true = np.outer(np.sin(2 * math.pi * t), [0.3, -0.3, 0.5])
    rot_hat = 1.1 * rot_true
    ext = {"onset_trans": onset} if extra is None else extra
    return make_log(t, d_true_trans=d_true, d_hat_trans=d_hat, d_true_rot=rot_true, d_hat_rot=rot_hat,
                    extra=ext, t_ob_bound=5.83)


def test_observer_convergence_exponential_estimate():
    # Given an estimate converging as e^(-t/tau), tau = 0.5 s, after a step disturbance at 3 s
    tau, w = 0.5, 0.5
    m = compute_metrics(observer_log(tau), windows(window=(6.0, 10.0)))
    ob = m["observer"]["trans"]
    # Then the centred 0.5 s moving RMS A e^(-t/tau) sqrt(sinh(v)/v) (v = w / tau) crosses band * A at
    # tau ln(sqrt(sinh(v)/v) / band), the same for both disturbed axes, amplitudes 1 and 2
    g = math.sqrt(math.sinh(w / tau) / (w / tau))
    for band, got in [(0.2, ob["convergence_s"]), (0.1, ob["convergence_s_bands"]["10"]),
                      (0.05, ob["convergence_s_bands"]["5"]), (0.02, ob["convergence_s_bands"]["2"])]:
        assert got["x"] == pytest.approx(tau * math.log(g / band), abs=2e-3)
        assert got["y"] == pytest.approx(tau * math.log(g / band), abs=2e-3)
        assert got["z"] is None  # no disturbance on z
    assert ob["convergence_s"]["x"] == pytest.approx(0.845, abs=2e-3)
    assert ob["amplitude"] == {"x": 1.0, "y": 2.0, "z": 0.0}
    assert ob["onset_s"] == 3.0
    # and in the window (long converged) the relative error is e^(-3/tau) ~ 0
    assert ob["rel_rms_error_window"]["x"] < 1e-2
    assert ob["rel_rms_error_window"]["z"] is None
    # and the rotational estimate, 10 % too large, has a relative error 0.1 on every axis and overall;
    # without an onset it has no convergence times
    rot = m["observer"]["rot"]
    for a in ("roll", "pitch", "yaw", "all"):
        assert rot["rel_rms_error_window"][a] == pytest.approx(0.1)
    assert rot["onset_s"] is None and rot["convergence_s"]["roll"] is None
    assert m["observer"]["t_ob_bound"] == 5.83
    assert_plain_json(m)


def test_observer_that_never_converges():
    # Given a rotational estimate with a persistent 10 % error on a sinusoid starting at 1 s
    m = compute_metrics(observer_log(extra={"onset_rot": 1.0}), windows(window=(6.0, 10.0)))
    conv = m["observer"]["rot"]
    # Then it converges into the 20 % band (error RMS 0.1/sqrt 2 of amplitude) at once but never
    # into the 5 % band
    assert conv["convergence_s"]["roll"] == pytest.approx(0.0, abs=1e-9)
    assert conv["convergence_s_bands"]["5"]["roll"] is None
    assert conv["convergence_s_bands"]["2"]["yaw"] is None


def test_moving_mean_truncates_at_edges():
    # Given a ramp sampled every 0.1 s
    t = np.arange(0.0, 1.0 + 1e-9, 0.1)
    # When averaged over 0.2 s centred windows
    y = moving_mean(t, t, 0.2 + 1e-9)
    # Then the interior is the ramp itself and the ends use only the existing neighbours
    np.testing.assert_allclose(y[1:-1], t[1:-1], atol=1e-12)
    assert y[0] == pytest.approx(0.05) and y[-1] == pytest.approx(0.95)


def test_json_round_trip_of_full_metrics():
    # Given the metrics of a log with steps and observers
    m = compute_metrics(observer_log(), windows(step_times=[5.0]))
    # When dumped and loaded as strict JSON
    back = json.loads(json.dumps(m, allow_nan=False))
    # Then nothing changes
    assert back == m


def test_observer_convergence_is_judged_until_the_next_event():
    # Given a rotational step disturbance at 1 s estimated with a 0.2 s exponential lag, and a
    # transient estimation error at 6 s, right after the translational onset at 5.5 s
    t = np.arange(0.0, 10.0, 0.001)
    on = (t >= 1.0).astype(float)
    d_true = np.outer(on, [0.3, -0.3, 0.5])
    d_hat = d_true * (1.0 - np.exp(-np.clip(t - 1.0, 0, None) / 0.2))[:, None]
    d_hat[(t >= 6.0) & (t < 6.5)] += 1.0
    flog = make_log(t, d_true_rot=d_true, d_hat_rot=d_hat, extra={"onset_rot": 1.0, "onset_trans": 5.5})
    # When the metrics are computed with a reference step at 8 s
    rot = compute_metrics(flog, windows(window=(3.0, 5.0), step_times=[8.0]))["observer"]["rot"]
    # Then the evaluation stops at the translational onset, so the 6 s transient does not count
    assert rot["until_s"] == pytest.approx(5.5, abs=2e-3)
    g = math.sqrt(math.sinh(0.5 / 0.2) / (0.5 / 0.2))
    assert rot["convergence_s_bands"]["10"]["roll"] == pytest.approx(0.2 * math.log(g / 0.1), abs=2e-3)
    # and the translational observer (no estimate logged) is None
    assert compute_metrics(flog, windows())["observer"]["trans"] is None


def test_the_default_windows_of_a_mission_not_at_hand_score_a_flight():
    # Given a flight replayed without its mission (a mission file of the user's, not bundled): the
    # [metrics] defaults, whose step_times (None) a loaded mission would have filled in
    from fxt_offboard.mission import MetricWindows

    pos = np.full((len(T), 3), 0.1)
    flog = make_log(T, pos=pos)
    # When it is scored with them
    m = compute_metrics(flog, MetricWindows())
    # Then it has its whole-run metrics from t = 2 s and no step metrics (none are known)
    assert m["rmse"]["x"] == pytest.approx(0.1, rel=1e-12)
    assert m["params"]["step_times"] == [] and m["steps"] == []
