"""Per-controller performance metrics of one flight (docs/design.md §13; our figures in §14 and docs/results.md).

:func:`compute_metrics` reads a :class:`~fxt_offboard.sim.flightlog.FlightLog` and returns a plain,
JSON-serializable dict (Python floats/bools/None only); its layout is documented key by key in
``docs/json-schema.md``. Everything is vectorised numpy: a 25,000-row log takes a few milliseconds.

Conventions (docs/design.md §13):

* Tracking errors are ``measured - reference`` on the axes x, y, z [m] and yaw [rad]; the yaw error is
  wrapped to (-pi, pi] (:func:`~fxt_offboard.base.rotations.wrap_pi`), so a reference at +pi and a yaw at -pi
  is a zero error.
* "Over t >= t_from" selects the ticks with ``t >= t_from``; "over the window" the half-open interval
  ``t0 <= t < t1``, so that a reference step exactly at ``t1`` (docs/design.md §12: window 20-40 s, step
  at 40 s) does not enter the window.
* RMS values and means are sample means (the log is one row per controller tick); the IAE is a
  trapezoid integral in time.
* A value that does not apply (no samples, no disturbance, no observer, a step of zero size) or is
  not finite (a diverged run) is ``None``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from fxt_offboard.analysis.bounds import airframe_thrust_limits, min_step_time, raw_step
from fxt_offboard.base.rotations import wrap_pi
from fxt_offboard.sim.flightlog import FlightLog

__all__ = [
    "AXES",
    "ATT_AXES",
    "TRANS_AXES",
    "CONVERGENCE_BANDS",
    "MetricWindows",
    "compute_metrics",
    "moving_mean",
    "moving_rms",
]

log = logging.getLogger(__name__)

AXES: tuple[str, ...] = ("x", "y", "z", "yaw")
"""Tracking-error axes (docs/design.md §13): position x, y, z [m] and yaw [rad]."""
ATT_AXES: tuple[str, ...] = ("roll", "pitch", "yaw")
"""Attitude axes of ``euler`` / ``euler_des`` and of the rotational disturbance [rad, rad/s^2]."""
TRANS_AXES: tuple[str, ...] = ("x", "y", "z")
"""Axes of the translational disturbance [m/s^2]."""
CONVERGENCE_BAND: float = 0.20
"""Observer convergence band for ``convergence_s``: fraction of the disturbance amplitude (docs/design.md §13)."""
CONVERGENCE_BANDS: tuple[tuple[str, float], ...] = (("10", 0.10), ("5", 0.05), ("2", 0.02))
"""The tighter bands reported in ``convergence_s_bands`` (docs/design.md §13, §7.3), keyed by percent."""
OBSERVER_RMS_WINDOW_S: float = 0.5
"""Width of the moving RMS of the observer error used for convergence [s] (docs/design.md §13)."""
MIN_STEP: float = 1e-6
"""Steps smaller than this (m or rad) are not steps: their axis gets ``None`` metrics."""
MIN_AMPLITUDE: float = 1e-12
"""A disturbance component whose amplitude is below this is absent: no convergence time."""


class MetricWindows(Protocol):
    """What :func:`compute_metrics` needs to know about the mission (docs/design.md §12, §13).

    Any object with these attributes works (a mission config, a dataclass, a SimpleNamespace).
    """

    # read-only properties, so that a frozen dataclass (the mission's [metrics] table) matches
    @property
    def t_from(self) -> float:
        """Start of the "whole run" metrics (2 s: after the hover at the start) [s]."""

    @property
    def window(self) -> tuple[float, float]:
        """Disturbance-rejection window t0, t1 (20-40 s) [s]."""

    @property
    def step_times(self) -> Sequence[float] | None:
        """Reference step times (40, 80 s) [s]; None: no step metrics."""

    @property
    def settle_band(self) -> float:
        """Settling band as a fraction of the step size, 0.02 by default."""

    @property
    def smooth_s(self) -> float:
        """Width of the centred moving average used for settling (0.5 s) [s]."""

    # (optional) settle_band_abs: an absolute band [m; rad for yaw] instead, when not None;
    # bound_tilt_rad: the tilt the minimum-time bound of a step allows (bounds.min_step_time)


# --------------------------------------------------------------------------------------------------
# small helpers


def _f(x: Any) -> float | None:
    """Plain float, or None when not finite / not available."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def _rms(a: np.ndarray) -> np.ndarray:
    """Per-column RMS of an (N, k) array; NaN for N = 0."""
    if a.shape[0] == 0:
        return np.full(a.shape[1:], np.nan)
    return np.sqrt(np.mean(np.square(a), axis=0))


def _per_axis(values: np.ndarray, names: Sequence[str]) -> dict[str, float | None]:
    return {n: _f(v) for n, v in zip(names, np.broadcast_to(values, (len(names),)))}


def _trapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Trapezoid integral of ``y`` (N, k) over ``t`` (N,), per column."""
    if len(t) < 2:
        return np.zeros(y.shape[1:])
    dt = np.diff(t)
    return np.sum(0.5 * (y[1:] + y[:-1]) * dt[:, None], axis=0)


def moving_mean(t: np.ndarray, y: np.ndarray, width: float) -> np.ndarray:
    """Centred moving average of ``y`` over ``[t - width/2, t + width/2]`` (docs/design.md §13 settling).

    ``t`` is increasing (N,), ``y`` is (N,) or (N, k). At the ends the window is truncated to the
    samples that exist (no padding), so the average never mixes in data from outside ``t``.
    Works for non-uniform sampling; O(N log N).
    """
    y = np.asarray(y, dtype=float)
    n = len(t)
    if n == 0 or width <= 0.0:
        return y.copy()
    lo = np.searchsorted(t, t - 0.5 * width, side="left")
    hi = np.searchsorted(t, t + 0.5 * width, side="right")
    cs = np.concatenate([np.zeros((1, *y.shape[1:])), np.cumsum(y, axis=0)], axis=0)
    cnt = (hi - lo).astype(float)
    if y.ndim > 1:
        cnt = cnt[:, None]
    return (cs[hi] - cs[lo]) / cnt


def moving_rms(t: np.ndarray, y: np.ndarray, width: float) -> np.ndarray:
    """Centred moving RMS, same window as :func:`moving_mean` (docs/design.md §13 observer convergence)."""
    return np.sqrt(np.maximum(moving_mean(t, np.square(y), width), 0.0))


def _last_crossing(t: np.ndarray, g: np.ndarray, level: float) -> tuple[float, bool]:
    """Where a non-negative signal ``g`` last crosses ``level``.

    Returns ``(time, inside_at_end)``. If ``g`` ends inside (``g <= level``): the time at which it
    entered the band for good (linear interpolation between the last outside sample and the next;
    ``t[0]`` if it never was outside). If it ends outside: the time of the last inside->outside
    crossing (interpolated), or ``t[-1]`` if it was never inside.
    """
    outside = g > level
    if not outside[-1]:
        idx = np.flatnonzero(outside)
        if idx.size == 0:
            return float(t[0]), True
        k = int(idx[-1])  # last outside sample; k + 1 is inside
        return _interp_cross(t, g, level, k), True
    idx = np.flatnonzero(~outside)
    if idx.size == 0:
        return float(t[-1]), False
    k = int(idx[-1])  # last inside sample; k + 1 is outside
    return _interp_cross(t, g, level, k), False


def _interp_cross(t: np.ndarray, g: np.ndarray, level: float, k: int) -> float:
    g0, g1 = float(g[k]), float(g[k + 1])
    if g1 == g0:
        return float(t[k + 1])
    s = min(max((level - g0) / (g1 - g0), 0.0), 1.0)
    return float(t[k] + s * (t[k + 1] - t[k]))


# --------------------------------------------------------------------------------------------------
# metric groups


def _tracking(t: np.ndarray, e: np.ndarray, t_from: float, window: tuple[float, float]) -> dict:
    """RMSE, IAE, window RMSE / max / mean of the tracking error (docs/design.md §13 bullets 1-2)."""
    m_from = t >= t_from
    t0, t1 = window
    m_win = (t >= t0) & (t < t1)
    e_from, e_win = e[m_from], e[m_win]
    nan4 = np.full(4, np.nan)
    has_win = e_win.shape[0] > 0
    return {
        "rmse": _per_axis(_rms(e_from), AXES),
        "rmse_window": _per_axis(_rms(e_win), AXES),
        "iae": _per_axis(_trapz(np.abs(e_from), t[m_from]) if e_from.shape[0] else nan4, AXES),
        "max_abs_window": _per_axis(np.max(np.abs(e_win), axis=0) if has_win else nan4, AXES),
        "mean_error_window": _per_axis(np.mean(e_win, axis=0) if has_win else nan4, AXES),
    }


def _reference(flog: FlightLog) -> np.ndarray:
    ref = np.empty((len(flog.t), 4))
    ref[:, :3] = flog.pos_ref
    ref[:, 3] = flog.yaw_ref
    return ref


def _empty_axis(size: float | None) -> dict:
    return {"size": _f(size), "overshoot_pct": None, "settling_s": None, "settled": None}


def _steps(flog: FlightLog, e: np.ndarray, step_times: Sequence[float], band: float, smooth_s: float,
           band_abs: float | None = None, tilt: float | None = None) -> list:
    """Overshoot and settling per reference step and axis (docs/design.md §13 bullet 3).

    Segment of a step: ``ts <= t < next step`` (or the end of the log). Size: reference at the last
    sample of the segment minus reference at the last sample before ``ts`` (yaw difference wrapped).
    Overshoot: ``max(sign(size) * e) / |size| * 100`` on the raw error, clipped at 0. Settling: on the
    centred moving average of the error within the segment (width ``smooth_s``), see
    :func:`_last_crossing` with ``level = band * |size|`` (or ``band_abs``), reported relative to ``ts``.
    """
    t = flog.t
    ref = _reference(flog)
    times = sorted(float(s) for s in step_times)
    out = []
    for i, ts in enumerate(times):
        t_next = times[i + 1] if i + 1 < len(times) else math.inf
        i0 = int(np.searchsorted(t, ts, side="left"))  # first sample of the segment
        i1 = int(np.searchsorted(t, t_next, side="left"))  # one past its last sample
        axes: dict[str, dict] = {}
        if i0 == 0 or i1 - i0 < 2:
            log.debug("step at %.3f s: not inside the log, skipped", ts)
            out.append({"t": ts, "axes": {a: _empty_axis(None) for a in AXES}, "pos": None})
            continue
        size = ref[i1 - 1] - ref[i0 - 1]
        size[3] = float(wrap_pi(size[3]))
        ts_seg = t[i0:i1]
        e_seg = e[i0:i1]
        e_smooth = moving_mean(ts_seg, e_seg, smooth_s)
        for k, a in enumerate(AXES):
            s = float(size[k])
            if not math.isfinite(s) or abs(s) < MIN_STEP:
                axes[a] = _empty_axis(s)
                continue
            excursion = np.max(math.copysign(1.0, s) * e_seg[:, k])
            overshoot = max(float(excursion), 0.0) / abs(s) * 100.0
            level = band * abs(s) if band_abs is None else band_abs
            t_cross, settled = _last_crossing(ts_seg, np.abs(e_smooth[:, k]), level)
            axes[a] = {
                "size": s,
                "overshoot_pct": _f(overshoot),
                "settling_s": _f(t_cross - ts),
                "settled": bool(settled),
            }
        out.append({"t": ts, "axes": axes, "pos": _pos_step(flog, ref, i0, i1, ts, band, band_abs, tilt)})
    return out


def _pos_step(flog: FlightLog, ref: np.ndarray, i0: int, i1: int, ts: float, band: float,
              band_abs: float | None, tilt: float | None) -> dict | None:
    """The position step as a whole (:mod:`fxt_offboard.analysis.bounds`, docs/design.md §13.7):
    its size, the airframe's minimum time, the raw-error settling and overshoot, and their ratio."""
    d = ref[i1 - 1, :3] - ref[i0 - 1, :3]
    size = float(np.linalg.norm(d))
    if not math.isfinite(size) or size < MIN_STEP:
        return None
    m = flog.meta
    g = m.extra.get("gravity")  # (a record that does not say its gravity gets no bound)
    t_min = None
    if g is not None and m.hover_omega > 0.0:
        t_lo, t_hi = airframe_thrust_limits(m.mass, float(g), m.hover_omega, m.omega_min, m.omega_max)
        t_min = min_step_time(d, m.mass, float(g), t_lo, t_hi, tilt)
    level = band * size if band_abs is None else band_abs
    t_settle, settled, over = raw_step(flog.t[i0:i1], flog.pos[i0:i1], ref[i1 - 1, :3], d, ts, level)
    return {"size_m": size, "t_min_s": _f(t_min), "settling_raw_s": _f(t_settle), "settled_raw": settled,
            "overshoot_raw_pct": _f(over),
            "ratio": _f(t_settle / t_min) if settled and t_min else None}


def _attitude(flog: FlightLog, t_from: float) -> dict:
    """RMSE of ``euler - euler_des`` over t >= t_from, yaw wrapped (docs/design.md §13 bullet 4)."""
    m = flog.t >= t_from
    d = flog.euler[m] - flog.euler_des[m]
    d[:, 2] = wrap_pi(d[:, 2])
    return _per_axis(_rms(d), ATT_AXES)


def _effort(flog: FlightLog, t_from: float) -> dict:
    """Rotor effort over t >= t_from (docs/design.md §13 bullet 5), from the rotor *commands*.

    ``rotor_rms_dev``: RMS over all rotors and ticks of ``rotor_cmd - hover_omega`` [rad/s];
    ``mean_abs_domega_dt``: mean over rotors and tick intervals of ``|diff(rotor_cmd)| / diff(t)``
    [rad/s^2]; ``saturation_frac``: fraction of rotor samples at a rotor limit (the "sat" column of
    docs/paper_steps-*.md); ``saturated_ticks_frac``: fraction of ticks in which the allocation clipped
    anything (a rotor or the yaw demand, ``saturated == 1``).
    """
    m = flog.t >= t_from
    w = flog.rotor_cmd[m]
    t = flog.t[m]
    if w.shape[0] == 0:
        return {"rotor_rms_dev": None, "mean_abs_domega_dt": None, "saturation_frac": None,
                "saturated_ticks_frac": None}
    dev = float(np.sqrt(np.mean(np.square(w - flog.meta.hover_omega))))
    rate = None
    if w.shape[0] > 1:
        dt = np.diff(t)
        ok = dt > 0
        if np.any(ok):
            rate = float(np.mean(np.abs(np.diff(w, axis=0)[ok]) / dt[ok, None]))
    span = flog.meta.omega_max - flog.meta.omega_min
    tol = 1e-9 * span
    at_limit = (w <= flog.meta.omega_min + tol) | (w >= flog.meta.omega_max - tol)
    sat = float(np.mean(flog.saturated[m] >= 0.5))
    return {"rotor_rms_dev": _f(dev), "mean_abs_domega_dt": _f(rate), "saturation_frac": _f(float(np.mean(at_limit))),
            "saturated_ticks_frac": _f(sat)}


def _no_convergence(onset: float | None, until: float | None, names: Sequence[str]) -> dict:
    """The convergence block when there is no onset or no data after it: all ``None``."""
    return {
        "onset_s": _f(onset),
        "until_s": _f(until),
        "amplitude": dict.fromkeys(names),
        "convergence_s": dict.fromkeys(names),
        "convergence_s_bands": {key: dict.fromkeys(names) for key, _ in CONVERGENCE_BANDS},
    }


def _convergence(t: np.ndarray, err: np.ndarray, d_true: np.ndarray, onset: float, until: float,
                 names: Sequence[str]) -> dict:
    """Observer convergence times after ``onset`` per axis and band (docs/design.md §13 bullet 6).

    Evaluated on the interval ``onset <= t < until`` (``until``: the next event that changes the
    conditions, see :func:`_observer_one`). Amplitude per axis: ``max |d_true|`` on the interval. The
    centred 0.5 s moving RMS of the estimation error (interval samples only) is compared with
    ``band * amplitude``; the convergence time is the last crossing of that level minus the onset,
    ``None`` when the moving RMS is still above it at the end of the interval (never converges) or
    the axis has no disturbance.
    """
    m = (t >= onset) & (t < until)
    tt, ee, dd = t[m], err[m], d_true[m]
    if tt.size < 2:
        return _no_convergence(onset, until if math.isfinite(until) else None, names)
    amp = np.max(np.abs(dd), axis=0)
    mrms = moving_rms(tt, ee, OBSERVER_RMS_WINDOW_S)

    def conv(frac: float) -> dict[str, float | None]:
        res: dict[str, float | None] = {}
        for k, n in enumerate(names):
            if not math.isfinite(amp[k]) or amp[k] < MIN_AMPLITUDE or not np.all(np.isfinite(mrms[:, k])):
                res[n] = None
                continue
            t_cross, inside = _last_crossing(tt, mrms[:, k], frac * float(amp[k]))
            res[n] = _f(t_cross - onset) if inside else None
        return res

    return {
        "onset_s": float(onset),
        "until_s": float(min(until, tt[-1])),
        "amplitude": _per_axis(amp, names),
        "convergence_s": conv(CONVERGENCE_BAND),
        "convergence_s_bands": {key: conv(frac) for key, frac in CONVERGENCE_BANDS},
    }


# mean square of d_true below which an axis counts as undisturbed (RMS 1e-6 m/s^2 or rad/s^2: the
# numerical floor of the truth computation), so no ratio is formed against rounding noise
_NO_DISTURBANCE_MS = 1e-12


def _observer_one(flog: FlightLog, kind: str, window: tuple[float, float],
                  step_times: Sequence[float]) -> dict | None:
    """One observer (``kind`` = "trans" or "rot"); ``None`` when its estimate is all NaN.

    ``rel_rms_error_window``: per axis ``RMS(d_hat - d_true) / RMS(d_true)`` over the window, and
    ``all`` = ``sqrt(sum_axes MS(err) / sum_axes MS(d_true))`` (ratio of vector RMS norms); rows with a
    non-finite estimate are ignored. Convergence: :func:`_convergence` from the onset
    ``meta.extra["onset_<kind>"]`` (all ``None`` when the log carries no onset) until the first later
    event: the other observer's onset or a reference step (docs/design.md §12: the moment at 10 s is judged
    until the force comes on at 15 s, the force until the 40 s step), else the end of the log.
    """
    d_hat = getattr(flog, f"d_hat_{kind}")
    d_true = getattr(flog, f"d_true_{kind}")
    if d_hat.size == 0 or np.all(np.isnan(d_hat)):
        return None
    names = TRANS_AXES if kind == "trans" else ATT_AXES
    t = flog.t
    err = d_hat - d_true
    t0, t1 = window
    m = (t >= t0) & (t < t1) & np.all(np.isfinite(err), axis=1)
    rel: dict[str, float | None] = dict.fromkeys(names)
    rel["all"] = None
    if np.any(m):
        ms_err = np.mean(np.square(err[m]), axis=0)
        ms_true = np.mean(np.square(d_true[m]), axis=0)
        for k, n in enumerate(names):
            rel[n] = _f(math.sqrt(ms_err[k] / ms_true[k])) if ms_true[k] > _NO_DISTURBANCE_MS else None
        tot = float(np.sum(ms_true))
        rel["all"] = _f(math.sqrt(float(np.sum(ms_err)) / tot)) if tot > _NO_DISTURBANCE_MS else None
    onset = flog.meta.extra.get(f"onset_{kind}")
    if onset is None:
        conv = _no_convergence(None, None, names)
    else:
        onset = float(onset)
        other = flog.meta.extra.get("onset_rot" if kind == "trans" else "onset_trans")
        events = [float(e) for e in (other, *step_times) if e is not None and float(e) > onset]
        fin = np.all(np.isfinite(err), axis=1)
        conv = _convergence(t[fin], err[fin], d_true[fin], onset, min(events, default=math.inf), names)
    return {"rel_rms_error_window": rel, **conv}


def _observer(flog: FlightLog, window: tuple[float, float], step_times: Sequence[float]) -> dict | None:
    """Both observers (docs/design.md §13 bullet 6); ``None`` for a controller without any (all-NaN d_hat)."""
    trans = _observer_one(flog, "trans", window, step_times)
    rot = _observer_one(flog, "rot", window, step_times)
    if trans is None and rot is None:
        return None
    return {"trans": trans, "rot": rot, "t_ob_bound": _f(flog.meta.t_ob_bound)}


# --------------------------------------------------------------------------------------------------


def compute_metrics(log: FlightLog, windows: MetricWindows) -> dict:
    """All metrics of docs/design.md §13 for one flight, as a JSON-serializable dict (see docs/json-schema.md).

    Keys: ``controller``, ``profile``, ``params`` (the windows used), ``rmse``, ``rmse_window``,
    ``iae``, ``max_abs_window``, ``mean_error_window`` (each ``{x, y, z, yaw}``), ``steps``,
    ``attitude_rmse`` (``{roll, pitch, yaw}``), ``effort``, ``observer`` and ``timing``.
    """
    flog = log
    t_from = float(windows.t_from)
    window = (float(windows.window[0]), float(windows.window[1]))
    step_times = tuple(float(s) for s in windows.step_times or ())
    band = float(windows.settle_band)
    band_abs = getattr(windows, "settle_band_abs", None)
    tilt = getattr(windows, "bound_tilt_rad", None)
    smooth_s = float(windows.smooth_s)
    t = flog.t
    e = flog.pos_error()

    out: dict[str, Any] = {
        "controller": flog.meta.controller,
        "profile": flog.meta.profile,
        "params": {
            "t_from": t_from,
            "window": [window[0], window[1]],
            "step_times": list(step_times),
            "settle_band": band,
            "smooth_s": smooth_s,
            **({"settle_band_abs": float(band_abs)} if band_abs is not None else {}),
            **({"bound_tilt_rad": float(tilt)} if tilt is not None else {}),
        },
    }
    out.update(_tracking(t, e, t_from, window))
    out["steps"] = _steps(flog, e, step_times, band, smooth_s, band_abs, tilt)
    out["attitude_rmse"] = _attitude(flog, t_from)
    out["effort"] = _effort(flog, t_from)
    out["observer"] = _observer(flog, window, step_times)
    wall = _f(flog.meta.wall_time)
    sim = float(flog.duration)
    out["timing"] = {
        "wall_time_s": wall,
        "sim_time_s": sim,
        "real_time_factor": _f(sim / wall) if wall else None,
    }
    return out


def period_jitter(periods: Sequence[float], nominal: float) -> dict:
    """Timing of a real-time loop: mean period and the p99 / max absolute deviation from ``nominal``
    (milliseconds)."""
    p = np.asarray(periods, dtype=float)
    if p.size == 0:
        return {"n": 0, "mean_ms": None, "p99_dev_ms": None, "max_dev_ms": None}
    dev = np.abs(p - nominal) * 1e3
    return {"n": int(p.size), "mean_ms": float(p.mean() * 1e3), "p99_dev_ms": float(np.percentile(dev, 99)),
            "max_dev_ms": float(dev.max())}
