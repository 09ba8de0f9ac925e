"""Rotations, the one module for them: quaternions ``q_wxyz``, ZYX Euler angles, angle wrapping,
and the Euler-angle kinematics ``W(eta)`` of the paper's model (docs/design.md §1, §6).

Every rotation here maps **body** vectors into the **world** (inertial) frame, whatever the pair
of frames is (ENU/FLU in the plant and the laws, NED/FRD on MAVLink): ``q_wxyz`` is the Hamilton
quaternion of that rotation, ``R(q)`` its matrix, and the function names say the direction
(``world_from_body``, ``body_from_world``). ZYX Euler angles are ``(roll, pitch, yaw)`` with
``R = Rz(yaw) Ry(pitch) Rx(roll)``, eq. (2.1). Converting between ENU/FLU and NED/FRD is not a
rotation of the vehicle but a change of convention: that lives in :mod:`fxt_offboard.base.frames`.

Scalar code on tuples (the hot paths call these every tick), usable inside the compiled cores
(:func:`~fxt_offboard.base.compiled.jitable`); the ``*_array`` variants work on numpy arrays of
shape (N, ...).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, TypeVar

import numpy as np

from fxt_offboard.base.arrays import F64
from fxt_offboard.base.compiled import jitable

__all__ = [
    "wrap_pi",
    "quat_mul",
    "quat_conj",
    "quat_normalize",
    "quat_canonical",
    "quat_from_euler_zyx",
    "euler_zyx_from_quat",
    "euler_zyx_from_quat_array",
    "matrix_from_quat",
    "quat_from_matrix",
    "quat_from_two_vectors",
    "world_from_body",
    "body_from_world",
    "world_from_body_array",
    "body_z_in_world",
    "yaw_from_quat",
    "angle_trig",
    "thrust_axis",
    "w_mul",
    "w_inv_mul",
    "w_dot_mul",
    "euler_acceleration",
]

V3 = tuple[float, float, float]
Q = tuple[float, float, float, float]
A = TypeVar("A", float, F64)  # wrap_pi's angle: a float or an array of them
Trig = tuple[float, float, float, float]

_TWO_PI = 2.0 * math.pi


@jitable
def wrap_pi(a: A) -> A:
    """Wrap an angle [rad] (a float or a numpy array) to (-pi, pi]."""
    return math.pi - (math.pi - a) % _TWO_PI


# ---------------------------------------------------------------------------------- quaternions
@jitable
def quat_mul(a: Sequence[float], b: Sequence[float]) -> Q:
    """Hamilton product ``a (x) b`` of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@jitable
def quat_conj(q: Sequence[float]) -> Q:
    """Conjugate (the inverse rotation of a unit quaternion)."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Sequence[float]) -> Q:
    """``q / |q|``; a zero or non-finite quaternion is an error."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"not a quaternion: {tuple(q)!r}")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


@jitable
def quat_canonical(q: Sequence[float]) -> Q:
    """The representative with w >= 0 (q and -q are the same rotation; PX4 ``Quaternion::canonical``)."""
    return (q[0], q[1], q[2], q[3]) if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


@jitable
def quat_from_euler_zyx(roll: float, pitch: float, yaw: float) -> Q:
    """ZYX Euler angles (R = Rz(yaw) Ry(pitch) Rx(roll), eq. (2.1)) -> unit quaternion w, x, y, z."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@jitable
def _zyx_terms(w: Any, x: Any, y: Any, z: Any) -> tuple[Any, Any, Any, Any, Any]:  # floats or arrays
    """The rotation-matrix entries ZYX Euler angles come from, ``(R32, R33, R31, R21, R11)`` of a
    unit quaternion: arithmetic only, so floats and numpy arrays alike."""
    return (2 * (y * z + w * x), 1 - 2 * (x * x + y * y), 2 * (x * z - w * y), 2 * (x * y + w * z),
            1 - 2 * (y * y + z * z))


@jitable
def euler_zyx_from_quat(q_wxyz: Sequence[float]) -> V3:
    """Unit quaternion w, x, y, z -> ZYX Euler (roll, pitch, yaw) [rad]:
    ``roll = atan2(R32, R33)``, ``pitch = -asin(R31)``, ``yaw = atan2(R21, R11)``."""
    w, x, y, z = q_wxyz
    r32, r33, r31, r21, r11 = _zyx_terms(w, x, y, z)
    r31 = -1.0 if r31 < -1.0 else (1.0 if r31 > 1.0 else r31)
    return (math.atan2(r32, r33), -math.asin(r31), math.atan2(r21, r11))


def euler_zyx_from_quat_array(q_wxyz: np.ndarray) -> np.ndarray:
    """:func:`euler_zyx_from_quat` row by row: quaternions (N, 4) w, x, y, z -> (N, 3) roll, pitch,
    yaw [rad] (a non-finite quaternion gives non-finite angles)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    r32, r33, r31, r21, r11 = _zyx_terms(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
    return np.stack([np.arctan2(r32, r33), -np.arcsin(np.clip(r31, -1.0, 1.0)), np.arctan2(r21, r11)], axis=1)


@jitable
def matrix_from_quat(q_wxyz: Sequence[float]) -> tuple[V3, V3, V3]:
    """Body -> world rotation matrix (rows) of a unit quaternion w, x, y, z."""
    w, x, y, z = q_wxyz
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quat_from_matrix(r: Sequence[Sequence[float]]) -> Q:
    """Rotation matrix (rows) -> unit quaternion with w >= 0 (Shepperd's method)."""
    tr = r[0][0] + r[1][1] + r[2][2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s)
    elif r[0][0] > r[1][1] and r[0][0] > r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[0][0] - r[1][1] - r[2][2])
        q = ((r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s)
    elif r[1][1] > r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[1][1] - r[0][0] - r[2][2])
        q = ((r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r[2][2] - r[0][0] - r[1][1])
        q = ((r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s)
    return quat_canonical(quat_normalize(q))


def quat_from_two_vectors(u: Sequence[float], v: Sequence[float]) -> Q:
    """Shortest rotation taking unit vector ``u`` to unit vector ``v`` (PX4 ``Quaternion(src, dst)``)."""
    d = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
    cx, cy, cz = u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]
    if d < -1.0 + 1e-6:  # antiparallel: half turn about any axis orthogonal to u
        ax = (abs(u[0]), abs(u[1]), abs(u[2]))
        if ax[0] < ax[1]:
            axis = (0.0, u[2], -u[1]) if ax[0] < ax[2] else (u[1], -u[0], 0.0)
        else:
            axis = (-u[2], 0.0, u[0]) if ax[1] < ax[2] else (u[1], -u[0], 0.0)
        return quat_normalize((0.0, *axis))
    return quat_normalize((1.0 + d, cx, cy, cz))


@jitable
def world_from_body(q_wxyz: Sequence[float], v_body: Sequence[float]) -> V3:
    """``R(q) v``: a body-frame vector in the world frame."""
    w, x, y, z = q_wxyz
    return (
        (1 - 2 * (y * y + z * z)) * v_body[0] + 2 * (x * y - w * z) * v_body[1] + 2 * (x * z + w * y) * v_body[2],
        2 * (x * y + w * z) * v_body[0] + (1 - 2 * (x * x + z * z)) * v_body[1] + 2 * (y * z - w * x) * v_body[2],
        2 * (x * z - w * y) * v_body[0] + 2 * (y * z + w * x) * v_body[1] + (1 - 2 * (x * x + y * y)) * v_body[2],
    )


@jitable
def body_from_world(q_wxyz: Sequence[float], v_world: Sequence[float]) -> V3:
    """``R(q)^T v``: a world-frame vector in the body frame."""
    r = matrix_from_quat(q_wxyz)
    v = v_world
    return (r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
            r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
            r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2])


def world_from_body_array(q_wxyz: np.ndarray, v_body: np.ndarray) -> np.ndarray:
    """``R(q) v`` row by row: quaternions (N, 4) w, x, y, z and vectors (N, 3)."""
    w = q_wxyz[:, :1]
    u = q_wxyz[:, 1:]
    t = 2.0 * np.cross(u, v_body)
    return v_body + w * t + np.cross(u, t)


@jitable
def body_z_in_world(q_wxyz: Sequence[float]) -> V3:
    """Third column of R(q): the body z (thrust) axis in the world frame."""
    w, x, y, z = q_wxyz
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


@jitable
def yaw_from_quat(q_wxyz: Sequence[float]) -> float:
    """ZYX yaw of a unit quaternion [rad] (the third angle of :func:`euler_zyx_from_quat`)."""
    w, x, y, z = q_wxyz
    return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


# ------------------------------------------------------------------------ Euler-angle kinematics
@jitable
def angle_trig(roll: float, pitch: float) -> Trig:
    """``(cos roll, sin roll, cos pitch, sin pitch)``, computed once per tick for the functions below."""
    return (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch))


@jitable
def thrust_axis(tr: Trig, yaw: float) -> V3:
    """Third column of R(eta) (2.1): the body z axis in the world frame, from ZYX angles."""
    cph, sph, cth, sth = tr
    cps, sps = math.cos(yaw), math.sin(yaw)
    return (cps * sth * cph + sps * sph, sps * sth * cph - cps * sph, cth * cph)


@jitable
def w_mul(tr: Trig, v: Sequence[float]) -> V3:
    """``W(eta) v`` with W = [[1, 0, -s_th], [0, c_ph, s_ph c_th], [0, -s_ph, c_ph c_th]]
    (Euler-angle rates -> body rates, ``w_b = W(eta) eta_dot``)."""
    cph, sph, cth, sth = tr
    return (v[0] - sth * v[2], cph * v[1] + sph * cth * v[2], -sph * v[1] + cph * cth * v[2])


@jitable
def w_inv_mul(tr: Trig, w: Sequence[float]) -> V3:
    """``W(eta)^-1 w`` (body rates -> Euler-angle rates); valid for |pitch| < pi/2."""
    cph, sph, cth, sth = tr
    tth = sth / cth
    return (
        w[0] + sph * tth * w[1] + cph * tth * w[2],
        cph * w[1] - sph * w[2],
        (sph * w[1] + cph * w[2]) / cth,
    )


@jitable
def w_dot_mul(tr: Trig, roll_rate: float, pitch_rate: float, v: Sequence[float]) -> V3:
    """``W_dot(eta, eta_dot) v``, the time derivative of W (docs/design.md §1)."""
    cph, sph, cth, sth = tr
    return (
        -cth * pitch_rate * v[2],
        -sph * roll_rate * v[1] + (cph * cth * roll_rate - sph * sth * pitch_rate) * v[2],
        -cph * roll_rate * v[1] + (-sph * cth * roll_rate - cph * sth * pitch_rate) * v[2],
    )


@jitable
def euler_acceleration(tr: Trig, w_b: Sequence[float], w_b_dot: Sequence[float]) -> V3:
    """``eta_dd = W^-1 (w_b_dot - W_dot eta_dot)`` with ``eta_dot = W^-1 w_b``: Euler-angle
    accelerations from body rates and their derivative."""
    eta_dot = w_inv_mul(tr, w_b)
    wd = w_dot_mul(tr, eta_dot[0], eta_dot[1], eta_dot)
    return w_inv_mul(tr, (w_b_dot[0] - wd[0], w_b_dot[1] - wd[1], w_b_dot[2] - wd[2]))
