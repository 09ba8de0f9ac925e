"""The flight logger (PX4's ``logger``, SDLOG_MODE 0): one ULog file per armed flight, opened at
arming and closed at disarming (or when the SITL stops), with the topics of
:mod:`sitl.autopilot.log_topics` at their intervals, the STATUSTEXTs as log strings, the
parameters at arming and every change (docs/mavlink.md, "Flight logs").

Written as it flies: the buffer goes to disk every FLUSH_S of simulated time and at the end, so a
killed SITL keeps all but the last moments. A write error (a full disk, a vanished folder) stops
this flight's log with one warning and a STATUSTEXT; the vehicle flies on.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.base import frames
from fxt_offboard.base.rotations import body_from_world, body_z_in_world
from fxt_offboard.mavlink.px4 import Main, mode_name
from sitl.autopilot import geo
from sitl.autopilot.battery import Battery
from sitl.autopilot.commander import POSCTL_ORBIT, Commander
from sitl.autopilot.log_store import LogStore
from sitl.autopilot.log_topics import ARMING_STATE_ARMED, ARMING_STATE_STANDBY, INTERVALS_S, NAV_STATE, TOPICS
from sitl.autopilot.parameters import ParamStore
from sitl.autopilot.ulog import UlogWriter
from sitl.autopilot.vehicle import PositionCommand, Vehicle

__all__ = ["FlightLogger", "FLUSH_S", "SW_RELEASE"]

log = logging.getLogger(__name__)

M = mavlink
FLUSH_S = 0.5  # s of simulated time between writes to disk
SW_RELEASE = (1 << 24) | (14 << 16) | 0xFF  # v1.14.0 official, as AUTOPILOT_VERSION reports
NAN = math.nan
_NAN3 = (NAN, NAN, NAN)


def _ned_or_nan(v) -> tuple[float, float, float]:
    if v is None:
        return _NAN3
    return frames.ned_from_enu(v)


class FlightLogger:
    """Writes the flight logs into ``store``; ``battery()`` returns the simulated battery."""

    def __init__(self, store: LogStore, vehicle: Vehicle, commander: Commander, params: ParamStore,
                 battery: Callable[[], Battery], sysid: int = 1, compid: int = 1, mission_name: str = ""):
        self.store = store
        self.vehicle = vehicle
        self.commander = commander
        self.params = params
        self.battery = battery
        self.sysid, self.compid = sysid, compid
        self.mission_name = mission_name
        af = vehicle.plant.airframe
        self.omega_max = af.omega_max
        self.thrust_max = af.thrust_max
        self.airframe_name = af.name
        self.w: UlogWriter | None = None
        self._f: BinaryIO | None = None
        self.path: Path | None = None
        self.files: list = []  # the logs this logger wrote
        self._due: dict[str, float] = {}
        self._t_flush = 0.0
        self._now = 0.0
        self._seen: dict[str, tuple] = {}  # the on-change topics' keys when last written
        self._builders = {t.name: getattr(self, "_" + t.name) for t in TOPICS}

    @property
    def active(self) -> bool:
        return self.w is not None

    # ------------------------------------------------------------------ flight boundaries
    def update(self, now: float) -> None:
        """Once per control period, after the step: open at arming, sample, close at disarming."""
        self._now = now
        armed = self.commander.armed
        if armed and self.w is None and self.path is None:
            self._open(now)
        if self.w is not None:
            self._sample(now)
            if now - self._t_flush >= FLUSH_S:
                self._flush(now)
        if not armed:
            self.close(now)

    def _open(self, now: float) -> None:
        try:
            path = self.store.new_path()
            f = self.store.open(path)
        except OSError as exc:
            self._failed(f"cannot create a log in {self.store.root}: {exc.strerror or exc}")
            return
        us = int(round(now * 1e6))
        info = [("char[]", "sys_name", "PX4"), ("char[]", "ver_hw", "SITL"), ("char[]", "ver_sw", "fxt-sitl"),
                ("uint32_t", "ver_sw_release", SW_RELEASE), ("char[]", "sys_os_name", "Linux"),
                ("char[]", "sys_toolchain", "Python"), ("int32_t", "time_ref_utc", 0),
                ("char[]", "sys_uuid", "fxt-sitl-0001"), ("char[]", "fxt_airframe", self.airframe_name),
                ("char[]", "fxt_mission", self.mission_name)]
        params = {n: (int(self.params[n]) if self.params.spec(n).is_int else float(self.params[n]))
                  for n in self.params}
        self.path = path
        self.store.writing = path
        self._f = f
        self.w = UlogWriter(f, us, TOPICS, info, params)
        self._due = dict.fromkeys(INTERVALS_S, now)
        self._seen = {}
        self._t_flush = now
        self._flush(now)
        log.info("logging to %s", path)

    def close(self, now: float | None = None) -> None:
        """Finish the current log (disarmed, or the SITL stops)."""
        if self.w is not None:
            self._flush(self._now if now is None else now)
        if self._f is not None:
            try:
                self._f.close()
            except OSError as exc:
                log.warning("closing %s: %s", self.path, exc.strerror or exc)
            self.files.append(self.path)
        self.w = None
        self._f = None
        self.path = None
        self.store.writing = None

    def _flush(self, now: float) -> None:
        self._t_flush = now
        assert self.w is not None  # called while a log is open
        try:
            self.w.sync()
            self.w.flush()
        except OSError as exc:
            self._failed(f"writing {self.path} failed: {exc.strerror or exc}; this flight's log ends here")
            f, self._f = self._f, None
            if f is not None:
                with contextlib.suppress(OSError):
                    f.close()
                self.files.append(self.path)
            self.w = None

    def _failed(self, why: str) -> None:
        log.warning("flight log: %s", why)
        self.commander.say(M.MAV_SEVERITY_ERROR, f"[logger] {why}")

    # ------------------------------------------------------------------ what else goes in
    def text(self, severity: int, text: str) -> None:
        """A STATUSTEXT, as a log string at the time of the last update."""
        if self.w is not None:
            self.w.log(severity, int(round(self._now * 1e6)), text)

    def param_changed(self, name: str) -> None:
        if self.w is not None:
            v = self.params[name]
            self.w.param(name, int(v) if self.params.spec(name).is_int else float(v))

    # ------------------------------------------------------------------ samples
    def _changes(self) -> dict[str, tuple]:
        """What makes the on-change topics publish at once."""
        c = self.commander
        ld = c.land_detector
        return {"vehicle_status": (c.armed, c.main, c.sub, c.failsafe, c.terminated),
                "vehicle_land_detected": (ld.ground_contact, ld.maybe_landed, ld.landed),
                "home_position": tuple(c.home)}

    def _sample(self, now: float) -> None:
        w = self.w
        assert w is not None  # called while a log is open
        us = int(round(now * 1e6))
        due_at = self._due
        changes = self._changes()
        seen = self._seen
        for name, iv in INTERVALS_S.items():
            key = changes.get(name)
            if now + 1e-9 < due_at[name] and (key is None or key == seen.get(name)):
                continue
            if key is not None:
                seen[name] = key
            w.write(name, *self._builders[name](us))
            nd = due_at[name] + iv
            due_at[name] = nd if nd > now else now + iv

    def _status_fields(self):
        c = self.commander
        if c.terminated:
            nav = NAV_STATE["TERMINATION"]
        elif c.main == Main.POSCTL and c.sub == POSCTL_ORBIT:
            nav = NAV_STATE["ORBIT"]
        else:
            nav = NAV_STATE.get(mode_name(c.main, c.sub), 4)
        return c, nav

    # one builder per topic: (timestamp, fields...) in the order of log_topics.TOPICS
    def _vehicle_local_position(self, us: int) -> tuple:
        v = self.vehicle
        p, vel = frames.ned_from_enu(v.pos), frames.ned_from_enu(v.vel)
        a = frames.ned_from_enu(v.truth[0:3])
        hdg = frames.yaw_ned_from_enu(v.euler[2])
        return (us, us, True, True, True, True, *p, *vel, vel[2], *a, hdg, True, True, geo.ORIGIN_LAT,
                geo.ORIGIN_LON, geo.ORIGIN_ALT, 0.5, 0.8, 0.1, 0.1)

    def _vehicle_local_position_setpoint(self, us: int) -> tuple:
        cmd = self.commander.last_command
        if isinstance(cmd, PositionCommand):
            p, vel, acc = _ned_or_nan(cmd.pos_sp), _ned_or_nan(cmd.vel_sp), _ned_or_nan(cmd.acc_sp)
            yaw = frames.yaw_ned_from_enu(cmd.yaw_sp) if math.isfinite(cmd.yaw_sp) else NAN
            yaw_rate = -cmd.yaw_rate
        else:
            p = vel = acc = _NAN3
            yaw = yaw_rate = NAN
        thr = self._thrust_ned()
        return (us, *p, yaw, yaw_rate, *vel, *acc, *thr)

    def _thrust_ned(self) -> tuple[float, float, float]:
        v = self.vehicle
        t = v.last_thrust / self.thrust_max
        return frames.ned_from_enu(tuple(t * c for c in body_z_in_world(v.q)))

    def _vehicle_attitude(self, us: int) -> tuple:
        q = frames.q_ned_frd_from_enu_flu(self.vehicle.q)
        return (us, us, *q, 0.0, 0.0, 0.0, 0.0, 0)

    def _vehicle_attitude_setpoint(self, us: int) -> tuple:
        v = self.vehicle
        q = frames.q_ned_frd_from_enu_flu(v.q_sp) if v.q_sp is not None else (NAN,) * 4
        return (us, 0.0, *q, 0.0, 0.0, -v.last_thrust / self.thrust_max)

    def _vehicle_angular_velocity(self, us: int) -> tuple:
        v = self.vehicle
        w = frames.frd_from_flu(v.omega)
        wd = frames.frd_from_flu(v.rate_ctrl.omega_dot)
        return (us, us, *w, *wd)

    def _vehicle_rates_setpoint(self, us: int) -> tuple:
        v = self.vehicle
        r = frames.frd_from_flu(v.rate_sp) if v.rate_sp is not None else _NAN3
        return (us, *r, 0.0, 0.0, -v.last_thrust / self.thrust_max, False)

    def _vehicle_thrust_setpoint(self, us: int) -> tuple:
        return (us, us, 0.0, 0.0, -self.vehicle.last_thrust / self.thrust_max)

    def _vehicle_torque_setpoint(self, us: int) -> tuple:
        v = self.vehicle
        tq = frames.frd_from_flu(v.rate_ctrl.last_output) if v.rate_sp is not None else _NAN3
        return (us, us, *tq)

    def _vehicle_status(self, us: int) -> tuple:
        c, nav = self._status_fields()
        armed_us = int(round(c.t_arm * 1e6)) if c.armed and c.t_arm is not None else 0
        return (us, armed_us, 0, ARMING_STATE_ARMED if c.armed else ARMING_STATE_STANDBY, nav, nav, 2, c.failsafe,
                M.MAV_TYPE_QUADROTOR, self.sysid, self.compid, False, True)

    def _vehicle_land_detected(self, us: int) -> tuple:
        c = self.commander
        ld = c.land_detector
        v = self.vehicle
        low = ld.low_thrust(v.thrust_now / self.thrust_max)
        vz_max = self.params["LNDMC_Z_VEL_MAX"]
        return (us, False, ld.ground_contact, ld.maybe_landed, ld.landed, v.vel[2] < -vz_max, low,
                abs(v.vel[2]) > vz_max, math.hypot(v.vel[0], v.vel[1]) > self.params["LNDMC_XY_VEL_MAX"])

    def _actuator_motors(self, us: int) -> tuple:
        c = [w / self.omega_max for w in self.vehicle.rotor] if self.commander.armed else [0.0] * 4
        return (us, us, 0, *c, *((NAN,) * 8))

    def _actuator_outputs(self, us: int) -> tuple:
        armed = self.commander.armed
        out = [1000.0 + 1000.0 * w / self.omega_max for w in self.vehicle.rotor] if armed else [900.0] * 4
        return (us, 4, *out, *((0.0,) * 12))

    def _sensor_combined(self, us: int) -> tuple:
        v = self.vehicle
        g = v.plant.airframe.gravity
        a = v.truth[0:3]
        f = frames.frd_from_flu(body_from_world(v.q, (a[0], a[1], a[2] + g)))
        w = frames.frd_from_flu(v.omega)
        return (us, *w, 4000, 0, *f, 4000)

    def _vehicle_global_position(self, us: int) -> tuple:
        p = frames.ned_from_enu(self.vehicle.pos)
        lat, lon = geo.global_from_ne(p[0], p[1])
        return (us, us, lat, lon, geo.ORIGIN_ALT - p[2], 0.5, 0.8, False)

    def _vehicle_gps_position(self, us: int) -> tuple:
        v = self.vehicle
        p, vel = frames.ned_from_enu(v.pos), frames.ned_from_enu(v.vel)
        lat, lon = geo.global_from_ne(p[0], p[1])
        gs = math.hypot(vel[0], vel[1])
        return (us, us, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round((geo.ORIGIN_ALT - p[2]) * 1e3)), 3,
                0.8, 1.2, gs, *vel, math.atan2(vel[1], vel[0]), True, 16)

    def _home_position(self, us: int) -> tuple:
        h = frames.ned_from_enu(self.commander.home)
        lat, lon = geo.global_from_ne(h[0], h[1])
        return (us, lat, lon, geo.ORIGIN_ALT - h[2], *h, 0.0, True, True, True,
                self.commander.nav.home_commanded)

    def _battery_status(self, us: int) -> tuple:
        b = self.battery()
        n = int(self.params["BAT1_N_CELLS"])
        return (us, True, b.voltage_v, b.current_a, b.current_a, b.consumed_mah, b.remaining, n, 0)
