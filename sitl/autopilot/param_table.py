"""The autopilot's parameters: names, PX4 v1.14 defaults, ranges and units, as data (no logic).

Where PX4 has the parameter, name, meaning and default are PX4's (its parameter reference); the
SITL's own carry the ``SIM_`` prefix. ``used`` says whether the SITL acts on it: PX4 scripts set
parameters the SITL has no counterpart for (RC and data-link failsafes without RC, calibration
ids), and those are stored and echoed like PX4 does but change nothing (docs/mavlink.md,
"Parameters"). Per-airframe defaults (as PX4's airframe files set them) come from
:func:`airframe_defaults`.

The defaults of the rate and attitude loops are not written here: they are read from the laws'
one copy of them (:data:`fxt_offboard.control.rate_control.PX4_RATE_DEFAULTS`,
:data:`sitl.autopilot.attitude_control.PX4_ATTITUDE_DEFAULTS`,
:data:`sitl.autopilot.position_control.PX4_POSITION_DEFAULTS`), which the offboard's model of the
rate loop reads too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fxt_offboard.base.px4_failure import FD_FAIL_DEG, FD_FAIL_TTRI_S
from fxt_offboard.control.rate_control import PX4_RATE_DEFAULTS as _RATE
from sitl.autopilot.attitude_control import PX4_ATTITUDE_DEFAULTS as _ATT
from sitl.autopilot.position_control import PX4_POSITION_DEFAULTS as _POS

__all__ = ["ParamSpec", "PARAM_SPECS", "READ_ONLY", "OBL_ACT_LAND", "OBL_ACT_HOLD", "OBL_ACT_RTL",
           "airframe_defaults", "CBRK_FLIGHTTERM_KEY"]

#: the value of CBRK_FLIGHTTERM that disables flight termination (PX4's circuit_breaker.h)
CBRK_FLIGHTTERM_KEY = 121212

# COM_OBL_RC_ACT values (PX4): what to do when offboard setpoints stop
OBL_ACT_RTL = 3
OBL_ACT_LAND = 4
OBL_ACT_HOLD = 5

_INT32 = 6  # MAV_PARAM_TYPE_INT32
_REAL32 = 9  # MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    lo: float
    hi: float
    is_int: bool = False
    doc: str = ""
    choices: tuple[int, ...] = ()
    used: bool = True

    @property
    def mav_type(self) -> int:
        return _INT32 if self.is_int else _REAL32


def _f(name: str, default: float, lo: float, hi: float, doc: str, used: bool = True) -> ParamSpec:
    return ParamSpec(name, default, lo, hi, False, doc, (), used)


def _i(name: str, default: int, lo: int, hi: int, doc: str, choices: tuple[int, ...] = (),
       used: bool = True) -> ParamSpec:
    return ParamSpec(name, default, lo, hi, True, doc, choices, used)


def _rate_axis(axis: str, short: str) -> tuple[ParamSpec, ...]:
    a = axis.lower()
    r = f"MC_{axis}RATE_"
    return (
        _f(r + "P", _RATE[r + "P"], 0.0, 0.6, f"{a} rate P (normalized torque per rad/s)"),
        _f(r + "I", _RATE[r + "I"], 0.0, 5.0, f"{a} rate I (normalized torque per rad)"),
        _f(r + "D", _RATE[r + "D"], 0.0, 0.1, f"{a} rate D (normalized torque per rad/s^2)"),
        _f(r + "FF", _RATE[r + "FF"], 0.0, 1.0, f"{a} rate feed-forward"),
        _f(r + "K", _RATE[r + "K"], 0.01, 5.0, f"{a} rate gain multiplying P, I, D, FF"),
        _f(f"MC_{short}_INT_LIM", _RATE[f"MC_{short}_INT_LIM"], 0.0, 1.0,
           f"{a} rate integrator limit (normalized torque)"),
    )


PARAM_SPECS: tuple[ParamSpec, ...] = (
    # commander
    _f("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "offboard setpoint timeout [s]"),
    _i("COM_OBL_RC_ACT", OBL_ACT_HOLD, 0, 7, "offboard-loss action: 3 Return, 4 Land, 5 Hold",
       (OBL_ACT_RTL, OBL_ACT_LAND, OBL_ACT_HOLD)),
    _f("COM_DISARM_PRFLT", 10.0, -1.0, 20.0, "auto-disarm if no takeoff after arming [s]; < 0 off"),
    _f("COM_DISARM_LAND", 2.0, -1.0, 20.0, "auto-disarm after landing [s]; < 0 off"),
    _i("COM_RC_IN_MODE", 4, 0, 4, "manual control input (4: none; the SITL has no sticks)", used=False),
    _i("COM_ARM_WO_GPS", 1, 0, 2, "arming without GPS", used=False),
    _i("NAV_RCL_ACT", 2, 0, 6, "RC-loss action (the SITL has no RC: never triggered)", used=False),
    _i("NAV_DLL_ACT", 0, 0, 6, "data-link-loss action (not simulated)", used=False),
    # failure detector (sitl/autopilot/failure_detector.py)
    _i("FD_FAIL_R", int(FD_FAIL_DEG), 0, 180, "roll beyond this is an attitude failure [deg]; 0 off"),
    _i("FD_FAIL_P", int(FD_FAIL_DEG), 0, 180, "pitch beyond this is an attitude failure [deg]; 0 off"),
    _f("FD_FAIL_R_TTRI", FD_FAIL_TTRI_S, 0.02, 5.0, "roll failure trigger time [s]"),
    _f("FD_FAIL_P_TTRI", FD_FAIL_TTRI_S, 0.02, 5.0, "pitch failure trigger time [s]"),
    _i("CBRK_FLIGHTTERM", CBRK_FLIGHTTERM_KEY, 0, 121212,
       "flight-termination circuit breaker (121212: an attitude failure in flight terminates nothing)"),
    _f("COM_LKDOWN_TKO", 3.0, -1.0, 5.0, "an attitude failure this long after spool-up is a lockdown [s]"),
    _f("COM_SPOOLUP_TIME", 1.0, 0.0, 30.0, "rotor spool-up time after arming [s]"),
    # navigator
    _f("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0, "takeoff altitude above home [m]"),
    _f("NAV_ACC_RAD", 10.0, 0.05, 200.0, "mission acceptance radius when an item has none [m]"),
    _f("NAV_MC_ALT_RAD", 0.8, 0.05, 200.0, "mission altitude acceptance radius [m]"),
    _f("RTL_RETURN_ALT", 60.0, 0.0, 150.0, "return altitude above home [m]"),
    _f("RTL_DESCEND_ALT", 30.0, 2.0, 100.0, "return: descend to this altitude above home before landing [m]"),
    _f("RTL_CONE_ANG", 45.0, 0.0, 90.0, "return: cone half-angle lowering the return altitude near home [deg]; 0 off"),
    _f("RTL_LAND_DELAY", 0.0, -1.0, 300.0, "return: hover this long over home before landing [s]; < 0 forever"),
    _i("GF_ACTION", 1, 0, 5, "geofence action (fences are stored, not enforced)", used=False),
    # mixer
    _i("MC_AIRMODE", 0, 0, 2, "airmode: 1 keeps roll and pitch torque by moving the collective thrust "
       "(2, PX4's yaw airmode, flies as 1)", (0, 1, 2)),
    # multicopter position control
    _f("MPC_THR_HOVER", 0.5, 0.1, 0.8, "hover thrust (normalized collective thrust)"),
    _f("MPC_THR_MIN", 0.12, 0.05, 1.0, "lowest collective thrust in the air (normalized)"),
    _f("MPC_THR_MAX", 1.0, 0.0, 1.0, "highest collective thrust (normalized)"),
    _f("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0, "horizontal speed limit [m/s]"),
    _f("MPC_XY_CRUISE", 5.0, 3.0, 20.0, "horizontal speed in mission and goto [m/s]"),
    _f("MPC_Z_VEL_MAX_UP", _POS["MPC_Z_VEL_MAX_UP"], 0.5, 8.0, "climb speed limit [m/s]"),
    _f("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "descent speed limit [m/s]"),
    _f("MPC_TILTMAX_AIR", _POS["MPC_TILTMAX_AIR"], 20.0, 89.0, "tilt limit in the air [deg]"),
    _f("MPC_LAND_SPEED", 0.7, 0.1, 3.0, "landing speed below MPC_LAND_ALT2 [m/s]"),
    _f("MPC_LAND_ALT1", 10.0, 0.0, 122.0, "landing: slow down below this altitude [m]"),
    _f("MPC_LAND_ALT2", 5.0, 0.0, 122.0, "landing: MPC_LAND_SPEED below this altitude [m]"),
    _f("MPC_TKO_SPEED", 1.5, 1.0, 5.0, "takeoff climb speed [m/s]"),
    _f("MPC_XY_P", _POS["MPC_XY_P"], 0.0, 2.0, "horizontal position P [1/s]"),
    _f("MPC_Z_P", _POS["MPC_Z_P"], 0.1, 1.5, "vertical position P [1/s]"),
    _f("MPC_XY_VEL_P_ACC", _POS["MPC_XY_VEL_P_ACC"], 1.2, 5.0, "horizontal velocity P [m/s^2 per m/s]"),
    _f("MPC_XY_VEL_I_ACC", _POS["MPC_XY_VEL_I_ACC"], 0.0, 60.0, "horizontal velocity I [m/s^2 per m]"),
    _f("MPC_XY_VEL_D_ACC", _POS["MPC_XY_VEL_D_ACC"], 0.1, 2.0, "horizontal velocity D [m/s^2 per m/s^2]"),
    _f("MPC_Z_VEL_P_ACC", _POS["MPC_Z_VEL_P_ACC"], 2.0, 15.0, "vertical velocity P [m/s^2 per m/s]"),
    _f("MPC_Z_VEL_I_ACC", _POS["MPC_Z_VEL_I_ACC"], 0.2, 3.0, "vertical velocity I [m/s^2 per m]"),
    _f("MPC_Z_VEL_D_ACC", _POS["MPC_Z_VEL_D_ACC"], 0.0, 2.0, "vertical velocity D [m/s^2 per m/s^2]"),
    _f("MPC_YAWRAUTO_MAX", 45.0, 5.0, 360.0, "yaw rate limit in the auto modes [deg/s]"),
    # multicopter attitude and rate control
    _f("MC_ROLL_P", _ATT["MC_ROLL_P"], 0.0, 12.0, "roll attitude P [1/s]"),
    _f("MC_PITCH_P", _ATT["MC_PITCH_P"], 0.0, 12.0, "pitch attitude P [1/s]"),
    _f("MC_YAW_P", _ATT["MC_YAW_P"], 0.0, 5.0, "yaw attitude P [1/s]"),
    _f("MC_YAW_WEIGHT", _ATT["MC_YAW_WEIGHT"], 0.0, 1.0, "yaw weight of the attitude error"),
    _f("MC_ROLLRATE_MAX", _ATT["MC_ROLLRATE_MAX"], 0.0, 1800.0, "roll rate limit [deg/s]"),
    _f("MC_PITCHRATE_MAX", _ATT["MC_PITCHRATE_MAX"], 0.0, 1800.0, "pitch rate limit [deg/s]"),
    _f("MC_YAWRATE_MAX", _ATT["MC_YAWRATE_MAX"], 0.0, 1800.0, "yaw rate limit [deg/s]"),
    *_rate_axis("ROLL", "RR"),
    *_rate_axis("PITCH", "PR"),
    *_rate_axis("YAW", "YR"),
    _f("IMU_DGYRO_CUTOFF", _RATE["IMU_DGYRO_CUTOFF"], 0.0, 1000.0,
       "low-pass of the rate derivative (D term) [Hz]; 0 off"),
    # land detector
    _f("LNDMC_Z_VEL_MAX", 0.5, 0.1, 10.0, "land detector: largest vertical speed [m/s]"),
    _f("LNDMC_XY_VEL_MAX", 1.5, 0.1, 10.0, "land detector: largest horizontal speed [m/s]"),
    _f("LNDMC_TRIG_TIME", 1.0, 0.1, 10.0, "land detector: landed after this long [s]"),
    _f("LNDMC_LOW_T_THR", 0.3, 0.1, 0.9, "land detector: low thrust, share of hover above MPC_THR_MIN"),
    # battery (PX4's simulated battery)
    _i("BAT1_N_CELLS", 4, 1, 16, "battery cells in series"),
    _f("BAT1_V_CHARGED", 4.05, 3.4, 4.3, "full cell voltage [V]"),
    _f("BAT1_V_EMPTY", 3.6, 3.0, 4.0, "empty cell voltage [V]"),
    _f("BAT1_CAPACITY", 5000.0, -1.0, 100000.0, "battery capacity [mAh]"),
    _f("SIM_BAT_DRAIN", 60.0, 1.0, 86400.0, "simulated battery: full discharge time while armed [s]"),
    _f("SIM_BAT_MIN_PCT", 50.0, 0.0, 100.0, "simulated battery: it never drains below this [%]"),
    # identity (read-only)
    _i("MAV_SYS_ID", 1, 1, 250, "MAVLink system id (read-only)"),
    _i("SYS_AUTOSTART", 0, 0, 9999999, "airframe id (read-only)"),
    _i("CAL_ACC0_ID", 1310988, 0, 2**31 - 1, "accelerometer calibration id (simulated sensor)", used=False),
    _i("CAL_GYRO0_ID", 1310988, 0, 2**31 - 1, "gyro calibration id (simulated sensor)", used=False),
    _i("CAL_MAG0_ID", 197388, 0, 2**31 - 1, "magnetometer calibration id (simulated sensor)", used=False),
    # the simulator's own
    _i("SIM_GT_ENABLE", 0, 0, 1, "publish ground-truth DEBUG_FLOAT_ARRAY every tick (simulator only)"),
    _f("SIM_SPEED", 1.0, 0.01, 1000.0, "real-time speed factor (like PX4_SIM_SPEED_FACTOR); read-only"),
    _i("SIM_LOCKSTEP", 0, 0, 1, "1 when the clock is lockstep; read-only"),
    _f("SIM_LS_TIMEOUT", 2.0, 0.05, 60.0, "lockstep peer timeout (wall clock) [s]"),
)

READ_ONLY = frozenset({"SIM_SPEED", "SIM_LOCKSTEP", "MAV_SYS_ID", "SYS_AUTOSTART"})


def airframe_defaults(name: str, hover_thrust: float, torque_max: tuple[float, float, float],
                      inertia: tuple[float, float, float]) -> dict[str, float]:
    """What the airframe's file sets on top of PX4's defaults (as PX4's ROMFS airframes do).

    ``hover_thrust`` is m g / T_max; ``torque_max`` [N m] the torque of a full-scale normalized
    torque per body axis and ``inertia`` [kg m^2] the nominal inertia. ``px4_quad`` (shaped like
    PX4's default SITL quadrotor) flies PX4's own rate gains. The paper's airframe keeps the rate
    loop it was tuned with (bandwidth about 32 rad/s roll/pitch and 13 rad/s yaw on J0,
    docs/design.md §14), written in PX4's normalized units: MC_*RATE_P = k_alpha J / tau_max.
    """
    out: dict[str, float] = {"MPC_THR_HOVER": round(min(max(hover_thrust, 0.1), 0.8), 3)}
    if name == "px4_quad":
        out["SYS_AUTOSTART"] = 4001  # PX4's gz_x500
        return out
    if name == "paper_quad":
        # the gains of the angular-acceleration form, converted: x J / tau_max per axis
        kp, ki, kd, lim = (33.0, 33.0, 13.0), (20.0, 20.0, 2.5), (0.03, 0.03, 0.0), (30.0, 30.0, 6.0)
        for k, (axis, short) in enumerate((("ROLL", "RR"), ("PITCH", "PR"), ("YAW", "YR"))):
            s = inertia[k] / torque_max[k]
            out[f"MC_{axis}RATE_P"] = kp[k] * s
            out[f"MC_{axis}RATE_I"] = ki[k] * s
            out[f"MC_{axis}RATE_D"] = kd[k] * s
            out[f"MC_{short}_INT_LIM"] = lim[k] * s
        # the paper airframe has ~0.18 N m of yaw torque at hover: slow auto-mode yaw
        out["MC_YAWRATE_MAX"] = 60.0
        out["MPC_XY_CRUISE"] = 3.0
        out["MPC_XY_VEL_MAX"] = 5.0
        out["MPC_Z_VEL_MAX_DN"] = 1.0
    return out


def _check_table() -> None:
    names = [s.name for s in PARAM_SPECS]
    if len(names) != len(set(names)) or any(len(n) > 16 for n in names):
        raise ValueError("parameter names must be unique and at most 16 characters")
    bad = [s.name for s in PARAM_SPECS if not (s.lo <= s.default <= s.hi and math.isfinite(s.default))]
    if bad:
        raise ValueError(f"defaults outside their ranges: {bad}")


_check_table()
