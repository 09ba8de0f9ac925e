"""The commander (PX4's ``commander``): arming and its refusals, mode switching rules, the
offboard-loss failsafe, the failure detector's lockdown and flight termination
(:mod:`sitl.autopilot.failure_detector`), the land detector with auto-disarm, and what the vehicle
flies in each mode (the AUTO modes and the orbit through :class:`~sitl.autopilot.navigator.Navigator`). Time
``now`` is simulated seconds since boot.

It talks to the rest of the autopilot through three callables: ``say(severity, text)`` (a
STATUSTEXT), ``heartbeat(now)`` (an immediate HEARTBEAT, as PX4 sends on every state change) and
``offboard_setpoint()`` (the last accepted offboard setpoint, or None).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.mavlink.px4 import AutoSub, Main, mode_name
from sitl.autopilot.failure_detector import LOCKDOWN_TEXT, TERMINATE_TEXT, FailureDetector
from sitl.autopilot.land_detector import LandDetector
from sitl.autopilot.navigator import Navigator, Orbit
from sitl.autopilot.param_table import CBRK_FLIGHTTERM_KEY, OBL_ACT_LAND, OBL_ACT_RTL
from sitl.autopilot.parameters import ParamStore
from sitl.autopilot.setpoints import OffboardSetpoint
from sitl.autopilot.vehicle import AttitudeCommand, IdleCommand, PositionCommand, RatesCommand, Vehicle, VehicleCommand

__all__ = ["Commander", "FORCE_DISARM_MAGIC", "MANUAL_MODES", "POSCTL_ORBIT"]

M = mavlink
FORCE_DISARM_MAGIC = 21196
MANUAL_MODES = (Main.MANUAL, Main.ALTCTL, Main.POSCTL, Main.ACRO, Main.STABILIZED)
CONTACT_M = 0.05  # m above the floor that counts as touching it (the land detector's ground contact)
POSCTL_ORBIT = 1  # PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT: the orbit shows as POSCTL / ORBIT


class Commander:
    """Vehicle state machine: mode (``main``, ``sub``), ``armed``, ``failsafe``, ``terminated``."""

    def __init__(self, vehicle: Vehicle, params: ParamStore, say: Callable[[int, str], None],
                 heartbeat: Callable[[float], None], offboard_setpoint: Callable[[], OffboardSetpoint | None],
                 reached: Callable[[int], None] = lambda seq: None):
        self.vehicle = vehicle
        self.params = params
        self.say = say
        self.heartbeat = heartbeat
        self.offboard_setpoint = offboard_setpoint
        self.land_detector = LandDetector(params)
        self.nav = Navigator(vehicle, params, say, reached, landed=lambda: self.land_detector.landed)
        self.fd = FailureDetector(params)
        self.reset()

    def reset(self) -> None:
        self.main: int = Main.AUTO
        self.sub: int = AutoSub.LOITER
        self.armed = False
        self.failsafe = False
        self.terminated = False  # flight termination (PX4's NAVIGATION_STATE_TERMINATION): motors off until reboot
        self.fd.reset()
        self.t_arm: float | None = None
        self.t_landed: float | None = None
        self.took_off = False
        self.nav.reset()
        self.land_detector.reset(landed=self.vehicle.on_ground)
        self._cmd: VehicleCommand = IdleCommand()

    @property
    def home(self):
        return self.nav.home

    @property
    def last_command(self) -> VehicleCommand:
        """What the vehicle was asked to fly over the last period."""
        return self._cmd

    @property
    def landed(self) -> bool:
        """The land detector's verdict (PX4's vehicle_land_detected.landed)."""
        return self.land_detector.landed

    # ------------------------------------------------------------------ offboard
    def offboard_alive(self, now: float) -> bool:
        """An offboard setpoint younger than COM_OF_LOSS_T."""
        sp = self.offboard_setpoint()
        return sp is not None and now - sp.t <= self.params["COM_OF_LOSS_T"] + 1e-9

    # ------------------------------------------------------------------ arming
    def arm_disarm(self, p1: float, p2: float, now: float) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM: the MAV_RESULT."""
        force = p2 == FORCE_DISARM_MAGIC
        if p1 == 1.0:
            return self._arm(now)
        if p1 == 0.0:
            if not self.armed:
                return M.MAV_RESULT_ACCEPTED
            v = self.vehicle
            if not (self.landed or v.held or force):
                self.say(M.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
                return M.MAV_RESULT_DENIED
            self.disarm(now, "commanded")
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_DENIED

    def _arm(self, now: float) -> int:
        if self.armed:
            return M.MAV_RESULT_ACCEPTED
        if self.terminated:
            self.say(M.MAV_SEVERITY_CRITICAL, "Arming denied: flight terminated, reboot first")
            return M.MAV_RESULT_DENIED
        if self.failsafe:
            self.say(M.MAV_SEVERITY_CRITICAL, "Arming denied: failsafe active")
            return M.MAV_RESULT_DENIED
        if self.main in MANUAL_MODES or (self.main == Main.AUTO and self.sub in (AutoSub.LAND, AutoSub.RTL)):
            self.say(M.MAV_SEVERITY_CRITICAL, "Arming denied: not in an armable mode")
            return M.MAV_RESULT_DENIED
        if self.main == Main.OFFBOARD and not self.offboard_alive(now):
            self.say(M.MAV_SEVERITY_CRITICAL, "Arming denied: no offboard setpoints")
            return M.MAV_RESULT_DENIED
        v = self.vehicle
        self.armed = True
        self.t_arm = now
        self.took_off = not v.on_ground
        if not self.nav.home_commanded:
            self.nav.set_home((v.pos[0], v.pos[1], v.ground_z), commanded=False)  # PX4 sets home on arming
        if not (self.main == Main.AUTO and self.sub == AutoSub.MISSION):
            self.nav.hold(v.pos, v.euler[2])
        self.land_detector.reset(landed=v.on_ground)
        v.release()
        v.rate_ctrl.reset()
        v.pos_ctrl.reset()
        self.heartbeat(now)
        return M.MAV_RESULT_ACCEPTED

    def disarm(self, now: float, why: str) -> None:
        self.armed = False
        self.t_arm = None
        self.say(M.MAV_SEVERITY_INFO, f"Disarmed ({why})")
        self.heartbeat(now)

    # ------------------------------------------------------------------ modes
    def set_mode(self, base_mode: float, main: float, sub: float, now: float,
                 takeoff_alt: float | None = None) -> int:
        """MAV_CMD_DO_SET_MODE / SET_MODE with PX4's custom mode: the MAV_RESULT.

        ``takeoff_alt`` [m, local ENU z] for AUTO.TAKEOFF (None: MIS_TAKEOFF_ALT above home)."""
        if not (math.isfinite(base_mode) and math.isfinite(main)) or self.terminated:
            return M.MAV_RESULT_DENIED
        if not int(base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return M.MAV_RESULT_UNSUPPORTED
        main = int(main)
        sub = int(sub) if math.isfinite(sub) else 0
        if main == Main.OFFBOARD:
            if not self.offboard_alive(now):
                self.say(M.MAV_SEVERITY_CRITICAL, "Switching to Offboard denied: no setpoints")
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            self.enter(Main.OFFBOARD, 0, now)
            return M.MAV_RESULT_ACCEPTED
        if main in MANUAL_MODES:
            self.say(M.MAV_SEVERITY_CRITICAL, f"Switching to {mode_name(main, 0)} denied: no manual control")
            return M.MAV_RESULT_DENIED
        if main == Main.AUTO:
            if sub == AutoSub.MISSION:
                if not any(it.is_nav or it.command == 20 for it in self.nav.mission):
                    self.say(M.MAV_SEVERITY_CRITICAL, "Mission denied: no valid mission")
                    return M.MAV_RESULT_FAILED
                if self.nav.current >= len(self.nav.mission):
                    self.nav.current = 0
                self.enter(Main.AUTO, AutoSub.MISSION, now)
                return M.MAV_RESULT_ACCEPTED
            if sub in (AutoSub.LOITER, AutoSub.LAND, AutoSub.RTL, AutoSub.TAKEOFF):
                if sub == AutoSub.TAKEOFF:
                    self.nav.start_takeoff(takeoff_alt)
                self.enter(Main.AUTO, sub, now)
                return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_DENIED

    def enter(self, main: int, sub: int, now: float, fresh: bool = True) -> None:
        """Switch mode; ``fresh``: the mode starts from where the vehicle is (False when the navigator
        hands over with its own setpoint, e.g. Takeoff ending in Hold at the takeoff altitude)."""
        changed = (main, sub) != (self.main, self.sub)
        v = self.vehicle
        nav = self.nav
        if not (main == Main.POSCTL and sub == POSCTL_ORBIT):
            nav.orbit = None
        if main == Main.AUTO and changed and fresh and sub == AutoSub.LOITER:
            nav.hold(v.pos, v.euler[2])
        if main == Main.AUTO and changed:
            if sub == AutoSub.LAND:
                nav.start_land()
            elif sub == AutoSub.RTL:
                nav.start_rtl(now)
            elif sub == AutoSub.MISSION:
                nav.start_mission()
        if main != Main.OFFBOARD and changed:
            v.pos_ctrl.reset()
        if main == Main.OFFBOARD:
            self.failsafe = False
        self.main, self.sub = main, sub
        if changed:
            self.heartbeat(now)  # MAVSDK waits for the heartbeat to show the new mode

    def in_auto(self, sub: int) -> bool:
        return self.main == Main.AUTO and self.sub == sub

    # ------------------------------------------------------------------ navigation commands
    def reposition(self, pos, yaw: float, speed: float | None, now: float) -> int:
        """MAV_CMD_DO_REPOSITION: Hold at a new target (PX4 switches to Hold and flies there)."""
        self.enter(Main.AUTO, AutoSub.LOITER, now)
        self.nav.reposition(pos, yaw, speed)
        return M.MAV_RESULT_ACCEPTED

    def orbit(self, orbit: Orbit, now: float) -> int:
        """MAV_CMD_DO_ORBIT (flying only)."""
        if not self.armed or self.landed:
            self.say(M.MAV_SEVERITY_CRITICAL, "Orbit denied: not flying")
            return M.MAV_RESULT_DENIED
        self.nav.start_orbit(orbit)
        self.enter(Main.POSCTL, POSCTL_ORBIT, now)
        return M.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ per tick
    def terminate(self, now: float, text: str) -> None:
        """Flight termination (PX4's ``Action::Terminate``): the outputs go to their failsafe values
        (for a multicopter: rotors off) until reboot; the HEARTBEAT says MAV_STATE_FLIGHT_TERMINATION."""
        if self.terminated:
            return
        self.say(M.MAV_SEVERITY_EMERGENCY, text)
        self.terminated = True
        self.failsafe = True
        self.enter(Main.MANUAL, 0, now)  # (PX4 reports TERMINATION with the MANUAL main mode)
        self.heartbeat(now)

    def flight_termination(self, p1: float, now: float) -> int:
        """MAV_CMD_DO_FLIGHTTERMINATION (PX4's Commander::handle_command): param1 > 0.5 terminates an
        armed vehicle; anything else is denied."""
        if not (math.isfinite(p1) and p1 > 0.5) or not self.armed:
            return M.MAV_RESULT_DENIED
        self.terminate(now, "Flight termination commanded")
        return M.MAV_RESULT_ACCEPTED

    def _attitude_controlled(self) -> bool:
        """PX4's ``flag_control_attitude_enabled`` (ModeUtil/control_mode.cpp) for the current mode."""
        if self.main == Main.ACRO or self.terminated:
            return False
        if self.main == Main.OFFBOARD:
            return isinstance(self._cmd, (PositionCommand, AttitudeCommand))
        return True

    def _failure_check(self, now: float) -> None:
        """The failure detector on the estimated attitude, and PX4's reaction to a critical failure
        (failsafe.cpp ``checkStateAndMode``): lockdown within COM_LKDOWN_TKO + COM_SPOOLUP_TIME of
        arming, else termination unless CBRK_FLIGHTTERM is engaged."""
        v = self.vehicle
        est = v.estimator if v.estimator is not None else v
        roll, pitch, _ = est.euler  # (|roll| and |pitch| are the same in FLU/ENU and FRD/NED)
        was = self.fd.critical
        if not self.fd.update(now, roll, pitch, self.armed and self._attitude_controlled()) or was:
            return
        p = self.params
        what = f"attitude failure ({self.fd.reason()})"
        if self.t_arm is not None and now - self.t_arm < p["COM_LKDOWN_TKO"] + p["COM_SPOOLUP_TIME"]:
            self.say(M.MAV_SEVERITY_EMERGENCY, LOCKDOWN_TEXT)
            self.disarm(now, what)
        elif int(p["CBRK_FLIGHTTERM"]) != CBRK_FLIGHTTERM_KEY:
            self.terminate(now, TERMINATE_TEXT)
        else:
            self.say(M.MAV_SEVERITY_CRITICAL, f"{what.capitalize()}: CBRK_FLIGHTTERM engaged, no action")

    def vehicle_command(self, now: float) -> VehicleCommand:
        """What the vehicle flies over the next period; the offboard-loss failsafe acts first."""
        if self.terminated:
            self._cmd = IdleCommand()
            return self._cmd
        if self.main == Main.OFFBOARD and not self.offboard_alive(now):
            act = int(self.params["COM_OBL_RC_ACT"])
            sub = {OBL_ACT_LAND: AutoSub.LAND, OBL_ACT_RTL: AutoSub.RTL}.get(act, AutoSub.LOITER)
            name = {AutoSub.LAND: "Land", AutoSub.RTL: "Return"}.get(sub, "Hold")
            self.say(M.MAV_SEVERITY_CRITICAL, f"Failsafe: offboard lost, {name}")
            self.failsafe = True  # before the mode change, whose heartbeat must already say CRITICAL
            self.enter(Main.AUTO, sub, now)
        if not self.armed:
            self._cmd = IdleCommand()
            return self._cmd
        if self.main == Main.OFFBOARD:
            sp = self.offboard_setpoint()
            assert sp is not None  # alive: the failsafe above leaves OFFBOARD otherwise
            cmd = sp.command
        elif self.main == Main.AUTO or (self.main == Main.POSCTL and self.sub == POSCTL_ORBIT):
            cmd, nxt = self.nav.command(now, self.sub if self.main == Main.AUTO else -1)
            if nxt is not None and self.main == Main.AUTO:
                self.enter(Main.AUTO, nxt, now, fresh=False)
                if nxt != AutoSub.LOITER:
                    cmd, _ = self.nav.command(now, nxt)
        else:
            cmd = self.nav.command(now, AutoSub.LOITER)[0]
        if isinstance(cmd, PositionCommand) and self.landed and not cmd.climb_from(self.vehicle.pos[2]):
            cmd = RatesCommand((0.0, 0.0, 0.0), 0.0)  # PX4's takeoff handling: landed, idle until a climb is asked
        self._cmd = cmd
        return cmd

    def after_step(self, now: float) -> None:
        """Failure detector, land detector, landing and auto-disarm (COM_DISARM_LAND, COM_DISARM_PRFLT)."""
        self._failure_check(now)
        v = self.vehicle
        cmd = self._cmd
        climb = isinstance(cmd, PositionCommand) and cmd.climb_from(v.pos[2])
        # contact: on the floor, or within CONTACT_M of it (what a downward range sensor tells PX4's detector)
        contact = v.on_ground or v.pos[2] - v.ground_z <= CONTACT_M
        landed = self.land_detector.update(now, self.armed, contact, v.thrust_now / v.thrust_max, v.vel, climb)
        if not self.armed:
            self.t_landed = None
            return
        if not landed:
            if not v.on_ground:
                self.took_off = True
            self.t_landed = None
            return
        if self.t_landed is None:
            self.t_landed = now
        if self.took_off:
            lim = self.params["COM_DISARM_LAND"]
            if lim >= 0 and now - self.t_landed >= lim:
                self.disarm(now, "landed")
                if self.main == Main.AUTO and self.sub in (AutoSub.LAND, AutoSub.RTL, AutoSub.MISSION):
                    self.enter(Main.AUTO, AutoSub.LOITER, now)
                    self.failsafe = False
        else:
            lim = self.params["COM_DISARM_PRFLT"]
            if lim >= 0 and self.t_arm is not None and now - self.t_arm >= lim:
                self.disarm(now, "no takeoff")

    def landed_state(self) -> int:
        """MAV_LANDED_STATE for EXTENDED_SYS_STATE."""
        taking_off = self.armed and self.in_auto(AutoSub.TAKEOFF)
        if self.landed and not taking_off:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.armed and (self.in_auto(AutoSub.LAND) or (self.in_auto(AutoSub.RTL) and self.nav.rtl_landing)):
            return M.MAV_LANDED_STATE_LANDING
        if taking_off:
            return M.MAV_LANDED_STATE_TAKEOFF
        return M.MAV_LANDED_STATE_IN_AIR
