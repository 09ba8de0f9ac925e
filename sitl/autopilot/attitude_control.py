"""The attitude controller of the bundled autopilot, a pure law mirroring PX4's ``mc_att_control``
(``AttitudeControl``), with PX4's ``ControlMath::bodyzToAttitude`` that turns the position
controller's thrust vector into its setpoint.

Frames and units: inertial ENU (z up), body FLU, SI; quaternions ``w, x, y, z`` rotate body vectors
into the inertial frame (:mod:`sitl.autopilot.position_control` gives the conventions). The rate
setpoint goes to :class:`fxt_offboard.control.rate_control.RateController`. No time, I/O or MAVLink.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

from fxt_offboard.base.config import check_fields, field
from fxt_offboard.base.rotations import (
    body_z_in_world,
    quat_canonical,
    quat_conj,
    quat_from_matrix,
    quat_from_two_vectors,
    quat_mul,
    quat_normalize,
)

__all__ = ["PX4_ATTITUDE_DEFAULTS", "AttitudeGains", "AttitudeController", "attitude_from_thrust_yaw", "tilt_angle",
           "clamp"]

V3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


# ------------------------------------------------------------------------------------------ gains
PX4_ATTITUDE_DEFAULTS: Mapping[str, float] = MappingProxyType({
    # PX4 v1.14 src/modules/mc_att_control/mc_att_control_params.c
    "MC_ROLL_P": 6.5, "MC_PITCH_P": 6.5, "MC_YAW_P": 2.8, "MC_YAW_WEIGHT": 0.4,
    "MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 220.0, "MC_YAWRATE_MAX": 200.0,  # deg/s
})
"""PX4's defaults of the attitude loop's parameters, the one copy: :class:`AttitudeGains` and the
SITL's parameter table (:mod:`sitl.autopilot.param_table`) read theirs from it."""
_ATT = PX4_ATTITUDE_DEFAULTS


@dataclass(frozen=True)
class AttitudeGains:
    """PX4 ``MC_ROLL_P``, ``MC_PITCH_P``, ``MC_YAW_P``, ``MC_YAW_WEIGHT`` and the rate limits
    (defaults :data:`PX4_ATTITUDE_DEFAULTS`).

    The default yaw rate limit is much lower than PX4's 200 deg/s: the paper airframe has ~0.18 N m
    of yaw torque at hover (PX4's auto modes use MPC_YAWRAUTO_MAX = 45 deg/s for the same reason).
    """

    p: V3 = field((_ATT["MC_ROLL_P"], _ATT["MC_PITCH_P"], _ATT["MC_YAW_P"]), unit="1/s",
                  doc="rad/s of rate setpoint per rad of error (roll, pitch, yaw)", length=3, min=0.0, max=100.0)
    yaw_weight: float = field(_ATT["MC_YAW_WEIGHT"],
                              doc="yaw share of the attitude error (tilt prioritized, MC_YAW_WEIGHT)",
                              gt=0.0, max=1.0)
    rate_max: V3 = field((math.radians(_ATT["MC_ROLLRATE_MAX"]), math.radians(_ATT["MC_PITCHRATE_MAX"]),
                          math.radians(60.0)), unit="rad/s",
                         doc="body-rate setpoint limits (MC_ROLLRATE_MAX, MC_PITCHRATE_MAX, yaw)",
                         length=3, gt=0.0, max=100.0)

    def __post_init__(self) -> None:
        check_fields(self)


def clamp(v: float, lo: float, hi: float) -> float:
    """``v`` limited to ``[lo, hi]``."""
    return lo if v < lo else (hi if v > hi else v)


def tilt_angle(q_wxyz: Sequence[float]) -> float:
    """Angle between body z and ENU z [rad] (0 = level)."""
    return math.acos(clamp(body_z_in_world(quat_normalize(q_wxyz))[2], -1.0, 1.0))


def attitude_from_thrust_yaw(body_z: Sequence[float], yaw: float) -> Quat:
    """Attitude whose z axis is ``body_z`` (ENU, any length) and whose heading is ``yaw`` [rad]
    (PX4 ``ControlMath::bodyzToAttitude``)."""
    n = math.sqrt(body_z[0] ** 2 + body_z[1] ** 2 + body_z[2] ** 2)
    bz = (0.0, 0.0, 1.0) if not n > 1e-9 else (body_z[0] / n, body_z[1] / n, body_z[2] / n)
    yc = (-math.sin(yaw), math.cos(yaw), 0.0)  # heading's left axis in the horizontal plane
    bx = (yc[1] * bz[2] - yc[2] * bz[1], yc[2] * bz[0] - yc[0] * bz[2], yc[0] * bz[1] - yc[1] * bz[0])
    if bz[2] < 0.0:  # keep the nose forward while inverted
        bx = (-bx[0], -bx[1], -bx[2])
    nx = math.sqrt(bx[0] ** 2 + bx[1] ** 2 + bx[2] ** 2)
    if nx < 1e-6:  # thrust axis horizontal along the heading's left axis
        bx = (0.0, 0.0, 1.0)
    else:
        bx = (bx[0] / nx, bx[1] / nx, bx[2] / nx)
    by = (bz[1] * bx[2] - bz[2] * bx[1], bz[2] * bx[0] - bz[0] * bx[2], bz[0] * bx[1] - bz[1] * bx[0])
    rows = ((bx[0], by[0], bz[0]), (bx[1], by[1], bz[1]), (bx[2], by[2], bz[2]))
    return quat_from_matrix(rows)


# ------------------------------------------------------------------------------------------ attitude
class AttitudeController:
    """PX4 ``mc_att_control`` / ``AttitudeControl::update``: quaternion-error P law, tilt prioritized.

    The desired attitude is split into the shortest tilt that aligns the thrust axes (full weight)
    and the remaining rotation about the thrust axis (weight ``yaw_weight``); the yaw gain is
    divided by that weight so small yaw errors still see ``p[2]``. The error ``2 Im(q^-1 q_sp)``
    (sin of half the angle, times the axis, in body FLU) is multiplied by ``p``, the yaw-rate
    feed-forward (about ENU z) is added in body axes and every axis is clamped to ``rate_max``.
    Stateless apart from the gains (``reset()`` exists for symmetry).
    """

    def __init__(self, gains: AttitudeGains):
        self.gains = gains
        yw = gains.yaw_weight
        self._p = (gains.p[0], gains.p[1], gains.p[2] / yw)

    def reset(self) -> None:
        """Nothing to reset (a pure P law)."""

    def step(self, q_sp_wxyz: Sequence[float], q_wxyz: Sequence[float], yaw_rate_ff: float = 0.0) -> V3:
        """Attitude setpoint and estimate (FLU -> ENU) -> body-rate setpoint [rad/s, FLU]."""
        q = quat_normalize(q_wxyz)
        qd = quat_normalize(q_sp_wxyz)
        yw = self.gains.yaw_weight
        # reduced attitude: rotate the current thrust axis onto the desired one (ENU), then the body
        qd_red = quat_from_two_vectors(body_z_in_world(q), body_z_in_world(qd))
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            qd_red = qd  # upside down: the reduced attitude is not unique, use the full one
        else:
            qd_red = quat_mul(qd_red, q)
        # mix: full tilt plus yaw_weight of the remaining rotation about the thrust axis
        qm = quat_canonical(quat_mul(quat_conj(qd_red), qd))
        w = clamp(qm[0], -1.0, 1.0)
        z = clamp(qm[3], -1.0, 1.0)
        qd = quat_mul(qd_red, (math.cos(yw * math.acos(w)), 0.0, 0.0, math.sin(yw * math.asin(z))))
        qe = quat_canonical(quat_mul(quat_conj(q), qd))
        kp = self._p
        rate = [2.0 * qe[1] * kp[0], 2.0 * qe[2] * kp[1], 2.0 * qe[3] * kp[2]]
        if yaw_rate_ff:
            # ENU z expressed in the body frame = third row of R(q)
            wq, xq, yq, zq = q
            ez_b = (2.0 * (xq * zq - wq * yq), 2.0 * (yq * zq + wq * xq), 1.0 - 2.0 * (xq * xq + yq * yq))
            for i in range(3):
                rate[i] += ez_b[i] * yaw_rate_ff
        lim = self.gains.rate_max
        return (clamp(rate[0], -lim[0], lim[0]), clamp(rate[1], -lim[1], lim[1]), clamp(rate[2], -lim[2], lim[2]))
