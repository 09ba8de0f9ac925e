"""Disturbance observers: the adaptive fixed-time disturbance observer AFxTDO ((3.7)-(3.10),
(3.52)-(3.55), docs/design.md §7) and the linear extended-state observer of the ESOBC baseline
(docs/design.md §9).

Both are three independent scalar channels driven by a *known model* acceleration (what the
plant would do without disturbance, computed by the controller from the applied inputs) and
the measured rate (velocity, or Euler-angle rates). Each law is a pair of functions on a state
array (estimate, update), compiled into the controller core and plain Python when called from
Python; the classes hold a state for use on their own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from fxt_offboard.base.arrays import F64, FloatBuf, Floats
from fxt_offboard.base.compiled import jitable
from fxt_offboard.base.rotations import wrap_pi
from fxt_offboard.control.sig import power

__all__ = ["AfxtdoGains", "afxtdo_gains", "settling_bound", "Afxtdo", "Eso", "eso_betas", "afxtdo_estimate",
           "afxtdo_update", "eso_estimate", "eso_update", "AFX_COLS"]

Vec3 = tuple[float, float, float]


# per-axis AFxTDO constants, one row each: L1, L2, eps, r0, kappa1, r1, adaptation exponent q/p
AFX_COLS = 7


@dataclass(frozen=True)
class AfxtdoGains:
    """Injection gains L1 (sub-linear), L2 (super-linear), adaptation r0, r1, leakage kappa1, exponent."""

    l1: float
    l2: float
    r0: float
    r1: float
    kappa1: float
    adapt_exp: float
    eps: float

    def row(self) -> tuple[float, ...]:
        """The constants as one row of the compiled observer's gain table (``AFX_COLS``)."""
        return (self.l1, self.l2, self.eps, self.r0, self.kappa1, self.r1, self.adapt_exp)


def afxtdo_gains(kappa1: float, kappa2: float, r0: float, p: int, q: int, formula: str = "fixed",
                 eps: float = 0.01, l1: float | None = None, l2: float | None = None,
                 r1: float | None = None) -> AfxtdoGains:
    """Observer gains from (3.9)/(3.10), and (3.54)/(3.55) with the rotational gains (docs/design.md §7.2).

    ``formula="fixed"`` (default, deviations D2, D4): ``L1 = k1 (1/2)^m``, ``L2 = k2 6^((q-p)/2p) (1/2)^n``,
    ``r1 = k2 (p+q)/q 2^-n r0^((p-q)/2p)``, with ``m = (p+q)/2q``, ``n = (p+q)/2p``.
    ``formula="paper"``: the printed ``6^(2p/(p-q))`` and ``2^n r0^((q-p)/2p)``. The adaptive term is
    ``h^(q/p)`` in both (deviation D3 is unconditional, docs/design.md §7.2). Explicit ``l1``, ``l2``, ``r1``
    override the formulas.
    """
    if not (0 < p < q):
        raise ValueError("need integers 0 < p < q (docs/design.md, deviation D1)")
    m = (p + q) / (2 * q)
    n = (p + q) / (2 * p)
    if formula == "fixed":
        L1 = kappa1 * 0.5**m
        L2 = kappa2 * 6.0 ** ((q - p) / (2 * p)) * 0.5**n
        R1 = kappa2 * (p + q) / q * 2.0 ** (-n) * r0 ** ((p - q) / (2 * p))
    elif formula == "paper":
        L1 = kappa1 * 0.5**m
        L2 = kappa2 * 6.0 ** (2 * p / (p - q)) * 0.5**n
        R1 = kappa2 * (p + q) / q * 2.0**n * r0 ** ((q - p) / (2 * p))
    else:
        raise ValueError("formula must be 'fixed' or 'paper'")
    return AfxtdoGains(
        l1=L1 if l1 is None else l1,
        l2=L2 if l2 is None else l2,
        r0=r0,
        r1=R1 if r1 is None else r1,
        kappa1=kappa1,
        adapt_exp=q / p,
        eps=eps,
    )


def settling_bound(kappa1: float, kappa2: float, p: int, q: int, rho0: float = 1.0) -> float:
    """Fixed-time bound (3.21): ``T_ob <= 2q/(k1 rho0 (q-p)) + 2p/(k2 rho0 (q-p))`` [s] (deviation D5,
    docs/design.md §7.3); (3.56) with the rotational gains.

    rho0 in (0, 1) comes from Lemma 1; rho0 -> 1 gives the smallest bound (5.83 s with Table 1).
    """
    return (2 * q / (kappa1 * (q - p)) + 2 * p / (kappa2 * (q - p))) / rho0


@jitable
def afxtdo_estimate(s_hat: FloatBuf, h_hat: FloatBuf, d_hat: FloatBuf, init: FloatBuf, gains: F64, a: float, b: float,
                    s: Floats, err: FloatBuf) -> None:
    """``d_hat[k]`` of the adaptive fixed-time disturbance observer (3.7) / (3.52) (docs/design.md §7.1), algebraic
    in the current measured rate ``s`` (docs/design.md §11 step 3/5); into ``d_hat``:

    ``s_tilde = s - s_hat``, ``d_hat = L1 sig^a(s_tilde) + L2 sig^b(s_tilde) + h_hat S_eps(s_tilde)``.

    ``init[0] == 0`` starts ``s_hat`` at ``s`` (and ``h_hat`` at 0).
    """
    if init[0] == 0.0:
        for i in range(3):
            s_hat[i] = s[i]
            h_hat[i] = 0.0
        init[0] = 1.0
    for i in range(3):
        e = s[i] - s_hat[i]
        d_hat[i] = 0.0
        if e != 0.0:
            l1, l2, eps = gains[i, 0], gains[i, 1], gains[i, 2]
            ae = abs(e)
            sgn = math.tanh(e / eps) if eps > 0.0 else math.copysign(1.0, e)
            d_hat[i] = math.copysign(l1 * power(ae, a, err) + l2 * power(ae, b, err), e) + h_hat[i] * sgn


@jitable
def afxtdo_update(s_hat: FloatBuf, h_hat: FloatBuf, d_hat: Floats, gains: F64, s: Floats, model: Floats, dt: float,
                  err: FloatBuf) -> None:
    """Advance the AFxTDO by explicit Euler with the known model acceleration and the last ``d_hat``
    ((3.7)-(3.10), (3.52)-(3.55)): ``s_hat_dot = model + d_hat``,
    ``h_hat_dot = r0 |s_tilde| - kappa1 h_hat - r1 h_hat^(q/p)``, ``h_hat >= 0``."""
    for i in range(3):
        r0, kappa1, r1, expo = gains[i, 3], gains[i, 4], gains[i, 5], gains[i, 6]
        e = s[i] - s_hat[i]
        s_hat[i] += dt * (model[i] + d_hat[i])
        h = h_hat[i]
        h += dt * (r0 * abs(e) - kappa1 * h - r1 * power(h, expo, err))
        h_hat[i] = h if h > 0.0 else 0.0


@jitable
def eso_estimate(z: F64, init: FloatBuf, y: Floats, rate: Floats, d_hat: FloatBuf) -> None:
    """``d_hat = z3`` of the third-order linear extended-state observer (docs/design.md §9); ``init[0]
    == 0`` starts it at z1 = y, z2 = the measured rate, z3 = 0 (``z``: 3 axes x (z1, z2, z3))."""
    if init[0] == 0.0:
        for i in range(3):
            z[i, 0], z[i, 1], z[i, 2] = y[i], rate[i], 0.0
        init[0] = 1.0
    for i in range(3):
        d_hat[i] = z[i, 2]


@jitable
def eso_update(z: F64, betas: F64, wrap_last: bool, y: Floats, model: Floats, dt: float) -> None:
    """``eps = z1 - y``; ``z1' = z2 - b1 eps``; ``z2' = z3 + model - b2 eps``; ``z3' = -b3 eps``
    (explicit Euler; ``wrap_last`` wraps the yaw output error and estimate)."""
    for i in range(3):
        z1, z2, z3 = z[i, 0], z[i, 1], z[i, 2]
        b1, b2, b3 = betas[i, 0], betas[i, 1], betas[i, 2]
        e = z1 - y[i]
        if i == 2 and wrap_last:
            e = wrap_pi(e)
        z[i, 0] = z1 + dt * (z2 - b1 * e)
        z[i, 1] = z2 + dt * (z3 + model[i] - b2 * e)
        z[i, 2] = z3 - dt * b3 * e
        if i == 2 and wrap_last:
            z[i, 0] = wrap_pi(z[i, 0])


class Afxtdo:
    """The AFxTDO (:func:`afxtdo_estimate`, :func:`afxtdo_update`) with its own state.

    Translational use: s = v, model = (T_app/m) R e3 - g e3 ((3.7)-(3.10)); rotational: s = eta_dot,
    model = tau_n_app - Cn ((3.52)-(3.55)).
    """

    def __init__(self, gains: Sequence[AfxtdoGains], a: float = 0.6, b: float = 5.0 / 3.0):
        if len(gains) != 3:
            raise ValueError("one gain set per axis")
        self.gains = tuple(gains)
        self.a, self.b = float(a), float(b)
        self._g = np.array([g.row() for g in self.gains])
        self._s_hat, self._h_hat, self._d_hat = np.zeros(3), np.zeros(3), np.zeros(3)
        self._init, self._err = np.zeros(1), np.zeros(1)

    @property
    def s_hat(self) -> list[float] | None:
        return self._s_hat.tolist() if self._init[0] else None

    @property
    def h_hat(self) -> list[float]:
        return self._h_hat.tolist()

    @h_hat.setter
    def h_hat(self, value: Sequence[float]) -> None:
        self._h_hat[:] = value

    def reset(self) -> None:
        self._init[0] = 0.0
        self._h_hat[:] = 0.0
        self._d_hat[:] = 0.0

    def estimate(self, s: Vec3) -> Vec3:
        afxtdo_estimate(self._s_hat, self._h_hat, self._d_hat, self._init, self._g, self.a, self.b, s, self._err)
        return cast(Vec3, tuple(self._d_hat.tolist()))

    def update(self, s: Vec3, model: Vec3, dt: float) -> None:
        if not self._init[0]:
            self.estimate(s)
        afxtdo_update(self._s_hat, self._h_hat, self._d_hat, self._g, s, model, dt, self._err)


def eso_betas(mode: str, w_o: float, poles: Sequence[float] = (2.0, 5.0, 10.0),
              literal: Sequence[float] = (2.0, 5.0, 10.0)) -> Vec3:
    """ESO gains (beta1, beta2, beta3) (docs/design.md §9, deviation D14).

    ``bandwidth``: ``(3 w_o, 3 w_o^2, w_o^3)`` (triple pole at -w_o); ``poles``: the characteristic
    polynomial of poles at ``-poles``; ``literal``: Table 1's (2, 5, 10), marginally stable.
    """
    if mode == "bandwidth":
        return (3.0 * w_o, 3.0 * w_o * w_o, w_o**3)
    if mode == "poles":
        p1, p2, p3 = poles
        return (p1 + p2 + p3, p1 * p2 + p1 * p3 + p2 * p3, p1 * p2 * p3)
    if mode == "literal":
        return (float(literal[0]), float(literal[1]), float(literal[2]))
    raise ValueError("eso mode must be 'bandwidth', 'poles' or 'literal'")


class Eso:
    """The ESO (:func:`eso_estimate`, :func:`eso_update`) with its own state."""

    def __init__(self, betas: Sequence[Vec3], wrap_last: bool = False):
        if len(betas) != 3:
            raise ValueError("one beta triple per axis")
        self.betas = tuple(tuple(b) for b in betas)
        self.wrap_last = bool(wrap_last)
        self._b = np.array(self.betas, dtype=np.float64)
        self._z, self._init, self._d = np.zeros((3, 3)), np.zeros(1), np.zeros(3)

    @property
    def z(self) -> list[list[float]] | None:
        return self._z.tolist() if self._init[0] else None

    def reset(self) -> None:
        self._init[0] = 0.0

    def estimate(self, y: Vec3, rate: Vec3) -> Vec3:
        eso_estimate(self._z, self._init, y, rate, self._d)
        return cast(Vec3, tuple(self._d.tolist()))

    def update(self, y: Vec3, rate: Vec3, model: Vec3, dt: float) -> None:
        if not self._init[0]:
            self.estimate(y, rate)
        eso_update(self._z, self._b, self.wrap_last, y, model, dt)
