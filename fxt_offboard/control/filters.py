"""Filters of the cascade: the fixed-time command filter (3.4)/(3.49), the attitude reference
prefilter (docs/design.md §5) and the optional first-order Q-filter (docs/design.md §7.5).

Each law is one function on a state array (three axes), compiled into the controller core and
plain Python when called from Python; the classes hold a state for use on their own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

import numpy as np

from fxt_offboard.base.arrays import FloatBuf, Floats
from fxt_offboard.base.compiled import jitable
from fxt_offboard.base.rotations import wrap_pi
from fxt_offboard.control.sig import power

__all__ = ["FxtCommandFilter", "AttitudePrefilter", "LowPass3", "fxt_filter_step", "prefilter_step",
           "lowpass_step"]

Vec3 = tuple[float, float, float]


@jitable
def fxt_filter_step(x: FloatBuf, init: FloatBuf, inv_sigma: Floats, a: float, b: float, clamp: bool, target: Floats,
                    dt: float, out: FloatBuf, rate: FloatBuf, err: FloatBuf) -> None:
    """Fixed-time command filter (3.4) / (3.49), per axis:

    ``y = x_d - x*``, ``x_d_dot = -(1/sigma) [sig^a(y) + sig^b(y)]``, ``x_d(0) = x*(0)``.

    Writes ``x_d[k]`` into ``out`` and ``x_d_dot[k]`` into ``rate``, then advances ``x`` by ``dt``
    (explicit Euler). ``x_d_dot`` is the filter's own right-hand side, never a numerical
    derivative. With ``clamp`` (docs/design.md §11, default) the rate is limited to ``|y|/dt`` so
    one step never overshoots the target, which removes the sub-linear term's period-2 chatter and
    the super-linear term's Euler instability. ``init[0] == 0`` starts the state at the target.
    """
    if init[0] == 0.0:
        x[0], x[1], x[2] = target[0], target[1], target[2]
        init[0] = 1.0
    for i in range(3):
        out[i] = x[i]
        rate[i] = 0.0
    for i in range(3):
        y = x[i] - target[i]
        if y == 0.0:
            continue
        ay = abs(y)
        f = -math.copysign(power(ay, a, err) + power(ay, b, err), y) * inv_sigma[i]
        if clamp:
            lim = ay / dt
            if f > lim:
                f = lim
            elif f < -lim:
                f = -lim
        rate[i] = f
        x[i] += dt * f


@jitable
def prefilter_step(eta: FloatBuf, rate: FloatBuf, init: FloatBuf, w: float, eta_c: Floats, dt: float, out: FloatBuf,
                   out_rate: FloatBuf) -> None:
    """Critically damped 2nd-order prefilter on the attitude command eta_c (docs/design.md §5,
    deviation D19): ``eta_f_dd = w_f^2 (eta_c - eta_f) - 2 w_f eta_f_dot`` (yaw difference wrapped),
    semi-implicit Euler; ``eta_d = eta_f``, ``eta_d_dot = eta_f_dot`` (before the advance).
    ``w_f = 0`` disables it (``eta_d = eta_c``, ``eta_d_dot = 0``: the paper as printed)."""
    if w == 0.0:
        for i in range(3):
            out[i] = eta_c[i]
            out_rate[i] = 0.0
        return
    if init[0] == 0.0:
        eta[0], eta[1], eta[2] = eta_c[0], eta_c[1], eta_c[2]
        rate[0] = rate[1] = rate[2] = 0.0
        init[0] = 1.0
    for i in range(3):
        out[i] = eta[i]
        out_rate[i] = rate[i]
    w2 = w * w
    for i in range(3):
        err = eta_c[i] - eta[i]
        if i == 2:
            err = wrap_pi(err)
        acc = w2 * err - 2.0 * w * rate[i]
        rate[i] += dt * acc
        eta[i] += dt * rate[i]
    eta[2] = wrap_pi(eta[2])


@jitable
def lowpass_step(y: FloatBuf, tau: float, x: Floats, dt: float, out: FloatBuf) -> None:
    """First-order low-pass (the Q-filter of docs/design.md §7.5), exact discretization; tau = 0 passes through."""
    if tau == 0.0:
        for i in range(3):
            out[i] = x[i]
        return
    k = 1.0 - math.exp(-dt / tau)
    for i in range(3):
        y[i] += k * (x[i] - y[i])
        out[i] = y[i]


class FxtCommandFilter:
    """The fixed-time command filter (3.4) / (3.49), :func:`fxt_filter_step` with its own state (three axes)."""

    def __init__(self, sigma: Sequence[float], a: float = 0.6, b: float = 5.0 / 3.0, clamp: bool = True):
        if len(sigma) != 3 or not all(s > 0.0 for s in sigma):
            raise ValueError("sigma must hold 3 positive time constants")
        self.inv_sigma = np.array([1.0 / s for s in sigma])
        self.a, self.b, self.clamp = float(a), float(b), bool(clamp)
        self._x, self._init = np.zeros(3), np.zeros(1)
        self._out, self._rate, self._err = np.zeros(3), np.zeros(3), np.zeros(1)

    @property
    def x(self) -> list[float] | None:
        """The filter state x_d (None before the first step)."""
        return self._x.tolist() if self._init[0] else None

    def reset(self) -> None:
        self._init[0] = 0.0

    def step(self, target: Vec3, dt: float) -> tuple[Vec3, Vec3]:
        """Output ``(x_d[k], x_d_dot[k])`` for the current target, then advance the state by dt."""
        fxt_filter_step(self._x, self._init, self.inv_sigma, self.a, self.b, self.clamp, target, dt, self._out,
                        self._rate, self._err)
        return cast(Vec3, tuple(self._out.tolist())), cast(Vec3, tuple(self._rate.tolist()))


class AttitudePrefilter:
    """:func:`prefilter_step` with its own state."""

    def __init__(self, w_f: float):
        if not w_f >= 0.0:
            raise ValueError("w_f must be >= 0")
        self.w_f = float(w_f)
        self._eta, self._rate, self._init = np.zeros(3), np.zeros(3), np.zeros(1)
        self._out, self._out_rate = np.zeros(3), np.zeros(3)

    def reset(self) -> None:
        self._init[0] = 0.0

    def step(self, eta_c: Vec3, dt: float) -> tuple[Vec3, Vec3]:
        """Output ``(eta_d[k], eta_d_dot[k])``, then advance."""
        prefilter_step(self._eta, self._rate, self._init, self.w_f, eta_c, dt, self._out, self._out_rate)
        return cast(Vec3, tuple(self._out.tolist())), cast(Vec3, tuple(self._out_rate.tolist()))


class LowPass3:
    """:func:`lowpass_step` with its own state (starts at zero)."""

    def __init__(self, tau: float):
        if not tau >= 0.0:
            raise ValueError("tau must be >= 0")
        self.tau = float(tau)
        self.y = np.zeros(3)
        self._out = np.zeros(3)

    def reset(self) -> None:
        self.y[:] = 0.0

    def step(self, x: Vec3, dt: float) -> Vec3:
        lowpass_step(self.y, self.tau, x, dt, self._out)
        return cast(Vec3, tuple(self._out.tolist()))
