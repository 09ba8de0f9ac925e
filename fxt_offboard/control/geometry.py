"""Euler-angle kinematics of the paper's model (docs/design.md §1, §4, §6): R(eta) e3, W, W^-1, W_dot, the
normalized Coriolis term Cn of (2.6) (deviations D8/D9) and the thrust/attitude extraction (3.41).

Paper frame: inertial z up, body z up, ZYX Euler angles eta = (phi, theta, psi),
``w_b = W(eta) eta_dot``. Scalar code (hot path).
"""

from __future__ import annotations

import math

from fxt_offboard.base.compiled import hypot, jitable
from fxt_offboard.base.rotations import Trig, w_dot_mul, w_inv_mul

__all__ = ["coriolis_n", "thrust_attitude"]


@jitable
def coriolis_n(tr: Trig, eta_dot: tuple[float, float, float], w_b: tuple[float, float, float],
               j0: tuple[float, float, float]) -> tuple[float, float, float]:
    """Normalized Coriolis term ``Cn = W^-1 [W_dot eta_dot + J0^-1 (w_b x J0 w_b)]``, the
    ``C(eta, eta_dot) eta_dot`` of (2.6) for the nominal inertia, added to (3.60) (docs/design.md §6,
    deviations D8/D9).

    With it the nominal model is exactly ``eta_dd = tau_n - Cn + tau_ext``.
    """
    p, q, r = w_b
    jx, jy, jz = j0
    wd = w_dot_mul(tr, eta_dot[0], eta_dot[1], eta_dot)
    g = ((jz - jy) * q * r / jx, (jx - jz) * r * p / jy, (jy - jx) * p * q / jz)
    return w_inv_mul(tr, (wd[0] + g[0], wd[1] + g[1], wd[2] + g[2]))


@jitable
def thrust_attitude(u: tuple[float, float, float], psi_r: float, mass: float, gravity: float,
                    fz_min: float, tilt_max: float) -> tuple[float, float, float, bool]:
    """Desired (T_d [N], phi_d, theta_d [rad]) from the virtual acceleration ``u_xi`` (docs/design.md §4, (3.41)).

    ``u_xi`` is the desired ``(T/m) R e3 - g e3`` of (3.25); with ``f = u_xi + g e3`` limited to
    ``f_z >= fz_min`` and a tilt of at most ``tilt_max``:
    ``T_d = m |f|``, ``phi_d = asin((f_x s_psi - f_y c_psi)/|f|)``,
    ``theta_d = atan2(f_x c_psi + f_y s_psi, f_z)``. Returns also whether a limit was active.
    """
    fx, fy, fz = u[0], u[1], u[2] + gravity
    limited = False
    if fz < fz_min:
        fz = fz_min
        limited = True
    fxy = hypot(fx, fy)
    lim = fz * math.tan(tilt_max)
    if fxy > lim:
        s = lim / fxy
        fx *= s
        fy *= s
        limited = True
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    c, s = math.cos(psi_r), math.sin(psi_r)
    ratio = (fx * s - fy * c) / fn
    ratio = -1.0 if ratio < -1.0 else (1.0 if ratio > 1.0 else ratio)
    return mass * fn, math.asin(ratio), math.atan2(fx * c + fy * s, fz), limited
