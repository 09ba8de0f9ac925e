"""The one place where MAVLink frames meet the paper's frames (both the SITL and the offboard use it).

MAVLink (PX4): local frame **NED** (x north, y east, z down), body frame **FRD** (x forward, y right,
z down), quaternions ``q_wxyz`` rotating FRD vectors into NED, yaw measured from north, clockwise.
Paper / plant / controllers: inertial **ENU** (x east, y north, z up), body **FLU** (x forward, y left,
z up), ZYX Euler angles, yaw measured from east, counter-clockwise.

    pos/vel:  NED (n, e, d)  <->  ENU (e, n, -d)
    body:     FRD (p, q, r)  <->  FLU (p, -q, -r)
    attitude: R_ned_frd = A R_enu_flu B,  A = [[0,1,0],[1,0,0],[0,0,-1]],  B = diag(1, -1, -1)
              i.e. roll_frd = roll_flu, pitch_frd = -pitch_flu, yaw_ned = pi/2 - yaw_enu

Every function is its own inverse partner; sign tests live in tests/test_frames.py.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol, Self, TypeVar

from fxt_offboard.base.rotations import quat_canonical, quat_mul, wrap_pi

__all__ = [
    "ned_from_enu",
    "enu_from_ned",
    "frd_from_flu",
    "flu_from_frd",
    "q_ned_frd_from_enu_flu",
    "q_enu_flu_from_ned_frd",
    "euler_ned_frd_from_enu_flu",
    "euler_enu_flu_from_ned_frd",
    "yaw_ned_from_enu",
    "yaw_enu_from_ned",
]

V3 = tuple[float, float, float]


class _Signed(Protocol):
    def __neg__(self) -> Self: ...


# a component: a float, or a column of them (an array) to convert many vectors at once
C = TypeVar("C", bound=_Signed)
Q = tuple[float, float, float, float]
_S = math.sqrt(0.5)


def ned_from_enu(v: Sequence[C]) -> tuple[C, C, C]:
    """Position / velocity / force: ENU (e, n, u) -> NED (n, e, d)."""
    return (v[1], v[0], -v[2])


def enu_from_ned(v: Sequence[C]) -> tuple[C, C, C]:
    """Position / velocity / force: NED (n, e, d) -> ENU (e, n, u)."""
    return (v[1], v[0], -v[2])


def frd_from_flu(v: Sequence[C]) -> tuple[C, C, C]:
    """Body vector (rates, torques): FLU -> FRD."""
    return (v[0], -v[1], -v[2])


def flu_from_frd(v: Sequence[C]) -> tuple[C, C, C]:
    """Body vector (rates, torques): FRD -> FLU."""
    return (v[0], -v[1], -v[2])


_Q_A = (0.0, _S, _S, 0.0)  # ENU -> NED: rotation by pi about (1, 1, 0)/sqrt 2
_Q_B = (0.0, 1.0, 0.0, 0.0)  # FRD -> FLU: rotation by pi about x


def q_ned_frd_from_enu_flu(q: Sequence[float]) -> Q:
    """Attitude quaternion (w, x, y, z), FLU->ENU  ->  FRD->NED."""
    return quat_canonical(quat_mul(quat_mul(_Q_A, q), _Q_B))


def q_enu_flu_from_ned_frd(q: Sequence[float]) -> Q:
    """Attitude quaternion (w, x, y, z), FRD->NED  ->  FLU->ENU (A and B are their own inverses)."""
    return quat_canonical(quat_mul(quat_mul(_Q_A, q), _Q_B))


def yaw_ned_from_enu(yaw_enu: float) -> float:
    """Heading: from east counter-clockwise -> from north clockwise, wrapped to (-pi, pi]."""
    return wrap_pi(math.pi / 2 - yaw_enu)


def yaw_enu_from_ned(yaw_ned: float) -> float:
    return wrap_pi(math.pi / 2 - yaw_ned)


def euler_ned_frd_from_enu_flu(euler: Sequence[float]) -> V3:
    """ZYX Euler (roll, pitch, yaw) of FLU in ENU -> of FRD in NED (PX4's ATTITUDE convention)."""
    return (euler[0], -euler[1], yaw_ned_from_enu(euler[2]))


def euler_enu_flu_from_ned_frd(euler: Sequence[float]) -> V3:
    return (euler[0], -euler[1], yaw_enu_from_ned(euler[2]))
