"""The translational AFxTDO on its own (docs/design.md §7.3): the scalar plant ``s_dot = d(t)``
with a zero model, so the observer's estimate ``d_hat`` is compared with ``d`` alone, free of any
closed loop. The figures of design §7.3 and deviations D2, D3, D21 and D24 are measured here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from fxt_offboard.control.observers import Afxtdo, AfxtdoGains

__all__ = ["IsolatedRun", "isolated_afxtdo", "last_exit"]


class IsolatedRun(NamedTuple):
    t_s: np.ndarray
    d_hat: np.ndarray
    d: np.ndarray
    h_hat: np.ndarray


def isolated_afxtdo(gains: AfxtdoGains, dist: Callable[[float], float], duration_s: float,
                    dt_s: float = 1e-3) -> IsolatedRun:
    """The observer with ``gains`` on three identical channels of ``s_dot = dist(t)``, stepped at
    ``dt_s`` (the plant integrated exactly for a piecewise-smooth ``dist``, by Simpson's rule)."""
    ob = Afxtdo((gains,) * 3)
    n = int(round(duration_s / dt_s))
    s = 0.0
    ts, dh, dd, hh = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        t = k * dt_s
        est = ob.estimate((s, s, s))
        ob.update((s, s, s), (0.0, 0.0, 0.0), dt_s)
        ts[k], dh[k], dd[k], hh[k] = t, est[0], dist(t), ob.h_hat[0]
        s += dt_s * (dist(t) + 4.0 * dist(t + dt_s / 2) + dist(t + dt_s)) / 6.0
    return IsolatedRun(ts, dh, dd, hh)


def last_exit(t_s: np.ndarray, err: np.ndarray, band: float) -> float:
    """The last time ``|err|`` was outside ``band`` (0 when it never was) [s]."""
    bad = np.abs(err) > band
    return float(t_s[bad].max()) if bad.any() else 0.0
