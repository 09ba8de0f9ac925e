"""The cascade of docs/design.md §3, one controller tick, compiled: the one implementation of the
four controllers' laws (AFxTDOBC, ESOBC, FTBC, BC): :func:`_tick` calls the stages of §11 in turn, one
function each, read equation by equation.

Everything a controller is lives in two flat float arrays, so that one compiled function serves a
single controller (:class:`~fxt_offboard.control.controllers.CascadeController`), a closed loop and
a batch of runs alike:

* ``cp`` (parameters, layout ``CP_*``): airframe nominal model, switches, exponents, the filters'
  time constants, the 12 stabilizing terms, the two observers;
* ``cs`` (state, layout ``CS_*``): filter and observer states, the previous rotor imbalance, the
  last valid command, the count of rejected ticks.

Inputs per tick (``IN_*``): the measured state (paper frame), the reference, ``dt`` and the measured
rotor speeds (NaN when there are none; read only with the ``observer_rotors = "measured"`` switch). Outputs
(``OUT_*``): the command and the telemetry of :class:`~fxt_offboard.control.controllers.ControllerStatus`.
"""

from __future__ import annotations

import math

import numpy as np

from fxt_offboard.base.airframe import spin_sum
from fxt_offboard.base.arrays import F64, FloatBuf, Floats
from fxt_offboard.base.compiled import A1, compiled, jitable
from fxt_offboard.base.rotations import V3, Trig, angle_trig, thrust_axis, w_inv_mul, w_mul, wrap_pi
from fxt_offboard.control.allocation import allocate, wrench
from fxt_offboard.control.filters import fxt_filter_step, lowpass_step, prefilter_step
from fxt_offboard.control.geometry import coriolis_n, thrust_attitude
from fxt_offboard.control.observers import AFX_COLS, afxtdo_estimate, afxtdo_update, eso_estimate, eso_update
from fxt_offboard.control.sig import stabilize

__all__ = ["cascade_step", "cascade_step_impl", "cascade_reset", "KIND_AFXTDOBC", "KIND_ESOBC", "KIND_FTBC", "KIND_BC",
           "OBS_NONE", "OBS_AFXTDO", "OBS_ESO", "IN_ROTOR", "IN_CHECKED", "CP_SIZE", "CS_SIZE", "IN_SIZE", "OUT_SIZE",
           "TICK_VALID", "TICK_REJECTED", "TICK_RESTARTED"]

KIND_AFXTDOBC, KIND_ESOBC, KIND_FTBC, KIND_BC = 0, 1, 2, 3
OBS_NONE, OBS_AFXTDO, OBS_ESO = 0, 1, 2

# ---------------------------------------------------------------- parameters cp
CP_KIND, CP_MASS, CP_GRAVITY, CP_JR, CP_J0 = 0, 1, 2, 3, 4  # J0: 4..6
CP_L, CP_RHO, CP_RHOBAR, CP_LO2, CP_HI2, CP_HOVER = 7, 8, 9, 10, 11, 12
CP_PSI_MEAS, CP_CORIOLIS, CP_GYRO, CP_CLAMP = 13, 14, 15, 16
CP_A, CP_B, CP_FZ_MIN, CP_TILT_MAX, CP_WF, CP_QTAU = 17, 18, 19, 20, 21, 22
CP_ISIG_POS, CP_ISIG_ATT = 23, 26  # 3 each
CP_MEAS_ROTOR = 29  # observers' model from the measured rotor speeds (when given)
CP_SAT_V, CP_SAT_A = 30, 31  # saturation-aware position law (docs/design.md §4.2): v_max, a_brake; 0 = off
CP_SHAPE_T = 32  # prescribed-time reference (docs/design.md §4.2): the shortest approach [s]; 0 = off
CP_STAB = 33  # 4 loops x 3 axes x STAB_COLS
STAB_COLS = 7  # kind, k, b, a, b_exp, delta, k_lin
CP_OBS_T = CP_STAB + 12 * STAB_COLS  # observer blocks: type, wrap, AFxTDO gains (3 x 7), ESO betas (3 x 3)
OBS_COLS = 2 + 3 * AFX_COLS + 9
CP_OBS_R = CP_OBS_T + OBS_COLS
CP_AIRMODE = CP_OBS_R + OBS_COLS  # the allocation keeps roll and pitch by moving the collective (allocation.py)
CP_SIZE = CP_AIRMODE + 1

# ---------------------------------------------------------------- state cs
CS_INIT = 0  # 5 flags: position filter, attitude filter, prefilter, translational, rotational observer
CS_FPOS, CS_FATT = 5, 8
CS_PRE_ETA, CS_PRE_RATE = 11, 14
CS_QF = 17
CS_OBS_T, CS_OBS_R = 20, 29  # AFxTDO: s_hat, h_hat, d_hat; ESO: z (3 x 3)
CS_OM_R = 38
CS_SHAPE = 39  # prescribed-time reference: started flag, offset (3), last reference (3), elapsed, duration
CS_LAST = 48  # the last valid command: OUT_* 0..13, then a flag whether there is one
CS_HAS_LAST = CS_LAST + 14
CS_INVALID = CS_HAS_LAST + 1
CS_SIZE = CS_INVALID + 1

# ---------------------------------------------------------------- inputs and outputs
IN_POS, IN_VEL, IN_EULER, IN_OMEGA, IN_REF_POS, IN_REF_VEL, IN_REF_YAW, IN_REF_YAW_RATE, IN_DT = \
    0, 3, 6, 9, 12, 15, 18, 19, 20
IN_ROTOR = 21  # measured rotor speeds (4; NaN when not measured), read only with CP_MEAS_ROTOR
IN_CHECKED = 21  # the inputs the NaN policy checks (everything before IN_ROTOR)
IN_SIZE = 25
OUT_THRUST, OUT_TORQUE, OUT_ROTOR, OUT_RATE_SP, OUT_THRUST_SP, OUT_SAT, OUT_VALID = 0, 1, 4, 8, 11, 12, 13
OUT_EULER_CMD, OUT_EULER_DES, OUT_EULER_DES_RATE, OUT_VEL_DES = 14, 17, 20, 23
OUT_D_HAT_T, OUT_D_HAT_R, OUT_TRANS_MODEL, OUT_ROT_MODEL, OUT_H_HAT_T, OUT_H_HAT_R = 26, 29, 32, 35, 38, 41
OUT_TILT_LIMITED = 44
OUT_SIZE = 45
OUT_CMD = 14  # command part
TICK_VALID, TICK_REJECTED, TICK_RESTARTED = 1, 0, -1


@jitable
def _put3(out: FloatBuf, i: int, v: Floats) -> None:
    out[i], out[i + 1], out[i + 2] = v[0], v[1], v[2]


@jitable
def _stab(cp: F64, loop: int, axis: int, e: float, err: FloatBuf) -> float:
    o = CP_STAB + (loop * 3 + axis) * STAB_COLS
    return stabilize(int(cp[o]), cp[o + 1], cp[o + 2], cp[o + 3], cp[o + 4], cp[o + 5], cp[o + 6], e, err)


@jitable(inline=True)  # (returns a view: see fxt_offboard.base.compiled)
def _afx_gains(cp: F64, base: int) -> F64:
    return cp[base + 2:base + 2 + 3 * AFX_COLS].reshape((3, AFX_COLS))


@jitable(inline=True)
def _eso_betas(cp: F64, base: int) -> F64:
    return cp[base + 2 + 3 * AFX_COLS:base + OBS_COLS].reshape((3, 3))


@jitable
def _obs_estimate(cp: F64, cs: F64, base: int, sbase: int, flag: int, y: Floats, rate: Floats, out: FloatBuf,
                  err: FloatBuf) -> None:
    """d_hat[k] of one observer (zero without one)."""
    kind = cp[base]
    if kind == OBS_AFXTDO:
        afxtdo_estimate(cs[sbase:sbase + 3], cs[sbase + 3:sbase + 6], cs[sbase + 6:sbase + 9],
                        cs[CS_INIT + flag:CS_INIT + flag + 1], _afx_gains(cp, base), cp[CP_A], cp[CP_B], rate, err)
        for i in range(3):
            out[i] = cs[sbase + 6 + i]
    elif kind == OBS_ESO:
        eso_estimate(cs[sbase:sbase + 9].reshape((3, 3)), cs[CS_INIT + flag:CS_INIT + flag + 1], y, rate, out)
    else:
        out[0] = out[1] = out[2] = 0.0


@jitable
def _obs_update(cp: F64, cs: F64, base: int, sbase: int, y: Floats, rate: Floats, model: Floats, dt: float,
                err: FloatBuf) -> None:
    kind = cp[base]
    if kind == OBS_AFXTDO:
        afxtdo_update(cs[sbase:sbase + 3], cs[sbase + 3:sbase + 6], cs[sbase + 6:sbase + 9], _afx_gains(cp, base),
                      rate, model, dt, err)
    elif kind == OBS_ESO:
        eso_update(cs[sbase:sbase + 9].reshape((3, 3)), _eso_betas(cp, base), cp[base + 1] != 0.0, y, model, dt)


@jitable
def _soft_limit(n: float, lim: float) -> float:
    """The factor that takes a magnitude ``n`` smoothly under ``lim``: ``1 / (1 + (n/lim)^4)^(1/4)``
    (1 for n << lim, lim/n for n >> lim)."""
    if lim <= 0.0:
        return 0.0
    r = n / lim
    r2 = r * r
    return 1.0 / math.sqrt(math.sqrt(1.0 + r2 * r2))


@jitable
def _saturation_aware(v_max: float, a_brake: float, e1: V3, fb: V3) -> tuple[V3, V3]:
    """docs/design.md §4.2: the virtual speed of (3.3) bounded, as a vector, by what the vehicle
    can still brake from (``sqrt(2 a_brake |e1|)``) and by ``v_max``; the step-2 coupling term
    ``e1`` bounded at ``a_brake`` likewise. Small errors are left to the fixed-time law."""
    en = math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
    n = math.sqrt(fb[0] * fb[0] + fb[1] * fb[1] + fb[2] * fb[2])
    lim = v_max
    if a_brake > 0.0:
        lim = min(lim, math.sqrt(2.0 * a_brake * en))
    k = _soft_limit(n, lim) if n > 0.0 else 1.0
    c = _soft_limit(en, a_brake) if (a_brake > 0.0 and en > 0.0) else 1.0
    return (fb[0] * k, fb[1] * k, fb[2] * k), (e1[0] * c, e1[1] * c, e1[2] * c)


@jitable
def _shaped(cp: F64, cs: F64, pos: V3, ref_pos: V3, ref_vel: V3, dt: float) -> tuple[V3, V3]:
    """docs/design.md §4.2: the position reference approached along a minimum-jerk path.

    When the reference jumps (at the first tick, and whenever it moves by more than its own velocity
    explains), the offset between it and where the path is (the vehicle, at the first tick) decays
    as ``1 - s^3 (10 - 15 s + 6 s^2)``, ``s = t / T``, over ``T = max(t_shape, sqrt(5.77 d / a_brake),
    1.875 d / v_max)``: the path's peak acceleration (5.77 d / T^2) and speed (1.875 d / T) stay
    within a_brake and v_max. Returns the shaped reference position and velocity.
    """
    b = CS_SHAPE
    jump = cs[b] == 0.0
    if not jump:
        j = 0.0
        for i in range(3):
            r = ref_pos[i] - cs[b + 4 + i] - ref_vel[i] * dt
            j += r * r
        jump = j > 1e-6  # 1 mm in one tick: a new target, not a moving one
    if jump:
        s_old = 1.0
        if cs[b] != 0.0 and cs[b + 8] > 0.0:
            s_old = min(cs[b + 7] / cs[b + 8], 1.0)
        d2 = 0.0
        for i in range(3):
            here = pos[i] if cs[b] == 0.0 else cs[b + 4 + i] - (1.0 - _mj(s_old)) * cs[b + 1 + i]
            cs[b + 1 + i] = ref_pos[i] - here
            d2 += cs[b + 1 + i] * cs[b + 1 + i]
        d = math.sqrt(d2)
        t = cp[CP_SHAPE_T]
        if cp[CP_SAT_A] > 0.0:
            t = max(t, math.sqrt(5.7735 * d / cp[CP_SAT_A]))
        if cp[CP_SAT_V] > 0.0:
            t = max(t, 1.875 * d / cp[CP_SAT_V])
        cs[b], cs[b + 7], cs[b + 8] = 1.0, 0.0, t
    for i in range(3):
        cs[b + 4 + i] = ref_pos[i]
    big_t = cs[b + 8]
    s = min(cs[b + 7] / big_t, 1.0)
    left = 1.0 - _mj(s)
    rate = 30.0 * s * s * (1.0 - s) * (1.0 - s) / big_t
    cs[b + 7] += dt
    off = (cs[b + 1], cs[b + 2], cs[b + 3])
    return ((ref_pos[0] - left * off[0], ref_pos[1] - left * off[1], ref_pos[2] - left * off[2]),
            (ref_vel[0] + rate * off[0], ref_vel[1] + rate * off[1], ref_vel[2] + rate * off[2]))


@jitable
def _mj(s: float) -> float:
    """The minimum-jerk progress 10 s^3 - 15 s^4 + 6 s^5 (0 -> 1 with zero slope and curvature at both ends)."""
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@jitable
def _position_step1(cp: F64, cs: F64, pos: V3, vel: V3, ref_pos: V3, ref_vel: V3, dt: float, v3a: FloatBuf,
                    v3b: FloatBuf, err: FloatBuf) -> tuple[V3, V3, V3, V3]:
    """Position loop, step 1 (docs/design.md §4.1, §11 step 2): ``e1 = xi - xi_d`` (3.1), the
    virtual velocity ``v* = xi_d_dot - K1 sig(e1) - B1 sig(e1)`` (3.3), bounded by the
    saturation-aware law of §4.2 when it is on, the FxT command filter (3.4) -> ``(v_d[k],
    v_d_dot[k])`` and ``e2 = v - v_d`` (3.5). Returns ``(e1 as step 2 uses it, v_d, v_d_dot, e2)``."""
    e1 = (pos[0] - ref_pos[0], pos[1] - ref_pos[1], pos[2] - ref_pos[2])
    fb = (_stab(cp, 0, 0, e1[0], err), _stab(cp, 0, 1, e1[1], err), _stab(cp, 0, 2, e1[2], err))
    e1_c = e1
    if cp[CP_SAT_V] > 0.0:
        fb, e1_c = _saturation_aware(cp[CP_SAT_V], cp[CP_SAT_A], e1, fb)
    v_star = (ref_vel[0] - fb[0], ref_vel[1] - fb[1], ref_vel[2] - fb[2])
    fxt_filter_step(cs[CS_FPOS:CS_FPOS + 3], cs[CS_INIT:CS_INIT + 1], cp[CP_ISIG_POS:CP_ISIG_POS + 3], cp[CP_A],
                    cp[CP_B], cp[CP_CLAMP] != 0.0, v_star, dt, v3a, v3b, err)
    v_d = (v3a[0], v3a[1], v3a[2])
    v_d_dot = (v3b[0], v3b[1], v3b[2])
    return e1_c, v_d, v_d_dot, (vel[0] - v_d[0], vel[1] - v_d[1], vel[2] - v_d[2])


@jitable
def _translational_estimate(cp: F64, cs: F64, pos: V3, vel: V3, dt: float, v3a: FloatBuf,
                            err: FloatBuf) -> tuple[V3, V3]:
    """The translational disturbance estimate ``d_hat[k]`` (AFxTDO (3.7), the ESO of docs/design.md
    §9, zero without an observer), algebraic in the current measurement (§11 step 3), and the one
    step 2 uses: ``d_hat`` through the Q-filter of §7.5 (``q_tau = 0``: unfiltered). Returns both."""
    _obs_estimate(cp, cs, CP_OBS_T, CS_OBS_T, 3, pos, vel, v3a, err)
    d_hat = (v3a[0], v3a[1], v3a[2])
    lowpass_step(cs[CS_QF:CS_QF + 3], cp[CP_QTAU], d_hat, dt, v3a)
    return d_hat, (v3a[0], v3a[1], v3a[2])


@jitable
def _position_step2(cp: F64, psi: float, ref_yaw: float, e1_c: V3, v_d_dot: V3, d_use: V3, e2: V3,
                    err: FloatBuf) -> tuple[float, V3, bool]:
    """Position loop, step 2 (docs/design.md §4.1): the virtual control
    ``u_xi = v_d_dot - d_hat - e1 - K2 sig(e2) - B2 sig(e2)`` (3.5)/(3.26), then the thrust and
    attitude it asks for, ``(T_d, phi_c, theta_c)`` by (3.41) within the thrust and tilt limits, at
    the measured or the reference heading (``CP_PSI_MEAS``, deviations D18, D25). Returns
    ``(T_d, eta_c = (phi_c, theta_c, psi_d), whether a limit was active)``."""
    u = (v_d_dot[0] - d_use[0] - e1_c[0] - _stab(cp, 1, 0, e2[0], err),
         v_d_dot[1] - d_use[1] - e1_c[1] - _stab(cp, 1, 1, e2[1], err),
         v_d_dot[2] - d_use[2] - e1_c[2] - _stab(cp, 1, 2, e2[2], err))
    psi_r = psi if cp[CP_PSI_MEAS] != 0.0 else ref_yaw
    thrust_d, phi_c, theta_c, limited = thrust_attitude(u, psi_r, cp[CP_MASS], cp[CP_GRAVITY], cp[CP_FZ_MIN],
                                                        cp[CP_TILT_MAX])
    return thrust_d, (phi_c, theta_c, ref_yaw), limited


@jitable
def _attitude_reference(cp: F64, cs: F64, eta_c: V3, ref_yaw_rate: float, dt: float, v3a: FloatBuf,
                        v3b: FloatBuf) -> tuple[V3, V3]:
    """The attitude reference prefilter (docs/design.md §5, §11 step 4): ``eta_c`` -> ``(eta_d[k],
    eta_d_dot[k])``, the reference's yaw rate added to ``eta_d_dot`` when non-zero."""
    prefilter_step(cs[CS_PRE_ETA:CS_PRE_ETA + 3], cs[CS_PRE_RATE:CS_PRE_RATE + 3], cs[CS_INIT + 2:CS_INIT + 3],
                   cp[CP_WF], eta_c, dt, v3a, v3b)
    eta_d = (v3a[0], v3a[1], v3a[2])
    eta_d_dot = (v3b[0], v3b[1], v3b[2])
    if ref_yaw_rate != 0.0:
        eta_d_dot = (eta_d_dot[0], eta_d_dot[1], eta_d_dot[2] + ref_yaw_rate)
    return eta_d, eta_d_dot


@jitable
def _attitude_step3(cp: F64, cs: F64, euler: V3, eta_d: V3, eta_d_dot: V3, dt: float, v3a: FloatBuf, v3b: FloatBuf,
                    err: FloatBuf) -> tuple[V3, V3, V3]:
    """Attitude loop, step 3 (docs/design.md §6.1, §6.2): ``e3 = eta - eta_d`` (3.42) (yaw wrapped),
    ``w* = eta_d_dot - K3 sig(e3) - B3 sig(e3)`` (3.47) and the FxT command filter (3.49) ->
    ``(w_d[k], w_d_dot[k])``. Returns ``(e3, w_d, w_d_dot)``."""
    e3 = (euler[0] - eta_d[0], euler[1] - eta_d[1], wrap_pi(euler[2] - eta_d[2]))
    w_star = (eta_d_dot[0] - _stab(cp, 2, 0, e3[0], err), eta_d_dot[1] - _stab(cp, 2, 1, e3[1], err),
              eta_d_dot[2] - _stab(cp, 2, 2, e3[2], err))
    fxt_filter_step(cs[CS_FATT:CS_FATT + 3], cs[CS_INIT + 1:CS_INIT + 2], cp[CP_ISIG_ATT:CP_ISIG_ATT + 3], cp[CP_A],
                    cp[CP_B], cp[CP_CLAMP] != 0.0, w_star, dt, v3a, v3b, err)
    return e3, (v3a[0], v3a[1], v3a[2]), (v3b[0], v3b[1], v3b[2])


@jitable
def _attitude_step4(cp: F64, cs: F64, tr: Trig, euler: V3, eta_dot: V3, w_b: V3, e3: V3, w_d: V3, w_d_dot: V3,
                    v3a: FloatBuf, err: FloatBuf) -> tuple[V3, V3, V3]:
    """Attitude loop, step 4 (docs/design.md §6.3): ``e4 = eta_dot - w_d`` (3.50), the Coriolis term
    ``Cn`` (deviations D8, D9; zero with ``coriolis = false``), the rotational estimate ``tau_hat[k]``
    (AFxTDO (3.52), the ESO of §9, zero without an observer) and the normalized torque
    ``tau_n = Cn + w_d_dot - e3 - tau_hat - K4 sig(e4) - B4 sig(e4)`` (3.60) [rad/s^2].
    Returns ``(tau_n, Cn, tau_hat)``."""
    e4 = (eta_dot[0] - w_d[0], eta_dot[1] - w_d[1], eta_dot[2] - w_d[2])
    j0 = (cp[CP_J0], cp[CP_J0 + 1], cp[CP_J0 + 2])
    cn = coriolis_n(tr, eta_dot, w_b, j0) if cp[CP_CORIOLIS] != 0.0 else (0.0, 0.0, 0.0)
    _obs_estimate(cp, cs, CP_OBS_R, CS_OBS_R, 4, euler, eta_dot, v3a, err)
    tau_hat = (v3a[0], v3a[1], v3a[2])
    tau_n = (cn[0] + w_d_dot[0] - e3[0] - tau_hat[0] - _stab(cp, 3, 0, e4[0], err),
             cn[1] + w_d_dot[1] - e3[1] - tau_hat[1] - _stab(cp, 3, 1, e4[1], err),
             cn[2] + w_d_dot[2] - e3[2] - tau_hat[2] - _stab(cp, 3, 2, e4[2], err))
    return tau_n, cn, tau_hat


@jitable
def _torque_allocation(cp: F64, cs: F64, tr: Trig, w_b: V3, thrust_d: float, tau_n: V3, out: F64,
                       err: FloatBuf) -> tuple[float, V3, float]:
    """Normalized -> physical torque (docs/design.md §6.4),
    ``tau_b = J0 ⊙ (W(eta) tau_n) + Jr Om_r,prev (w_b x e3)`` (the gyroscopic term with ``CP_GYRO``),
    then the allocation with yaw-first desaturation (§8, §11 step 6): the rotor speeds and what
    they apply into ``out``, their signed sum ``Om_r`` kept for the next tick's gyroscopic term.
    Returns ``(T_app, tau_app, Om_r)``."""
    wt = w_mul(tr, tau_n)
    if cp[CP_GYRO] != 0.0:
        h = cp[CP_JR] * cs[CS_OM_R]
        gyro = (h * w_b[1], -h * w_b[0], 0.0)
    else:
        gyro = (0.0, 0.0, 0.0)
    j0 = (cp[CP_J0], cp[CP_J0 + 1], cp[CP_J0 + 2])
    tau_b = (j0[0] * wt[0] + gyro[0], j0[1] * wt[1] + gyro[1], j0[2] * wt[2] + gyro[2])
    om = out[OUT_ROTOR:OUT_ROTOR + 4]
    t_app, tq0, tq1, tq2, sat, ok = allocate(cp[CP_L], cp[CP_RHO], cp[CP_RHOBAR], cp[CP_LO2], cp[CP_HI2], thrust_d,
                                             tau_b[0], tau_b[1], tau_b[2], om, cp[CP_AIRMODE] != 0.0)
    if not ok:
        err[0] = 1.0
    om_r = spin_sum(om[0], om[1], om[2], om[3])
    cs[CS_OM_R] = om_r
    out[OUT_THRUST] = t_app
    out[OUT_TORQUE], out[OUT_TORQUE + 1], out[OUT_TORQUE + 2] = tq0, tq1, tq2
    out[OUT_SAT] = 1.0 if sat else 0.0
    return t_app, (tq0, tq1, tq2), om_r


@jitable
def _observer_models(cp: F64, inp: Floats, tr: Trig, psi: float, w_b: V3, cn: V3, t_app: float, tau_app: V3,
                     om_r: float) -> tuple[V3, V3]:
    """The model accelerations the observers advance with (docs/design.md §6.4, §7.1): of the
    applied thrust and torque, or, with ``CP_MEAS_ROTOR`` and measured speeds, of the wrench the
    rotors actually turn at. ``(T/m) R(eta) e3 - g e3`` and ``W^-1 (J0^-1 ⊙ (tau - Jr Om_r (w_b x e3)))
    - Cn``; returns ``(translational, rotational)``."""
    m, g = cp[CP_MASS], cp[CP_GRAVITY]
    t_obs, q_obs, om_r_obs = t_app, tau_app, om_r
    if cp[CP_MEAS_ROTOR] != 0.0:
        m0, m1, m2, m3 = inp[IN_ROTOR], inp[IN_ROTOR + 1], inp[IN_ROTOR + 2], inp[IN_ROTOR + 3]
        if math.isfinite(m0 + m1 + m2 + m3):
            t_obs, w0, w1, w2 = wrench(cp[CP_L], cp[CP_RHO], cp[CP_RHOBAR], m0 * m0, m1 * m1, m2 * m2, m3 * m3)
            q_obs, om_r_obs = (w0, w1, w2), spin_sum(m0, m1, m2, m3)
    r13, r23, r33 = thrust_axis(tr, psi)
    ta = t_obs / m
    trans_model = (ta * r13, ta * r23, ta * r33 - g)
    if cp[CP_GYRO] != 0.0:
        h = cp[CP_JR] * om_r_obs
        net = (q_obs[0] - h * w_b[1], q_obs[1] + h * w_b[0], q_obs[2])
    else:
        net = q_obs
    j0 = (cp[CP_J0], cp[CP_J0 + 1], cp[CP_J0 + 2])
    tau_n_app = w_inv_mul(tr, (net[0] / j0[0], net[1] / j0[1], net[2] / j0[2]))
    return trans_model, (tau_n_app[0] - cn[0], tau_n_app[1] - cn[1], tau_n_app[2] - cn[2])


@jitable
def _put_outputs(cp: F64, cs: F64, out: FloatBuf, rate_sp: V3, thrust_d: float, eta_c: V3, eta_d: V3, eta_d_dot: V3,
                 v_d: V3, d_hat: V3, tau_hat: V3, trans_model: V3, rot_model: V3, limited: bool) -> None:
    """The rest of the command (docs/design.md §3: the body-rate setpoint ``W(eta) w_d``, the
    requested ``T_d``; valid) and the telemetry of ``ControllerStatus`` (the estimates NaN without
    an observer, the adaptive gains ``h_hat``, ``lambda_hat`` of the AFxTDOs)."""
    out[OUT_RATE_SP], out[OUT_RATE_SP + 1], out[OUT_RATE_SP + 2] = rate_sp
    out[OUT_THRUST_SP] = thrust_d
    out[OUT_VALID] = 1.0
    _put3(out, OUT_EULER_CMD, eta_c)
    _put3(out, OUT_EULER_DES, eta_d)
    _put3(out, OUT_EULER_DES_RATE, eta_d_dot)
    _put3(out, OUT_VEL_DES, v_d)
    nan = math.nan
    has_t, has_r = cp[CP_OBS_T] != OBS_NONE, cp[CP_OBS_R] != OBS_NONE
    _put3(out, OUT_D_HAT_T, d_hat if has_t else (nan, nan, nan))
    _put3(out, OUT_D_HAT_R, tau_hat if has_r else (nan, nan, nan))
    _put3(out, OUT_TRANS_MODEL, trans_model)
    _put3(out, OUT_ROT_MODEL, rot_model)
    if cp[CP_OBS_T] == OBS_AFXTDO:
        for i in range(3):  # element by element: a slice assignment costs seconds of compile time
            out[OUT_H_HAT_T + i] = cs[CS_OBS_T + 3 + i]
            out[OUT_H_HAT_R + i] = cs[CS_OBS_R + 3 + i]
    out[OUT_TILT_LIMITED] = 1.0 if limited else 0.0


@jitable(allocates=True)
def _tick(cp: F64, cs: F64, inp: Floats, out: F64, err: FloatBuf) -> None:
    """One tick of docs/design.md §11 for valid inputs, stage by stage; the command and telemetry
    into ``out``. ``v3a``, ``v3b`` receive the filters' and observers' outputs."""
    pos = (inp[IN_POS], inp[IN_POS + 1], inp[IN_POS + 2])
    vel = (inp[IN_VEL], inp[IN_VEL + 1], inp[IN_VEL + 2])
    euler = (inp[IN_EULER], inp[IN_EULER + 1], inp[IN_EULER + 2])
    w_b = (inp[IN_OMEGA], inp[IN_OMEGA + 1], inp[IN_OMEGA + 2])
    ref_pos = (inp[IN_REF_POS], inp[IN_REF_POS + 1], inp[IN_REF_POS + 2])
    ref_vel = (inp[IN_REF_VEL], inp[IN_REF_VEL + 1], inp[IN_REF_VEL + 2])
    ref_yaw, ref_yaw_rate, dt = inp[IN_REF_YAW], inp[IN_REF_YAW_RATE], inp[IN_DT]
    v3a, v3b = np.empty(3), np.empty(3)
    if cp[CP_SHAPE_T] > 0.0:  # the prescribed-time reference (§4.2)
        ref_pos, ref_vel = _shaped(cp, cs, pos, ref_pos, ref_vel, dt)
    tr = angle_trig(euler[0], euler[1])
    eta_dot = w_inv_mul(tr, w_b)
    e1_c, v_d, v_d_dot, e2 = _position_step1(cp, cs, pos, vel, ref_pos, ref_vel, dt, v3a, v3b, err)
    d_hat, d_use = _translational_estimate(cp, cs, pos, vel, dt, v3a, err)
    thrust_d, eta_c, limited = _position_step2(cp, euler[2], ref_yaw, e1_c, v_d_dot, d_use, e2, err)
    eta_d, eta_d_dot = _attitude_reference(cp, cs, eta_c, ref_yaw_rate, dt, v3a, v3b)
    e3, w_d, w_d_dot = _attitude_step3(cp, cs, euler, eta_d, eta_d_dot, dt, v3a, v3b, err)
    tau_n, cn, tau_hat = _attitude_step4(cp, cs, tr, euler, eta_dot, w_b, e3, w_d, w_d_dot, v3a, err)
    t_app, tau_app, om_r = _torque_allocation(cp, cs, tr, w_b, thrust_d, tau_n, out, err)
    # the observers advance with the applied inputs (§7.1, §11 step 7)
    trans_model, rot_model = _observer_models(cp, inp, tr, euler[2], w_b, cn, t_app, tau_app, om_r)
    _obs_update(cp, cs, CP_OBS_T, CS_OBS_T, pos, vel, trans_model, dt, err)
    _obs_update(cp, cs, CP_OBS_R, CS_OBS_R, euler, eta_dot, rot_model, dt, err)
    _put_outputs(cp, cs, out, w_mul(tr, w_d), thrust_d, eta_c, eta_d, eta_d_dot, v_d, d_hat, tau_hat, trans_model,
                 rot_model, limited)


# the outputs whose finiteness makes a command valid: rotors, thrust, torque, rate setpoint (in the
# order the sum is taken)
_CHECKED = np.array([OUT_ROTOR, OUT_ROTOR + 1, OUT_ROTOR + 2, OUT_ROTOR + 3, OUT_THRUST, OUT_TORQUE, OUT_TORQUE + 1,
                     OUT_TORQUE + 2, OUT_RATE_SP, OUT_RATE_SP + 1, OUT_RATE_SP + 2])
OUT_SIZE_CHECK = len(_CHECKED)


@jitable
def cascade_reset(cs: FloatBuf) -> None:
    """Forget every filter and observer state (the next tick initializes them, docs/design.md §11);
    the last valid command and the count of rejected ticks are kept."""
    for i in range(CS_LAST):
        cs[i] = 0.0


@jitable
def _reject(cp: F64, cs: F64, out: FloatBuf) -> None:
    """The last valid command again (the hover command if none), flagged invalid (docs/design.md §16)."""
    cs[CS_INVALID] += 1.0
    if cs[CS_HAS_LAST] != 0.0:
        for i in range(OUT_CMD):
            out[i] = cs[CS_LAST + i]
    else:
        w = cp[CP_HOVER]
        out[OUT_THRUST] = cp[CP_MASS] * cp[CP_GRAVITY]
        out[OUT_TORQUE] = out[OUT_TORQUE + 1] = out[OUT_TORQUE + 2] = 0.0
        out[OUT_ROTOR] = out[OUT_ROTOR + 1] = out[OUT_ROTOR + 2] = out[OUT_ROTOR + 3] = w
        out[OUT_RATE_SP] = out[OUT_RATE_SP + 1] = out[OUT_RATE_SP + 2] = 0.0
        out[OUT_THRUST_SP] = cp[CP_MASS] * cp[CP_GRAVITY]
        out[OUT_SAT] = 0.0
    out[OUT_VALID] = 0.0


@jitable(allocates=True)
def cascade_step_impl(cp: F64, cs: F64, inp: Floats, out: F64) -> int:
    """One controller tick with the NaN policy of docs/design.md §16.

    A non-finite measurement or reference, a non-positive ``dt`` or a tilt at the Euler singularity
    never reaches the rotors: the tick is rejected without touching any state and the last valid
    command is repeated (hover if none), ``OUT_VALID = 0``. A finite input so large that a power
    overflows (or any non-finite result) is rejected the same way, and the filters and observers
    start afresh from the next valid tick (the telemetry then reads NaN). Returns ``TICK_VALID``,
    ``TICK_REJECTED`` (the input) or ``TICK_RESTARTED`` (an overflow).
    """
    s = 0.0
    for i in range(IN_CHECKED):
        s += inp[i]  # finite iff every term is (the cheap all-finite test of the hot path)
    if not math.isfinite(s) or not inp[IN_DT] > 0.0 or abs(inp[IN_EULER + 1]) >= 1.5:
        _reject(cp, cs, out)
        return TICK_REJECTED
    err = np.zeros(1)
    _tick(cp, cs, inp, out, err)
    c = 0.0
    for i in range(OUT_SIZE_CHECK):
        c += out[_CHECKED[i]]
    if err[0] != 0.0 or not math.isfinite(c):
        cascade_reset(cs)
        for i in range(OUT_CMD, OUT_SIZE):
            out[i] = math.nan
        _reject(cp, cs, out)
        return TICK_RESTARTED
    for i in range(OUT_CMD):
        cs[CS_LAST + i] = out[i]
    cs[CS_HAS_LAST] = 1.0
    return TICK_VALID


#: :func:`cascade_step_impl` compiled for a call from Python (closed loops call the jitable form)
cascade_step = compiled(cascade_step_impl, signature=f"int64({A1}, {A1}, {A1}, {A1})")
