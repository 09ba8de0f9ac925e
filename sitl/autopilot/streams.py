"""Telemetry streams (PX4's ``mavlink_main`` streams): one builder per message, each stream at its
rate (PX4's onboard-link defaults, changed by SET_MESSAGE_INTERVAL), one-shot messages on
REQUEST_MESSAGE, and the simulator-only ground truth. Everything on the wire is NED/FRD; the
vehicle is in the paper frame and every conversion goes through :mod:`fxt_offboard.base.frames`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import AbstractContextManager

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.base import frames
from fxt_offboard.base.rotations import body_from_world
from fxt_offboard.mavlink.codec import ESC_STATUS, FastMessage
from fxt_offboard.mavlink.layouts import GT_ARRAY_ID, GT_ARRAY_NAME
from fxt_offboard.mavlink.link import Framer
from fxt_offboard.mavlink.px4 import SIM_EPOCH_US, Main, custom_mode
from sitl.autopilot import geo
from sitl.autopilot.battery import Battery
from sitl.autopilot.commander import Commander
from sitl.autopilot.parameters import ParamStore
from sitl.autopilot.setpoints import SetpointIntake
from sitl.autopilot.vehicle import Vehicle

__all__ = ["Streams", "DEFAULT_RATES_HZ", "ON_REQUEST_ONLY", "SITL_ONLY", "HOME_LAT", "HOME_LON", "HOME_ALT"]

M = mavlink

# PX4 "onboard" link defaults [Hz] (docs/mavlink.md)
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_ODOMETRY: 30.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_TIMESYNC: 10.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    ESC_STATUS.id: 10.0,
}
ON_REQUEST_ONLY = (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS)
# what only the simulator sends (rotor speeds in rad/s, ESC telemetry of simulated motors; the ground
# truth is SIM_GT_ENABLE's): absent with ``px4_only``, as on a real PX4 v1.14 without ESC telemetry
SITL_ONLY = (M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, ESC_STATUS.id)

HOME_LAT, HOME_LON, HOME_ALT = geo.ORIGIN_LAT, geo.ORIGIN_LON, geo.ORIGIN_ALT  # the local origin

_AUTO_FLAGS = M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
_POS_FLAGS = M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
_SENSOR_BITS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG |
                M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS |
                M.MAV_SYS_STATUS_SENSOR_VISION_POSITION | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS |
                M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY |
                M.MAV_SYS_STATUS_GEOFENCE)  # no fence, hence never breached: MAVProxy reads a clear bit as a breach

_F_ODO = FastMessage.from_class(M.MAVLink_odometry_message)
_F_AOS = FastMessage.from_class(M.MAVLink_actuator_output_status_message)
_F_DFA = FastMessage.from_class(M.MAVLink_debug_float_array_message)
# the streams of 30 Hz and more take the fast path too (the SITL core's time per tick)
_F_ATT = FastMessage.from_class(M.MAVLink_attitude_message)
_F_ATTQ = FastMessage.from_class(M.MAVLink_attitude_quaternion_message)
_F_LPOS = FastMessage.from_class(M.MAVLink_local_position_ned_message)
_F_IMU = FastMessage.from_class(M.MAVLink_highres_imu_message)
_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_NAN21 = (math.nan,) * 21
_ZERO28 = (0.0,) * 28
_GT_NAME = GT_ARRAY_NAME.encode()

Send = Callable[..., None]  # send(frame: bytes, link=None): broadcast, or to one link


class Streams:
    """Builds and schedules the autopilot's outgoing telemetry. ``send(frame, link=None)`` delivers.

    ``px4_only``: nothing a real PX4 v1.14 does not send: no ground truth whatever SIM_GT_ENABLE
    says, no SITL_ONLY message (asked for, they are UNSUPPORTED)."""

    def __init__(self, framer: Framer, send: Send, vehicle: Vehicle, commander: Commander,
                 intake: SetpointIntake, params: ParamStore, bad_frames: Callable[[], int],
                 mission_status: Callable[[], tuple[int, int, int]] = lambda: (0, 0, 0), px4_only: bool = False):
        self.framer = framer
        self.enc = framer.enc
        self.send = send
        self.vehicle = vehicle
        self.commander = commander
        self.intake = intake
        self.params = params
        self.bad_frames = bad_frames
        self.mission_status = mission_status
        self.battery = Battery(params)
        self.thrust_max = vehicle.plant.airframe.thrust_max
        self.omega_max = vehicle.plant.airframe.omega_max
        self.builders: dict[int, Callable[[float], bytes]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_q,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._lpos,
            M.MAVLINK_MSG_ID_ODOMETRY: self.odometry,
            M.MAVLINK_MSG_ID_HIGHRES_IMU: self._imu,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._ext_state,
            M.MAVLINK_MSG_ID_TIMESYNC: self._timesync,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self._attitude_target,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self._servo,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._home,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._version,
            M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: self._actuator_status,
            ESC_STATUS.id: self._esc_status,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery,
            M.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self._mission_current,
        }
        self.px4_only = px4_only
        if px4_only:
            for mid in SITL_ONLY:
                del self.builders[mid]
        self.reset()

    def reset(self) -> None:
        self.intervals_us = {k: int(round(1e6 / hz)) for k, hz in DEFAULT_RATES_HZ.items()
                             if k in self.builders or k not in SITL_ONLY}
        self.next_due = dict.fromkeys(self.intervals_us, 0.0)
        self._due_first = 0.0  # the earliest next_due of an active stream (publish skips the scan before it)
        self.pending_once: list[int] = []
        self.last_tick_us: int | None = None
        self.battery.reset()
        self._t_battery: float | None = None
        self._mission_seen: tuple[int, int, int] | None = None

    # ------------------------------------------------------------------ scheduling
    def publish(self, now: float, tick_state: bool, batch: Callable[[], AbstractContextManager[object]]) -> None:
        """Once per control tick. With ``tick_state`` first the tick's ODOMETRY, at once and in a
        datagram of its own (the lockstep state message, docs/mavlink.md: it is what the offboard is
        waiting for); then, inside ``batch()`` (a context that packs frames into shared datagrams),
        the ground truth of the period that just ended (when SIM_GT_ENABLE) and every stream due."""
        now_us = int(round(now * 1e6))
        prev_us = self.last_tick_us
        self.last_tick_us = now_us
        if tick_state:
            self.send(self.odometry(now))
        self._update_battery(now)  # after the state: off the lockstep round trip
        with batch():
            if self.params["SIM_GT_ENABLE"] >= 1 and prev_us is not None and not self.px4_only:
                self.send(self._ground_truth(prev_us))
            if now + 1e-9 >= self._due_first:
                self._send_due(now, tick_state)
            if self.mission_status() != self._mission_seen:
                self.send_built(M.MAVLINK_MSG_ID_MISSION_CURRENT, now)  # PX4 sends it at once on a change
            self.flush_once(now)

    def _send_due(self, now: float, tick_state: bool) -> None:
        first = math.inf
        next_due = self.next_due
        for mid, iv in self.intervals_us.items():
            if iv <= 0 or (tick_state and mid == M.MAVLINK_MSG_ID_ODOMETRY):
                continue
            due = next_due.get(mid, 0.0)
            if now + 1e-9 >= due:
                self.send_built(mid, now)
                nd = due + iv * 1e-6
                due = next_due[mid] = nd if nd > now else now + iv * 1e-6
            first = due if due < first else first
        self._due_first = first

    def mission_changed(self) -> None:
        """Send MISSION_CURRENT with the next publish."""
        self._mission_seen = None

    def _update_battery(self, now: float) -> None:
        if self._t_battery is not None and now > self._t_battery:
            v = self.vehicle
            af = v.plant.airframe
            # shaft power of the four rotors: torque kappa w^2 times w
            power = sum(af.drag_coeff * w ** 3 for w in v.rotor)
            self.battery.update(now - self._t_battery, self.commander.armed, power)
        self._t_battery = now

    def send_built(self, mid: int, now: float, link=None) -> None:
        b = self.builders.get(mid)
        if b is not None:
            self.send(b(now), link)

    def flush_once(self, now: float, link=None) -> None:
        while self.pending_once:
            self.send_built(self.pending_once.pop(0), now, link)

    # ------------------------------------------------------------------ interval commands
    def set_interval(self, msg_id: float, interval: float, now: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL (interval in us; 0 = default rate, < 0 = off)."""
        if not (math.isfinite(msg_id) and math.isfinite(interval)):
            return M.MAV_RESULT_DENIED
        mid = int(msg_id)
        if (mid not in M.mavlink_map and mid != ESC_STATUS.id) or (self.px4_only and mid in SITL_ONLY):
            return M.MAV_RESULT_UNSUPPORTED
        if interval == 0:
            if mid in DEFAULT_RATES_HZ:
                self.intervals_us[mid] = int(round(1e6 / DEFAULT_RATES_HZ[mid]))
            else:
                self.intervals_us.pop(mid, None)
        elif interval < 0:
            self.intervals_us[mid] = -1
        else:
            self.intervals_us[mid] = max(int(interval), 1)
        self.next_due[mid] = now
        self._due_first = min(self._due_first, now)
        return M.MAV_RESULT_ACCEPTED

    def get_interval(self, link, msg_id: float) -> int:
        """MAV_CMD_GET_MESSAGE_INTERVAL: answers MESSAGE_INTERVAL to ``link``."""
        if not math.isfinite(msg_id):
            return M.MAV_RESULT_DENIED
        mid = int(msg_id)
        iv = self.intervals_us.get(mid, 0 if mid in M.mavlink_map else -1)
        self.send(self.framer.pack(self.enc.message_interval_encode(mid, iv)), link)
        return M.MAV_RESULT_ACCEPTED

    def request_message(self, msg_id: float) -> int:
        """MAV_CMD_REQUEST_MESSAGE: the message goes out after the COMMAND_ACK."""
        if not math.isfinite(msg_id):
            return M.MAV_RESULT_DENIED
        mid = int(msg_id)
        if mid not in self.builders:
            return M.MAV_RESULT_UNSUPPORTED
        self.pending_once.append(mid)
        return M.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ builders (NED / FRD on the wire)
    def _pack(self, msg) -> bytes:
        return self.framer.pack(msg)

    def heartbeat(self, now: float) -> bytes:
        c = self.commander
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if c.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        # PX4's get_mavlink_navigation_mode (mavlink_messages.cpp): AUTO and OFFBOARD carry the auto,
        # guided and stabilize flags; the altitude and position modes manual input and stabilize;
        # flight termination manual input alone
        if c.terminated:
            base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        elif c.main in (Main.AUTO, Main.OFFBOARD):
            base |= _AUTO_FLAGS
        elif c.main in (Main.POSCTL, Main.ALTCTL):
            base |= _POS_FLAGS
        status = (M.MAV_STATE_FLIGHT_TERMINATION if c.terminated else M.MAV_STATE_CRITICAL if c.failsafe else
                  M.MAV_STATE_ACTIVE if c.armed else M.MAV_STATE_STANDBY)
        return self._pack(self.enc.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                                    custom_mode(c.main, c.sub), status))

    def _est(self):
        """The state the autopilot streams: its estimator's, or the plant's when it has none."""
        v = self.vehicle
        return v.estimator if v.estimator is not None else v

    def _ned(self):
        e = self._est()
        return (frames.ned_from_enu(e.pos), frames.ned_from_enu(e.vel),
                frames.q_ned_frd_from_enu_flu(e.q), frames.frd_from_flu(e.omega))

    def _attitude(self, now: float) -> bytes:
        e = self._est()
        r, p, y = frames.euler_ned_frd_from_enu_flu(e.euler)
        w = frames.frd_from_flu(e.omega)
        return self.framer.frame(_F_ATT, int(now * 1e3), r, p, y, w[0], w[1], w[2])

    def _attitude_q(self, now: float) -> bytes:
        e = self._est()
        q = frames.q_ned_frd_from_enu_flu(e.q)
        w = frames.frd_from_flu(e.omega)
        # wire order: time_boot_ms, q1..q4, rates[3], repr_offset_q[4]
        return self.framer.frame(_F_ATTQ, int(now * 1e3), q[0], q[1], q[2], q[3], w[0], w[1], w[2], *_ZERO4)

    def _lpos(self, now: float) -> bytes:
        p, v, _, _ = self._ned()
        return self.framer.frame(_F_LPOS, int(now * 1e3), p[0], p[1], p[2], v[0], v[1], v[2])

    def odometry(self, now: float) -> bytes:
        """ODOMETRY: the state message (in lockstep, one per tick, ``time_usec`` = the tick)."""
        p, v, q, w = self._ned()
        vb = body_from_world(q, v)  # ODOMETRY velocity in the child (body FRD) frame, as PX4 sends it
        # wire order: time_usec, x, y, z, q[4], vx, vy, vz, rates[3], pose_cov[21], vel_cov[21],
        # frame_id, child_frame_id, reset_counter, estimator_type, quality
        return self.framer.frame(_F_ODO, int(round(now * 1e6)), p[0], p[1], p[2], *q, vb[0], vb[1], vb[2],
                                 w[0], w[1], w[2], *_NAN21, *_NAN21, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD,
                                 0, M.MAV_ESTIMATOR_TYPE_NAIVE, 100)

    def _imu(self, now: float) -> bytes:
        v = self.vehicle
        g = v.plant.airframe.gravity
        a = v.truth[0:3]
        f_enu = (a[0], a[1], a[2] + g)  # specific force = a - g_vec
        e = self._est()
        f = frames.frd_from_flu(body_from_world(e.q, f_enu))
        w = frames.frd_from_flu(e.omega)
        alt = HOME_ALT + e.pos[2]
        pressure = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return self.framer.frame(_F_IMU, int(now * 1e6), f[0], f[1], f[2], w[0], w[1], w[2], 0.21, 0.0, 0.42,
                                 pressure, 0.0, alt, 25.0, 0x1FFF, 0)

    def _sys_status(self, now: float) -> bytes:
        bits = _SENSOR_BITS | M.MAV_SYS_STATUS_PREARM_CHECK
        health = _SENSOR_BITS | (M.MAV_SYS_STATUS_PREARM_CHECK if not self.commander.failsafe else 0)
        b = self.battery
        return self._pack(self.enc.sys_status_encode(bits, bits, health, 100, int(b.voltage_v * 1000),
                                                     int(b.current_a * 100), int(round(b.remaining * 100)), 0,
                                                     self.bad_frames() & 0xFFFF, 0, 0, 0, 0))

    def _battery(self, now: float) -> bytes:
        b = self.battery
        cells = b.cell_voltages_mv()
        return self._pack(self.enc.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
                                                         32767, cells, int(b.current_a * 100), int(b.consumed_mah),
                                                         -1, int(round(b.remaining * 100)), 0,
                                                         M.MAV_BATTERY_CHARGE_STATE_OK))

    def _gps_raw(self, now: float) -> bytes:
        """GPS_RAW_INT: a 3D fix at the true position (what pymavlink's log tools need)."""
        p, v, _, _ = self._ned()
        lat, lon = geo.global_from_ne(p[0], p[1])
        gs = math.hypot(v[0], v[1])
        cog = int((math.degrees(math.atan2(v[1], v[0])) % 360.0) * 100) if gs > 0.1 else 65535
        return self._pack(self.enc.gps_raw_int_encode(int(now * 1e6), M.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
                                                      int(round(lon * 1e7)), int((HOME_ALT - p[2]) * 1000), 80, 120,
                                                      int(gs * 100), cog, 16, int((HOME_ALT - p[2] + 48.0) * 1000),
                                                      500, 800, 200, 0, 0))

    def _vfr_hud(self, now: float) -> bytes:
        p, v, _, _ = self._ned()
        gs = math.hypot(v[0], v[1])
        hdg = int(math.degrees(frames.yaw_ned_from_enu(self._est().euler[2])) % 360.0)
        thr = int(round(100.0 * self.vehicle.thrust_now / self.thrust_max)) if self.commander.armed else 0
        return self._pack(self.enc.vfr_hud_encode(gs, gs, hdg, thr, HOME_ALT - p[2], -v[2]))

    def _mission_current(self, now: float) -> bytes:
        st = self.mission_status()
        self._mission_seen = st
        seq, total, state = st
        return self._pack(self.enc.mission_current_encode(seq, total, state, 0))

    def _ext_state(self, now: float) -> bytes:
        return self._pack(self.enc.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED,
                                                             self.commander.landed_state()))

    def _timesync(self, now: float) -> bytes:
        return self._pack(self.enc.timesync_encode(0, int(now * 1e9)))

    def _system_time(self, now: float) -> bytes:
        return self._pack(self.enc.system_time_encode(int(SIM_EPOCH_US + now * 1e6), int(now * 1e3)))

    def _attitude_target(self, now: float) -> bytes:
        sp = self.intake.sp
        offboard = sp is not None and self.commander.main == Main.OFFBOARD
        mask = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
        rates = sp.rate_sp_frd if sp is not None and offboard else (0.0, 0.0, 0.0)
        thr = sp.thrust_norm if sp is not None and offboard else self.vehicle.last_thrust / self.thrust_max
        return self._pack(self.enc.attitude_target_encode(int(now * 1e3), mask, [1.0, 0.0, 0.0, 0.0], rates[0],
                                                          rates[1], rates[2], thr))

    def _servo(self, now: float) -> bytes:
        armed = self.commander.armed
        pwm = [int(1000 + 1000 * w / self.omega_max) for w in self.vehicle.rotor] if armed else [900] * 4
        return self._pack(self.enc.servo_output_raw_encode(int(now * 1e6) & 0xFFFFFFFF, 0, pwm[0], pwm[1], pwm[2],
                                                           pwm[3], 0, 0, 0, 0))

    @staticmethod
    def _lat_lon(ned: tuple[float, float, float]) -> tuple[float, float]:
        return geo.global_from_ne(ned[0], ned[1])

    def _global(self, now: float) -> bytes:
        p, v, _, _ = self._ned()
        lat, lon = self._lat_lon(p)
        alt = HOME_ALT - p[2]
        rel = -(p[2] - frames.ned_from_enu(self.commander.home)[2])
        hdg = int((math.degrees(frames.yaw_ned_from_enu(self._est().euler[2])) % 360.0) * 100)
        return self._pack(self.enc.global_position_int_encode(int(now * 1e3), int(lat * 1e7), int(lon * 1e7),
                                                              int(round(alt * 1e3)), int(round(rel * 1e3)),
                                                              int(v[0] * 100),
                                                              int(v[1] * 100), int(v[2] * 100), hdg))

    def _home(self, now: float) -> bytes:
        h = frames.ned_from_enu(self.commander.home)
        lat, lon = self._lat_lon(h)
        return self._pack(self.enc.home_position_encode(int(lat * 1e7), int(lon * 1e7), int((HOME_ALT - h[2]) * 1e3),
                                                        h[0], h[1], h[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                        int(now * 1e6)))

    def _version(self, now: float) -> bytes:
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT |
                M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY |
                M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT |
                M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE |
                M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET |
                M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
        sw = (1 << 24) | (14 << 16) | (0 << 8) | 0xFF  # reports as PX4 v1.14.0 (official)
        return self._pack(self.enc.autopilot_version_encode(caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                                            0x46585453, [0] * 18))

    def _actuator_status(self, now: float) -> bytes:
        """ACTUATOR_OUTPUT_STATUS with the four actual rotor speeds [rad/s] (airframe order)."""
        return self.framer.frame(_F_AOS, int(round(now * 1e6)), 4, *self.vehicle.rotor, *_ZERO28)

    def _esc_status(self, now: float) -> bytes:
        rpm = [int(round(w * 60.0 / (2.0 * math.pi))) for w in self.vehicle.rotor]
        return self.framer.frame(ESC_STATUS, int(now * 1e6), *rpm, *([16.8] * 4), *([2.0] * 4), 0)

    def _ground_truth(self, tick_us: int) -> bytes:
        """Simulator-only: the plant's true accelerations and external wrench (DEBUG_FLOAT_ARRAY "GT",
        layout ``GT_LAYOUT``, paper frame). A real autopilot has no such message."""
        tr = self.vehicle.truth
        return self.framer.frame(_F_DFA, tick_us, GT_ARRAY_ID, _GT_NAME, *tr, *((0.0,) * (58 - len(tr))))
