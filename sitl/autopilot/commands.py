"""MAV_CMD handling (PX4's ``commander`` / ``navigator`` command intake): COMMAND_LONG and
COMMAND_INT decoded into one :class:`Cmd` (COMMAND_INT's x/y in degE7 and its frame honoured), each
command answered with PX4's MAV_RESULT. Global positions are projected into the local frame by
:mod:`sitl.autopilot.geo`; altitudes are AMSL unless the frame says relative (to home).

Hardware the SITL lacks answers at once: calibration and the camera, gimbal and actuator commands
are refused (DENIED / UNSUPPORTED) instead of timing out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.mavlink.px4 import AutoSub, Main
from sitl.autopilot import geo
from sitl.autopilot.commander import Commander
from sitl.autopilot.mission_protocol import MissionProtocol
from sitl.autopilot.navigator import Orbit
from sitl.autopilot.streams import Streams

__all__ = ["Cmd", "CommandHandler"]

M = mavlink
NAN = math.nan
_REL_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_REFUSED_HARDWARE = (M.MAV_CMD_PREFLIGHT_CALIBRATION, M.MAV_CMD_PREFLIGHT_STORAGE,
                     M.MAV_CMD_DO_MOTOR_TEST, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN)


@dataclass(frozen=True)
class Cmd:
    """A command with its seven parameters; ``lat``/``lon`` [deg] and ``alt`` [m] for the positional
    ones, ``frame`` from COMMAND_INT (COMMAND_LONG: MAV_FRAME_GLOBAL, AMSL)."""

    command: int
    p: tuple[float, ...]
    frame: int
    lat: float
    lon: float
    alt: float

    @classmethod
    def from_message(cls, msg) -> Cmd:
        if msg.get_type() == "COMMAND_INT":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
            glob = msg.frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_LOCAL_OFFSET_NED)
            lat = msg.x * 1e-7 if glob else NAN
            lon = msg.y * 1e-7 if glob else NAN
            return cls(msg.command, p, int(msg.frame), lat, lon, msg.z)
        p = tuple(getattr(msg, f"param{i}") for i in range(1, 8))
        return cls(msg.command, p, M.MAV_FRAME_GLOBAL, p[4], p[5], p[6])

    @property
    def has_latlon(self) -> bool:
        return (math.isfinite(self.lat) and math.isfinite(self.lon) and not (self.lat == 0.0 and self.lon == 0.0)
                and abs(self.lat) <= 90.0 and abs(self.lon) <= 180.0)


class CommandHandler:
    """Turns a :class:`Cmd` into actions on the rooms and a MAV_RESULT."""

    def __init__(self, commander: Commander, streams: Streams, missions: MissionProtocol, say):
        self.c = commander
        self.s = streams
        self.missions = missions
        self.say = say

    def _up_from_alt(self, cmd: Cmd, alt: float) -> float:
        """Local ENU z of an altitude in the command's frame (relative: above home)."""
        if cmd.frame in _REL_FRAMES:
            return self.c.home[2] + alt
        return alt - geo.ORIGIN_ALT

    def _local(self, cmd: Cmd) -> tuple[float, float, float]:
        """The command's position in local ENU; NaN where not given."""
        if cmd.has_latlon:
            n, e = geo.ne_from_global(cmd.lat, cmd.lon)
        else:
            n = e = NAN
        up = self._up_from_alt(cmd, cmd.alt) if math.isfinite(cmd.alt) else NAN
        return (e, n, up)

    def handle(self, link, cmd: Cmd, now: float) -> int:
        c, s = self.c, self.s
        k = cmd.command
        p = cmd.p
        flag = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if k == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return c.arm_disarm(p[0], p[1], now)
        if k == M.MAV_CMD_DO_SET_MODE:
            return c.set_mode(p[0], p[1], p[2], now)
        if k == M.MAV_CMD_NAV_TAKEOFF:
            # param7: altitude AMSL (PX4); not given or below home: MIS_TAKEOFF_ALT above home
            up = self._up_from_alt(cmd, cmd.alt) if math.isfinite(cmd.alt) else NAN
            alt = up if math.isfinite(up) and up > c.home[2] + 0.5 else None
            return c.set_mode(flag, Main.AUTO, AutoSub.TAKEOFF, now, alt)
        if k == M.MAV_CMD_NAV_LAND:
            return c.set_mode(flag, Main.AUTO, AutoSub.LAND, now)
        if k == M.MAV_CMD_DO_FLIGHTTERMINATION:
            return c.flight_termination(p[0], now)
        if k == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return c.set_mode(flag, Main.AUTO, AutoSub.RTL, now)
        if k == M.MAV_CMD_DO_REPOSITION:
            return self._reposition(cmd, now)
        if k == M.MAV_CMD_DO_ORBIT:
            return self._orbit(cmd, now)
        if k == M.MAV_CMD_DO_CHANGE_SPEED:
            return self._change_speed(p)
        if k == M.MAV_CMD_DO_SET_HOME:
            return self._set_home(cmd)
        if k == M.MAV_CMD_MISSION_START:
            if math.isfinite(p[0]) and p[0] >= 1 and not self._set_current(int(p[0])):
                return M.MAV_RESULT_DENIED
            return c.set_mode(flag, Main.AUTO, AutoSub.MISSION, now)
        if k == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            return M.MAV_RESULT_ACCEPTED if math.isfinite(p[0]) and self._set_current(int(p[0])) else \
                M.MAV_RESULT_DENIED
        if k == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return s.set_interval(p[0], p[1], now)
        if k == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            return s.get_interval(link, p[0])
        if k == M.MAV_CMD_REQUEST_MESSAGE:
            return s.request_message(p[0])
        if k == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return s.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        if k in _REFUSED_HARDWARE:
            if k == M.MAV_CMD_PREFLIGHT_CALIBRATION:
                self.say(M.MAV_SEVERITY_CRITICAL, "[cal] calibration denied: the simulated sensors need none")
            return M.MAV_RESULT_DENIED
        return M.MAV_RESULT_UNSUPPORTED

    # ------------------------------------------------------------------ navigation
    def _reposition(self, cmd: Cmd, now: float) -> int:
        p = cmd.p
        target = self._local(cmd)
        if not all(math.isfinite(v) or math.isnan(v) for v in (*target, p[0], p[3])):
            return M.MAV_RESULT_DENIED
        speed = p[0] if math.isfinite(p[0]) and p[0] > 0 else None
        yaw = math.radians(90.0 - p[3]) if math.isfinite(p[3]) else NAN  # NED degrees -> ENU rad
        if not self.c.armed:
            self.say(M.MAV_SEVERITY_CRITICAL, "Reposition denied: not armed")
            return M.MAV_RESULT_DENIED
        if self.c.landed and not (math.isfinite(target[2]) and target[2] > self.c.vehicle.pos[2] + 0.2):
            self.say(M.MAV_SEVERITY_CRITICAL, "Reposition denied: landed")
            return M.MAV_RESULT_DENIED
        return self.c.reposition(target, yaw, speed, now)

    def _orbit(self, cmd: Cmd, now: float) -> int:
        p = cmd.p
        v = self.c.vehicle
        radius = p[0] if math.isfinite(p[0]) else 10.0
        if not 1.0 <= abs(radius) <= 1000.0:
            self.say(M.MAV_SEVERITY_CRITICAL, f"Orbit denied: radius {radius:g} m outside [1, 1000] m")
            return M.MAV_RESULT_DENIED
        speed = abs(p[1]) if math.isfinite(p[1]) and p[1] != 0.0 else 1.0
        speed = min(speed, self.c.params["MPC_XY_VEL_MAX"])
        behaviour = int(p[2]) if math.isfinite(p[2]) else 0
        target = self._local(cmd)
        cx, cy, cz = (v.pos[i] if math.isnan(target[i]) else target[i] for i in range(3))
        return self.c.orbit(Orbit((cx, cy, cz), radius, speed, behaviour, v.euler[2]), now)

    def _change_speed(self, p) -> int:
        kind, speed = p[0], p[1]
        if not (math.isfinite(kind) and math.isfinite(speed)):
            return M.MAV_RESULT_DENIED
        nav = self.c.nav
        if speed == -2.0:  # back to the default
            nav.cruise = None
        elif speed > 0.0 and int(kind) in (0, 1):
            nav.cruise = min(speed, self.c.params["MPC_XY_VEL_MAX"])
        elif speed != -1.0 and not (speed > 0.0):
            return M.MAV_RESULT_DENIED
        return M.MAV_RESULT_ACCEPTED

    def _set_home(self, cmd: Cmd) -> int:
        v = self.c.vehicle
        if cmd.p[0] == 1.0:
            self.c.nav.set_home((v.pos[0], v.pos[1], v.ground_z if v.on_ground else v.pos[2]))
            return M.MAV_RESULT_ACCEPTED
        if not cmd.has_latlon or not math.isfinite(cmd.alt):
            return M.MAV_RESULT_DENIED
        n, e = geo.ne_from_global(cmd.lat, cmd.lon)
        self.c.nav.set_home((e, n, cmd.alt - geo.ORIGIN_ALT))
        return M.MAV_RESULT_ACCEPTED

    def _set_current(self, seq: int) -> bool:
        if not self.missions.set_current(seq):
            return False
        self.c.nav.current = seq
        self.s.mission_changed()
        return True
