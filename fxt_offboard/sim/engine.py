"""The compiled closed loop: plant, controller tick and the flight-log row in one numba loop.

One tick (docs/design.md §11, §13), the same whichever path runs it:

1. measure: position, velocity, ZYX Euler angles and body rates of the plant state, and the
   mission's piecewise-constant reference at ``t = k dt`` (:func:`_measure`);
2. the controller tick (:func:`fxt_offboard.control.cascade.cascade_step` for the four built-in
   controllers; any other controller's ``step`` from Python);
3. record and advance: the true lumped disturbances at the tick (plant derivative minus the
   observers' model), one flight-log row, then ``sub`` RK4 plant steps with the command held
   (:func:`_record_and_advance`); a state that is non-finite or beyond 10 km stops the run.

:func:`fly_ticks` runs ticks ``k0..k1`` of one run entirely compiled (:func:`fly`, which
:func:`fxt_offboard.sim.parallel.fly_group` runs for many runs at once); :func:`measure_tick` and
:func:`record_tick` are the two halves around a controller stepped from Python. The log row layout
is :data:`LOG_SLICES` (the order of :data:`~fxt_offboard.sim.flightlog.LOG_FIELDS`).
"""

from __future__ import annotations

import math

import numpy as np

from fxt_offboard.base.compiled import A1, A2, compiled, jitable
from fxt_offboard.base.rotations import euler_zyx_from_quat
from fxt_offboard.control import cascade as C
from fxt_offboard.plant import kernels as K
from fxt_offboard.sim.flightlog import LOG_FIELDS

__all__ = ["LOG_SLICES", "LOG_WIDTH", "REF_COLS", "fly_ticks", "fly", "measure_tick", "record_tick",
           "STOP_DIVERGED_Z", "SCRATCH", "link_cores"]

#: field name -> (first column, number of columns, 0 for a scalar) of a log row
LOG_SLICES: dict[str, tuple[int, int]] = {}
_c = 0
for _name, (_cols, _) in LOG_FIELDS.items():
    LOG_SLICES[_name] = (_c, _cols)
    _c += max(_cols, 1)
LOG_WIDTH = _c

(L_T, L_POS, L_VEL, L_EULER, L_OMEGA, L_POS_REF, L_VEL_REF, L_YAW_REF, L_EULER_DES, L_RATE_SP, L_THRUST,
 L_TORQUE, L_ROTOR_CMD, L_ROTOR, L_SAT, L_DHAT_T, L_DTRUE_T, L_DHAT_R, L_DTRUE_R, L_FORCE, L_MOMENT) = \
    (LOG_SLICES[n][0] for n in ("t", "pos", "vel", "euler", "omega", "pos_ref", "vel_ref", "yaw_ref", "euler_des",
                                "rate_sp", "thrust_cmd", "torque_cmd", "rotor_cmd", "rotor", "saturated",
                                "d_hat_trans", "d_true_trans", "d_hat_rot", "d_true_rot", "force_ext", "moment_ext"))

#: reference table columns: pos_enu[3], vel_enu[3], yaw [rad], yaw rate [rad/s]
REF_COLS = 8
STOP_DIVERGED_Z = 1e4  # |z| beyond 10 km: the run is lost
SCRATCH = 29  # floats of record scratch: 17 derivatives, 12 truth values


#: the plant's truth and RK4 as :func:`_record_and_advance` calls them (bound to the compiled cores
#: of :mod:`fxt_offboard.plant.kernels` by :func:`link_plant`, as the halves below are by :func:`link_cores`)
_truth = K.truth_impl
_advance = K.advance_impl


def link_plant() -> None:
    """Bind the record half's plant calls to the compiled :data:`fxt_offboard.plant.kernels.truth` and
    :data:`~fxt_offboard.plant.kernels.advance`."""
    global _truth, _advance
    _truth, _advance = K.truth.load(), K.advance.load()


@jitable
def _measure(x, k, t, ref_t, ref_v, noise, noisy, hist, d, inp):
    """The controller's inputs at tick ``k`` (time ``t``; ``IN_*`` of the cascade): the plant state
    ``d`` ticks ago (``hist``, at least ``d + 1`` rows, keeps the last states; docs/design.md §2.4)
    plus, when ``noisy``, row ``k`` of ``noise``; the rotor speeds of that state; the reference
    step active at ``t`` (times before the first step get the first)."""
    src = x
    if d > 0:
        for i in range(17):
            hist[k % (d + 1), i] = x[i]
        src = hist[(k - d) % (d + 1)] if k >= d else hist[0]
    for i in range(6):
        inp[C.IN_POS + i] = src[i]
    eul = euler_zyx_from_quat((src[6], src[7], src[8], src[9]))
    inp[C.IN_EULER], inp[C.IN_EULER + 1], inp[C.IN_EULER + 2] = eul
    inp[C.IN_OMEGA], inp[C.IN_OMEGA + 1], inp[C.IN_OMEGA + 2] = src[10], src[11], src[12]
    for i in range(4):
        inp[C.IN_ROTOR + i] = src[13 + i]
    if noisy:
        for i in range(12):
            inp[C.IN_POS + i] += noise[k, i]
    j = 0
    while j + 1 < ref_t.shape[0] and ref_t[j + 1] <= t:  # bisect_right - 1 over a short table
        j += 1
    for i in range(REF_COLS):
        inp[C.IN_REF_POS + i] = ref_v[j, i]


@jitable
def _put(row, at, src, first, n):
    for i in range(n):
        row[at + i] = src[first + i]


@jitable
def _record_and_advance(pp, dist, x, t, h, sub, inp, out, row, scratch):
    """Log row of the tick (``out``: the command and the controller's current status, ``OUT_*``),
    then ``sub`` RK4 steps of length ``h``. False when the run has diverged."""
    xd, tru = scratch[0:17], scratch[17:SCRATCH]
    _truth(pp, dist, t, x, out[C.OUT_ROTOR:C.OUT_ROTOR + 4], xd, tru)

    row[L_T] = t
    _put(row, L_POS, x, 0, 6)  # the true pos, vel, euler, omega (the measurement may be noisy or late)
    eul = euler_zyx_from_quat((x[6], x[7], x[8], x[9]))
    row[L_EULER], row[L_EULER + 1], row[L_EULER + 2] = eul
    _put(row, L_OMEGA, x, 10, 3)
    _put(row, L_POS_REF, inp, C.IN_REF_POS, 7)  # pos_ref, vel_ref, yaw_ref
    _put(row, L_EULER_DES, out, C.OUT_EULER_DES, 3)
    _put(row, L_RATE_SP, out, C.OUT_RATE_SP, 3)
    row[L_THRUST] = out[C.OUT_THRUST_SP]
    _put(row, L_TORQUE, out, C.OUT_TORQUE, 3)
    _put(row, L_ROTOR_CMD, out, C.OUT_ROTOR, 4)
    _put(row, L_ROTOR, x if pp[K.PP_LAG] > 0.0 else out, 13 if pp[K.PP_LAG] > 0.0 else C.OUT_ROTOR, 4)
    row[L_SAT] = 1.0 if out[C.OUT_SAT] != 0.0 else 0.0
    _put(row, L_DHAT_T, out, C.OUT_D_HAT_T, 3)
    for i in range(3):
        row[L_DTRUE_T + i] = tru[i] - out[C.OUT_TRANS_MODEL + i]
    _put(row, L_DHAT_R, out, C.OUT_D_HAT_R, 3)
    for i in range(3):
        row[L_DTRUE_R + i] = tru[3 + i] - out[C.OUT_ROT_MODEL + i]
    _put(row, L_FORCE, tru, 6, 6)  # force_ext, moment_ext

    _advance(pp, dist, t, x, out[C.OUT_ROTOR:C.OUT_ROTOR + 4], h, sub)
    s = 0.0
    for i in range(17):
        s += x[i]
    return math.isfinite(s) and abs(x[2]) <= STOP_DIVERGED_Z


@compiled(signature=f"void({A1}, int64, float64, {A1}, {A2}, {A2}, boolean, {A2}, int64, {A1})", allocates=False)
def measure_tick(x, k, t, ref_t, ref_v, noise, noisy, hist, d, inp):
    """:func:`_measure`, compiled (for a controller stepped from Python, and linked into the loops)."""
    _measure(x, k, t, ref_t, ref_v, noise, noisy, hist, d, inp)


@compiled(signature=f"boolean({A1}, {A2}, {A1}, float64, float64, int64, {A1}, {A1}, {A1}, {A1})", prepare=link_plant,
          allocates=False)
def record_tick(pp, dist, x, t, h, sub, inp, out, row, scratch):
    """:func:`_record_and_advance`, compiled (``scratch``: :data:`SCRATCH` floats)."""
    return _record_and_advance(pp, dist, x, t, h, sub, inp, out, row, scratch)


#: the three halves :func:`fly` calls: their jitable forms (interpreted, with NUMBA_DISABLE_JIT=1),
#: bound to the compiled cores by :func:`link_cores` before a loop is compiled, so that each is
#: compiled once and linked into every loop instead of compiled again inside each (the cascade alone
#: takes seconds)
_measure_step = _measure
_cascade_step = C.cascade_step_impl
_record_step = _record_and_advance


def link_cores() -> None:
    """Bind :func:`fly`'s halves to the compiled :func:`measure_tick`,
    :data:`~fxt_offboard.control.cascade.cascade_step` and :func:`record_tick`."""
    global _measure_step, _cascade_step, _record_step
    _measure_step, _cascade_step, _record_step = measure_tick.load(), C.cascade_step.load(), record_tick.load()


@jitable(allocates=True)
def fly(pp, dist, cp, cs, x, ref_t, ref_v, noise, noisy, hist, d, dt, h, sub, k0, k1, out, log):
    """Ticks ``k0 <= k < k1`` of one run, rows ``k - k0`` of ``log``; returns the number of ticks
    flown (fewer when the run diverged: the last row is the tick that found it)."""
    inp = np.empty(C.IN_SIZE)
    scratch = np.empty(SCRATCH)
    inp[C.IN_DT] = dt
    return _fly_loop(pp, dist, cp, cs, x, ref_t, ref_v, noise, noisy, hist, d, dt, h, sub, k0, k1, out, log, inp,
                     scratch)


@jitable
def _fly_loop(pp, dist, cp, cs, x, ref_t, ref_v, noise, noisy, hist, d, dt, h, sub, k0, k1, out, log, inp, scratch):
    """:func:`fly`'s ticks, with its work arrays (no reference counts in the loop)."""
    for k in range(k0, k1):
        t = k * dt
        _measure_step(x, k, t, ref_t, ref_v, noise, noisy, hist, d, inp)
        _cascade_step(cp, cs, inp, out)
        if not _record_step(pp, dist, x, t, h, sub, inp, out, log[k - k0], scratch):
            return k - k0 + 1
    return k1 - k0


@compiled(signature=f"int64({A1}, {A2}, {A1}, {A1}, {A1}, {A1}, {A2}, {A2}, boolean, {A2}, int64, float64, float64, "
                    f"int64, int64, int64, {A1}, {A2})", prepare=link_cores)
def fly_ticks(pp, dist, cp, cs, x, ref_t, ref_v, noise, noisy, hist, d, dt, h, sub, k0, k1, out, log):
    """Ticks ``k0..k1`` of one run with a built-in controller, ``x``/``cs``/``hist``/``out`` updated
    in place (``out`` carries the controller's status between calls); returns the ticks flown."""
    return fly(pp, dist, cp, cs, x, ref_t, ref_v, noise, noisy, hist, d, dt, h, sub, k0, k1, out, log)
