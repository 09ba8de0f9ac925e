"""Re-run a controller on a recorded flight and compare its outputs with what was logged.

The offboard's controller is a pure function of the sequence of states it was fed, so a tlog of one
of our flights (``fxt fly --tlog``) holds everything needed to reproduce every command it sent:

* the metadata STATUSTEXTs (controller, profile, output, control_dt, airframe parameters);
* every ODOMETRY the autopilot sent (the state, float32 as on the wire; ``time_usec`` = tick time);
* every setpoint the offboard answered with, stamped with its tick (SET_ACTUATOR_CONTROL_TARGET
  ``time_usec``, or SET_ATTITUDE_TARGET ``time_boot_ms``);
* the controller's internals per tick (DEBUG_FLOAT_ARRAY "FXT", including the references).

:func:`rerun` rebuilds the controller (by default the one that flew, with the logged profile; or any
other controller / profile for a what-if comparison), feeds it the ticks exactly as
``OffboardFlight`` did (``state_from_odometry(ODOMETRY)``, ``t = time_usec * 1e-6``, the logged
references, ``dt = control_dt``, starting right after the reset at the first tick) and compares,
tick by tick, the rerun's setpoints and internals with the logged ones after rounding them the same
way (float32, ``clip(rotor / omega_max, 0, 1)`` for the motors, ``thrust_sp / thrust_max`` for the
collective thrust). Identical code on identical inputs reproduces the log bit for bit; the
tolerance (relative or absolute 1e-6) only absorbs float32 rounding.

Which ticks are fed: the offboard steps its controller once per new ODOMETRY ``time_usec`` (lockstep:
every tick from t = 0, the ticks before arming and the landing ticks after the mission included)
and answers every step with one setpoint. The rerun feeds each distinct ODOMETRY tick as many times
as a setpoint answers it: in a lockstep log that is every tick once; a tick the offboard never saw
(two states in one read) is skipped, and a tick controlled twice (real-time mode) is fed twice.
Ticks after the last logged setpoint are fed once (their answers are not in the log). A setpoint
resent byte for byte (the autopilot repeated a tick whose answer was lost, and the offboard sent the
same frame again without recomputing) is not a step.

References: the FXT arrays carry the references as float32. When the mission named in the metadata
is a bundled one whose references round to exactly the logged ones, its float64 references are used
(what the offboard really used, e.g. yaw pi/4); otherwise the logged values are (held after the last
logged array, since the record ends with the mission while the setpoints go on during landing).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fxt_offboard.analysis.rerun_log import (
    LoggedSetpoints,
    LoggedTicks,
    Warnings,
    flight_pairs,
    last_by_time,
    logged_internals,
    logged_setpoints,
    odometry_ticks,
    references,
)
from fxt_offboard.analysis.rerun_report import ATOL, RTOL, RerunReport, SignalDiff, compare_signal
from fxt_offboard.base.airframe import Airframe, load_airframe
from fxt_offboard.control.controllers import CONTROLLERS, Controller, Reference, make_controller
from fxt_offboard.control.gains import Profile, bundled_profiles, load_profile
from fxt_offboard.mavlink.layouts import (
    AUTOPILOT_ID,
    FXT_LAYOUT,
    FXT_OFFSETS,
    FXT_SIZE,
    OFFBOARD_ID,
    setpoint_values,
    state_from_odometry,
    tick_internals,
)
from fxt_offboard.mavlink.tlog import TlogContents, read_tlog
from fxt_offboard.mission import Mission

__all__ = ["rerun", "RerunReport", "SignalDiff", "RTOL", "ATOL", "DEFAULT_AIRFRAME", "FXT_SIGNALS"]

log = logging.getLogger(__name__)

DEFAULT_AIRFRAME = "paper_quad"

_UNITS = {
    "ref_pos": "m", "ref_vel": "m/s", "ref_yaw": "rad", "ref_yaw_rate": "rad/s", "euler_des": "rad",
    "rate_sp": "rad/s", "thrust_sp": "N", "thrust_app": "N", "saturated": "-", "torque": "N m",
    "d_hat_trans": "m/s^2", "d_hat_rot": "rad/s^2", "trans_model": "m/s^2", "rot_model": "rad/s^2",
    "rotor_cmd": "rad/s", "valid": "-",
}
_REF_NAMES = ("ref_pos", "ref_vel", "ref_yaw", "ref_yaw_rate")
FXT_SIGNALS = tuple(n for n, _ in FXT_LAYOUT if n not in _REF_NAMES)  # the controller's outputs
# airframe parameters in the metadata: (meta key, Airframe attribute)
_AIRFRAME_KEYS = (("mass", "mass"), ("hover_omega", "hover_omega"), ("omega_min", "omega_min"),
                  ("omega_max", "omega_max"), ("gravity", "gravity"), ("thrust_max", "thrust_max"))


@dataclass
class _Fed:
    rows_fx: list = field(default_factory=list)  # FXT rows per tick (None: not fed)
    rows_sp: list = field(default_factory=list)  # setpoint values per tick (None: not fed)
    steps: int = 0


def _resolve_profile(profile: Profile | str | os.PathLike[str] | None, logged: str) -> Profile:
    if isinstance(profile, Profile):
        return profile
    name = str(profile) if profile is not None else logged
    if name in bundled_profiles() or (name.endswith(".toml") and Path(name).is_file()):
        return load_profile(name)
    if profile is None:
        raise ValueError(f"the flight used profile {logged!r}, which is not a bundled profile "
                         f"({', '.join(bundled_profiles())}): pass profile= (a Profile or a .toml path)")
    raise ValueError(f"profile {name!r}: not a bundled profile ({', '.join(bundled_profiles())}) nor a .toml file")


def _resolve_airframe(airframe: Airframe | str | os.PathLike[str] | None, pairs: dict[str, Any]) -> Airframe:
    if isinstance(airframe, Airframe):
        return airframe
    if airframe is not None:
        return load_airframe(airframe)
    return load_airframe(str(pairs.get("airframe", DEFAULT_AIRFRAME)))


class _Odo:
    """The fields of one logged ODOMETRY that :func:`state_from_odometry` reads."""

    __slots__ = ("time_usec", "x", "y", "z", "q", "vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed")

    def __init__(self, *values) -> None:
        for name, v in zip(self.__slots__, values):
            setattr(self, name, v)


def _feed(ctrl: Controller, ticks: LoggedTicks, refs: np.ndarray, reps: np.ndarray, output: str,
          control_dt: float, af: Airframe) -> _Fed:
    """Step the controller through the ticks exactly as the offboard did, and record its outputs."""
    od, keep = ticks.od, ticks.keep
    cols = [od[k][keep].tolist() for k in ("x", "y", "z", "q", "vx", "vy", "vz", "rollspeed", "pitchspeed",
                                           "yawspeed")]
    refs_l = refs.tolist()
    reps_l = reps.tolist()
    fed = _Fed()
    ctrl.reset()
    for i, t_us in enumerate(ticks.tick_us.tolist()):
        n_rep = reps_l[i]
        if n_rep == 0:
            fed.rows_fx.append(None)
            fed.rows_sp.append(None)
            continue
        t = t_us * 1e-6
        odo = _Odo(t_us, *(c[i] for c in cols))
        rf = refs_l[i]
        ref = Reference((rf[0], rf[1], rf[2]), (rf[3], rf[4], rf[5]), rf[6], rf[7])
        for _ in range(n_rep):
            cmd = ctrl.step(t, state_from_odometry(odo), ref, control_dt)
            fed.steps += 1
        fed.rows_fx.append(tick_internals(ref, ctrl.status, cmd)[:FXT_SIZE])
        fed.rows_sp.append(setpoint_values(output, cmd, af.omega_max, af.thrust_max))
    return fed


def _compare_setpoints(sps: LoggedSetpoints, fed: _Fed, reps: np.ndarray, output: str, t_mission: np.ndarray,
                       af: Airframe) -> tuple[list[SignalDiff], int]:
    """Setpoints on the answered ticks: (signals, logged setpoints without a rerun tick)."""
    if not len(sps.sp_t):
        return [], 0
    nan4 = (math.nan,) * 4
    rerun_all = np.array([r if r is not None else nan4 for r in fed.rows_sp], dtype=np.float64).astype(np.float32)
    was_fed = reps > 0
    # the last fed tick per setpoint key (rates: ms resolution)
    key_t, key_i, _ = last_by_time(sps.tick_key[was_fed], np.flatnonzero(was_fed))
    p = np.searchsorted(key_t, sps.sp_t)
    pc = np.minimum(p, max(len(key_t) - 1, 0))
    ok = (p < len(key_t)) & (key_t[pc] == sps.sp_t) if len(key_t) else np.zeros(len(sps.sp_t), dtype=bool)
    ti = key_i[pc[ok]]
    lg = sps.sp_last[ok].astype(np.float32)
    rr = rerun_all[ti]
    tt = t_mission[ti]
    if output == "motors":
        signals = [compare_signal("setpoint.rotor", "setpoint", "rad/s", rr, lg, tt, scale=af.omega_max)]
    else:
        signals = [compare_signal("setpoint.rates", "setpoint", "rad/s", rr[:, :3], lg[:, :3], tt),
                   compare_signal("setpoint.thrust", "setpoint", "-", rr[:, 3], lg[:, 3], tt)]
    return signals, int(np.count_nonzero(~ok))


def _compare_internals(fx_t: np.ndarray, fx_v: np.ndarray, ticks: LoggedTicks, fed: _Fed, reps: np.ndarray,
                       t_mission: np.ndarray, with_refs: bool) -> tuple[list[SignalDiff], int]:
    """Internals on the ticks with an FXT array: (signals, logged arrays without a rerun tick)."""
    if not len(fx_t):
        return [], 0
    tick_us = ticks.tick_us
    ntick = len(tick_us)
    tu = np.where(reps > 0, tick_us, np.iinfo(np.int64).min)
    if np.all(np.diff(tick_us) > 0):
        p = np.searchsorted(tick_us, fx_t)
        pc = np.minimum(p, ntick - 1)
        ok = (p < ntick) & (tu[pc] == fx_t)
    else:  # time steps back: match by dictionary (last fed wins)
        pos_of = {t_: i for i, t_ in enumerate(tu.tolist())}
        pc = np.array([pos_of.get(t_, 0) for t_ in fx_t.tolist()], dtype=np.int64)
        ok = np.array([t_ in pos_of for t_ in fx_t.tolist()], dtype=bool)
    ti = pc[ok]
    nan_row = [math.nan] * FXT_SIZE
    fx_rerun = np.array([fed.rows_fx[i] if fed.rows_fx[i] is not None else nan_row for i in ti.tolist()],
                        dtype=np.float64).astype(np.float32)
    fx_log = fx_v[ok].astype(np.float32)
    tt = t_mission[ti]
    names = list(FXT_SIGNALS) + (list(_REF_NAMES) if with_refs else [])
    signals = []
    for nm in names:
        o, k = FXT_OFFSETS[nm]
        signals.append(compare_signal(nm, "FXT", _UNITS.get(nm, ""), fx_rerun[:, o:o + k], fx_log[:, o:o + k], tt))
    return signals, int(np.count_nonzero(~ok))


def _check_airframe(af: Airframe, pairs: dict[str, Any], warn: Warnings) -> None:
    """The airframe the flight's controller used, as far as the metadata tells."""
    for key, attr in _AIRFRAME_KEYS:
        if key in pairs and isinstance(pairs[key], float):
            have = float(getattr(af, attr))
            if not math.isclose(pairs[key], have, rel_tol=1e-9, abs_tol=1e-12):
                warn.add(f"airframe {af.name}: {key} = {have:.10g}, but the flight's metadata says {pairs[key]:.10g} "
                         f"(the rerun uses {af.name}; pass airframe= for the one that flew)")


def _check_bound(ctrl: Controller, pairs: dict[str, Any], prof: Profile, warn: Warnings) -> None:
    logged_bound, bound = pairs.get("t_ob_bound"), ctrl.t_ob_bound
    if (logged_bound is None) != (bound is None) or (
            logged_bound is not None and bound is not None and not math.isclose(logged_bound, bound, rel_tol=1e-9)):
        warn.add(f"profile {prof.name!r} gives an observer settling bound {ctrl.t_ob_bound}, the flight logged "
                 f"{logged_bound}: the profile's gains have changed since the flight")


def rerun(
    source: TlogContents | str | os.PathLike[str],
    controller: str | None = None,
    profile: Profile | str | None = None,
    *,
    airframe: Airframe | str | None = None,
    mission: Mission | str | os.PathLike[str] | bool | None = None,
    autopilot: tuple[int, int] = AUTOPILOT_ID,
    offboard: tuple[int, int] = OFFBOARD_ID,
) -> RerunReport:
    """Rebuild a controller, feed it a recorded flight tick by tick, compare with the log.

    Args:
        source: a tlog path or :func:`read_tlog` result of one of our flights.
        controller: the controller to rerun (default: the one that flew, from the metadata).
        profile: a :class:`Profile`, a bundled profile name or a .toml path (default: the logged
            profile, which must be a bundled one: ``recommended`` or ``paper``).
        airframe: the controller's nominal airframe (default: the metadata's ``airframe`` if any,
            else ``paper_quad``); checked against the logged mass / rotor limits (warning if not).
        mission: where the references come from. None: the bundled mission named in the metadata
            if its references round to the logged ones, else the logged (float32) references.
            False: always the logged ones. A Mission (or path / bundled name): that mission, its
            references then also compared with the logged ones.
        autopilot, offboard: (sysid, compid) of the two sides.

    Returns:
        :class:`RerunReport` (per-signal differences, ``identical``, ``format()``).

    Raises:
        ValueError: not one of our tlogs (no metadata), unknown controller or profile, no ODOMETRY.
    """
    contents = source if isinstance(source, TlogContents) else read_tlog(source)
    path = str(contents.path) if contents.path is not None else None
    pairs = flight_pairs(contents, offboard)
    warn = Warnings()
    logged_ctrl, logged_prof = str(pairs["controller"]), str(pairs["profile"])
    output = str(pairs["output"])
    control_dt = float(pairs["control_dt"])
    name = controller or logged_ctrl
    name = name.lower() if name.lower() in CONTROLLERS else name
    prof = _resolve_profile(profile, logged_prof)
    af = _resolve_airframe(airframe, pairs)
    _check_airframe(af, pairs, warn)
    try:
        ctrl = make_controller(name, af, prof)
    except ValueError as exc:
        hint = "" if controller else " (a controller of one's own: pass it as module:attr or file.py:attr)"
        raise ValueError(f"{exc}{hint}") from None
    if ctrl.name.lower() == logged_ctrl.lower() and prof.name == logged_prof:
        _check_bound(ctrl, pairs, prof, warn)

    ticks = odometry_ticks(contents, autopilot, path, warn)
    sps = logged_setpoints(contents, offboard, output, ticks, warn)
    fx_t, fx_v = logged_internals(contents, offboard)
    refs = references(mission, pairs, control_dt, ticks.tick_us, fx_t, fx_v, path, warn)
    fed = _feed(ctrl, ticks, refs.refs, sps.reps, output, control_dt, af)

    t_mission = (ticks.tick_us - int(pairs.get("t0_us", 0))).astype(np.float64) * 1e-6
    sp_signals, sp_unmatched = _compare_setpoints(sps, fed, sps.reps, output, t_mission, af)
    fx_signals, fx_unmatched = _compare_internals(fx_t, fx_v, ticks, fed, sps.reps, t_mission, refs.mission is not None)
    unmatched = {}
    if len(sps.sp_t):
        unmatched["setpoint"] = sp_unmatched
    if len(fx_t):
        unmatched["FXT"] = fx_unmatched
    for k, v in unmatched.items():
        if v:
            warn.add(f"{v} logged {k} ticks have no ODOMETRY tick to rerun")

    fed_t = t_mission[sps.reps > 0]
    rep = RerunReport(
        path=path, controller=ctrl.name, profile=prof.name, logged_controller=logged_ctrl, logged_profile=logged_prof,
        output=output, control_dt=control_dt, airframe=af.name, references=refs.source,
        odometry_ticks=len(ticks.tick_us), steps=fed.steps, skipped_ticks=sps.skipped, repeated_ticks=sps.repeated,
        resent_setpoints=sps.resent, unmatched=unmatched, signals=sp_signals + fx_signals,
        t_first=float(fed_t[0]) if len(fed_t) else math.nan, t_last=float(fed_t[-1]) if len(fed_t) else math.nan,
        invalid_steps=ctrl.invalid_ticks, warnings=list(warn),
    )
    log.info("rerun %s: %s (%d steps)", path or "<tlog>", "identical" if rep.identical else "different", fed.steps)
    return rep


