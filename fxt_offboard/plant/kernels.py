"""The plant's compiled core (docs/design.md §2.2, §2.3): disturbance evaluation, rotor forces,
rigid-body derivatives and the fixed-step RK4, as numba functions on flat float arrays.

This is the one implementation of the plant's arithmetic: :class:`~fxt_offboard.plant.dynamics.QuadrotorPlant`
and :mod:`~fxt_offboard.plant.disturbances` call it from Python, the compiled closed loops call it directly.
With ``NUMBA_DISABLE_JIT=1`` the same functions run as plain Python (slowly).

Layouts (index constants below):

* plant parameters ``pp``: mass, gravity, rotor inertia, J (3, scaled), rho, l rho, rho_bar,
  omega_min, omega_max, motor lag, linear drag (3), the disturbance time grid;
* disturbance table ``dist``: one row per additive component (constant, step or sinusoid; force in
  the inertial frame [N] or moment about the body axes [N m]);
* state ``x``: pos_enu[3], vel_enu[3], q_wxyz[4], omega_flu[3], rotor_omega[4].

Rotor i is the airframe's rotor i of the layout :data:`fxt_offboard.base.airframe.PLUS`: the rotor
wrench and the gyroscopic speed sum are that module's :func:`~fxt_offboard.base.airframe.rotor_wrench`
and :func:`~fxt_offboard.base.airframe.spin_sum`, the ones the controllers' allocation uses.
"""

from __future__ import annotations

import math

import numpy as np

from fxt_offboard.base.airframe import rotor_wrench, spin_sum
from fxt_offboard.base.arrays import F64, FloatBuf, Floats
from fxt_offboard.base.compiled import A1, A2, compiled, jitable
from fxt_offboard.base.rotations import (
    angle_trig,
    body_from_world,
    euler_acceleration,
    euler_zyx_from_quat,
    world_from_body,
)

__all__ = [
    "PP_SIZE", "PP_MASS", "PP_GRAVITY", "PP_JR", "PP_J", "PP_RHO", "PP_LRHO", "PP_RHOBAR", "PP_OMEGA_MIN",
    "PP_OMEGA_MAX", "PP_LAG", "PP_DRAG", "PP_GRID",
    "DIST_COLS", "DIST_NONE", "DIST_CONSTANT", "DIST_STEP", "DIST_SINUSOID",
    "disturbance_at", "thrust_torque", "clip_rotors", "derivatives", "derivatives_impl", "advance", "advance_impl",
    "truth", "truth_impl",
]

# plant parameters
PP_MASS, PP_GRAVITY, PP_JR, PP_J = 0, 1, 2, 3  # J: 3..5
PP_RHO, PP_LRHO, PP_RHOBAR = 6, 7, 8
PP_OMEGA_MIN, PP_OMEGA_MAX, PP_LAG = 9, 10, 11
PP_DRAG = 12  # 12..14
PP_GRID = 15  # disturbance time grid (0: none)
PP_SIZE = 16

# disturbance rows: kind, target (0 force, 1 moment), value/amplitude[3], freq[3], phase[3], offset[3],
# t_on, t_off, time base (0 absolute, 1 since onset); DIST_NONE rows pad the tables of a batch
DIST_NONE, DIST_CONSTANT, DIST_STEP, DIST_SINUSOID = -1.0, 0.0, 1.0, 2.0
DIST_COLS = 17


@jitable
def disturbance_at(dist: F64, t: float, grid: float) -> tuple[float, float, float, float, float, float]:
    """Sum of the table's components at time ``t``: (fx, fy, fz, mx, my, mz).

    With ``grid`` > 0 a time within 1e-9 grid spacings of a grid point ``k grid`` is evaluated at
    that point: RK4 stage times ``t + h/2`` differ from the half-step grid only by rounding, and
    snapping them makes the disturbance the same function of the step index however the caller
    computed its times.
    """
    if grid > 0.0:
        kf = t / grid
        k = math.floor(kf + 0.5)
        if abs(kf - k) <= 1e-9:
            t = k * grid
    fx = fy = fz = mx = my = mz = 0.0
    for i in range(dist.shape[0]):
        kind = dist[i, 0]
        if kind == DIST_NONE:
            continue
        if kind == DIST_CONSTANT:
            v0, v1, v2 = dist[i, 2], dist[i, 3], dist[i, 4]
        elif kind == DIST_STEP:
            if not (dist[i, 14] <= t < dist[i, 15]):
                continue
            v0, v1, v2 = dist[i, 2], dist[i, 3], dist[i, 4]
        else:
            if t < dist[i, 14]:
                continue
            tau = t if dist[i, 16] == 0.0 else t - dist[i, 14]
            two_pi_tau = 2.0 * math.pi * tau
            v0 = dist[i, 2] * math.sin(two_pi_tau * dist[i, 5] + dist[i, 8]) + dist[i, 11]
            v1 = dist[i, 3] * math.sin(two_pi_tau * dist[i, 6] + dist[i, 9]) + dist[i, 12]
            v2 = dist[i, 4] * math.sin(two_pi_tau * dist[i, 7] + dist[i, 10]) + dist[i, 13]
        if dist[i, 1] == 0.0:
            fx += v0
            fy += v1
            fz += v2
        else:
            mx += v0
            my += v1
            mz += v2
    return fx, fy, fz, mx, my, mz


@jitable
def thrust_torque(pp: Floats, o0: float, o1: float, o2: float, o3: float) -> tuple[float, float, float, float]:
    """Rotor speeds -> (T [N], tau_x, tau_y, tau_z [N m]) by (2.3) and (2.5), the airframe's
    layout (:func:`fxt_offboard.base.airframe.rotor_wrench`)."""
    return rotor_wrench(pp[PP_LRHO], pp[PP_RHO], pp[PP_RHOBAR], o0 * o0, o1 * o1, o2 * o2, o3 * o3)


@jitable
def clip_rotors(pp: Floats, u: Floats, out: FloatBuf) -> bool:
    """Rotor-speed command -> [omega_min, omega_max]; False (``out`` untouched) when non-finite."""
    lo, hi = pp[PP_OMEGA_MIN], pp[PP_OMEGA_MAX]
    for i in range(4):
        if not math.isfinite(u[i]):
            return False
    for i in range(4):
        w = u[i]
        out[i] = lo if w < lo else (hi if w > hi else w)
    return True


@jitable
def _rigid(pp: Floats, x: Floats, thrust: float, tx: float, ty: float, tz: float, om_r: float, d: Floats,
           out: FloatBuf) -> None:
    """Derivatives of the 13 rigid-body states for a rotor wrench and a disturbance (into ``out``):
    the translational dynamics (2.2) and the rotational dynamics (2.4) in their body-rate Newton-Euler
    form (deviation D9, docs/design.md §2.2)."""
    m = pp[PP_MASS]
    jx, jy, jz = pp[PP_J], pp[PP_J + 1], pp[PP_J + 2]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
    # third column of R: thrust direction
    r13 = 2.0 * (qx * qz + qw * qy)
    r23 = 2.0 * (qy * qz - qw * qx)
    r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
    inv_m = 1.0 / m
    h = pp[PP_JR] * om_r
    fx, fy, fz = thrust * r13 + d[0], thrust * r23 + d[1], thrust * r33 + d[2]
    dx, dy, dz = pp[PP_DRAG], pp[PP_DRAG + 1], pp[PP_DRAG + 2]
    if dx > 0.0 or dy > 0.0 or dz > 0.0:
        # linear body drag F = R (-D (R^T v))
        q4 = (qw, qx, qy, qz)
        vb = body_from_world(q4, (x[3], x[4], x[5]))
        fd = world_from_body(q4, (-dx * vb[0], -dy * vb[1], -dz * vb[2]))
        fx, fy, fz = fx + fd[0], fy + fd[1], fz + fd[2]
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3] = fx * inv_m
    out[4] = fy * inv_m
    out[5] = fz * inv_m - pp[PP_GRAVITY]
    out[6] = 0.5 * (-qx * p - qy * q - qz * r)
    out[7] = 0.5 * (qw * p + qy * r - qz * q)
    out[8] = 0.5 * (qw * q - qx * r + qz * p)
    out[9] = 0.5 * (qw * r + qx * q - qy * p)
    # J w_dot = tau + tau_d - w x (J w) - Jr Om_r (w x e3),  w x e3 = (q, -p, 0)
    out[10] = (tx + d[3] - (jz - jy) * q * r - h * q) / jx
    out[11] = (ty + d[4] - (jx - jz) * r * p + h * p) / jy
    out[12] = (tz + d[5] - (jy - jx) * p * q) / jz


@jitable
def _full(pp: Floats, x: Floats, cmd: Floats, d: Floats, out: FloatBuf) -> None:
    """All 17 derivatives: ideal rotors (speeds = command) or first-order lag towards it."""
    lag = pp[PP_LAG]
    if lag > 0.0:
        o0, o1, o2, o3 = x[13], x[14], x[15], x[16]
        k = 1.0 / lag
        out[13], out[14], out[15], out[16] = (cmd[0] - o0) * k, (cmd[1] - o1) * k, (cmd[2] - o2) * k, (cmd[3] - o3) * k
    else:
        o0, o1, o2, o3 = cmd[0], cmd[1], cmd[2], cmd[3]
        out[13] = out[14] = out[15] = out[16] = 0.0
    thrust, tx, ty, tz = thrust_torque(pp, o0, o1, o2, o3)
    _rigid(pp, x, thrust, tx, ty, tz, spin_sum(o0, o1, o2, o3), d, out)


@jitable
def derivatives_impl(pp: Floats, dist: F64, t: float, x: Floats, cmd: Floats, out: FloatBuf) -> None:
    """dx/dt for a clipped rotor command ``cmd`` [rad/s] (docs/design.md §2.2), into ``out`` (17)."""
    d = disturbance_at(dist, t, pp[PP_GRID])
    _full(pp, x, cmd, d, out)


derivatives = compiled(derivatives_impl, signature=f"void({A1}, {A2}, float64, {A1}, {A1}, {A1})")


@jitable
def _normalize_quat(x: FloatBuf) -> None:
    n = 1.0 / math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    x[6] *= n
    x[7] *= n
    x[8] *= n
    x[9] *= n


@jitable(allocates=True)
def _advance_generic(pp: Floats, dist: F64, t: float, x: FloatBuf, cmd: Floats, h: float, n: int) -> None:
    """Plain RK4 on :func:`derivatives` (motor lag or drag: the velocity feeds back)."""
    grid = pp[PP_GRID]
    hh = 0.5 * h
    h6 = h / 6.0
    k1, k2, k3, k4, y = np.empty(17), np.empty(17), np.empty(17), np.empty(17), np.empty(17)
    for k in range(n):
        tk = t + k * h
        _full(pp, x, cmd, disturbance_at(dist, tk, grid), k1)
        for i in range(17):
            y[i] = x[i] + hh * k1[i]
        dm = disturbance_at(dist, tk + hh, grid)
        _full(pp, y, cmd, dm, k2)
        for i in range(17):
            y[i] = x[i] + hh * k2[i]
        _full(pp, y, cmd, dm, k3)
        for i in range(17):
            y[i] = x[i] + h * k3[i]
        _full(pp, y, cmd, disturbance_at(dist, tk + h, grid), k4)
        for i in range(17):
            x[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        _normalize_quat(x)


@jitable
def _stage(qw: float, qx: float, qy: float, qz: float, p: float, q: float, r: float, tm: float,
           tx: float, ty: float, tz: float, hq: float, d: Floats, ix: float, iy: float, iz: float,
           cx: float, cy: float, cz: float, inv_m: float,
           g: float) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """One RK4 stage of the ideal-rotor path: (q_wxyz', omega', vel') of the rigid body, (2.2) and
    (2.4) in body rates as in :func:`_rigid`."""
    return (
        0.5 * (-qx * p - qy * q - qz * r),
        0.5 * (qw * p + qy * r - qz * q),
        0.5 * (qw * q - qx * r + qz * p),
        0.5 * (qw * r + qx * q - qy * p),
        (tx + d[3] - hq * q) * ix - cx * q * r,
        (ty + d[4] + hq * p) * iy - cy * r * p,
        (tz + d[5]) * iz - cz * p * q,
        tm * 2.0 * (qx * qz + qw * qy) + d[0] * inv_m,
        tm * 2.0 * (qy * qz - qw * qx) + d[1] * inv_m,
        tm * (1.0 - 2.0 * (qx * qx + qy * qy)) + d[2] * inv_m - g,
    )


@jitable(allocates=True)
def advance_impl(pp: Floats, dist: F64, t: float, x: FloatBuf, u: Floats, h: float, n: int) -> bool:
    """``n`` RK4 steps of length ``h`` from ``t`` with the rotor command ``u`` held (zero-order hold),
    ``x`` updated in place; False (``x`` untouched) for a non-finite command.

    With ideal rotors and no drag the rotational states do not depend on the translational ones, so
    velocity and position follow from the stage attitudes in closed form (pos' = pos + h v +
    h^2/6 (a1 + a2 + a3)): identical to RK4 on :func:`derivatives` up to rounding. The quaternion is
    renormalized after every step (RK4 drifts by O(h^5)).
    """
    cmd = np.empty(4)
    if not clip_rotors(pp, u, cmd):
        return False
    for i in range(4):
        x[13 + i] = x[13 + i] if pp[PP_LAG] > 0.0 else cmd[i]
    if pp[PP_LAG] > 0.0 or pp[PP_DRAG] > 0.0 or pp[PP_DRAG + 1] > 0.0 or pp[PP_DRAG + 2] > 0.0:
        _advance_generic(pp, dist, t, x, cmd, h, n)
        return True
    grid = pp[PP_GRID]
    jx, jy, jz = pp[PP_J], pp[PP_J + 1], pp[PP_J + 2]
    cx, cy, cz = (jz - jy) / jx, (jx - jz) / jy, (jy - jx) / jz
    ix, iy, iz = 1.0 / jx, 1.0 / jy, 1.0 / jz
    inv_m = 1.0 / pp[PP_MASS]
    g = pp[PP_GRAVITY]
    thrust, tx, ty, tz = thrust_torque(pp, cmd[0], cmd[1], cmd[2], cmd[3])
    tm = thrust * inv_m
    hq = pp[PP_JR] * spin_sum(cmd[0], cmd[1], cmd[2], cmd[3])
    hh = 0.5 * h
    h6 = h / 6.0
    hh6 = h * h6
    px, py, pz, vx, vy, vz = x[0], x[1], x[2], x[3], x[4], x[5]
    qw, qx, qy, qz, p, q, r = x[6], x[7], x[8], x[9], x[10], x[11], x[12]
    d1 = disturbance_at(dist, t, grid)
    for k in range(n):
        tk = t + k * h
        d0 = d1
        dm = disturbance_at(dist, tk + hh, grid)
        d1 = disturbance_at(dist, tk + h, grid)
        a1 = _stage(qw, qx, qy, qz, p, q, r, tm, tx, ty, tz, hq, d0, ix, iy, iz, cx, cy, cz, inv_m, g)
        a2 = _stage(qw + hh * a1[0], qx + hh * a1[1], qy + hh * a1[2], qz + hh * a1[3],
                    p + hh * a1[4], q + hh * a1[5], r + hh * a1[6], tm, tx, ty, tz, hq, dm, ix, iy, iz, cx, cy, cz,
                    inv_m, g)
        a3 = _stage(qw + hh * a2[0], qx + hh * a2[1], qy + hh * a2[2], qz + hh * a2[3],
                    p + hh * a2[4], q + hh * a2[5], r + hh * a2[6], tm, tx, ty, tz, hq, dm, ix, iy, iz, cx, cy, cz,
                    inv_m, g)
        a4 = _stage(qw + h * a3[0], qx + h * a3[1], qy + h * a3[2], qz + h * a3[3],
                    p + h * a3[4], q + h * a3[5], r + h * a3[6], tm, tx, ty, tz, hq, d1, ix, iy, iz, cx, cy, cz,
                    inv_m, g)
        px += h * vx + hh6 * (a1[7] + a2[7] + a3[7])
        py += h * vy + hh6 * (a1[8] + a2[8] + a3[8])
        pz += h * vz + hh6 * (a1[9] + a2[9] + a3[9])
        vx += h6 * (a1[7] + 2.0 * (a2[7] + a3[7]) + a4[7])
        vy += h6 * (a1[8] + 2.0 * (a2[8] + a3[8]) + a4[8])
        vz += h6 * (a1[9] + 2.0 * (a2[9] + a3[9]) + a4[9])
        qw += h6 * (a1[0] + 2.0 * (a2[0] + a3[0]) + a4[0])
        qx += h6 * (a1[1] + 2.0 * (a2[1] + a3[1]) + a4[1])
        qy += h6 * (a1[2] + 2.0 * (a2[2] + a3[2]) + a4[2])
        qz += h6 * (a1[3] + 2.0 * (a2[3] + a3[3]) + a4[3])
        p += h6 * (a1[4] + 2.0 * (a2[4] + a3[4]) + a4[4])
        q += h6 * (a1[5] + 2.0 * (a2[5] + a3[5]) + a4[5])
        r += h6 * (a1[6] + 2.0 * (a2[6] + a3[6]) + a4[6])
        nq = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw *= nq
        qx *= nq
        qy *= nq
        qz *= nq
    x[0], x[1], x[2], x[3], x[4], x[5] = px, py, pz, vx, vy, vz
    x[6], x[7], x[8], x[9], x[10], x[11], x[12] = qw, qx, qy, qz, p, q, r
    return True


advance = compiled(advance_impl, signature=f"boolean({A1}, {A2}, float64, {A1}, {A1}, float64, int64)")


@jitable(allocates=True)
def truth_impl(pp: Floats, dist: F64, t: float, x: Floats, u: Floats, xd: FloatBuf, out: FloatBuf) -> bool:
    """The truth a lumped-disturbance observer is judged against, at ``t`` for the rotor command
    ``u``: the linear acceleration (inertial, m/s^2), the Euler-angle accelerations
    ``eta_dd = W^-1 (w_dot - W_dot eta_dot)`` (rad/s^2) and the external force (inertial, N) and
    moment (body, N m), into ``out`` (12); ``xd`` receives the 17 derivatives. False (nothing
    written) for a non-finite command."""
    cmd = np.empty(4)
    if not clip_rotors(pp, u, cmd):
        return False
    derivatives_impl(pp, dist, t, x, cmd, xd)
    eta = euler_zyx_from_quat((x[6], x[7], x[8], x[9]))
    eta_dd = euler_acceleration(angle_trig(eta[0], eta[1]), (x[10], x[11], x[12]), (xd[10], xd[11], xd[12]))
    d = disturbance_at(dist, t, pp[PP_GRID])
    for i in range(3):
        out[i] = xd[3 + i]
        out[3 + i] = eta_dd[i]
    for i in range(6):
        out[6 + i] = d[i]
    return True


truth = compiled(truth_impl, signature=f"boolean({A1}, {A2}, float64, {A1}, {A1}, {A1}, {A1})")
