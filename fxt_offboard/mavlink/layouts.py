"""Our message layouts: what our flights put on the wire and in the tlog besides standard traffic,
as standard messages (docs/mavlink.md), shared by the writers (offboard, SITL) and the readers
(flight record, rerun):

* the flight's metadata, one ``STATUSTEXT`` "fxt meta key=value" per pair (:func:`meta_texts`);
* the controller's internals per tick, ``DEBUG_FLOAT_ARRAY`` "FXT" (:data:`FXT_LAYOUT`), and the
  setpoint values it answered with: one tick-output function for the offboard and the rerun
  (:func:`tick_internals`, :func:`setpoint_values`), which is what makes a rerun bit-exact;
* the simulator's ground truth, ``DEBUG_FLOAT_ARRAY`` "GT" (:data:`GT_LAYOUT`);
* the state the controllers read, from ``ODOMETRY`` (:func:`state_from_odometry`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, cast

from fxt_offboard.base import frames
from fxt_offboard.base.rotations import euler_zyx_from_quat, world_from_body
from fxt_offboard.control.controllers import Command, ControllerStatus, Reference, VehicleState

__all__ = ["FXT_ARRAY_NAME", "FXT_ARRAY_ID", "FXT_LAYOUT", "FXT_OFFSETS", "FXT_SIZE", "GT_ARRAY_NAME", "GT_ARRAY_ID",
           "GT_LAYOUT", "GT_SLICES", "pack_internals", "unpack_internals", "tick_internals", "setpoint_values",
           "state_from_odometry", "AUTOPILOT_ID", "OFFBOARD_ID", "META_PREFIX", "META_KEYS", "META_OPTIONAL_KEYS",
           "OUTPUT_MODES", "STATUSTEXT_MAX", "flight_meta_pairs", "meta_texts", "parse_meta_pairs",
           "raw_meta_pairs"]

log = logging.getLogger(__name__)

AUTOPILOT_ID = (1, 1)  # (sysid, compid) of the SITL autopilot
OFFBOARD_ID = (1, 191)  # (sysid, compid) of the offboard controller (MAV_COMP_ID_ONBOARD_COMPUTER)

# DEBUG_FLOAT_ARRAY "FXT" (array_id 1), one per control tick, time_usec = the tick's simulated time.
# Paper frame (ENU / FLU / ZYX Euler), SI. NaN where a controller has no such signal.
FXT_ARRAY_NAME = "FXT"
FXT_ARRAY_ID = 1
FXT_LAYOUT: tuple[tuple[str, int], ...] = (
    ("ref_pos", 3),  # position reference ENU [m]
    ("ref_vel", 3),  # velocity reference ENU [m/s]
    ("ref_yaw", 1),  # yaw reference ENU [rad]
    ("ref_yaw_rate", 1),  # [rad/s]
    ("euler_des", 3),  # prefiltered desired roll, pitch, yaw [rad]
    ("rate_sp", 3),  # body-rate setpoint FLU [rad/s]
    ("thrust_sp", 1),  # position loop's collective thrust T_d [N]
    ("thrust_app", 1),  # thrust after allocation [N]
    ("saturated", 1),  # 1 when the allocation clipped
    ("torque", 3),  # applied body torque FLU [N m]
    ("d_hat_trans", 3),  # translational disturbance estimate [m/s^2]
    ("d_hat_rot", 3),  # rotational disturbance estimate [rad/s^2]
    ("trans_model", 3),  # translational observer model acceleration [m/s^2]
    ("rot_model", 3),  # rotational observer model Euler acceleration [rad/s^2]
    ("rotor_cmd", 4),  # controller's rotor speeds [rad/s]
    ("valid", 1),  # 0 when the controller rejected the tick (NaN policy)
)
FXT_OFFSETS: dict[str, tuple[int, int]] = {}
_o = 0
for _name, _n in FXT_LAYOUT:
    FXT_OFFSETS[_name] = (_o, _n)
    _o += _n
FXT_SIZE = _o
del _o, _name, _n
_NANS = {n: (math.nan,) * n for n in range(59)}

# DEBUG_FLOAT_ARRAY "GT" (array_id 1) from the SITL, one per tick (simulator-only ground truth)
GT_ARRAY_NAME = "GT"
GT_ARRAY_ID = 1
GT_LAYOUT = ("acc_enu[3]", "eta_dd[3]", "force_ext_enu[3]", "moment_ext_flu[3]")
GT_SLICES = {"acc": (0, 3), "eta_dd": (3, 6), "force_ext": (6, 9), "moment_ext": (9, 12)}  # GT_LAYOUT


def pack_internals(values: Mapping[str, float | Sequence[float]]) -> list[float]:
    """Fill the 58 floats of DEBUG_FLOAT_ARRAY.data in FXT_LAYOUT order (missing names: NaN)."""
    out: list[float] = []
    for name, n in FXT_LAYOUT:
        v = values.get(name)
        if v is None:
            out.extend(_NANS[n])
        elif n == 1:
            out.append(cast(float, v))  # a name of one float holds a float
        else:
            out.extend(cast(Sequence[float], v))
    out.extend(_NANS[58 - FXT_SIZE])
    return out


def unpack_internals(data: Sequence[float]) -> dict[str, tuple[float, ...] | float]:
    out: dict[str, tuple[float, ...] | float] = {}
    for name, (o, n) in FXT_OFFSETS.items():
        out[name] = float(data[o]) if n == 1 else tuple(float(x) for x in data[o:o + n])
    return out


# ------------------------------------------------------------------------------ the tick's outputs
def tick_internals(ref: Reference, status: ControllerStatus, cmd: Command) -> list[float]:
    """The "FXT" array of one controller tick (58 floats, FXT_LAYOUT order)."""
    return pack_internals({
        "ref_pos": ref.pos, "ref_vel": ref.vel, "ref_yaw": ref.yaw, "ref_yaw_rate": ref.yaw_rate,
        "euler_des": status.euler_des, "rate_sp": cmd.rate_sp, "thrust_sp": cmd.thrust_sp,
        "thrust_app": cmd.thrust, "saturated": 1.0 if cmd.saturated else 0.0, "torque": cmd.torque,
        "d_hat_trans": status.d_hat_trans, "d_hat_rot": status.d_hat_rot, "trans_model": status.trans_model,
        "rot_model": status.rot_model, "rotor_cmd": cmd.rotor, "valid": 1.0 if cmd.valid else 0.0,
    })


def setpoint_values(output: str, cmd: Command, omega_max: float, thrust_max: float) -> tuple[float, ...]:
    """What the setpoint of a tick carries: ``motors``: the four rotor speeds as fractions of
    ``omega_max`` (SET_ACTUATOR_CONTROL_TARGET controls, clipped to [0, 1]); ``rates``: body rates
    FRD [rad/s] and the collective thrust as a fraction of ``thrust_max`` (SET_ATTITUDE_TARGET)."""
    if output == "motors":
        k = 1.0 / omega_max
        return tuple(min(max(w * k, 0.0), 1.0) for w in cmd.rotor)
    r = frames.frd_from_flu(cmd.rate_sp)
    return (r[0], r[1], r[2], min(max(cmd.thrust_sp / thrust_max, 0.0), 1.0))


def state_from_odometry(msg) -> VehicleState:
    """ODOMETRY (NED position, FRD->NED attitude, body-FRD velocity and rates) -> the controllers'
    paper-frame state (ENU, ZYX Euler of FLU->ENU, FLU rates)."""
    q_ned = tuple(msg.q)
    q_enu = frames.q_enu_flu_from_ned_frd(q_ned)
    v_ned = world_from_body(q_ned, (msg.vx, msg.vy, msg.vz))  # child frame (body FRD) -> NED
    return VehicleState(
        frames.enu_from_ned((msg.x, msg.y, msg.z)),
        frames.enu_from_ned(v_ned),
        euler_zyx_from_quat(q_enu),
        frames.flu_from_frd((msg.rollspeed, msg.pitchspeed, msg.yawspeed)),
    )


# ------------------------------------------------------------------------------------ metadata
META_PREFIX = "fxt meta "
STATUSTEXT_MAX = 50  # bytes of STATUSTEXT.text
# required metadata keys and the output mode
META_KEYS = ("controller", "profile", "mission", "control_dt", "plant_dt", "mass", "hover_omega", "omega_min",
             "omega_max", "t_ob_bound", "output")
# optional: disturbance onsets [s of mission time]; t0_us = time_usec of mission time 0
META_OPTIONAL_KEYS = ("onset_trans", "onset_rot", "t0_us")
_META_STR = ("controller", "profile", "mission", "output")
OUTPUT_MODES = ("rates", "motors")


def flight_meta_pairs(*, controller: str, profile: str, mission: str, control_dt: float, plant_dt: float,
                      mass: float, hover_omega: float, omega_min: float, omega_max: float,
                      t_ob_bound: float | None, output: str, onsets: Mapping[str, float] | None = None,
                      t0_us: int | None = None) -> dict[str, Any]:
    """The metadata pairs of a flight, in the order they are announced."""
    pairs: dict[str, Any] = {"controller": controller, "profile": profile, "mission": mission,
                             "control_dt": control_dt, "plant_dt": plant_dt, "mass": mass,
                             "hover_omega": hover_omega, "omega_min": omega_min, "omega_max": omega_max,
                             "t_ob_bound": t_ob_bound, "output": output}
    for k in ("onset_trans", "onset_rot"):
        if onsets and onsets.get(k) is not None:
            pairs[k] = float(onsets[k])
    if t0_us is not None:
        pairs["t0_us"] = int(t0_us)
    return pairs


def _fmt(v: Any) -> str:
    if v is None:
        return "None"
    if isinstance(v, float):
        return repr(v)  # shortest exact round trip
    return str(v)


def meta_texts(pairs: Mapping[str, Any]) -> list[str]:
    """The ``STATUSTEXT`` texts announcing a flight's metadata (writer side), one pair each.

    Raises:
        ValueError: a required key is missing, an unknown ``output`` mode, or a pair longer than a
            STATUSTEXT holds.
    """
    missing = [k for k in META_KEYS if k not in pairs]
    if missing:
        raise ValueError(f"flight metadata lacks {', '.join(missing)}")
    if pairs["output"] not in OUTPUT_MODES:
        raise ValueError(f"output must be one of {OUTPUT_MODES}, got {pairs['output']!r}")
    texts = []
    for k, v in pairs.items():
        s = f"{META_PREFIX}{k}={_fmt(v)}"
        if len(s.encode()) > STATUSTEXT_MAX:
            raise ValueError(f"metadata pair too long for a STATUSTEXT ({len(s.encode())} > {STATUSTEXT_MAX}): {s!r}")
        texts.append(s)
    return texts


def _num(key: str, v: str) -> float:
    try:
        return float(v)
    except ValueError:
        raise ValueError(f"fxt meta {key}: not a number: {v!r}") from None


def raw_meta_pairs(texts: Iterable[str], strict: bool = False) -> dict[str, str]:
    """The ``"fxt meta key=value"`` pairs among ``texts`` as text (others ignored; later pairs win).
    A malformed pair is skipped (with a warning when ``strict``)."""
    raw: dict[str, str] = {}
    for text in texts:
        if not text.startswith(META_PREFIX):
            continue
        key, sep, value = text[len(META_PREFIX):].partition("=")
        if not sep or not key:
            if strict:
                log.warning("malformed metadata text %r ignored", text)
            continue
        if key in raw and raw[key] != value:
            log.debug("metadata %s redefined: %r -> %r", key, raw[key], value)
        raw[key] = value
    return raw


def parse_meta_pairs(texts: Iterable[str]) -> dict[str, Any]:
    """``"fxt meta key=value"`` texts (others ignored; later pairs win) -> typed pairs.

    Raises:
        ValueError: a required key (:data:`META_KEYS`) is missing or malformed.
    """
    raw = raw_meta_pairs(texts, strict=True)
    missing = [k for k in META_KEYS if k not in raw]
    if missing:
        raise ValueError(f"tlog lacks flight metadata ({META_PREFIX!r}STATUSTEXTs) for: {', '.join(missing)}")
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if k in _META_STR:
            out[k] = v
        elif k == "t_ob_bound":
            out[k] = None if v.strip().lower() in ("none", "", "nan") else _num(k, v)
        elif k == "t0_us":
            out[k] = int(_num(k, v))
        elif k in META_KEYS or k in META_OPTIONAL_KEYS:
            out[k] = _num(k, v)
        else:
            try:
                out[k] = float(v)
            except ValueError:
                out[k] = v
    if out["output"] not in OUTPUT_MODES:
        raise ValueError(f"fxt meta output must be one of {OUTPUT_MODES}, got {out['output']!r}")
    return out

