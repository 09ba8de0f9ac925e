"""Control allocation for the rotor layout :data:`fxt_offboard.base.airframe.PLUS` (the "+" quadrotor
of docs/design.md §1 item 4): (T, tau_b) -> rotor speeds, the exact inverse of (2.3)/(2.5)
(:func:`fxt_offboard.base.airframe.rotor_wrench`), with yaw-first desaturation (docs/design.md §8) and,
as an option, airmode (roll and pitch kept by moving the collective thrust, as PX4's MC_AIRMODE).
Which rotor serves which axis comes from the layout's rotor indices (``ROLL_POS`` ... ``CCW_B``).
"""

from __future__ import annotations

import math

import numpy as np

from fxt_offboard.base.airframe import CW_A, CW_B, PITCH_NEG, PITCH_POS, ROLL_NEG, ROLL_POS, rotor_wrench
from fxt_offboard.base.arrays import FloatBuf
from fxt_offboard.base.compiled import jitable

__all__ = ["Allocator", "Allocation", "allocate"]


class Allocation(tuple[tuple[float, float, float, float], float, tuple[float, float, float], bool]):
    """``(omega (4 rad/s), thrust_app [N], torque_app (3 N m), saturated)``."""

    __slots__ = ()

    @property
    def omega(self) -> tuple[float, float, float, float]:
        return self[0]

    @property
    def thrust(self) -> float:
        return self[1]

    @property
    def torque(self) -> tuple[float, float, float]:
        return self[2]

    @property
    def saturated(self) -> bool:
        return self[3]


@jitable
def allocate(l: float, rho: float, rho_bar: float, lo2: float, hi2: float,  # noqa: E741 -- l: the arm length of (2.3)
             thrust: float, tx: float, ty: float, tz: float,
             om: FloatBuf, airmode: bool = False) -> tuple[float, float, float, float, bool, bool]:
    """Inverse mixer with rotor limits, the exact inverse of (2.3)/(2.5) (docs/design.md §8); rotor
    speeds into ``om``.

    ``s0 = T/(4 rho)``, ``s1 = tau_phi/(2 l rho)``, ``s2 = tau_theta/(2 l rho)``, ``s3 = tau_psi/(4 rho_bar)``;
    ``Om^2 = s0 +- s1 + s3`` for the rotors on +-y_b (roll) and ``s0 +- s2`` for those on -+x_b
    (pitch), ``+ s3`` for a clockwise rotor, ``- s3`` for a counter-clockwise one: with
    :data:`~fxt_offboard.base.airframe.PLUS`, ``Om1^2 = s0 - s2 + s3``, ``Om2^2 = s0 - s1 - s3``,
    ``Om3^2 = s0 + s2 + s3``, ``Om4^2 = s0 + s1 - s3``.
    Yaw authority is sacrificed first (|s3| shrunk to keep every Om_i^2 in range), then each Om_i^2
    is clipped. With ``airmode`` the collective yields before roll and pitch do (PX4's
    ``ControlAllocationSequentialDesaturation::mixAirmodeRP``): ``s0`` moves, up or down, until the
    four yaw-free ``Om_i^2`` fit the rotor range, or, when their spread is wider than the range, to
    its middle (the clip then shortens roll and pitch alike); yaw takes what is left. Returns the
    applied thrust and torques recomputed from the clipped speeds, whether anything was limited,
    and False when an input was not a number.
    """
    s0 = thrust / (4.0 * rho)
    s1 = tx / (2.0 * l * rho)
    s2 = ty / (2.0 * l * rho)
    s3 = tz / (4.0 * rho_bar)
    # the yaw-free part of each rotor's Om^2, in om until it is clipped
    om[PITCH_NEG], om[ROLL_NEG], om[PITCH_POS], om[ROLL_POS] = s0 - s2, s0 - s1, s0 + s2, s0 + s1
    sat = False
    if airmode:
        sat = _shift_collective(om, lo2, hi2)
    # admissible interval for s3 from each rotor (+ s3 for the clockwise ones, - s3 for the others)
    lo_s3, hi_s3 = -math.inf, math.inf
    for i in range(4):
        b = om[i]
        if i == CW_A or i == CW_B:  # noqa: SIM109 -- compiled: two comparisons, no tuple built
            lo_s3, hi_s3 = max(lo_s3, lo2 - b), min(hi_s3, hi2 - b)
        else:
            lo_s3, hi_s3 = max(lo_s3, b - hi2), min(hi_s3, b - lo2)
    if s3 > 0.0 and s3 > hi_s3:
        s3 = max(hi_s3, 0.0)
        sat = True
    elif s3 < 0.0 and s3 < lo_s3:
        s3 = min(lo_s3, 0.0)
        sat = True
    ok = True
    for i in range(4):
        v = om[i] + s3 if i == CW_A or i == CW_B else om[i] - s3  # noqa: SIM109 -- as above
        if v < lo2:
            v = lo2
            sat = True
        elif v > hi2:
            v = hi2
            sat = True
        elif v != v:  # NaN never leaves the allocator
            ok = False
            v = lo2
        om[i] = v
    q0, q1, q2, q3 = om[0], om[1], om[2], om[3]
    for i in range(4):
        om[i] = math.sqrt(om[i])
    t, t0, t1, t2 = wrench(l, rho, rho_bar, q0, q1, q2, q3)
    return t, t0, t1, t2, sat, ok


@jitable
def _shift_collective(om: FloatBuf, lo2: float, hi2: float) -> bool:
    """Airmode's step: one shift of all four ``Om_i^2`` (the collective thrust) that brings them into
    ``[lo2, hi2]``, or centres them there when they span more; True when it moved them."""
    mn = min(min(om[0], om[1]), min(om[2], om[3]))
    mx = max(max(om[0], om[1]), max(om[2], om[3]))
    if mx - mn > hi2 - lo2:
        d = 0.5 * (lo2 + hi2) - 0.5 * (mn + mx)
    elif mn < lo2:
        d = lo2 - mn
    elif mx > hi2:
        d = hi2 - mx
    else:
        return False
    for i in range(4):
        om[i] += d
    return True


@jitable
def wrench(l: float, rho: float, rho_bar: float,  # noqa: E741 -- l: the arm length of (2.3)
           q0: float, q1: float, q2: float, q3: float) -> tuple[float, float, float, float]:
    """Thrust and body torques of squared rotor speeds ``q_i = Om_i^2``, (2.3) and (2.5) of the
    nominal model (:func:`fxt_offboard.base.airframe.rotor_wrench`, arm length ``l``)."""
    return rotor_wrench(l * rho, rho, rho_bar, q0, q1, q2, q3)


class Allocator:
    """:func:`allocate` for one airframe: ``allocate(T, tau_x, tau_y, tau_z) -> Allocation``."""

    def __init__(self, arm_length: float, thrust_coeff: float, drag_coeff: float,
                 omega_min: float, omega_max: float, airmode: bool = False) -> None:
        self.l = arm_length
        self.rho = thrust_coeff
        self.rho_bar = drag_coeff
        self.lo2 = omega_min * omega_min
        self.hi2 = omega_max * omega_max
        self.airmode = bool(airmode)
        self._om = np.zeros(4)

    def allocate(self, thrust: float, tx: float, ty: float, tz: float) -> Allocation:
        om = self._om
        t_app, q0, q1, q2, sat, ok = allocate(self.l, self.rho, self.rho_bar, self.lo2, self.hi2, thrust, tx, ty, tz,
                                             om, self.airmode)
        if not ok:
            raise ValueError("non-finite allocation input")
        return Allocation(((float(om[0]), float(om[1]), float(om[2]), float(om[3])), float(t_app),
                           (float(q0), float(q1), float(q2)), bool(sat)))
