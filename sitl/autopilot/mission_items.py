"""Mission items as the navigator flies them, and PX4's checks of an uploaded item (the
MAV_MISSION_RESULT codes of ``mavlink_mission``'s ``parse_mavlink_mission_item``). Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot import geo

__all__ = ["Item", "NavCmd", "item_from_message", "MISSION_CAPACITY"]

M = mavlink
MISSION_CAPACITY = 2000  # items per mission type (PX4's dataman offboard mission storage is of this order)


class NavCmd(IntEnum):
    WAYPOINT = M.MAV_CMD_NAV_WAYPOINT
    LOITER_UNLIM = M.MAV_CMD_NAV_LOITER_UNLIM
    LOITER_TIME = M.MAV_CMD_NAV_LOITER_TIME
    RETURN_TO_LAUNCH = M.MAV_CMD_NAV_RETURN_TO_LAUNCH
    LAND = M.MAV_CMD_NAV_LAND
    TAKEOFF = M.MAV_CMD_NAV_TAKEOFF
    DO_CHANGE_SPEED = M.MAV_CMD_DO_CHANGE_SPEED


_NAV = frozenset({NavCmd.WAYPOINT, NavCmd.LOITER_UNLIM, NavCmd.LOITER_TIME, NavCmd.LAND, NavCmd.TAKEOFF})
_FLOWN = _NAV | {NavCmd.RETURN_TO_LAUNCH, NavCmd.DO_CHANGE_SPEED}
# accepted and stepped over: actions the SITL has no hardware for (camera, gimbal, servos, ROI, ...)
_PASS_THROUGH = frozenset({
    M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_SET_SERVO, M.MAV_CMD_DO_SET_RELAY,
    M.MAV_CMD_DO_REPEAT_SERVO, M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_MOUNT_CONTROL,
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_SET_ROI_LOCATION,
    M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_IMAGE_START_CAPTURE,
    M.MAV_CMD_IMAGE_STOP_CAPTURE, M.MAV_CMD_VIDEO_START_CAPTURE, M.MAV_CMD_VIDEO_STOP_CAPTURE,
    M.MAV_CMD_SET_CAMERA_MODE, M.MAV_CMD_SET_CAMERA_ZOOM, M.MAV_CMD_SET_CAMERA_FOCUS, M.MAV_CMD_NAV_DELAY,
    M.MAV_CMD_DO_VTOL_TRANSITION, M.MAV_CMD_CONDITION_DELAY, M.MAV_CMD_CONDITION_DISTANCE,
    M.MAV_CMD_CONDITION_YAW, M.MAV_CMD_DO_WINCH, M.MAV_CMD_DO_GRIPPER,
})
_GLOBAL_REL = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_GLOBAL_AMSL = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
_FRAMES = _GLOBAL_REL + _GLOBAL_AMSL + (M.MAV_FRAME_MISSION, M.MAV_FRAME_LOCAL_NED)
LOCAL_LIMIT_M = 1e5  # |x|, |y| of a LOCAL_NED item [m] (the SITL's position-setpoint limit too)
# rally points and fence vertices: the commands of those mission types
_FENCE_RALLY = frozenset({M.MAV_CMD_NAV_RALLY_POINT, M.MAV_CMD_NAV_FENCE_RETURN_POINT,
                          M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                          M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION})


@dataclass(frozen=True)
class Item:
    """One stored item, as uploaded (``x``/``y`` in degrees for global frames, metres for local)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float
    mission_type: int = 0

    @property
    def is_nav(self) -> bool:
        return self.command in _NAV

    @property
    def has_xy(self) -> bool:
        """A position is given (PX4 takes NaN or 0/0 latitude/longitude as "where the vehicle is")."""
        if self.frame == M.MAV_FRAME_LOCAL_NED:
            return math.isfinite(self.x) and math.isfinite(self.y)
        return math.isfinite(self.x) and math.isfinite(self.y) and not (self.x == 0.0 and self.y == 0.0)

    def local_target(self, pos_enu, home_enu) -> tuple[float, float, float]:
        """The item's position in the local ENU frame (horizontal: the vehicle's when not given)."""
        if self.frame == M.MAV_FRAME_LOCAL_NED:
            e, n, up = (self.y, self.x, -self.z)
            return (e if self.has_xy else pos_enu[0], n if self.has_xy else pos_enu[1],
                    up if math.isfinite(self.z) else pos_enu[2])
        if self.has_xy:
            n, e = geo.ne_from_global(self.x, self.y)
        else:
            e, n = pos_enu[0], pos_enu[1]
        if not math.isfinite(self.z):
            up = pos_enu[2]
        elif self.frame in _GLOBAL_AMSL:
            up = self.z - geo.ORIGIN_ALT
        else:
            up = home_enu[2] + self.z
        return (e, n, up)

    def wire(self) -> tuple:
        """Fields for MISSION_ITEM_INT (x, y as degE7 in global frames)."""
        glob = self.frame != M.MAV_FRAME_LOCAL_NED
        x = (int(round(self.x * 1e7)) if glob else int(self.x * 1e4)) if math.isfinite(self.x) else 0
        y = (int(round(self.y * 1e7)) if glob else int(self.y * 1e4)) if math.isfinite(self.y) else 0
        return (self.seq, self.frame, self.command, self.current, self.autocontinue, self.param1, self.param2,
                self.param3, self.param4, x, y, self.z)


def item_from_message(msg, mission_type: int) -> tuple[Item | None, int]:
    """MISSION_ITEM_INT (or the legacy float MISSION_ITEM) -> (item, MAV_MISSION_RESULT)."""
    is_int = msg.get_type() == "MISSION_ITEM_INT"
    frame, cmd = int(msg.frame), int(msg.command)
    if frame not in _FRAMES:
        return None, M.MAV_MISSION_UNSUPPORTED_FRAME
    if mission_type == M.MAV_MISSION_TYPE_MISSION:
        if cmd in _FENCE_RALLY or (cmd not in _FLOWN and cmd not in _PASS_THROUGH):
            return None, M.MAV_MISSION_UNSUPPORTED
    elif cmd not in _FENCE_RALLY:
        return None, M.MAV_MISSION_UNSUPPORTED
    local = frame == M.MAV_FRAME_LOCAL_NED
    if is_int:
        scale = 1e-4 if local else 1e-7
        x, y = msg.x * scale, msg.y * scale
    else:
        x, y = float(msg.x), float(msg.y)
    params = (msg.param1, msg.param2, msg.param3, msg.param4)
    positional = cmd in _NAV or cmd in _FENCE_RALLY
    if positional and local:
        # a local item goes back out as MISSION_ITEM_INT's int32 x, y in 1e-4 m: beyond LOCAL_LIMIT_M it
        # could not be downloaded again (and no vehicle flies 100 km in a local frame)
        if not (math.isfinite(x) and abs(x) <= LOCAL_LIMIT_M):
            return None, M.MAV_MISSION_INVALID_PARAM5_X
        if not (math.isfinite(y) and abs(y) <= LOCAL_LIMIT_M):
            return None, M.MAV_MISSION_INVALID_PARAM6_Y
    if positional and frame != M.MAV_FRAME_MISSION:
        if not local and cmd not in (NavCmd.TAKEOFF, NavCmd.LAND, NavCmd.LOITER_TIME, NavCmd.LOITER_UNLIM):
            if not (math.isfinite(x) and -90.0 <= x <= 90.0):
                return None, M.MAV_MISSION_INVALID_PARAM5_X
            if not (math.isfinite(y) and -180.0 <= y <= 180.0):
                return None, M.MAV_MISSION_INVALID_PARAM6_Y
        if cmd != NavCmd.LAND and not math.isfinite(msg.z) and cmd not in _FENCE_RALLY:
            return None, M.MAV_MISSION_INVALID_PARAM7
    if cmd == NavCmd.WAYPOINT and (not math.isfinite(params[0]) or params[0] < 0.0):
        return None, M.MAV_MISSION_INVALID_PARAM1
    if cmd == NavCmd.WAYPOINT and math.isfinite(params[1]) and params[1] < 0.0:
        return None, M.MAV_MISSION_INVALID_PARAM2
    p1, p2, p3, p4 = (0.0 if (i < 3 and not math.isfinite(v)) else float(v) for i, v in enumerate(params))
    return Item(int(msg.seq), frame, cmd, int(msg.current), int(msg.autocontinue), p1, p2, p3, p4, x, y, float(msg.z),
                mission_type), M.MAV_MISSION_ACCEPTED
