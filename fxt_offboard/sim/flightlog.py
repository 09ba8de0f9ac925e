"""The flight record every analysis works from: one row per controller tick.

A :class:`FlightLog` is produced by the in-process simulation (``fxt simulate``) and, later, rebuilt
from recorded tlogs; metrics, plots and reports only ever read this structure. Frames are the
paper's (inertial z up, body x forward / y left / z up); angles in rad; SI throughout.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field

import numpy as np

from fxt_offboard.base.rotations import wrap_pi

__all__ = ["FlightLog", "FlightMeta", "LogBuffers", "LOG_FIELDS"]

# name -> (columns, meaning). Columns 0 means a 1-D array of length N.
LOG_FIELDS: dict[str, tuple[int, str]] = {
    "t": (0, "time of the controller tick [s]"),
    "pos": (3, "position x, y, z (z up) [m]"),
    "vel": (3, "velocity [m/s]"),
    "euler": (3, "roll, pitch, yaw (ZYX) [rad]"),
    "omega": (3, "body rates p, q, r (body x fwd, y left, z up) [rad/s]"),
    "pos_ref": (3, "position reference [m]"),
    "vel_ref": (3, "velocity reference [m/s]"),
    "yaw_ref": (0, "yaw reference [rad]"),
    "euler_des": (3, "prefiltered desired attitude eta_d [rad]"),
    "rate_sp": (3, "body-rate setpoint handed to a rate loop [rad/s]"),
    "thrust_cmd": (0, "commanded collective thrust T_d [N]"),
    "torque_cmd": (3, "commanded body torque tau_b [N m]"),
    "rotor_cmd": (4, "rotor speed commands after allocation/saturation [rad/s]"),
    "rotor": (4, "actual rotor speeds of the plant [rad/s]"),
    "saturated": (0, "1 when allocation clipped at least one rotor, else 0"),
    "d_hat_trans": (3, "translational disturbance estimate [m/s^2] (NaN without observer)"),
    "d_true_trans": (3, "true lumped translational disturbance [m/s^2]"),
    "d_hat_rot": (3, "rotational (Euler-acceleration) disturbance estimate [rad/s^2] (NaN without observer)"),
    "d_true_rot": (3, "true lumped rotational disturbance [rad/s^2]"),
    "force_ext": (3, "external force applied to the plant [N]"),
    "moment_ext": (3, "external moment applied to the plant [N m]"),
}


@dataclass(frozen=True)
class FlightMeta:
    """What produced the log and what the metrics need to know about it."""

    controller: str
    profile: str
    mission: str
    control_dt: float
    plant_dt: float
    mass: float
    hover_omega: float
    omega_min: float
    omega_max: float
    t_ob_bound: float | None = None  # fixed-time observer settling bound 5/(k1) + 3/(k2) at rho0 -> 1 [s]
    wall_time: float | None = None  # seconds spent simulating
    extra: dict = field(default_factory=dict)


@dataclass
class FlightLog:
    """Arrays of :data:`LOG_FIELDS`, all with the same number of rows."""

    meta: FlightMeta
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    euler: np.ndarray
    omega: np.ndarray
    pos_ref: np.ndarray
    vel_ref: np.ndarray
    yaw_ref: np.ndarray
    euler_des: np.ndarray
    rate_sp: np.ndarray
    thrust_cmd: np.ndarray
    torque_cmd: np.ndarray
    rotor_cmd: np.ndarray
    rotor: np.ndarray
    saturated: np.ndarray
    d_hat_trans: np.ndarray
    d_true_trans: np.ndarray
    d_hat_rot: np.ndarray
    d_true_rot: np.ndarray
    force_ext: np.ndarray
    moment_ext: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.t)
        for name, (cols, _) in LOG_FIELDS.items():
            a = np.asarray(getattr(self, name), dtype=float)
            want = (n,) if cols == 0 else (n, cols)
            if a.shape != want:
                raise ValueError(f"log field {name}: shape {a.shape}, expected {want}")
            setattr(self, name, a)

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def from_rows(cls, meta: FlightMeta, rows: dict[str, list]) -> FlightLog:
        """Build from per-field lists of per-tick values."""
        arrays = {}
        for name, (cols, _) in LOG_FIELDS.items():
            a = np.asarray(rows[name], dtype=float)
            if cols and a.size == 0:
                a = a.reshape(0, cols)
            arrays[name] = a
        return cls(meta=meta, **arrays)

    @classmethod
    def from_buffers(cls, meta: FlightMeta, bufs: LogBuffers) -> FlightLog:
        """Build from a :class:`LogBuffers` filled row by row."""
        arrays = {}
        for name, (cols, _) in LOG_FIELDS.items():
            a = np.frombuffer(bufs.data[name], dtype=float).copy()
            arrays[name] = a.reshape(-1, cols) if cols else a
        return cls(meta=meta, **arrays)

    @classmethod
    def from_array(cls, meta: FlightMeta, rows: np.ndarray) -> FlightLog:
        """Build from an (N, width) array of rows laid out field after field in :data:`LOG_FIELDS`
        order (scalars one column); every field gets its own contiguous copy."""
        arrays, c = {}, 0
        for name, (cols, _) in LOG_FIELDS.items():
            w = max(cols, 1)
            a = np.ascontiguousarray(rows[:, c:c + w])
            arrays[name] = a if cols else a.reshape(-1)
            c += w
        if rows.shape[1] != c:
            raise ValueError(f"log rows have {rows.shape[1]} columns, expected {c}")
        return cls(meta=meta, **arrays)

    def head(self, n: int) -> FlightLog:
        """The first ``n`` rows (copies), with the same meta."""
        return FlightLog(meta=self.meta, **{name: getattr(self, name)[:n].copy() for name in LOG_FIELDS})

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0

    def pos_error(self) -> np.ndarray:
        """Tracking error x, y, z [m] and wrapped yaw error [rad] as (N, 4)."""
        e = np.empty((len(self.t), 4))
        e[:, :3] = self.pos - self.pos_ref
        e[:, 3] = wrap_pi(self.euler[:, 2] - self.yaw_ref)
        return e


class LogBuffers:
    """Growable flat float buffers, one per log field; ``add[name]`` appends a float or extends by a tuple.

    (Appending to ``array('d')`` and converting once is several times cheaper than building numpy
    arrays from lists of tuples.)
    """

    def __init__(self) -> None:
        self.data = {name: array("d") for name in LOG_FIELDS}
        self.add = {name: (self.data[name].append if cols == 0 else self.data[name].extend)
                    for name, (cols, _) in LOG_FIELDS.items()}


