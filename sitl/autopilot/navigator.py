"""The navigator (PX4's ``navigator`` and the auto flight tasks): what the autopilot's own position
cascade flies in Hold (with DO_REPOSITION targets), Takeoff, Land, Return, Orbit and Mission.
Everything is in the local ENU frame (z up) of the vehicle; global coordinates are converted by
:mod:`sitl.autopilot.geo` before they get here. Pure: time is passed in.

:meth:`Navigator.command` returns the vehicle command for the period and, when the mode is done,
the mode to switch to (Takeoff -> Hold, Return -> landing in place, Mission -> Return or Hold);
the commander owns mode changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from fxt_offboard.mavlink.px4 import AutoSub
from sitl.autopilot.mission_items import Item, NavCmd
from sitl.autopilot.vehicle import PositionCommand, Vehicle

__all__ = ["Navigator", "Orbit"]

NAN = math.nan
V3 = tuple[float, float, float]
ORBIT_FRONT_TO_CENTER, ORBIT_INITIAL_HEADING, ORBIT_UNCONTROLLED, ORBIT_FRONT_TANGENT = 0, 1, 2, 3


@dataclass
class Orbit:
    """DO_ORBIT: centre (ENU), radius [m] (> 0 clockwise seen from above, as MAVLink says), speed [m/s]."""

    center: V3
    radius: float
    speed: float
    yaw_behaviour: int
    yaw0: float


class Navigator:
    """The AUTO modes' setpoints. ``params`` is the parameter store; ``say(severity, text)`` announces;
    ``reached(seq)`` reports a reached mission item (MISSION_ITEM_REACHED)."""

    def __init__(self, vehicle: Vehicle, params, say: Callable[[int, str], None],
                 reached: Callable[[int], None] = lambda seq: None, landed: Callable[[], bool] = lambda: False):
        self.vehicle = vehicle
        self.params = params
        self.say = say
        self.reached = reached
        self.landed = landed  # the land detector's verdict (a LAND item is reached when it says landed)
        self.mission: list[Item] = []
        self.current = 0
        self.reset()

    def reset(self) -> None:
        v = self.vehicle
        self.home: V3 = (v.pos[0], v.pos[1], v.ground_z)
        self.home_commanded = False
        self.hold(v.pos, v.euler[2])
        self.takeoff_target: V3 | None = None
        self.orbit: Orbit | None = None
        self.cruise: float | None = None  # DO_CHANGE_SPEED (horizontal), None: MPC_XY_CRUISE
        self._rtl_phase = ""
        self._rtl_alt = 0.0
        self._t_phase = 0.0
        self._land_xy: tuple[float, float] = (v.pos[0], v.pos[1])
        self._item_t: float | None = None  # when the current mission item was reached (hold time)
        self._item_climb = False

    def set_home(self, home: V3, commanded: bool = True) -> None:
        """DO_SET_HOME (``commanded``: kept over later armings), or an arming: the return point and the
        reference of relative altitudes."""
        self.home = (float(home[0]), float(home[1]), float(home[2]))
        self.home_commanded = self.home_commanded or commanded

    @property
    def rtl_landing(self) -> bool:
        return self._rtl_phase == "land"

    # ------------------------------------------------------------------ setup by commands
    def hold(self, pos: V3, yaw: float) -> None:
        """Hold (AUTO.LOITER) at ``pos`` (NaN components: where the vehicle is) with heading ``yaw``."""
        v = self.vehicle
        x, y, z = (v.pos[i] if math.isnan(pos[i]) else pos[i] for i in range(3))
        self.hold_pos: V3 = (x, y, z)
        self.hold_yaw = v.euler[2] if math.isnan(yaw) else yaw
        self.hold_speed: float | None = None

    def reposition(self, pos: V3, yaw: float, speed: float | None) -> None:
        """DO_REPOSITION: fly to ``pos`` at ``speed`` (None: cruise) and hold there."""
        self.hold(pos, yaw)
        self.hold_speed = speed

    def start_takeoff(self, alt_enu: float | None) -> None:
        """AUTO.TAKEOFF: climb vertically to ``alt_enu`` (None: MIS_TAKEOFF_ALT above home)."""
        v = self.vehicle
        alt = self.home[2] + self.params["MIS_TAKEOFF_ALT"] if alt_enu is None else alt_enu
        alt = max(alt, v.pos[2] if not v.on_ground else v.ground_z + 0.5)
        self.takeoff_target = (v.pos[0], v.pos[1], alt)
        self.hold_yaw = v.euler[2]

    def start_land(self) -> None:
        """AUTO.LAND: descend where the vehicle is now (PX4 lands in place)."""
        v = self.vehicle
        self._land_xy = (v.pos[0], v.pos[1])
        self.hold_yaw = v.euler[2]

    def start_rtl(self, now: float) -> None:
        """AUTO.RTL: climb to the return altitude (RTL_RETURN_ALT, lowered inside RTL_CONE_ANG near
        home as PX4's cone does), fly home, descend to RTL_DESCEND_ALT, wait RTL_LAND_DELAY, land."""
        v = self.vehicle
        p = self.params
        dist = math.hypot(v.pos[0] - self.home[0], v.pos[1] - self.home[1])
        ret = p["RTL_RETURN_ALT"]
        cone = p["RTL_CONE_ANG"]
        if cone > 0.0:
            ret = min(ret, max(p["RTL_DESCEND_ALT"], dist / math.tan(math.radians(cone))))
        self._rtl_alt = max(v.pos[2], self.home[2] + ret)
        self._rtl_phase = "climb"
        self._t_phase = now
        self.hold_yaw = v.euler[2]

    def start_orbit(self, orbit: Orbit) -> None:
        self.orbit = orbit

    def start_mission(self) -> None:
        v = self.vehicle
        self.hold(v.pos, v.euler[2])
        self._item_t = None
        self._item_climb = self.vehicle.on_ground or self.vehicle.pos[2] - self.home[2] < 0.5

    # ------------------------------------------------------------------ speeds
    def cruise_speed(self) -> float:
        return self.cruise if self.cruise is not None else self.params["MPC_XY_CRUISE"]

    def land_speed(self, z: float) -> float:
        """PX4's landing speed: MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1, MPC_LAND_SPEED below
        MPC_LAND_ALT2, linear in between (altitude above home)."""
        p = self.params
        h = z - self.home[2]
        a1, a2 = p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]
        fast, slow = p["MPC_Z_VEL_MAX_DN"], p["MPC_LAND_SPEED"]
        if h >= a1 or a1 <= a2:
            return fast if h >= a1 else slow
        if h <= a2:
            return slow
        return slow + (fast - slow) * (h - a2) / (a1 - a2)

    # ------------------------------------------------------------------ per period
    def command(self, now: float, sub: int) -> tuple[PositionCommand, int | None]:
        """The setpoint for AUTO mode ``sub`` (or the orbit) and the mode to switch to, if any."""
        if self.orbit is not None:
            return self._orbit(), None
        if sub == AutoSub.LAND:
            return self._land(), None
        if sub == AutoSub.TAKEOFF:
            return self._takeoff()
        if sub == AutoSub.RTL:
            return self._rtl(now), None
        if sub == AutoSub.MISSION:
            return self._mission(now)
        return self._hold(), None

    def _hold(self) -> PositionCommand:
        sp = self.hold_speed if self.hold_speed is not None else self.cruise_speed()
        return PositionCommand(self.hold_pos, None, self.hold_yaw, speed_xy=sp)

    def _land(self) -> PositionCommand:
        v = self.vehicle
        return PositionCommand((self._land_xy[0], self._land_xy[1], NAN), (0.0, 0.0, -self.land_speed(v.pos[2])),
                               self.hold_yaw)

    def _takeoff(self) -> tuple[PositionCommand, int | None]:
        v = self.vehicle
        t = self.takeoff_target or (v.pos[0], v.pos[1], v.pos[2])
        if abs(v.pos[2] - t[2]) < 0.1 and abs(v.vel[2]) < 0.2:
            self.hold(t, self.hold_yaw)
            return self._hold(), AutoSub.LOITER
        return PositionCommand(t, None, self.hold_yaw, speed_up=self.params["MPC_TKO_SPEED"]), None

    def _rtl(self, now: float) -> PositionCommand:
        v = self.vehicle
        p = self.params
        h = self.home
        ph = self._rtl_phase
        if ph == "climb":
            if v.pos[2] >= self._rtl_alt - 0.3:
                ph = self._rtl_phase = "return"
            else:
                return PositionCommand((v.pos[0], v.pos[1], self._rtl_alt), None, self.hold_yaw)
        if ph == "return":
            if math.hypot(v.pos[0] - h[0], v.pos[1] - h[1]) < 1.0 and math.hypot(v.vel[0], v.vel[1]) < 0.5:
                ph = self._rtl_phase = "descend"
            else:
                yaw = math.atan2(h[1] - v.pos[1], h[0] - v.pos[0]) \
                    if math.hypot(h[0] - v.pos[0], h[1] - v.pos[1]) > 2.0 else self.hold_yaw
                self.hold_yaw = yaw
                return PositionCommand((h[0], h[1], self._rtl_alt), None, yaw, speed_xy=self.cruise_speed())
        if ph == "descend":
            target = min(self._rtl_alt, h[2] + p["RTL_DESCEND_ALT"])
            if v.pos[2] <= target + 0.3:
                ph = self._rtl_phase = "loiter"
                self._t_phase = now
            else:
                return PositionCommand((h[0], h[1], target), None, self.hold_yaw)
        if ph == "loiter":
            delay = p["RTL_LAND_DELAY"]
            if delay < 0 or now - self._t_phase < delay:
                return PositionCommand((h[0], h[1], min(self._rtl_alt, h[2] + p["RTL_DESCEND_ALT"])), None,
                                       self.hold_yaw)
            self._rtl_phase = "land"
            self._land_xy = (h[0], h[1])
        return self._land()

    def _orbit(self) -> PositionCommand:
        o = self.orbit
        assert o is not None  # called by command() only with an orbit
        v = self.vehicle
        dx, dy = v.pos[0] - o.center[0], v.pos[1] - o.center[1]
        d = math.hypot(dx, dy)
        ang = math.atan2(dy, dx) if d > 1e-3 else 0.0
        r = abs(o.radius)
        direction = -1.0 if o.radius > 0 else 1.0  # clockwise seen from above (z up): negative angle rate
        px, py = o.center[0] + r * math.cos(ang), o.center[1] + r * math.sin(ang)
        speed = o.speed if d > 0.5 * r else 0.0
        tx, ty = -math.sin(ang) * direction * speed, math.cos(ang) * direction * speed
        rate = direction * speed / r
        if o.yaw_behaviour == ORBIT_FRONT_TO_CENTER:
            yaw, yaw_rate = math.atan2(-dy, -dx), rate
        elif o.yaw_behaviour == ORBIT_FRONT_TANGENT:
            yaw, yaw_rate = math.atan2(ty, tx) if speed > 0 else v.euler[2], rate
        elif o.yaw_behaviour == ORBIT_INITIAL_HEADING:
            yaw, yaw_rate = o.yaw0, 0.0
        else:
            yaw, yaw_rate = NAN, 0.0
        return PositionCommand((px, py, o.center[2]), (tx, ty, 0.0), yaw, yaw_rate,
                               speed_xy=max(self.params["MPC_XY_VEL_MAX"], speed))

    # ------------------------------------------------------------------ mission
    def _mission(self, now: float) -> tuple[PositionCommand, int | None]:
        v = self.vehicle
        p = self.params
        while True:
            if self.current >= len(self.mission):
                self.hold(v.pos, v.euler[2])
                return self._hold(), AutoSub.LOITER
            it = self.mission[self.current]
            if it.command == NavCmd.DO_CHANGE_SPEED:
                if it.param2 > 0 and int(it.param1) in (0, 1):
                    self.cruise = it.param2
                self._advance()
                continue
            if it.command == NavCmd.RETURN_TO_LAUNCH:
                self.reached(self.current)
                self._advance()
                return self._hold(), AutoSub.RTL
            if not it.is_nav:
                self._advance()  # DO_ / camera items: accepted, nothing to fly
                continue
            break
        target = it.local_target(v.pos, self.home)
        if it.command == NavCmd.TAKEOFF or self._item_climb:
            alt = target[2] if it.command == NavCmd.TAKEOFF else max(target[2], self.home[2] + p["MIS_TAKEOFF_ALT"])
            if v.pos[2] < alt - p["NAV_MC_ALT_RAD"]:
                return PositionCommand((v.pos[0] if not self._item_climb else self.hold_pos[0],
                                        v.pos[1] if not self._item_climb else self.hold_pos[1], alt), None,
                                       self.hold_yaw, speed_up=p["MPC_TKO_SPEED"]), None
            if self._item_climb:
                self._item_climb = False
            if it.command == NavCmd.TAKEOFF and not it.has_xy:
                self._reach(now, it)
                return PositionCommand((v.pos[0], v.pos[1], alt), None, self.hold_yaw), None
        if it.command == NavCmd.LAND:
            if it.has_xy and math.hypot(v.pos[0] - target[0], v.pos[1] - target[1]) > 1.0:
                return PositionCommand((target[0], target[1], v.pos[2]), None, self.hold_yaw,
                                       speed_xy=self.cruise_speed()), None
            self._land_xy = (target[0], target[1]) if it.has_xy else (v.pos[0], v.pos[1])
            if self.landed():
                # PX4's MissionBlock::is_mission_item_reached_or_completed: NAV_CMD_LAND is reached
                # once the land detector says landed; the last one finishes the mission
                self._reach(now, it)
            return self._land(), None
        dist = math.hypot(v.pos[0] - target[0], v.pos[1] - target[1])
        yaw = self.hold_yaw
        # item yaw is NED degrees; PX4 stores wrap_2pi(radians(param4)) (mavlink_mission.cpp,
        # parse_mavlink_mission_item), and matrix::wrap of a value that is not finite is NaN: no
        # heading setpoint, as for a NaN param4
        if math.isfinite(it.param4) and it.command == NavCmd.WAYPOINT:
            yaw = math.radians(90.0 - it.param4)
        elif dist > 2.0:
            yaw = math.atan2(target[1] - v.pos[1], target[0] - v.pos[0])  # PX4 MPC_YAW_MODE 0: towards the waypoint
        self.hold_yaw = yaw
        acc = it.param2 if it.command == NavCmd.WAYPOINT and it.param2 > 0 else p["NAV_ACC_RAD"]
        if dist <= acc and abs(v.pos[2] - target[2]) <= p["NAV_MC_ALT_RAD"]:
            hold_s = it.param1 if it.command in (NavCmd.WAYPOINT, NavCmd.LOITER_TIME) else 0.0
            if it.command == NavCmd.LOITER_UNLIM:
                hold_s = math.inf
            if self._item_t is None:
                self._item_t = now
            if now - self._item_t >= hold_s - 1e-9:
                self._reach(now, it)
        return PositionCommand(target, None, yaw, speed_xy=self.cruise_speed()), None

    def _reach(self, now: float, it: Item) -> None:
        self.reached(self.current)
        self._advance()

    def _advance(self) -> None:
        self.current += 1
        self._item_t = None
