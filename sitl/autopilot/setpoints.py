"""Offboard setpoint intake (PX4's ``mavlink_receiver`` for SET_ATTITUDE_TARGET,
SET_ACTUATOR_CONTROL_TARGET, SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT):
every setpoint is validated and converted from NED/FRD into the vehicle's terms before it can
reach the rotors; rejected ones are counted and announced (at most once a second), never applied.

In lockstep the setpoint also answers a tick: its ``time_usec`` (or ``time_boot_ms``) echoes the
ODOMETRY it was computed from (docs/mavlink.md). A setpoint answering a slightly older tick than
the current one was overtaken on the link and is dropped.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.base import frames
from sitl.autopilot import geo
from sitl.autopilot.vehicle import (
    AttitudeCommand,
    MotorsCommand,
    PositionCommand,
    RatesCommand,
    Vehicle,
    VehicleCommand,
)

__all__ = ["SetpointIntake", "OffboardSetpoint", "IntakeCounters", "MAX_RATE_SP", "STALE_WINDOW_US"]

M = mavlink
MAX_RATE_SP = 50.0  # rad/s: body-rate setpoints beyond this are rejected (docs/mavlink.md)
STALE_WINDOW_US = 500_000  # setpoints echoing a state up to this much older than the last one are "overtaken"


@dataclass
class OffboardSetpoint:
    """The last accepted offboard setpoint, already in the vehicle's terms."""

    command: VehicleCommand
    t: float
    tick_echo_us: int | None  # the tick time the setpoint answers (lockstep handshake), if any
    kind: str = ""
    rate_sp_frd: tuple = (0.0, 0.0, 0.0)
    thrust_norm: float = 0.0
    extra: dict = field(default_factory=dict)


@dataclass
class IntakeCounters:
    setpoints: int = 0
    setpoints_rejected: int = 0
    setpoints_stale: int = 0


class SetpointIntake:
    """Validates offboard setpoints; ``sp`` is the last accepted one."""

    def __init__(self, vehicle: Vehicle, say: Callable[[int, str], None],
                 home_up: Callable[[], float] = lambda: 0.0):
        af = vehicle.plant.airframe
        self.vehicle = vehicle
        self.omega_max = af.omega_max
        self.thrust_max = af.thrust_max
        self.say = say
        self.home_up = home_up  # home altitude above the local origin [m] (relative-altitude frames)
        self.counters = IntakeCounters()
        self.reset()

    def reset(self) -> None:
        self.sp: OffboardSetpoint | None = None
        self.answered_tick_us: int | None = None
        self._last_warn_t = -math.inf
        self._held_yaw: float | None = None

    def _reject(self, now: float, why: str) -> None:
        self.counters.setpoints_rejected += 1
        if now - self._last_warn_t >= 1.0:
            self._last_warn_t = now
            self.say(M.MAV_SEVERITY_WARNING, f"Setpoint rejected: {why}")

    def _accept(self, sp: OffboardSetpoint) -> None:
        old = self.sp
        if (old is not None and sp.tick_echo_us is not None and old.tick_echo_us is not None
                and sp.kind == old.kind and 0 < old.tick_echo_us - sp.tick_echo_us <= STALE_WINDOW_US):
            # an answer to a slightly older state, overtaken on the link: keep the newer one (a new
            # client with its own time base differs by far more and is accepted)
            self.counters.setpoints_stale += 1
            return
        self.counters.setpoints += 1
        self.sp = sp
        if sp.tick_echo_us is not None:
            self.answered_tick_us = sp.tick_echo_us

    # ------------------------------------------------------------------ the three setpoint messages
    def attitude_target(self, msg, now: float) -> None:
        """SET_ATTITUDE_TARGET: body rates + thrust, or attitude (+ yaw rate) + thrust."""
        mask = msg.type_mask
        rates_given = not (mask & M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE) and \
            not (mask & M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE)
        att_given = not mask & M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
        if mask & M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
            return self._reject(now, "SET_ATTITUDE_TARGET without thrust")
        thr = msg.thrust
        if not (math.isfinite(thr) and 0.0 <= thr <= 1.0):
            return self._reject(now, f"thrust {thr!r} outside [0, 1]")
        yaw_rate = 0.0 if mask & M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE else msg.body_yaw_rate
        echo = int(msg.time_boot_ms) * 1000
        if rates_given:
            rates = (msg.body_roll_rate, msg.body_pitch_rate, yaw_rate)
            if not (math.isfinite(sum(rates)) and all(abs(r) <= MAX_RATE_SP for r in rates)):
                return self._reject(now, f"body rates {rates!r} non-finite or beyond {MAX_RATE_SP:g} rad/s")
            cmd: VehicleCommand = RatesCommand(frames.flu_from_frd(rates), thr * self.thrust_max)
            self._accept(OffboardSetpoint(cmd, now, echo, "rates", rates, thr))
        elif att_given:
            q = tuple(msg.q)
            n = math.sqrt(sum(c * c for c in q)) if math.isfinite(sum(q)) else math.nan
            if not (math.isfinite(n) and abs(n - 1.0) < 1e-2):
                return self._reject(now, f"attitude quaternion {q!r} not a unit quaternion")
            if not (math.isfinite(yaw_rate) and abs(yaw_rate) <= MAX_RATE_SP):
                return self._reject(now, f"yaw rate {yaw_rate!r} non-finite or beyond {MAX_RATE_SP:g} rad/s")
            q_enu = frames.q_enu_flu_from_ned_frd(tuple(c / n for c in q))
            cmd = AttitudeCommand(q_enu, thr * self.thrust_max, -yaw_rate)
            self._accept(OffboardSetpoint(cmd, now, echo, "attitude", (0.0, 0.0, yaw_rate), thr))
        else:
            self._reject(now, "SET_ATTITUDE_TARGET with neither rates nor attitude")

    def actuator_target(self, msg, now: float) -> None:
        """SET_ACTUATOR_CONTROL_TARGET group 0: rotor speeds as fractions of omega_max."""
        if msg.group_mlx != 0:
            return self._reject(now, f"actuator group {msg.group_mlx} (only group 0: rotors)")
        c = msg.controls[:4]
        if not (math.isfinite(sum(c)) and all(0.0 <= v <= 1.0 for v in c)):
            return self._reject(now, f"rotor commands {tuple(c)!r} outside [0, 1]")
        om = tuple(v * self.omega_max for v in c)
        self._accept(OffboardSetpoint(MotorsCommand(om), now, int(msg.time_usec), "motors"))

    # ------------------------------------------------------------------ position targets (PX4 type_mask rules)
    def position_target(self, msg, now: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED, LOCAL_OFFSET_NED (position relative to the vehicle,
        NED axes), BODY_NED / BODY_OFFSET_NED / BODY_FRD (position offset, velocity and acceleration in
        the heading-rotated body frame: forward, right, down), as PX4's ``mavlink_receiver`` takes them."""
        frame = msg.coordinate_frame
        if frame not in _LOCAL_FRAMES:
            return self._reject(now, f"position target frame {frame} (LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, "
                                     "BODY_OFFSET_NED, BODY_FRD)")
        v = self.vehicle
        pos_ned, vel_ned, acc_ned = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz)
        if frame != M.MAV_FRAME_LOCAL_NED:
            cur = frames.ned_from_enu(v.pos)
            if frame == M.MAV_FRAME_LOCAL_OFFSET_NED:
                pos_ned = (pos_ned[0] + cur[0], pos_ned[1] + cur[1], pos_ned[2] + cur[2])
            else:  # body frames: rotate by the heading (PX4 rotates by yaw only), offsets from the vehicle
                yaw = frames.yaw_ned_from_enu(v.euler[2])
                pb = _rot_yaw(yaw, pos_ned)
                pos_ned = (pb[0] + cur[0], pb[1] + cur[1], pb[2] + cur[2])
                vel_ned, acc_ned = _rot_yaw(yaw, vel_ned), _rot_yaw(yaw, acc_ned)
        self._position_setpoint(msg, now, pos_ned, vel_ned, acc_ned, None)

    def global_target(self, msg, now: float) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT (GLOBAL_INT / GLOBAL: altitude AMSL; *_RELATIVE_ALT*: above home):
        latitude and longitude projected around the local origin (sitl.autopilot.geo)."""
        frame = msg.coordinate_frame
        if frame not in _GLOBAL_FRAMES:
            return self._reject(now, f"global position target frame {frame} (GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT)")
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not (math.isfinite(msg.alt) and abs(lat) <= 90.0 and abs(lon) <= 180.0):
            return self._reject(now, "global position target outside the globe")
        n, e = geo.ne_from_global(lat, lon)
        if frame in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL):
            down = -(msg.alt - geo.ORIGIN_ALT)
        else:
            down = -(msg.alt + self.home_up())
        self._position_setpoint(msg, now, (n, e, down), (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz),
                                "global")

    def _position_setpoint(self, msg, now: float, pos_ned, vel_ned, acc_ned, kind: str | None) -> None:
        mask = msg.type_mask
        pos = [math.nan if mask & b else c for b, c in zip(_POS_BITS, pos_ned)]
        vel = [math.nan if mask & b else c for b, c in zip(_VEL_BITS, vel_ned)]
        acc = [math.nan if mask & b else c for b, c in zip(_ACC_BITS, acc_ned)]
        # PX4 refuses FORCE_SET only with an acceleration in use (mavlink_receiver.cpp,
        # handle_message_set_position_target_local_ned: "force not supported"); companions that set
        # the bit with the acceleration ignored (type_mask 0x0FF8 and the like) fly
        if mask & M.POSITION_TARGET_TYPEMASK_FORCE_SET and not all(math.isnan(c) for c in acc):
            return self._reject(now, "force setpoints are not supported (type_mask FORCE_SET with an acceleration)")
        why = _invalid_setpoint(pos, vel, acc)
        if why:
            return self._reject(now, why)
        yaw_ned = msg.yaw if not mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else math.nan
        yaw_rate_ned = msg.yaw_rate if not mask & M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else math.nan
        if math.isinf(yaw_ned) or math.isinf(yaw_rate_ned) or abs(yaw_rate_ned) > MAX_RATE_SP:
            return self._reject(now, f"yaw {yaw_ned!r} / yaw rate {yaw_rate_ned!r} out of range")
        if math.isnan(yaw_ned) and math.isnan(yaw_rate_ned):
            yaw_ned = self._yaw_hold(now)  # neither: keep the heading the setpoint stream started with
        else:
            self._held_yaw = None
        yaw_enu = math.nan if math.isnan(yaw_ned) else frames.yaw_enu_from_ned(yaw_ned)
        yaw_rate_enu = 0.0 if math.isnan(yaw_rate_ned) else -yaw_rate_ned
        cmd = PositionCommand(_enu_or_none(pos), _enu_or_none(vel), yaw_enu, yaw_rate_enu, _enu_or_none(acc))
        self._accept(OffboardSetpoint(cmd, now, None, kind or "position"))

    def _yaw_hold(self, now: float) -> float:
        sp = self.sp
        if self._held_yaw is None or sp is None or now - sp.t > 0.5:
            self._held_yaw = frames.yaw_ned_from_enu(self.vehicle.euler[2])
        return self._held_yaw


_LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                 M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD)
_GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL,
                  M.MAV_FRAME_GLOBAL_RELATIVE_ALT)
_POS_BITS = (M.POSITION_TARGET_TYPEMASK_X_IGNORE, M.POSITION_TARGET_TYPEMASK_Y_IGNORE,
             M.POSITION_TARGET_TYPEMASK_Z_IGNORE)
_VEL_BITS = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE, M.POSITION_TARGET_TYPEMASK_VY_IGNORE,
             M.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
_ACC_BITS = (M.POSITION_TARGET_TYPEMASK_AX_IGNORE, M.POSITION_TARGET_TYPEMASK_AY_IGNORE,
             M.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
_LIMITS = (1e5, 100.0, 100.0)  # |position| m, |velocity| m/s, |acceleration| m/s^2


def _rot_yaw(yaw: float, v) -> tuple[float, float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def _enu_or_none(v) -> tuple[float, float, float] | None:
    return None if all(math.isnan(c) for c in v) else frames.enu_from_ned(v)


def _invalid_setpoint(pos, vel, acc) -> str:
    """PX4's ``PositionControl::_inputValid``: x and y given together (position, velocity and
    acceleration each), every axis controlled by at least one of them, values finite and sane."""
    for name, vec, lim in (("position", pos, _LIMITS[0]), ("velocity", vel, _LIMITS[1]),
                           ("acceleration", acc, _LIMITS[2])):
        if math.isnan(vec[0]) != math.isnan(vec[1]):
            return f"{name} x and y must be given together"
        if any(math.isinf(c) or abs(c) > lim for c in vec if not math.isnan(c)):
            return f"{name} non-finite or beyond {lim:g}"
    for i, axis in enumerate("xyz"):
        if math.isnan(pos[i]) and math.isnan(vel[i]) and math.isnan(acc[i]):
            return f"no position, velocity or acceleration for {axis}"
    return ""
