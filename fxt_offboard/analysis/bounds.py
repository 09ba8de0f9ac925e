"""The physical limit of a step: the minimum time in which the airframe can move its position by a
vector ``d`` and stop there (docs/design.md §13.7), and the step's settling on the raw error.

**Bound.** The vehicle as a point mass whose thrust vector ``F`` obeys its rotor limits
``T_min <= |F| <= T_max`` (``T = 4 rho Om²`` at ``Om_min`` and ``Om_max``) and never points down
(``F_z >= 0``: no inverted flight), and, when the mission sets one (``[metrics] bound_tilt_rad``),
whose tilt from the vertical stays within a limit. Along the unit direction ``u`` of the step the largest
acceleration it can hold while keeping its path straight (``F = m (a u + g e3)``) is ``a1``, the
largest deceleration (along ``-u``) ``a2``; climbs and descents differ (a climb brakes with gravity,
a descent with thrust). The rest-to-rest minimum time over ``|d|`` with those two is bang-bang:
``t_min = sqrt(2 |d| (a1 + a2) / (a1 a2))``. It leaves out the attitude's own time to turn the
thrust, which the settling comparison covers with a constant (§13.7), and any speed limit (the
plant has none).

**Raw settling.** The last time the 3-D position error ``|p - p_ref|`` is above the band (the
mission's ``settle_band`` times ``|d|``, or ``settle_band_abs``) before the next step, with no
smoothing; settled only when the error then stays inside for at least :data:`HOLD_S` before the
segment ends (an error that keeps leaving the band until the last samples has not settled); the raw
overshoot is the largest excursion of the position past the target along ``u``,
in % of ``|d|``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["max_acceleration", "min_step_time", "airframe_thrust_limits", "raw_step", "HOLD_S"]

#: how long the raw error must stay in the band before the segment ends for the step to count as settled [s]
HOLD_S = 1.0


def airframe_thrust_limits(mass: float, gravity: float, hover_omega: float, omega_min: float,
                           omega_max: float) -> tuple[float, float]:
    """(T_min, T_max) [N] of four rotors from what a flight log records: hover holds ``m g`` at
    ``hover_omega``, and thrust goes with the speed squared."""
    w = mass * gravity / (hover_omega * hover_omega)
    return w * omega_min * omega_min, w * omega_max * omega_max


def max_acceleration(u: Sequence[float], mass: float, gravity: float, t_min: float, t_max: float,
                     tilt_max: float | None = None) -> float:
    """The largest ``a >= 0`` [m/s²] along the unit vector ``u`` (z up) with
    ``F = m (a u + g e3)``, ``T_min <= |F| <= T_max``, ``F_z >= 0`` and, with ``tilt_max`` [rad],
    ``|F_xy| <= F_z tan(tilt_max)``; 0 when none is above 0."""
    uz = float(u[2])
    g = gravity
    big, small = t_max / mass, t_min / mass
    sxy = math.sqrt(max(0.0, 1.0 - uz * uz))
    tan_t = math.tan(tilt_max) if tilt_max is not None else math.inf

    def ok(a: float) -> bool:
        fxy = a * sxy
        fz = a * uz + g
        f = math.sqrt(fxy * fxy + fz * fz)
        tilt_ok = tilt_max is None or fxy <= fz * tan_t + 1e-9
        return fz >= -1e-9 and small - 1e-9 <= f <= big + 1e-9 and tilt_ok

    disc = g * g * uz * uz + big * big - g * g
    cands = [-g * uz + math.sqrt(disc)] if disc >= 0.0 else []
    if uz < 0.0:
        cands.append(g / -uz)  # the thrust horizontal: the most a descent can gain
    r2 = small * small - g * g * (1.0 - uz * uz)
    if r2 > 0.0:
        cands.append(-g * uz - math.sqrt(r2))  # the least thrust, on the way down
    if tilt_max is not None and sxy - uz * tan_t > 0.0:
        cands.append(g * tan_t / (sxy - uz * tan_t))  # the thrust at the tilt limit
    good = [a for a in cands if a > 0.0 and ok(a)]
    return max(good) if good else 0.0


def min_step_time(d: Sequence[float], mass: float, gravity: float, t_min: float, t_max: float,
                  tilt_max: float | None = None) -> float | None:
    """The rest-to-rest minimum time [s] of the step ``d`` [m] (module docstring); None for no step
    or one the airframe cannot accelerate or stop along."""
    n = math.sqrt(sum(float(x) * float(x) for x in d))
    if not math.isfinite(n) or n <= 0.0:
        return None
    u = [float(x) / n for x in d]
    a1 = max_acceleration(u, mass, gravity, t_min, t_max, tilt_max)
    a2 = max_acceleration([-x for x in u], mass, gravity, t_min, t_max, tilt_max)
    if a1 <= 0.0 or a2 <= 0.0:
        return None
    return math.sqrt(2.0 * n * (a1 + a2) / (a1 * a2))


def raw_step(t: np.ndarray, pos: np.ndarray, target: np.ndarray, d: np.ndarray, t_step: float,
             band_m: float) -> tuple[float, bool, float]:
    """(settling time after ``t_step`` [s], settled before the segment ends, overshoot [% of |d|])
    of one segment on the raw position error (module docstring)."""
    err = np.linalg.norm(pos - target, axis=1)
    out = np.flatnonzero(err > band_m)
    t_in = float(t[out[-1] + 1]) if out.size and out[-1] < len(t) - 1 else (float(t[0]) if not out.size else math.inf)
    settled = t_in < math.inf and float(t[-1]) - t_in >= HOLD_S - 1e-9
    t_settle = t_in - t_step if settled else float(t[-1] - t_step)
    n = float(np.linalg.norm(d))
    past = (pos - target) @ (d / n) if n > 0.0 else np.zeros(len(t))
    return t_settle, bool(settled), max(float(np.max(past)), 0.0) / n * 100.0 if n > 0.0 else 0.0
