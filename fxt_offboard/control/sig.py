"""Signed power functions of the fixed-time laws (docs/design.md §0).

``sig^c(x) = |x|^c sign(x)``; the linear-zone variant ``sig_delta^c`` replaces the sub-linear
power by its secant ``delta^(c-1) x`` inside ``|x| < delta`` (bounded gain near 0, docs/design.md §10.2 and
deviation D20); ``S_eps`` is ``sign`` or its ``tanh`` smoothing (docs/design.md §7.4).

Scalar functions, evaluated per axis; they are compiled into the controller core
(:func:`~fxt_offboard.base.compiled.jitable`) and plain Python when called from Python.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from fxt_offboard.base.arrays import FloatBuf
from fxt_offboard.base.compiled import jitable

__all__ = ["sig", "SigLinearZone", "smooth_sign", "stabilizer", "stabilize", "power", "STAB_LINEAR", "STAB_POWER",
           "STAB_FXT", "STAB_KINDS"]

STAB_LINEAR, STAB_POWER, STAB_FXT = 0, 1, 2
STAB_KINDS = {"linear": STAB_LINEAR, "power": STAB_POWER, "fxt": STAB_FXT}


@jitable
def power(ax: float, c: float, err: FloatBuf) -> float:
    """``ax**c`` for ``ax >= 0``; a finite base whose power overflows sets ``err[0]`` (the laws treat
    that like Python's OverflowError: the tick is rejected, docs/design.md §16)."""
    r = ax**c
    if r == math.inf and ax != math.inf:
        err[0] = 1.0
    return r


@jitable
def sig(x: float, c: float) -> float:
    """``|x|^c sign(x)``; ``c = 0`` gives ``sign(x)`` with sign(0) = 0."""
    if x == 0.0:
        return 0.0
    return math.copysign(abs(x) ** c, x)


class SigLinearZone:
    """``sig_delta^c``: exact ``sig^c`` for ``|x| >= delta``, ``delta^(c-1) x`` inside (delta = 0: exact)."""

    __slots__ = ("c", "delta", "slope")

    def __init__(self, c: float, delta: float):
        if not delta >= 0.0:
            raise ValueError("delta must be >= 0")
        self.c = float(c)
        self.delta = float(delta)
        self.slope = delta ** (c - 1.0) if delta > 0.0 else 0.0

    def __call__(self, x: float) -> float:
        ax = abs(x)
        if ax < self.delta:
            return self.slope * x
        if ax == 0.0:
            return 0.0
        return math.copysign(ax**self.c, x)


@jitable
def smooth_sign(x: float, eps: float) -> float:
    """``S_eps(x)``: ``sign(x)`` for eps = 0, else ``tanh(x / eps)``."""
    if eps > 0.0:
        return math.tanh(x / eps)
    return 0.0 if x == 0.0 else math.copysign(1.0, x)


@jitable
def stabilize(kind: int, k: float, b: float, a: float, b_exp: float, delta: float, k_lin: float, e: float,
              err: FloatBuf) -> float:
    """One axis of a backstepping stabilizing term at the error ``e``:

    ``STAB_FXT``:    ``k sig_delta^a(e) + b sig^(b_exp)(e)``   (AFxTDOBC, (3.3)/(3.26), (3.47)/(3.60))
    ``STAB_POWER``:  ``k sig_delta^a(e)``                       (FTBC, docs/design.md §9)
    ``STAB_LINEAR``: ``k e``                                    (BC / ESOBC)

    ``k_lin = k delta^(a-1)`` is the slope inside the linear zone ``|e| < delta``.
    """
    if kind == STAB_LINEAR:
        return k * e
    ae = abs(e)
    if kind == STAB_POWER:
        if ae < delta:
            return k_lin * e
        return math.copysign(k * power(ae, a, err), e)
    if ae < delta:
        return k_lin * e + math.copysign(b * power(ae, b_exp, err), e)
    return math.copysign(k * power(ae, a, err) + b * power(ae, b_exp, err), e)


def stabilizer(kind: str, *, k: float, b: float = 0.0, a: float = 0.6, b_exp: float = 5.0 / 3.0,
               delta: float = 0.0) -> Callable[[float], float]:
    """One axis of a stabilizing term (:func:`stabilize`) as a function ``e -> value``."""
    if kind not in STAB_KINDS:
        raise ValueError(f"unknown stabilizer kind {kind!r}")
    if not delta >= 0.0:
        raise ValueError("delta must be >= 0")
    code = STAB_KINDS[kind]
    k_lin = k * delta ** (a - 1.0) if (delta > 0.0 and code != STAB_LINEAR) else 0.0
    err: list[float] = [0.0]
    return lambda e: stabilize(code, k, b, a, b_exp, delta, k_lin, e, err)
