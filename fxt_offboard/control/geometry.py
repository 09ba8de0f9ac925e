"""Euler-angle kinematics of the paper's model (SPEC 1, 4, 6): R(eta) e3, W, W^-1, W_dot, the
normalized Coriolis term Cn of (2.6) (erratum E8/E9) and the thrust/attitude extraction (3.41).

Paper frame: inertial z up, body z up, ZYX Euler angles eta = (phi, theta, psi),
``w_b = W(eta) eta_dot``. Scalar code (hot path).
"""

from __future__ import annotations

import math

__all__ = ["angle_trig", "thrust_axis", "w_mul", "w_inv_mul", "w_dot_mul", "coriolis_n", "thrust_attitude",
           "wrap_pi"]

Trig = tuple[float, float, float, float]

_TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    return math.pi - (math.pi - a) % _TWO_PI


def angle_trig(phi: float, theta: float) -> Trig:
    """``(cos phi, sin phi, cos theta, sin theta)``, computed once per tick for the functions below."""
    return (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta))


def thrust_axis(tr: Trig, psi: float) -> tuple[float, float, float]:
    """Third column of R(eta) (2.1): the body z axis in the inertial frame."""
    cph, sph, cth, sth = tr
    cps, sps = math.cos(psi), math.sin(psi)
    return (cps * sth * cph + sps * sph, sps * sth * cph - cps * sph, cth * cph)


def w_mul(tr: Trig, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """``W(eta) v`` with W = [[1, 0, -s_th], [0, c_ph, s_ph c_th], [0, -s_ph, c_ph c_th]] (Euler -> body rates)."""
    cph, sph, cth, sth = tr
    return (v[0] - sth * v[2], cph * v[1] + sph * cth * v[2], -sph * v[1] + cph * cth * v[2])


def w_inv_mul(tr: Trig, w: tuple[float, float, float]) -> tuple[float, float, float]:
    """``W(eta)^-1 w`` (body rates -> Euler-angle rates); valid for |theta| < pi/2."""
    cph, sph, cth, sth = tr
    tth = sth / cth
    return (
        w[0] + sph * tth * w[1] + cph * tth * w[2],
        cph * w[1] - sph * w[2],
        (sph * w[1] + cph * w[2]) / cth,
    )


def w_dot_mul(tr: Trig, phi_d: float, theta_d: float, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """``W_dot(eta, eta_dot) v`` (SPEC 1.3)."""
    cph, sph, cth, sth = tr
    return (
        -cth * theta_d * v[2],
        -sph * phi_d * v[1] + (cph * cth * phi_d - sph * sth * theta_d) * v[2],
        -cph * phi_d * v[1] + (-sph * cth * phi_d - cph * sth * theta_d) * v[2],
    )


def coriolis_n(tr: Trig, eta_dot: tuple[float, float, float], w_b: tuple[float, float, float],
               j0: tuple[float, float, float]) -> tuple[float, float, float]:
    """Normalized Coriolis term ``Cn = W^-1 [W_dot eta_dot + J0^-1 (w_b x J0 w_b)]`` (SPEC 6, E8/E9).

    With it the nominal model is exactly ``eta_dd = tau_n - Cn + tau_ext``.
    """
    p, q, r = w_b
    jx, jy, jz = j0
    wd = w_dot_mul(tr, eta_dot[0], eta_dot[1], eta_dot)
    g = ((jz - jy) * q * r / jx, (jx - jz) * r * p / jy, (jy - jx) * p * q / jz)
    return w_inv_mul(tr, (wd[0] + g[0], wd[1] + g[1], wd[2] + g[2]))


def thrust_attitude(u: tuple[float, float, float], psi_r: float, mass: float, gravity: float,
                    fz_min: float, tilt_max: float) -> tuple[float, float, float, bool]:
    """Desired (T_d [N], phi_d, theta_d [rad]) from the virtual acceleration ``u_xi`` (SPEC 4, (3.41)).

    ``u_xi`` is the desired ``(T/m) R e3 - g e3``; with ``f = u_xi + g e3`` limited to
    ``f_z >= fz_min`` and a tilt of at most ``tilt_max``:
    ``T_d = m |f|``, ``phi_d = asin((f_x s_psi - f_y c_psi)/|f|)``,
    ``theta_d = atan2(f_x c_psi + f_y s_psi, f_z)``. Returns also whether a limit was active.
    """
    fx, fy, fz = u[0], u[1], u[2] + gravity
    limited = False
    if fz < fz_min:
        fz = fz_min
        limited = True
    fxy = math.hypot(fx, fy)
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
