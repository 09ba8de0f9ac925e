"""Mission files: one flight described in strict TOML (docs/design.md §12, §13, §2.3).

A mission fixes everything a run needs besides the controller: the piecewise-constant reference
steps, the initial state, the duration, the plant and control rates, the airframe, the scenario
(external disturbances, inertia mismatch, motor lag) and the windows the metrics are computed on.

Frames and units are the paper's (docs/design.md §1): inertial x, y, z with z **up** (ENU), body x forward,
y left, z up (FLU), SI throughout; angles are in degrees only where the key name ends in ``_deg``
(``_deg_s`` for rates). Layout::

    [mission]            name, description (optional), duration, plant_rate_hz, control_rate_hz, airframe,
                         autopilot_rate_hz (optional: the SITL's own loop rate; the control rate if unset)
    [initial]            pos_enu, vel_enu, euler_deg, omega_flu, rotor_omega (all but pos_enu optional)
    [[reference.step]]   t, pos_enu, yaw_deg, vel_enu (optional), yaw_rate_deg_s (optional)
    [scenario]           inertia_scale, mass_scale, motor_lag
    [scenario.sensors]   pos_noise_m, vel_noise_m_s, att_noise_deg, rate_noise_rad_s, delay_s, seed
    [[scenario.disturbance]]   kind = paper_force | paper_moment | constant | step | sinusoid, ...
    [metrics]            t_from, window, step_times, settle_band, smooth_s
    [outcome]            roll_deg, pitch_deg, roll_ttri_s, pitch_ttri_s, path_error_m, path_error_frac,
                         path_error_s,
                         ground_z_m, ground_speed_m_s (when a run is lost: :mod:`fxt_offboard.mission.loss`)

Every malformed file raises a single :class:`~fxt_offboard.base.config.ConfigError` naming the file,
the dotted key (``reference.step[2].t``, ``scenario.disturbance[0].kind``) and what was expected.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fxt_offboard.base.airframe import Airframe
from fxt_offboard.base.config import ConfigError, field
from fxt_offboard.mission.disturbance_specs import DisturbanceSpec
from fxt_offboard.mission.limits import RATE_LIMIT_HZ, TIME_LIMIT_S
from fxt_offboard.mission.loss import LossLimits
from fxt_offboard.plant.disturbances import Composite, Disturbance
from fxt_offboard.plant.vehicle_config import InitialState, Sensors, VehicleConfig

__all__ = ["Mission", "InitialState", "RefStep", "Scenario", "Sensors", "MetricWindows", "Reference"]

Vec3 = tuple[float, float, float]
Reference = tuple[Vec3, Vec3, float, float]

_POS_LIM = 1e4  # m
_VEL_LIM = 1e3  # m/s
_ZERO3: Vec3 = (0.0, 0.0, 0.0)


# --------------------------------------------------------------------------------------------- parts
@dataclass(frozen=True)
class RefStep:
    """A reference held from ``t`` until the next step (docs/design.md §12: piecewise constant)."""

    t: float = field(unit="s", min=0.0, max=TIME_LIMIT_S)
    pos_enu: Vec3 = field(unit="m", min=-_POS_LIM, max=_POS_LIM)
    yaw_deg: float = field(unit="deg", min=-360.0, max=360.0)
    vel_enu: Vec3 = field(_ZERO3, unit="m/s", min=-_VEL_LIM, max=_VEL_LIM)
    yaw_rate_deg_s: float = field(0.0, unit="deg/s", min=-1e4, max=1e4)


# --------------------------------------------------------------------------------------------- scenario, metrics
@dataclass(frozen=True)
class Scenario:
    """Plant-side test conditions: J = inertia_scale * J0 and m = mass_scale * m0 (docs/design.md §2.1;
    the controllers keep the nominal J0 and m0), motor lag [s], disturbances."""

    inertia_scale: float | Vec3 = 1.0
    motor_lag: float = 0.0
    mass_scale: float = 1.0
    sensors: Sensors = Sensors()
    disturbances: tuple[DisturbanceSpec, ...] = ()

    @property
    def inertia_scale_xyz(self) -> Vec3:
        """Per-axis inertia scale (a scalar applies to all three axes)."""
        k = self.inertia_scale
        if isinstance(k, (int, float)):
            return (float(k), float(k), float(k))
        return (float(k[0]), float(k[1]), float(k[2]))


@dataclass(frozen=True)
class MetricWindows:
    """Where the metrics of docs/design.md §13 are evaluated (the defaults: §12).

    ``t_from``: start of the whole-run metrics [s]; ``window``: disturbance-rejection window [s];
    ``step_times``: reference steps whose overshoot/settling is reported (None = every step after
    ``t_from``, resolved by :class:`Mission`); ``settle_band``: settling band as a fraction of the step
    size (``settle_band_abs``: an absolute band instead); ``smooth_s``: centred moving-average width
    applied before the settling test [s].
    """

    t_from: float = field(2.0, unit="s", min=0.0, max=TIME_LIMIT_S)
    window: tuple[float, float] = field((20.0, 40.0), unit="s", min=0.0, max=TIME_LIMIT_S)
    step_times: tuple[float, ...] | None = field(None, unit="s", min=0.0, max=TIME_LIMIT_S)
    settle_band: float = field(0.02, gt=0.0, max=1.0)
    smooth_s: float = field(0.5, unit="s", min=0.0, max=TIME_LIMIT_S)
    settle_band_abs: float | None = field(None, unit="m (rad for yaw)", doc="an absolute settling band instead",
                                          gt=0.0, max=1e3)
    bound_tilt_rad: float | None = field(None, unit="rad", gt=0.0, lt=1.5707,
                                         doc="the tilt the minimum-time bound of a step allows (unset: the thrust "
                                             "and rotor limits only; docs/design.md §13.7)")


# --------------------------------------------------------------------------------------------- mission
@dataclass(frozen=True)
class Mission:
    """A complete, validated flight description (see module docstring).

    Constructing one directly runs the same cross-field checks as :func:`load_mission`; errors are
    :class:`ConfigError` naming ``source`` and the dotted key.
    """

    name: str
    source: str
    duration: float
    plant_rate_hz: float
    control_rate_hz: float
    airframe: Airframe
    initial: InitialState
    steps: tuple[RefStep, ...]
    scenario: Scenario = Scenario()
    metrics: MetricWindows = MetricWindows()
    outcome: LossLimits = LossLimits()
    description: str = ""
    autopilot_rate_hz: float | None = None
    _times: tuple[float, ...] = dataclasses.field(init=False, repr=False, compare=False)
    _refs: tuple[Reference, ...] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._validate()
        if self.metrics.step_times is None:
            auto = tuple(s.t for s in self.steps if s.t > self.metrics.t_from)
            object.__setattr__(self, "metrics", dataclasses.replace(self.metrics, step_times=auto))
        refs = tuple(
            (s.pos_enu, s.vel_enu, math.radians(s.yaw_deg), math.radians(s.yaw_rate_deg_s)) for s in self.steps
        )
        object.__setattr__(self, "_times", tuple(s.t for s in self.steps))
        object.__setattr__(self, "_refs", refs)

    # ----------------------------------------------------------------------------------------- API
    @property
    def control_dt(self) -> float:
        """Controller period [s]."""
        return 1.0 / self.control_rate_hz

    @property
    def plant_dt(self) -> float:
        """Plant integration step [s]."""
        return 1.0 / self.plant_rate_hz

    @property
    def plant_steps_per_tick(self) -> int:
        """Number of plant steps per controller tick (an integer by validation)."""
        return round(self.plant_rate_hz / self.control_rate_hz)

    def reference(self, t: float) -> Reference:
        """(pos_enu, vel_enu, yaw_rad, yaw_rate_rad_s) of the step active at ``t`` (piecewise constant).

        A step at ``t_k`` is active on ``[t_k, t_{k+1})``; times before 0 get the first step.
        """
        i = bisect.bisect_right(self._times, t) - 1
        return self._refs[i if i > 0 else 0]

    def reference_table(self) -> tuple[np.ndarray, np.ndarray]:
        """The steps as arrays for the compiled loops: start times (m,) [s] and rows (m, 8) of
        pos_enu [m], vel_enu [m/s], yaw [rad], yaw rate [rad/s], the values :meth:`reference` returns."""
        rows = np.array([(*p, *v, yaw, rate) for p, v, yaw, rate in self._refs], dtype=float).reshape(-1, 8)
        return np.array(self._times, dtype=float), rows

    @property
    def autopilot_loop_rate_hz(self) -> float:
        """The SITL autopilot's own loop rate [Hz]: ``autopilot_rate_hz``, or the control rate when the
        mission leaves it unset (so that a lockstep offboard answers every tick of the autopilot)."""
        return self.control_rate_hz if self.autopilot_rate_hz is None else self.autopilot_rate_hz

    @property
    def vehicle(self) -> VehicleConfig:
        """The vehicle this mission flies: its airframe, initial state, scenario, sensors, plant rate
        and the SITL autopilot's own loop rate (``autopilot_rate_hz``); what the SITL is configured
        by, apart from the references, control rate and metric windows that only the offboard and
        the metrics read."""
        sc = self.scenario
        return VehicleConfig(name=self.name, airframe=self.airframe, initial=self.initial,
                             plant_rate_hz=self.plant_rate_hz, loop_rate_hz=self.autopilot_loop_rate_hz,
                             inertia_scale=sc.inertia_scale, mass_scale=sc.mass_scale, motor_lag=sc.motor_lag,
                             disturbance=self.build_disturbance(), sensors=sc.sensors)

    def build_disturbance(self) -> Disturbance:
        """Sum of all scenario disturbances for this airframe (``Composite([])`` when there are none)."""
        return Composite([spec.build(self.airframe) for spec in self.scenario.disturbances])

    # ----------------------------------------------------------------------------------------- checks
    def _fail(self, key: str, expected: str, got: Any = dataclasses.MISSING) -> ConfigError:
        return ConfigError(self.source, key, expected, got)

    def _validate(self) -> None:
        """Cross-field checks (per-field types and ranges are enforced by the TOML schema)."""
        if not self.name.strip():
            raise self._fail("mission.name", "a non-empty string", self.name)
        if not (math.isfinite(self.duration) and 0.0 < self.duration <= TIME_LIMIT_S):
            raise self._fail("mission.duration", f"a number > 0 and <= {TIME_LIMIT_S:g} [s]", self.duration)
        for key in ("plant_rate_hz", "control_rate_hz", "autopilot_rate_hz"):
            rate = getattr(self, key)
            if rate is not None and not (math.isfinite(rate) and 0.0 < rate <= RATE_LIMIT_HZ):
                raise self._fail(f"mission.{key}", f"a number > 0 and <= {RATE_LIMIT_HZ:g} [Hz]", rate)
        for key in ("control_rate_hz", "autopilot_rate_hz"):
            if getattr(self, key) is not None:
                self._validate_tick_rate(key, getattr(self, key))
        self._validate_initial()
        self._validate_steps()
        self._validate_scenario()
        self._validate_metrics()

    def _validate_tick_rate(self, key: str, rate: float) -> None:
        """A loop rate that divides the plant rate (a whole number of plant steps per tick)."""
        ratio = self.plant_rate_hz / rate
        if not ratio <= 1e6:  # (a tiny rate: also infinite or NaN)
            raise self._fail(f"mission.{key}", "at most 1e6 plant steps per tick", rate)
        if ratio < 1.0 - 1e-9:
            raise self._fail(f"mission.{key}", f"<= plant_rate_hz ({self.plant_rate_hz} Hz)", rate)
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise self._fail(
                f"mission.{key}",
                f"a divisor of plant_rate_hz ({self.plant_rate_hz} Hz): an integer number of plant steps per tick",
                rate,
            )

    def _validate_initial(self) -> None:
        roll, pitch, _ = self.initial.euler_deg
        if not (abs(roll) < 90.0 and abs(pitch) < 90.0):
            raise self._fail("initial.euler_deg", "|roll| < 90 and |pitch| < 90 deg (ZYX Euler singularity)",
                             list(self.initial.euler_deg))
        if self.initial.rotor_omega is not None:
            lo, hi = self.airframe.omega_min, self.airframe.omega_max
            for i, om in enumerate(self.initial.rotor_omega):
                if not lo <= om <= hi:
                    raise self._fail(f"initial.rotor_omega[{i}]",
                                     f"within the airframe's rotor limits [{lo}, {hi}] rad/s", om)

    def _validate_steps(self) -> None:
        if not self.steps:
            raise self._fail("reference.step", "at least one [[reference.step]] table (the first at t = 0)")
        if self.steps[0].t != 0.0:
            raise self._fail("reference.step[0].t", "0.0 (the first step starts the run)", self.steps[0].t)
        for i, s in enumerate(self.steps):
            if i > 0 and not s.t > self.steps[i - 1].t:
                raise self._fail(f"reference.step[{i}].t",
                                 f"> the previous step's t ({self.steps[i - 1].t} s): strictly increasing", s.t)
            if not s.t < self.duration:
                raise self._fail(f"reference.step[{i}].t", f"< mission.duration ({self.duration} s)", s.t)

    def _validate_scenario(self) -> None:
        for k in self.scenario.inertia_scale_xyz:
            if not (math.isfinite(k) and 0.0 < k <= 10.0):
                raise self._fail("scenario.inertia_scale", "a number or 3 numbers in (0, 10]",
                                 self.scenario.inertia_scale)
        ms = self.scenario.mass_scale
        if not (isinstance(ms, (int, float)) and 0.0 < ms <= 10.0):
            raise self._fail("scenario.mass_scale", "a number in (0, 10]", ms)
        lag = self.scenario.motor_lag
        if not (math.isfinite(lag) and 0.0 <= lag <= 1.0):
            raise self._fail("scenario.motor_lag", "a number in [0, 1] [s]", lag)
        if 0.0 < lag < 0.5 * self.plant_dt:  # RK4 is unstable for h / lag > 2.785: the rotors would diverge
            raise self._fail("scenario.motor_lag", f"0 (ideal rotors) or at least half a plant step "
                             f"({0.5 * self.plant_dt:g} s at {self.plant_rate_hz:g} Hz)", lag)
        for i, spec in enumerate(self.scenario.disturbances):
            prefix = f"scenario.disturbance[{i}]"
            if not isinstance(spec, DisturbanceSpec):
                raise self._fail(prefix, "a DisturbanceSpec", spec)
            bad = spec.problem()
            if bad is not None:
                raise self._fail(f"{prefix}.{bad[0]}", bad[1], bad[2])
            if not spec.onset_time < self.duration:
                raise self._fail(f"{prefix}.onset", f"< mission.duration ({self.duration} s)", spec.onset_time)

    def _validate_metrics(self) -> None:
        m, dur = self.metrics, self.duration
        if not m.t_from < dur:
            raise self._fail("metrics.t_from", f"< mission.duration ({dur} s)", m.t_from)
        a, b = m.window
        if not (0.0 <= a < b <= dur):
            raise self._fail("metrics.window", f"[start, end] with 0 <= start < end <= duration ({dur} s)", [a, b])
        if not m.smooth_s <= dur:
            raise self._fail("metrics.smooth_s", f"<= mission.duration ({dur} s)", m.smooth_s)
        if m.step_times is not None:
            times = [s.t for s in self.steps]
            for i, ts in enumerate(m.step_times):
                if i > 0 and not ts > m.step_times[i - 1]:
                    raise self._fail(f"metrics.step_times[{i}]", "strictly increasing times", ts)
                if not any(abs(ts - tr) <= 1e-9 for tr in times[1:]):
                    raise self._fail(f"metrics.step_times[{i}]",
                                     f"the time of a reference step after t = 0 (one of {times[1:]})", ts)
