"""The position controller of the bundled autopilot, a pure law mirroring PX4's ``mc_pos_control``
(``PositionControl``, ``ControlMath``); the attitude controller it hands its setpoint to is
:mod:`sitl.autopilot.attitude_control` (PX4's ``mc_att_control``).

Frames and units: inertial ENU (z up), body FLU (x forward, y left, z up), SI; quaternions are
``w, x, y, z`` and rotate body vectors into the inertial frame (FLU -> ENU), yaw is about +z_ENU
from +x_ENU. PX4 works in NED/FRD; every formula below is its counterpart with z up, so signs of
vertical quantities are flipped relative to the PX4 source.

Cascade (one call of :meth:`PositionController.step`)::

    pos_sp --P--> vel_sp (+ feed-forward, limited) --PID--> acc_sp --> thrust vector
      (gravity compensated with m g, tilt limited, thrust limited, vertical priority)
      --> attitude setpoint (thrust axis + yaw) --> AttitudeController --> body-rate setpoint

The rate setpoint goes to :class:`fxt_offboard.control.rate_control.RateController` (run faster, e.g. 1 kHz
against 250 Hz here). A NaN component of ``pos_sp`` / ``vel_sp`` leaves that axis uncontrolled
in position / without velocity feed-forward, as in PX4; this is how the autopilot modes are
expressed (see :func:`land_setpoint`, :func:`takeoff_setpoint`):

* AUTO.LOITER: ``pos_sp = hold position``, ``vel_sp = None``.
* AUTO.TAKEOFF: ``pos_sp = (x, y, altitude)``, climb speed by ``speed_up=`` (PX4 MPC_TKO_SPEED).
* AUTO.LAND: ``pos_sp = (x, y, nan)``, ``vel_sp = (0, 0, -land_speed)`` (PX4 MPC_LAND_SPEED).
* SET_ATTITUDE_TARGET: :class:`AttitudeController` alone, thrust passed through.

No time, I/O or MAVLink here: the caller owns the clock and passes ``dt``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

from fxt_offboard.base.config import check_fields, field
from fxt_offboard.base.rotations import quat_normalize, yaw_from_quat
from sitl.autopilot.attitude_control import AttitudeController, AttitudeGains, attitude_from_thrust_yaw
from sitl.autopilot.attitude_control import clamp as _clamp

__all__ = ["PX4_POSITION_DEFAULTS", "PositionGains", "PositionController", "land_setpoint", "takeoff_setpoint"]

V2 = tuple[float, float]
V3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

NAN = float("nan")


# ------------------------------------------------------------------------------------------ gains
PX4_POSITION_DEFAULTS: Mapping[str, float] = MappingProxyType({
    # PX4 v1.14 src/modules/mc_pos_control/multicopter_position_control_params.c (acceleration form)
    "MPC_XY_P": 0.95, "MPC_Z_P": 1.0, "MPC_XY_VEL_P_ACC": 1.8, "MPC_Z_VEL_P_ACC": 4.0,
    "MPC_XY_VEL_I_ACC": 0.4, "MPC_Z_VEL_I_ACC": 2.0, "MPC_XY_VEL_D_ACC": 0.2, "MPC_Z_VEL_D_ACC": 0.0,
    "MPC_Z_VEL_MAX_UP": 3.0, "MPC_TILTMAX_AIR": 45.0,  # m/s, deg
})
"""PX4's defaults of the position loop's gains and of the limits that :class:`PositionGains` takes
as PX4 has them, the one copy: the SITL's parameter table (:mod:`sitl.autopilot.param_table`)
reads its defaults from it. (The horizontal speed and descent limits and the thrust range are the
airframe's: the table sets them per airframe.)"""
_POS = PX4_POSITION_DEFAULTS


@dataclass(frozen=True)
class PositionGains:
    """PX4 ``MPC_*`` position/velocity gains in acceleration form, ``(xy, z)`` pairs, and limits.

    Thrust limits are in newtons; the hover thrust is the controller's ``hover_thrust`` (PX4's
    ``MPC_THR_HOVER`` times the airframe's largest thrust), ``m g`` when not given.
    """

    pos_p: V2 = field((_POS["MPC_XY_P"], _POS["MPC_Z_P"]), unit="1/s", doc="MPC_XY_P, MPC_Z_P", length=2,
                      min=0.0, max=100.0)
    vel_p: V2 = field((_POS["MPC_XY_VEL_P_ACC"], _POS["MPC_Z_VEL_P_ACC"]), unit="1/s",
                      doc="MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC", length=2, min=0.0, max=100.0)
    vel_i: V2 = field((_POS["MPC_XY_VEL_I_ACC"], _POS["MPC_Z_VEL_I_ACC"]), unit="1/s^2",
                      doc="MPC_XY_VEL_I_ACC, MPC_Z_VEL_I_ACC", length=2, min=0.0, max=100.0)
    vel_d: V2 = field((_POS["MPC_XY_VEL_D_ACC"], _POS["MPC_Z_VEL_D_ACC"]), unit="-",
                      doc="MPC_XY_VEL_D_ACC, MPC_Z_VEL_D_ACC (on measured acceleration)", length=2, min=0.0, max=10.0)
    vel_max_xy: float = field(5.0, unit="m/s", doc="MPC_XY_VEL_MAX", gt=0.0, max=100.0)
    vel_max_up: float = field(_POS["MPC_Z_VEL_MAX_UP"], unit="m/s", doc="MPC_Z_VEL_MAX_UP", gt=0.0, max=100.0)
    vel_max_down: float = field(1.0, unit="m/s", doc="MPC_Z_VEL_MAX_DN", gt=0.0, max=100.0)
    tilt_max: float = field(math.radians(_POS["MPC_TILTMAX_AIR"]), unit="rad", doc="MPC_TILTMAX_AIR", gt=0.0,
                            lt=math.pi / 2)
    thrust_min: float = field(0.5, unit="N", doc="lowest collective thrust (MPC_THR_MIN)", min=0.0, max=1e4)
    thrust_max: float | None = field(None, unit="N", doc="highest collective thrust; None = the airframe's",
                                     gt=0.0, max=1e4)
    thrust_xy_margin: float = field(0.3, doc="share of thrust_max kept for horizontal (MPC_THR_XY_MARG)",
                                    min=0.0, max=0.5)
    vel_d_cutoff: float = field(5.0, unit="Hz", doc="low-pass on the velocity derivative (MPC_VELD_LP); 0 = none",
                                min=0.0, max=1e4)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.thrust_max is not None and not self.thrust_max > self.thrust_min:
            raise ValueError("thrust_max > thrust_min")


# ------------------------------------------------------------------------------------------ position
def land_setpoint(hold_xy: Sequence[float], land_speed: float) -> tuple[V3, V3]:
    """``(pos_sp, vel_sp)`` for AUTO.LAND: hold x, y, descend at ``land_speed`` [m/s] (PX4 MPC_LAND_SPEED).

    z is velocity controlled (``pos_sp[2]`` is NaN); the caller detects touchdown.
    """
    if not (land_speed > 0.0 and math.isfinite(land_speed)):
        raise ValueError("land_speed must be > 0 m/s")
    return (float(hold_xy[0]), float(hold_xy[1]), NAN), (0.0, 0.0, -float(land_speed))


def takeoff_setpoint(hold_xy: Sequence[float], altitude: float) -> tuple[V3, None]:
    """``(pos_sp, vel_sp)`` for AUTO.TAKEOFF: climb to ``altitude`` [m, ENU z] over ``hold_xy``.

    Pass the climb speed as ``PositionController.step(..., speed_up=...)`` (PX4 MPC_TKO_SPEED); the
    position P law then slows the climb down near the altitude.
    """
    if not math.isfinite(altitude):
        raise ValueError("altitude must be finite")
    return (float(hold_xy[0]), float(hold_xy[1]), float(altitude)), None


def _constrain_xy(v0: Sequence[float], v1: Sequence[float], vmax: float) -> tuple[float, float]:
    """PX4 ``ControlMath::constrainXY``: limit ``|v0 + v1|`` to ``vmax``, keeping ``v0`` (position
    part) first and as much of ``v1`` (feed-forward) as fits."""
    sx, sy = v0[0] + v1[0], v0[1] + v1[1]
    if math.hypot(sx, sy) <= vmax:
        return sx, sy
    n0 = math.hypot(v0[0], v0[1])
    if n0 >= vmax:
        return v0[0] / n0 * vmax, v0[1] / n0 * vmax
    if math.hypot(v1[0] - v0[0], v1[1] - v0[1]) < 1e-3:
        return v0[0] / n0 * vmax, v0[1] / n0 * vmax
    n1 = math.hypot(v1[0], v1[1])
    if n0 < 1e-3:
        return v1[0] / n1 * vmax, v1[1] / n1 * vmax
    ux, uy = v1[0] / n1, v1[1] / n1
    m = ux * v0[0] + uy * v0[1]
    c = n0 * n0 - vmax * vmax
    s = -m + math.sqrt(m * m - c)
    return v0[0] + ux * s, v0[1] + uy * s


class PositionController:
    """PX4 ``mc_pos_control`` (``PositionControl``) followed by ``mc_att_control``.

    ``mass`` [kg] and ``gravity`` [m/s^2] give the hover thrust ``m g``; ``thrust_max`` [N] is the
    airframe's collective limit (lowered further by ``PositionGains.thrust_max``).

    One :meth:`step` runs PX4's stages in PX4's order, each a method named after its PX4 counterpart
    in ``PositionControl.cpp``: :meth:`_set_state`, :meth:`_set_input_setpoint`,
    :meth:`_set_constraints`, then :meth:`_update` (:meth:`_position_control`, then
    :meth:`_velocity_control`, which runs :meth:`_acceleration_control`), then
    :meth:`_get_attitude_setpoint` and :meth:`_get_local_position_setpoint`. As in PX4, the stages
    share the controller's members (the ``_pos*``, ``_vel*``, ``_acc*``, ``_thr*``, ``_yaw*`` below);
    they are valid during one :meth:`step` only.

    After each :meth:`step` the intermediate setpoints are available as ``vel_sp``, ``acc_sp`` and
    ``thrust_sp`` (ENU, SI) for logging.
    """

    def __init__(self, pos_gains: PositionGains, att_gains: AttitudeGains, mass: float, gravity: float,
                 thrust_max: float, hover_thrust: float | None = None):
        if not (mass > 0.0 and math.isfinite(mass)):
            raise ValueError("mass must be > 0 kg")
        if not (gravity > 0.0 and math.isfinite(gravity)):
            raise ValueError("gravity must be > 0 m/s^2")
        if not (thrust_max > 0.0 and math.isfinite(thrust_max)):
            raise ValueError("thrust_max must be > 0 N")
        self.gains = pos_gains
        self.attitude = AttitudeController(att_gains)
        self.mass = float(mass)
        self.gravity = float(gravity)
        tmax = float(thrust_max) if pos_gains.thrust_max is None else min(float(thrust_max), pos_gains.thrust_max)
        if not tmax > mass * gravity:
            raise ValueError(f"thrust_max {tmax} N cannot lift m g = {mass * gravity} N")
        if not pos_gains.thrust_min < mass * gravity:
            raise ValueError("thrust_min must be below the hover thrust m g")
        hover = mass * gravity if hover_thrust is None else float(hover_thrust)
        if not (0.0 < hover < tmax and math.isfinite(hover)):
            raise ValueError(f"hover thrust {hover} N must lie in (0, {tmax}) N")
        self.hover_thrust = hover
        self.thrust_limits: tuple[float, float] = (pos_gains.thrust_min, tmax)
        self.vel_sp: V3 = (0.0, 0.0, 0.0)
        self.acc_sp: V3 = (0.0, 0.0, 0.0)
        self.thrust_sp: V3 = (0.0, 0.0, 0.0)
        self._vel_int = [0.0, 0.0, 0.0]
        self._vel_prev: V3 | None = None
        self._vel_dot = [0.0, 0.0, 0.0]
        # one step's inputs and stage results (PX4's members of the same names)
        self._pos: V3 = (0.0, 0.0, 0.0)
        self._vel: V3 = (0.0, 0.0, 0.0)
        self._q: Quat = (1.0, 0.0, 0.0, 0.0)
        self._pos_sp: V3 = (NAN, NAN, NAN)
        self._vel_ff: V3 = (NAN, NAN, NAN)
        self._acc_ff: V3 | None = None
        self._yaw_sp_in: float | None = None
        self._yawspeed_sp = 0.0
        self._lim_vel_xy = pos_gains.vel_max_xy
        self._lim_vel_up = pos_gains.vel_max_up
        self._lim_vel_down = pos_gains.vel_max_down
        self._vel_sp: V3 = (0.0, 0.0, 0.0)
        self._acc_sp = [0.0, 0.0, 0.0]
        self._thr_sp = [0.0, 0.0, 0.0]
        self._yaw_sp = 0.0

    @property
    def vel_integral(self) -> V3:
        """Velocity-loop integrator [m/s^2, ENU]."""
        i = self._vel_int
        return (i[0], i[1], i[2])

    def reset(self) -> None:
        """Zero the integrators and forget the velocity history."""
        self._vel_int = [0.0, 0.0, 0.0]
        self._vel_prev = None
        self._vel_dot = [0.0, 0.0, 0.0]
        self.vel_sp = self.acc_sp = self.thrust_sp = (0.0, 0.0, 0.0)
        self.attitude.reset()

    def step(self, pos_sp_enu: Sequence[float] | None, vel_sp_enu: Sequence[float] | None, yaw_sp_enu: float | None,
             pos: Sequence[float], vel: Sequence[float], q_wxyz: Sequence[float], dt: float, *,
             yaw_rate_ff: float = 0.0, speed_up: float | None = None,
             speed_down: float | None = None, speed_xy: float | None = None,
             acc_ff: Sequence[float] | None = None) -> tuple[float, V3, Quat]:
        """One control period -> ``(thrust [N], rate_sp [rad/s, FLU], q_sp_wxyz)``.

        ``pos_sp_enu`` [m] drives a P law; ``vel_sp_enu`` [m/s] is its feed-forward, or the whole
        velocity setpoint where the position component is None/NaN. An axis with neither is held at
        zero velocity. ``yaw_sp_enu`` [rad] None/NaN holds the current heading; ``yaw_rate_ff``
        [rad/s] is fed forward about ENU z. ``speed_up`` / ``speed_down`` / ``speed_xy`` [m/s] lower the
        gains' speed limits for this call (takeoff, landing and cruise speeds). ``acc_ff`` [m/s^2, ENU, NaN
        components ignored] is added to the velocity loop's output, and is the whole acceleration
        setpoint of an axis with neither position nor velocity (PX4 ``addIfNotNanVector3f``).

        The calls of PX4's ``MulticopterPositionControl::Run`` to its ``PositionControl``, then
        ``mc_att_control``; every input is checked before any state changes.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        self._set_state(pos, vel, q_wxyz)
        self._set_input_setpoint(pos_sp_enu, vel_sp_enu, yaw_sp_enu, yaw_rate_ff, acc_ff)
        self._set_constraints(speed_up, speed_down, speed_xy)
        self._update(dt)
        thrust, q_sp = self._get_attitude_setpoint()
        rate_sp = self.attitude.step(q_sp, self._q, self._yawspeed_sp)
        self._get_local_position_setpoint()
        return thrust, rate_sp, q_sp

    # ------------------------------------------------------------------ inputs (PX4 set*)
    def _set_state(self, pos: Sequence[float], vel: Sequence[float], q_wxyz: Sequence[float]) -> None:
        """The estimate: position [m], velocity [m/s] (ENU), attitude (PX4 ``PositionControl::setState``)."""
        p = (float(pos[0]), float(pos[1]), float(pos[2]))
        v = (float(vel[0]), float(vel[1]), float(vel[2]))
        if not all(math.isfinite(c) for c in (*p, *v)):
            raise ValueError("non-finite position or velocity estimate")
        self._pos, self._vel = p, v
        self._q = quat_normalize(q_wxyz)

    def _set_input_setpoint(self, pos_sp_enu: Sequence[float] | None, vel_sp_enu: Sequence[float] | None,
                            yaw_sp_enu: float | None, yaw_rate_ff: float, acc_ff: Sequence[float] | None) -> None:
        """Position, velocity, acceleration, yaw and yaw-rate setpoints, NaN (None) = not given
        (PX4 ``PositionControl::setInputSetpoint``)."""
        psp = (NAN, NAN, NAN) if pos_sp_enu is None else tuple(float(c) for c in pos_sp_enu)
        vff = (NAN, NAN, NAN) if vel_sp_enu is None else tuple(float(c) for c in vel_sp_enu)
        if len(psp) != 3 or len(vff) != 3 or any(math.isinf(c) for c in (*psp, *vff)):
            raise ValueError("setpoints need 3 components, finite or NaN")
        self._pos_sp, self._vel_ff = psp, vff
        self._acc_ff = None if acc_ff is None else (float(acc_ff[0]), float(acc_ff[1]), float(acc_ff[2]))
        self._yaw_sp_in = yaw_sp_enu
        self._yawspeed_sp = yaw_rate_ff

    def _set_constraints(self, speed_up: float | None, speed_down: float | None, speed_xy: float | None) -> None:
        """This period's speed limits [m/s]: the gains' own, lowered horizontally and replaced
        vertically where given (PX4 ``PositionControl::setConstraints``)."""
        g = self.gains
        vxy_max = g.vel_max_xy if speed_xy is None else min(float(speed_xy), g.vel_max_xy)
        if not (vxy_max > 0.0 and math.isfinite(vxy_max)):
            raise ValueError("horizontal speed limit must be > 0 m/s")
        up = g.vel_max_up if speed_up is None else float(speed_up)
        down = g.vel_max_down if speed_down is None else float(speed_down)
        if not (up > 0.0 and down > 0.0 and math.isfinite(up) and math.isfinite(down)):
            raise ValueError("vertical speed limits must be > 0 m/s")
        self._lim_vel_xy, self._lim_vel_up, self._lim_vel_down = vxy_max, up, down

    # ------------------------------------------------------------------ the loops (PX4 update)
    def _update(self, dt: float) -> None:
        """Position, then velocity (and acceleration) control, then the yaw setpoint: the current
        heading where none is given (PX4 ``PositionControl::update``; PX4 also returns whether the
        acceleration setpoint is finite, which the checks of the inputs make sure of here)."""
        self._position_control()
        self._velocity_control(dt)
        y = self._yaw_sp_in
        self._yaw_sp = yaw_from_quat(self._q) if y is None or math.isnan(y) else float(y)

    def _position_control(self) -> None:
        """Position P -> velocity setpoint: the P part plus the feed-forward, horizontally within
        the speed limit with the P part first, vertically clamped (PX4
        ``PositionControl::_positionControl``, ``ControlMath::constrainXY``)."""
        g, p, psp = self.gains, self._pos, self._pos_sp
        kpp = (g.pos_p[0], g.pos_p[0], g.pos_p[1])
        vp = [0.0 if math.isnan(psp[i]) else kpp[i] * (psp[i] - p[i]) for i in range(3)]
        vf = [0.0 if math.isnan(c) else c for c in self._vel_ff]
        vx, vy = _constrain_xy(vp, vf, self._lim_vel_xy)
        vz = _clamp(vp[2] + vf[2], -self._lim_vel_down, self._lim_vel_up)
        self._vel_sp = (vx, vy, vz)

    def _velocity_derivative(self, dt: float) -> None:
        """The measured acceleration for the D term: the velocity's difference quotient, low-passed
        at ``vel_d_cutoff`` (PX4 computes it in ``MulticopterPositionControl`` and passes it to
        ``setState`` as ``acceleration``)."""
        g, v, vd = self.gains, self._vel, self._vel_dot
        if self._vel_prev is not None:
            a = 1.0 if g.vel_d_cutoff <= 0.0 else 1.0 - math.exp(-2.0 * math.pi * g.vel_d_cutoff * dt)
            for i in range(3):
                vd[i] += a * ((v[i] - self._vel_prev[i]) / dt - vd[i])
        self._vel_prev = v

    def _velocity_control(self, dt: float) -> None:
        """Velocity PID (D on the measured acceleration) -> acceleration setpoint, plus the
        acceleration feed-forward; then :meth:`_acceleration_control`; then vertical anti-windup,
        vertical priority within the thrust limit (with a horizontal margin), horizontal tracking
        anti-windup and the integrator (PX4 ``PositionControl::_velocityControl``)."""
        g, grav = self.gains, self.gravity
        t_min, t_max = self.thrust_limits
        self._velocity_derivative(dt)
        v, vsp, vd, vi = self._vel, self._vel_sp, self._vel_dot, self._vel_int
        kvp = (g.vel_p[0], g.vel_p[0], g.vel_p[1])
        kvi = (g.vel_i[0], g.vel_i[0], g.vel_i[1])
        kvd = (g.vel_d[0], g.vel_d[0], g.vel_d[1])
        err = [vsp[i] - v[i] for i in range(3)]
        acc = [kvp[i] * err[i] + vi[i] - kvd[i] * vd[i] for i in range(3)]
        if self._acc_ff is not None:
            for i, a_i in enumerate(self._acc_ff):
                if math.isnan(a_i):
                    continue
                if math.isnan(self._pos_sp[i]) and math.isnan(self._vel_ff[i]):
                    acc[i] = a_i  # acceleration alone on this axis: no velocity loop
                    err[i] = 0.0
                else:
                    acc[i] += a_i
        self._acc_sp = acc
        self._acceleration_control()
        thr = self._thr_sp
        # vertical anti-windup: stop integrating into a thrust limit
        if (thr[2] <= t_min and err[2] <= 0.0) or (thr[2] >= t_max and err[2] >= 0.0):
            err[2] = 0.0
        # vertical priority with a horizontal margin, then the horizontal part within what is left
        nxy = math.hypot(thr[0], thr[1])
        xy_alloc = min(nxy, g.thrust_xy_margin * t_max)
        thr[2] = min(thr[2], math.sqrt(t_max * t_max - xy_alloc * xy_alloc))
        rest = t_max * t_max - thr[2] * thr[2]
        xy_max = math.sqrt(rest) if rest > 0.0 else 0.0
        if nxy > xy_max:
            s = xy_max / nxy
            thr[0] *= s
            thr[1] *= s
        # horizontal tracking anti-windup: feed the unachieved acceleration back into the integrator
        m_eff = self.hover_thrust / grav  # the mass the hover thrust implies
        ax_p, ay_p = thr[0] / m_eff, thr[1] / m_eff
        if acc[0] * acc[0] + acc[1] * acc[1] > ax_p * ax_p + ay_p * ay_p:
            arw = 2.0 / kvp[0] if kvp[0] > 0.0 else 0.0
            err[0] -= arw * (acc[0] - ax_p)
            err[1] -= arw * (acc[1] - ay_p)
        for i in range(3):
            vi[i] += kvi[i] * err[i] * dt
        vi[2] = _clamp(vi[2], -grav, grav)

    def _acceleration_control(self) -> None:
        """Acceleration setpoint -> thrust vector [N]: the thrust axis from the horizontal part and
        ``g``, tilt limited; the collective from the vertical part, the hover thrust scaled by
        ``(a_z + g) / g`` and projected on that axis, at least ``thrust_min`` (PX4
        ``PositionControl::_accelerationControl``, ``ControlMath::limitTilt``)."""
        acc, grav = self._acc_sp, self.gravity
        bz = _limit_tilt((acc[0], acc[1], grav), self.gains.tilt_max)
        thrust_z = self.hover_thrust * (acc[2] + grav) / grav
        collective = max(thrust_z / bz[2], self.thrust_limits[0])
        self._thr_sp = [bz[0] * collective, bz[1] * collective, bz[2] * collective]

    # ------------------------------------------------------------------ outputs (PX4 get*)
    def _get_attitude_setpoint(self) -> tuple[float, Quat]:
        """``(collective thrust [N], q_sp_wxyz)``: the attitude whose z axis is the thrust vector,
        at the yaw setpoint (PX4 ``PositionControl::getAttitudeSetpoint``, ``ControlMath::bodyzToAttitude``)."""
        thr = self._thr_sp
        q_sp = attitude_from_thrust_yaw(thr, self._yaw_sp)
        return math.sqrt(thr[0] * thr[0] + thr[1] * thr[1] + thr[2] * thr[2]), q_sp

    def _get_local_position_setpoint(self) -> None:
        """The period's velocity, acceleration and thrust setpoints into ``vel_sp``, ``acc_sp``,
        ``thrust_sp`` (PX4 ``PositionControl::getLocalPositionSetpoint``)."""
        acc, thr = self._acc_sp, self._thr_sp
        self.vel_sp = self._vel_sp
        self.acc_sp = (acc[0], acc[1], acc[2])
        self.thrust_sp = (thr[0], thr[1], thr[2])


def _limit_tilt(v: Sequence[float], tilt_max: float) -> V3:
    """Unit vector along ``v`` tilted at most ``tilt_max`` from ENU z (PX4 ``ControlMath::limitTilt``)."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    u = (v[0] / n, v[1] / n, v[2] / n)
    ang = min(math.acos(_clamp(u[2], -1.0, 1.0)), tilt_max)
    rx, ry = u[0], u[1]  # rejection from z
    nr = math.hypot(rx, ry)
    if nr < 1e-9:
        rx, ry, nr = 1.0, 0.0, 1.0
    s = math.sin(ang) / nr
    return (rx * s, ry * s, math.cos(ang))
