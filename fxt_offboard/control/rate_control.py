"""Body-rate controller of the bundled autopilot, a pure law in PX4's normalized form
(``lib/rate_control`` ``RateControl::update`` as used by ``mc_rate_control``).

Frames and units: body FLU (x forward, y left, z up), SI. The output is a *normalized* torque per
axis, as in PX4, which the mixer turns into newton metres with the airframe's torque authority::

    e        = rate_sp - omega
    u        = K (P e + I - D d(omega)/dt + FF rate_sp)          [normalized torque]
    I       += K I_gain f(e) e dt   (frozen while the last allocation saturated, clamped to +-INT_LIM)
    torque   = u * torque_max                                     [N m]

``f(e) = max(0, 1 - (e / 400 deg/s)^2)`` is PX4's integrator attenuation for large errors.
``torque_max`` is the torque of a full-scale normalized command: the full differential of the
rotors acting on that axis (:func:`torque_authority`), so PX4's default gains
(:data:`PX4_RATE_DEFAULTS`) mean the same as on PX4. The derivative acts on the measurement (PX4
differentiates the gyro) and is low-pass filtered (``IMU_DGYRO_CUTOFF``).

:data:`PX4_RATE_DEFAULTS` is the one place PX4's defaults of this loop are written: the SITL's
parameter table (:mod:`sitl.autopilot.param_table`) and the offboard's model of the autopilot's loop
(:mod:`fxt_offboard.offboard.rate_model`) read theirs from it.

No time, I/O or MAVLink here: the caller owns the clock and passes ``dt``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

from fxt_offboard.base.airframe import PLUS
from fxt_offboard.base.config import check_fields, field

__all__ = ["RateGains", "RateController", "PX4_RATE_DEFAULTS", "RATE_AXES", "default_rate_gains",
           "rate_gains_from_params", "torque_authority"]

V3 = tuple[float, float, float]
_I_ATTENUATION = math.radians(400.0)  # PX4: the integrator stops growing for errors beyond this

RATE_AXES: tuple[tuple[str, str], ...] = (("ROLL", "RR"), ("PITCH", "PR"), ("YAW", "YR"))
"""PX4's two spellings of each body axis in the rate loop's names: ``MC_ROLLRATE_P``, ``MC_RR_INT_LIM``."""

PX4_RATE_DEFAULTS: Mapping[str, float] = MappingProxyType({
    # PX4 v1.14 src/modules/mc_rate_control/mc_rate_control_params.c
    "MC_ROLLRATE_P": 0.15, "MC_ROLLRATE_I": 0.2, "MC_ROLLRATE_D": 0.003, "MC_ROLLRATE_FF": 0.0, "MC_ROLLRATE_K": 1.0,
    "MC_PITCHRATE_P": 0.15, "MC_PITCHRATE_I": 0.2, "MC_PITCHRATE_D": 0.003, "MC_PITCHRATE_FF": 0.0,
    "MC_PITCHRATE_K": 1.0,
    "MC_YAWRATE_P": 0.2, "MC_YAWRATE_I": 0.1, "MC_YAWRATE_D": 0.0, "MC_YAWRATE_FF": 0.0, "MC_YAWRATE_K": 1.0,
    "MC_RR_INT_LIM": 0.3, "MC_PR_INT_LIM": 0.3, "MC_YR_INT_LIM": 0.3,
    # PX4 src/modules/sensors/vehicle_angular_velocity/imu_gyro_parameters.c (PX4 releases have
    # shipped 10, 20 and 30 Hz; this project has always used 30 Hz)
    "IMU_DGYRO_CUTOFF": 30.0,
})
"""PX4's defaults of the rate loop's parameters (PX4 names and units), the one copy (module docstring)."""


@dataclass(frozen=True)
class RateGains:
    """Rate-loop gains per body axis (roll, pitch, yaw) in PX4's normalized units, K already applied
    (PX4 ``MC_*RATE_K`` x ``MC_*RATE_P/I/D/FF``; ``MC_*R_INT_LIM``; ``IMU_DGYRO_CUTOFF``)."""

    p: V3 = field(unit="1 per rad/s", doc="proportional (MC_*RATE_P)", length=3, min=0.0, max=10.0)
    i: V3 = field(unit="1 per rad", doc="integral (MC_*RATE_I)", length=3, min=0.0, max=50.0)
    d: V3 = field(unit="1 per rad/s^2", doc="derivative on the measured rate (MC_*RATE_D)", length=3, min=0.0,
                  max=1.0)
    int_lim: V3 = field(unit="-", doc="integrator limit (MC_*R_INT_LIM)", length=3, min=0.0, max=10.0)
    ff: V3 = field(tuple(PX4_RATE_DEFAULTS[f"MC_{a}RATE_FF"] for a, _ in RATE_AXES), unit="1 per rad/s",
                   doc="feed-forward of the rate setpoint (MC_*RATE_FF)",
                   length=3, min=0.0, max=10.0)
    d_cutoff: float = field(PX4_RATE_DEFAULTS["IMU_DGYRO_CUTOFF"], unit="Hz",
                            doc="low-pass on d(omega)/dt (IMU_DGYRO_CUTOFF); 0 = none",
                            min=0.0, max=1e4)

    def __post_init__(self) -> None:
        check_fields(self)


def rate_gains_from_params(params: Mapping[str, float]) -> RateGains:
    """The law's gains from PX4's rate-loop parameters: MC_*RATE_P/I/D/FF times MC_*RATE_K,
    MC_*R_INT_LIM and IMU_DGYRO_CUTOFF; a parameter missing from ``params`` or not finite takes its
    :data:`PX4_RATE_DEFAULTS` value."""
    def v(name: str) -> float:
        x = params.get(name)
        return float(x) if x is not None and math.isfinite(x) else PX4_RATE_DEFAULTS[name]

    def per_axis(term: str) -> V3:
        roll, pitch, yaw = (v(f"MC_{a}RATE_K") * v(f"MC_{a}RATE_{term}") for a, _ in RATE_AXES)
        return (roll, pitch, yaw)

    roll, pitch, yaw = (v(f"MC_{s}_INT_LIM") for _, s in RATE_AXES)
    return RateGains(p=per_axis("P"), i=per_axis("I"), d=per_axis("D"), ff=per_axis("FF"),
                     int_lim=(roll, pitch, yaw), d_cutoff=v("IMU_DGYRO_CUTOFF"))


def default_rate_gains() -> RateGains:
    """The law's gains of PX4's defaults (:data:`PX4_RATE_DEFAULTS`)."""
    return rate_gains_from_params({})


def torque_authority(arm_length: float, thrust_coeff: float, drag_coeff: float, omega_max: float) -> V3:
    """Torque [N m] of a full-scale normalized torque per body axis, from the rotor layout's
    geometry (:data:`fxt_offboard.base.airframe.PLUS`, docs/design.md §1 item 4): every rotor that
    pushes the axis the positive way at omega_max, the others stopped. For the "+" layout, roll and
    pitch: one rotor of the axis at omega_max and its opposite stopped (l rho Omega_max^2); yaw: the
    two rotors of one spin direction at omega_max and the other two stopped (2 kappa Omega_max^2)."""
    w2 = omega_max * omega_max
    per_rotor = PLUS.wrench_coefficients(arm_length, thrust_coeff, drag_coeff)
    out = [0.0, 0.0, 0.0]
    for k in range(3):
        for c in per_rotor:
            if c[1 + k] > 0.0:
                out[k] += c[1 + k]
        out[k] *= w2
    return (out[0], out[1], out[2])


class RateController:
    """PX4-style rate controller: normalized PID on the body-rate error, integrator attenuated for
    large errors and frozen on allocator saturation; ``torque_max`` [N m] per axis scales the output."""

    def __init__(self, gains: RateGains, torque_max: Sequence[float]):
        t = tuple(float(v) for v in torque_max)
        if len(t) != 3 or not all(v > 0.0 and math.isfinite(v) for v in t):
            raise ValueError("torque_max must be 3 positive finite numbers [N m]")
        self.gains = gains
        self.torque_max: V3 = (t[0], t[1], t[2])
        self._integral = [0.0, 0.0, 0.0]
        self._omega_prev: list[float] | None = None
        self._omega_dot = [0.0, 0.0, 0.0]
        self.last_output: V3 = (0.0, 0.0, 0.0)

    @property
    def integral(self) -> V3:
        """Current integrator state [normalized torque]."""
        i = self._integral
        return (i[0], i[1], i[2])

    @property
    def omega_dot(self) -> V3:
        """The filtered derivative of the measured rate [rad/s^2, FLU] (the D term's input)."""
        d = self._omega_dot
        return (d[0], d[1], d[2])

    def reset(self) -> None:
        """Zero the integrator and forget the rate history (derivative starts at 0)."""
        self._integral = [0.0, 0.0, 0.0]
        self._omega_prev = None
        self._omega_dot = [0.0, 0.0, 0.0]
        self.last_output = (0.0, 0.0, 0.0)

    def step(self, rate_sp_flu: Sequence[float], omega_flu: Sequence[float], dt: float,
             saturated: bool = False) -> V3:
        """One control period: rate setpoint and measured rate [rad/s, FLU] -> body torque [N m, FLU].

        ``saturated`` is the flag of the previous allocation; while set the integrator is frozen
        (PX4 freezes it on the mixer's saturation flags). ``last_output`` keeps the normalized torque.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        g = self.gains
        w = (float(omega_flu[0]), float(omega_flu[1]), float(omega_flu[2]))
        sp = (float(rate_sp_flu[0]), float(rate_sp_flu[1]), float(rate_sp_flu[2]))
        if not all(math.isfinite(v) for v in (*w, *sp)):
            raise ValueError("non-finite rate setpoint or measurement")

        # derivative of the measurement, first-order low-pass (exact for a held input)
        wd = self._omega_dot
        if self._omega_prev is not None:
            a = 1.0 if g.d_cutoff <= 0.0 else 1.0 - math.exp(-2.0 * math.pi * g.d_cutoff * dt)
            wp = self._omega_prev
            for i in range(3):
                wd[i] += a * ((w[i] - wp[i]) / dt - wd[i])
        self._omega_prev = list(w)

        integ = self._integral
        u = [0.0, 0.0, 0.0]
        for i in range(3):
            e = sp[i] - w[i]
            u[i] = g.p[i] * e + integ[i] - g.d[i] * wd[i] + g.ff[i] * sp[i]
            if not saturated:
                f = e / _I_ATTENUATION
                f = max(0.0, 1.0 - f * f)
                lim = g.int_lim[i]
                v = integ[i] + g.i[i] * f * e * dt
                integ[i] = -lim if v < -lim else (lim if v > lim else v)
        self.last_output = (u[0], u[1], u[2])
        tm = self.torque_max
        return (u[0] * tm[0], u[1] * tm[1], u[2] * tm[2])
