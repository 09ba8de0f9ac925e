"""Rebuild the per-tick :class:`~fxt_offboard.sim.flightlog.FlightLog` of one of our MAVLink flights from its tlog.

What our tlogs carry (MAVLink 2, common dialect; writers and readers share the layouts of
:mod:`fxt_offboard.mavlink.layouts`):

Autopilot (``AUTOPILOT_ID`` = sysid 1, compid 1)
    ``ODOMETRY`` once per control tick: ``time_usec`` = tick (simulated us since boot), frame
    ``MAV_FRAME_LOCAL_NED``, child frame ``MAV_FRAME_BODY_FRD``; x, y, z NED; ``q`` FRD->NED (w, x, y,
    z); vx, vy, vz in the body FRD frame (the child frame, as PX4 sends it); body FRD rates.
    ``ACTUATOR_OUTPUT_STATUS``: ``actuator[0..3]`` = actual rotor speeds [rad/s].
    ``DEBUG_FLOAT_ARRAY`` "GT" ground truth (``time_usec`` = tick), layout ``GT_LAYOUT``.
Offboard (``OFFBOARD_ID`` = sysid 1, compid 191)
    ``SET_ACTUATOR_CONTROL_TARGET`` (motors mode: ``time_usec`` = the tick it answers, group 0,
    ``controls[0..3]`` = rotor command / omega_max) or ``SET_ATTITUDE_TARGET`` (rates mode:
    ``time_boot_ms`` = tick, FRD body rates, normalized thrust); the controller's internals in one
    ``DEBUG_FLOAT_ARRAY`` "FXT" per tick (layout :data:`fxt_offboard.mavlink.layouts.FXT_LAYOUT`); and,
    before the mission, one ``STATUSTEXT`` per metadata pair,
    ``"fxt meta key=value"`` (``META_PREFIX``, ``META_KEYS``, ``meta_texts``).

Rows: one per ``ODOMETRY`` tick for which the offboard logged "FXT" with the same ``time_usec``
(ticks before the mission or without a reference are dropped and counted in
``meta.extra["tlog"]``). Mission time ``t = (time_usec - t0_us) * 1e-6`` with ``t0_us`` from the
optional meta key ``t0_us``, else the first such tick. Every frame conversion goes through
:mod:`fxt_offboard.base.frames`; Euler angles come from
:func:`fxt_offboard.base.rotations.euler_zyx_from_quat`.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from fxt_offboard.base.frames import enu_from_ned, flu_from_frd, q_enu_flu_from_ned_frd
from fxt_offboard.base.rotations import euler_zyx_from_quat, world_from_body_array
from fxt_offboard.mavlink.layouts import (
    AUTOPILOT_ID,
    FXT_ARRAY_NAME,
    FXT_OFFSETS,
    GT_ARRAY_NAME,
    GT_SLICES,
    META_KEYS,
    OFFBOARD_ID,
    flight_meta_pairs,
    parse_meta_pairs,
)
from fxt_offboard.mavlink.tlog import TlogContents, read_tlog
from fxt_offboard.sim.flightlog import LOG_FIELDS, FlightLog, FlightMeta

__all__ = ["flight_from_tlog", "meta_pairs", "parse_meta_texts"]

log = logging.getLogger(__name__)

_MAV_FRAME_LOCAL_NED = 1
_MAV_FRAME_BODY_FRD = 12


# ------------------------------------------------------------------------------------- metadata


def meta_pairs(meta: FlightMeta, output: str, t0_us: int | None = None) -> dict[str, Any]:
    """The metadata pairs of a flight record (onsets from ``meta.extra`` when present), as
    :func:`~fxt_offboard.mavlink.layouts.meta_texts` announces them."""
    return flight_meta_pairs(controller=meta.controller, profile=meta.profile, mission=meta.mission,
                             control_dt=meta.control_dt, plant_dt=meta.plant_dt, mass=meta.mass,
                             hover_omega=meta.hover_omega, omega_min=meta.omega_min, omega_max=meta.omega_max,
                             t_ob_bound=meta.t_ob_bound, output=output, onsets=meta.extra, t0_us=t0_us)


def parse_meta_texts(texts: Iterable[str]) -> tuple[FlightMeta, dict[str, Any]]:
    """``"fxt meta key=value"`` texts (others ignored; later pairs win) -> (FlightMeta, all pairs).

    Raises:
        ValueError: a required key (:data:`META_KEYS`) is missing or malformed.
    """
    out = parse_meta_pairs(texts)
    extra: dict[str, Any] = {"output": out["output"]}
    for k in ("onset_trans", "onset_rot", "t0_us"):
        if k in out:
            extra[k] = out[k]
    extra.update({k: v for k, v in out.items() if k not in META_KEYS and k not in extra})
    meta = FlightMeta(
        controller=out["controller"], profile=out["profile"], mission=out["mission"],
        control_dt=out["control_dt"], plant_dt=out["plant_dt"], mass=out["mass"],
        hover_omega=out["hover_omega"], omega_min=out["omega_min"], omega_max=out["omega_max"],
        t_ob_bound=out["t_ob_bound"], wall_time=None, extra=extra,
    )
    return meta, out


# ----------------------------------------------------------------------------------- time joins


class _Series:
    """Values keyed by tick time [us]; duplicate times keep the last value in file order."""

    def __init__(self, times: np.ndarray, values: np.ndarray) -> None:
        times = np.asarray(times, dtype=np.int64)
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 1:
            values = values[:, None]
        order = np.argsort(times, kind="stable")
        t = times[order]
        last = np.ones(len(t), dtype=bool)
        last[:-1] = t[1:] != t[:-1]
        self.t = t[last]
        self.v = values[order][last]
        self.cols = values.shape[1]

    def __len__(self) -> int:
        return len(self.t)

    def at(self, rows: np.ndarray, tol_us: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Values at ``rows`` (exact time, else the latest at most ``tol_us`` earlier); NaN where none.

        Returns (values (N, cols), found mask).
        """
        out = np.full((len(rows), self.cols), np.nan)
        if len(self.t) == 0:
            return out, np.zeros(len(rows), dtype=bool)
        i = np.searchsorted(self.t, rows, side="right") - 1
        ok = i >= 0
        ic = np.where(ok, i, 0)
        ok &= (rows - self.t[ic]) <= tol_us
        out[ok] = self.v[ic[ok]]
        return out, ok


def _empty_series(cols: int) -> _Series:
    return _Series(np.zeros(0, dtype=np.int64), np.zeros((0, cols)))


def _cols(v: tuple) -> np.ndarray:
    """A frames.* result on column arrays -> (N, 3)."""
    return np.column_stack([np.asarray(c, dtype=np.float64) for c in v])


# ------------------------------------------------------------------------------------- stages


def _odometry(contents: TlogContents, autopilot: tuple[int, int]) -> _Series:
    """The autopilot's ODOMETRY per tick: x, y, z, q[4], vx, vy, vz, rates[3] (NED / FRD)."""
    od = contents.arrays("ODOMETRY", *autopilot)
    good = (od["frame_id"] == _MAV_FRAME_LOCAL_NED) & (od["child_frame_id"] == _MAV_FRAME_BODY_FRD)
    if not good.all():
        log.warning("%d ODOMETRY messages with other frames ignored", int(np.count_nonzero(~good)))
    return _Series(od["time_usec"][good].astype(np.int64), np.column_stack([
        od[k][good] for k in ("x", "y", "z", "q", "vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed")]))


def _float_arrays(contents: TlogContents, side: tuple[int, int], name: str) -> _Series:
    """One DEBUG_FLOAT_ARRAY stream ("FXT" from the offboard, "GT" from the SITL), one per tick."""
    da = contents.arrays("DEBUG_FLOAT_ARRAY", *side)
    m = da["name"] == name.encode()
    if not m.any():
        return _empty_series(58)
    return _Series(da["time_usec"][m].astype(np.int64), da["data"][m].astype(np.float64))


def _state(odom: _Series, rows: np.ndarray) -> dict[str, np.ndarray]:
    """The vehicle state at the ticks, in the paper's frames."""
    ov, _ = odom.at(rows)
    pos_ned, q, v_frd, w_frd = ov[:, 0:3], ov[:, 3:7], ov[:, 7:10], ov[:, 10:13]
    qn = np.linalg.norm(q, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / qn
    euler = np.array([euler_zyx_from_quat(q_enu_flu_from_ned_frd(qq)) for qq in q.tolist()], dtype=np.float64)
    return {"pos": _cols(enu_from_ned(tuple(pos_ned.T))),
            "vel": _cols(enu_from_ned(tuple(world_from_body_array(q, v_frd).T))),
            "euler": euler.reshape(len(rows), 3),
            "omega": _cols(flu_from_frd(tuple(w_frd.T)))}


def _internals(fxt: _Series, gt: _Series, rows: np.ndarray, missing: dict[str, int]) -> dict[str, np.ndarray]:
    """References, commands and observer signals from "FXT"; the true disturbances from "GT"."""
    fx, _ = fxt.at(rows)
    gv, gok = gt.at(rows)
    if not gok.all():
        missing["GT"] = int(np.count_nonzero(~gok))

    def f(name: str) -> np.ndarray:
        o, k = FXT_OFFSETS[name]
        return fx[:, o:o + k]

    def g(name: str) -> np.ndarray:
        a, b = GT_SLICES[name]
        return gv[:, a:b]

    rate_sp = f("rate_sp")
    if np.isnan(rate_sp).any():
        missing["RATE_SP"] = int(np.count_nonzero(np.isnan(rate_sp).any(axis=1)))
    return {"pos_ref": f("ref_pos"), "vel_ref": f("ref_vel"), "yaw_ref": f("ref_yaw")[:, 0],
            "euler_des": f("euler_des"), "rate_sp": rate_sp, "thrust_cmd": f("thrust_sp")[:, 0],
            "torque_cmd": f("torque"), "saturated": f("saturated")[:, 0],
            "d_hat_trans": f("d_hat_trans"), "d_true_trans": g("acc") - f("trans_model"),
            "d_hat_rot": f("d_hat_rot"), "d_true_rot": g("eta_dd") - f("rot_model"),
            "force_ext": g("force_ext"), "moment_ext": g("moment_ext")}


def _rotors(contents: TlogContents, autopilot: tuple[int, int], offboard: tuple[int, int], output: str,
            omega_max: float, control_dt_us: int, rows: np.ndarray, missing: dict[str, int]) -> dict[str, np.ndarray]:
    """Actual rotor speeds (ACTUATOR_OUTPUT_STATUS) and the commanded ones (motors: the setpoints)."""
    ao = contents.arrays("ACTUATOR_OUTPUT_STATUS", *autopilot)
    rotor_s = _Series(ao["time_usec"].astype(np.int64), ao["actuator"][:, :4]) if len(ao["time_usec"]) \
        else _empty_series(4)
    rotor, ok = rotor_s.at(rows, control_dt_us)
    if not ok.all():
        missing["ACTUATOR_OUTPUT_STATUS"] = int(np.count_nonzero(~ok))
    if output != "motors":
        return {"rotor": rotor, "rotor_cmd": rotor.copy()}
    sa = contents.arrays("SET_ACTUATOR_CONTROL_TARGET", *offboard)
    g0 = sa["group_mlx"] == 0
    cmd_s = _Series(sa["time_usec"][g0].astype(np.int64), sa["controls"][g0][:, :4].astype(np.float64) * omega_max) \
        if g0.any() else _empty_series(4)
    rotor_cmd, ok = cmd_s.at(rows)
    if not ok.all():
        missing["SET_ACTUATOR_CONTROL_TARGET"] = int(np.count_nonzero(~ok))
    return {"rotor": rotor, "rotor_cmd": rotor_cmd}


def _fill_rate_setpoints(contents: TlogContents, offboard: tuple[int, int], rows: np.ndarray,
                         rate_sp: np.ndarray) -> None:
    """Rates mode fallback where "FXT" lacks the rate setpoint: the streamed SET_ATTITUDE_TARGET
    itself (FRD body rates, keyed by tick in ms)."""
    st = contents.arrays("SET_ATTITUDE_TARGET", *offboard)
    if not len(st["time_boot_ms"]):
        return
    s = _Series(st["time_boot_ms"].astype(np.int64), _cols(flu_from_frd(
        (st["body_roll_rate"], st["body_pitch_rate"], st["body_yaw_rate"]))))
    fb, ok = s.at(rows // 1000)
    hole = np.isnan(rate_sp).any(axis=1) & ok
    rate_sp[hole] = fb[hole]


def _report(contents: TlogContents, odometry_ticks: int, n: int, missing: dict[str, int]) -> dict[str, Any]:
    """What ``meta.extra["tlog"]`` says about the conversion (logged too)."""
    dropped = odometry_ticks - n
    if dropped:
        log.info("%d of %d ODOMETRY ticks have no offboard FXT array (before/after the flight); dropped",
                 dropped, odometry_ticks)
    if missing:
        # the first tick precedes the stream requests; only a real gap is worth a warning
        level = logging.WARNING if max(missing.values()) > max(2, n // 100) else logging.DEBUG
        log.log(level, "tlog rows lacking data (NaN): %s", ", ".join(f"{k} {v}" for k, v in missing.items()))
    return {"odometry_ticks": odometry_ticks, "rows": n, "dropped_ticks": dropped, "missing": missing,
            "stats": contents.stats.as_dict(), "path": str(contents.path) if contents.path is not None else None}


# ------------------------------------------------------------------------------------- rebuild


def flight_from_tlog(
    source: TlogContents | str | os.PathLike[str],
    *,
    autopilot: tuple[int, int] = AUTOPILOT_ID,
    offboard: tuple[int, int] = OFFBOARD_ID,
) -> FlightLog:
    """Rebuild the flight record of one of our flights from its tlog (a path or :func:`read_tlog` result).

    Field by field (paper frames, SI): pos = ENU of ODOMETRY NED; vel = ENU of R(q) v_FRD; euler =
    ZYX of the FLU->ENU attitude; omega = FLU of the FRD rates; pos_ref/vel_ref/yaw_ref/euler_des/
    rate_sp/torque_cmd/d_hat_* from the offboard's "FXT" arrays (rate_sp falls back to
    SET_ATTITUDE_TARGET rates); thrust_cmd = THRUST.x; saturated = THRUST.z; rotor =
    ACTUATOR_OUTPUT_STATUS (exact tick, else the latest within one control period); rotor_cmd =
    controls * omega_max in motors mode, the actual rotor speeds in rates mode; d_true_trans =
    GT acc - trans_model; d_true_rot = GT eta_dd - rot_model; force_ext / moment_ext from GT.
    Anything missing is NaN. ``meta.extra["tlog"]`` reports dropped ticks and missing data.

    Raises:
        ValueError: no metadata, or no tick with both ODOMETRY and an "FXT" array.
    """
    contents = source if isinstance(source, TlogContents) else read_tlog(source)
    texts = contents.arrays("STATUSTEXT", *offboard)["text"]
    meta0, pairs = parse_meta_texts(t.decode("utf-8", errors="replace") for t in texts.tolist())
    odom = _odometry(contents, autopilot)
    fxt = _float_arrays(contents, offboard, FXT_ARRAY_NAME)
    rows = np.intersect1d(odom.t, fxt.t)
    if len(rows) == 0:
        raise ValueError(f"no flight ticks: {len(odom)} ODOMETRY ticks, {len(fxt)} FXT arrays, none shared")
    t0_us = int(pairs.get("t0_us", rows[0]))
    missing: dict[str, int] = {}
    fields: dict[str, np.ndarray] = {"t": (rows - t0_us).astype(np.float64) * 1e-6, **_state(odom, rows)}
    fields.update(_internals(fxt, _float_arrays(contents, autopilot, GT_ARRAY_NAME), rows, missing))
    fields.update(_rotors(contents, autopilot, offboard, pairs["output"], meta0.omega_max,
                          max(int(round(meta0.control_dt * 1e6)), 1), rows, missing))
    if "RATE_SP" in missing:
        _fill_rate_setpoints(contents, offboard, rows, fields["rate_sp"])
    assert set(fields) == set(LOG_FIELDS)
    extra = {**meta0.extra, "t0_us": t0_us, "source": "tlog", "tlog": _report(contents, len(odom), len(rows), missing)}
    meta = dataclasses.replace(meta0, wall_time=None, extra=extra)
    return FlightLog(meta=meta, **fields)
