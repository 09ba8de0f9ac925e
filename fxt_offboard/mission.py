"""Mission files: one flight described in strict TOML (SPEC 12, 13, 2.3).

A mission fixes everything a run needs besides the controller: the piecewise-constant reference
steps, the initial state, the duration, the plant and control rates, the airframe, the scenario
(external disturbances, inertia mismatch, motor lag) and the windows the metrics are computed on.

Frames and units are the paper's (SPEC 1): inertial x, y, z with z **up** (ENU), body x forward,
y left, z up (FLU), SI throughout; angles are in degrees only where the key name ends in ``_deg``
(``_deg_s`` for rates). Layout::

    [mission]            name, description (optional), duration, plant_rate_hz, control_rate_hz, airframe
    [initial]            pos_enu, vel_enu, euler_deg, omega_flu, rotor_omega (all but pos_enu optional)
    [[reference.step]]   t, pos_enu, yaw_deg, vel_enu (optional), yaw_rate_deg_s (optional)
    [scenario]           inertia_scale, motor_lag
    [[scenario.disturbance]]   kind = paper_force | paper_moment | constant | step | sinusoid, ...
    [metrics]            t_from, window, step_times, settle_band, smooth_s

Every malformed file raises a single :class:`~fxt_offboard.config.ConfigError` naming the file,
the dotted key (``reference.step[2].t``, ``scenario.disturbance[0].kind``) and what was expected.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from fxt_offboard.config import ConfigError, check_keys, field, from_table, load_toml
from sitl.airframe import Airframe, bundled_airframes, load_airframe
from sitl.disturbances import (
    Composite,
    Constant,
    Disturbance,
    Sinusoid,
    Step,
    paper_force,
    paper_moment,
)

__all__ = [
    "Mission",
    "InitialState",
    "RefStep",
    "Scenario",
    "MetricWindows",
    "DisturbanceSpec",
    "PaperForceSpec",
    "PaperMomentSpec",
    "ConstantSpec",
    "StepSpec",
    "SinusoidSpec",
    "DISTURBANCE_KINDS",
    "load_mission",
    "bundled_missions",
    "missions_dir",
]

Vec3 = tuple[float, float, float]
Reference = tuple[Vec3, Vec3, float, float]

_POS_LIM = 1e4  # m
_VEL_LIM = 1e3  # m/s
_RATE_LIM = 1e5  # Hz
_TIME_LIM = 1e5  # s
_DIST_LIM = 1e4  # N, N m or rad/s^2
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_TIME_BASES = ("absolute", "onset")
_TARGETS = ("force", "moment")
_MOMENT_UNITS = ("newton_metre", "normalized")


# --------------------------------------------------------------------------------------------- parts
@dataclass(frozen=True)
class InitialState:
    """State at t = 0. ``rotor_omega = None`` starts the rotors at the airframe's hover speed."""

    pos_enu: Vec3 = field(unit="m", min=-_POS_LIM, max=_POS_LIM)
    vel_enu: Vec3 = field(_ZERO3, unit="m/s", min=-_VEL_LIM, max=_VEL_LIM)
    euler_deg: Vec3 = field(_ZERO3, unit="deg, roll pitch yaw (ZYX)", min=-180.0, max=180.0)
    omega_flu: Vec3 = field(_ZERO3, unit="rad/s, body p q r", min=-1e3, max=1e3)
    rotor_omega: tuple[float, float, float, float] | None = field(None, unit="rad/s", min=0.0, max=1e5)

    @property
    def euler_rad(self) -> Vec3:
        """Initial roll, pitch, yaw [rad]."""
        r, p, y = self.euler_deg
        return (math.radians(r), math.radians(p), math.radians(y))


@dataclass(frozen=True)
class RefStep:
    """A reference held from ``t`` until the next step (SPEC 12: piecewise constant)."""

    t: float = field(unit="s", min=0.0, max=_TIME_LIM)
    pos_enu: Vec3 = field(unit="m", min=-_POS_LIM, max=_POS_LIM)
    yaw_deg: float = field(unit="deg", min=-360.0, max=360.0)
    vel_enu: Vec3 = field(_ZERO3, unit="m/s", min=-_VEL_LIM, max=_VEL_LIM)
    yaw_rate_deg_s: float = field(0.0, unit="deg/s", min=-1e4, max=1e4)


# --------------------------------------------------------------------------------------------- disturbances
def _j0_scale(units: str | None, airframe: Airframe, v: Vec3) -> Vec3:
    """Moment vector in N m: ``normalized`` (rad/s^2) values are multiplied by the nominal J0."""
    if units == "normalized":
        j = airframe.inertia
        return (v[0] * j[0], v[1] * j[1], v[2] * j[2])
    return v


def _units_problem(target: str, units: str | None) -> tuple[str, str, Any] | None:
    if target == "force" and units is not None:
        return ("units", "no 'units' key for target = 'force' (forces are always N)", units)
    return None


@dataclass(frozen=True)
class DisturbanceSpec:
    """One ``[[scenario.disturbance]]`` table. Subclasses define the fields of each ``kind``."""

    def build(self, airframe: Airframe) -> Disturbance:
        """The disturbance model for ``airframe`` (normalized moments use its nominal inertia J0)."""
        raise NotImplementedError

    def problem(self) -> tuple[str, str, Any] | None:
        """Cross-field inconsistency as (key, expected, got), or None when the spec is valid."""
        return None

    @property
    def onset_time(self) -> float:
        """Time the disturbance switches on [s]."""
        return float(getattr(self, "onset", 0.0))


@dataclass(frozen=True)
class PaperForceSpec(DisturbanceSpec):
    """The (4.1) force H(t - onset) [cos(4 pi t + phase_x), sin(4 pi t + phase_y), sin(4 pi t)] N (SPEC 2.3)."""

    kind: str = dataclasses.field(default="paper_force", init=False)
    onset: float = field(15.0, unit="s", min=0.0, max=_TIME_LIM)
    phase_x_rad: float = field(2.0 * math.pi, unit="rad", min=-1e3, max=1e3)
    phase_y_rad: float = field(2.0 * math.pi, unit="rad", min=-1e3, max=1e3)
    time_base: str = field("absolute", choices=_TIME_BASES)

    def build(self, airframe: Airframe) -> Disturbance:
        return paper_force(self.onset, self.phase_x_rad, self.phase_y_rad, self.time_base)


@dataclass(frozen=True)
class PaperMomentSpec(DisturbanceSpec):
    """The (4.1) moment H(t - onset) [0.3 sin(pi t/3), 0.3 cos(pi t/3), 0.5 sin(pi t/3 + pi/3)].

    ``moment_mode = "normalized"`` (SPEC 2.3 / E16): rad/s^2 applied as J0 * d [N m];
    ``"literal"``: the numbers as N m (stress option).
    """

    kind: str = dataclasses.field(default="paper_moment", init=False)
    onset: float = field(10.0, unit="s", min=0.0, max=_TIME_LIM)
    moment_mode: str = field("normalized", choices=("normalized", "literal"))
    time_base: str = field("absolute", choices=_TIME_BASES)

    def build(self, airframe: Airframe) -> Disturbance:
        return paper_moment(airframe.inertia, self.onset, self.moment_mode, self.time_base)


@dataclass(frozen=True)
class ConstantSpec(DisturbanceSpec):
    """Always-on force [N, inertial] or moment [N m, body; or rad/s^2 with ``units = "normalized"``]."""

    kind: str = dataclasses.field(default="constant", init=False)
    target: str = field(choices=_TARGETS)
    value: Vec3 = field(unit="N | N m | rad/s^2", min=-_DIST_LIM, max=_DIST_LIM)
    units: str | None = field(None, choices=_MOMENT_UNITS, doc="moments only; default newton_metre")

    def build(self, airframe: Airframe) -> Disturbance:
        return Constant(self.target, _j0_scale(self.units, airframe, self.value))

    def problem(self) -> tuple[str, str, Any] | None:
        return _units_problem(self.target, self.units)


@dataclass(frozen=True)
class StepSpec(DisturbanceSpec):
    """``value`` applied for onset <= t < until (``until`` absent: stays on)."""

    kind: str = dataclasses.field(default="step", init=False)
    target: str = field(choices=_TARGETS)
    value: Vec3 = field(unit="N | N m | rad/s^2", min=-_DIST_LIM, max=_DIST_LIM)
    onset: float = field(unit="s", min=0.0, max=_TIME_LIM)
    until: float | None = field(None, unit="s", min=0.0, max=_TIME_LIM)
    units: str | None = field(None, choices=_MOMENT_UNITS, doc="moments only; default newton_metre")

    def build(self, airframe: Airframe) -> Disturbance:
        t_off = math.inf if self.until is None else self.until
        return Step(self.target, _j0_scale(self.units, airframe, self.value), self.onset, t_off)

    def problem(self) -> tuple[str, str, Any] | None:
        if self.until is not None and not self.until > self.onset:
            return ("until", f"> onset ({self.onset} s)", self.until)
        return _units_problem(self.target, self.units)


@dataclass(frozen=True)
class SinusoidSpec(DisturbanceSpec):
    """Per axis ``amplitude sin(2 pi freq_hz tau + phase_rad) + offset`` from ``onset`` on.

    ``tau = t`` (``time_base = "absolute"``) or ``t - onset`` (``"onset"``), as in SPEC 2.3 / E17.
    With ``units = "normalized"`` (moments only) amplitude and offset are rad/s^2, times J0.
    """

    kind: str = dataclasses.field(default="sinusoid", init=False)
    target: str = field(choices=_TARGETS)
    amplitude: Vec3 = field(unit="N | N m | rad/s^2", min=-_DIST_LIM, max=_DIST_LIM)
    freq_hz: Vec3 = field(unit="Hz", min=0.0, max=1e3)
    phase_rad: Vec3 = field(_ZERO3, unit="rad", min=-1e3, max=1e3)
    offset: Vec3 = field(_ZERO3, unit="N | N m | rad/s^2", min=-_DIST_LIM, max=_DIST_LIM)
    onset: float = field(0.0, unit="s", min=0.0, max=_TIME_LIM)
    time_base: str = field("absolute", choices=_TIME_BASES)
    units: str | None = field(None, choices=_MOMENT_UNITS, doc="moments only; default newton_metre")

    def build(self, airframe: Airframe) -> Disturbance:
        return Sinusoid(
            self.target,
            _j0_scale(self.units, airframe, self.amplitude),
            self.freq_hz,
            self.phase_rad,
            _j0_scale(self.units, airframe, self.offset),
            t_on=self.onset,
            time_base=self.time_base,
        )

    def problem(self) -> tuple[str, str, Any] | None:
        return _units_problem(self.target, self.units)


DISTURBANCE_KINDS: Mapping[str, type[DisturbanceSpec]] = MappingProxyType(
    {
        "paper_force": PaperForceSpec,
        "paper_moment": PaperMomentSpec,
        "constant": ConstantSpec,
        "step": StepSpec,
        "sinusoid": SinusoidSpec,
    }
)


# --------------------------------------------------------------------------------------------- scenario, metrics
@dataclass(frozen=True)
class Scenario:
    """Plant-side test conditions: J = inertia_scale * J0 (SPEC 2.1), motor lag [s], disturbances."""

    inertia_scale: float | Vec3 = 1.0
    motor_lag: float = 0.0
    disturbances: tuple[DisturbanceSpec, ...] = ()

    @property
    def inertia_scale_xyz(self) -> Vec3:
        """Per-axis inertia scale (a scalar applies to all three axes)."""
        k = self.inertia_scale
        if isinstance(k, (int, float)):
            return (float(k), float(k), float(k))
        return (float(k[0]), float(k[1]), float(k[2]))


@dataclass(frozen=True)
class _ScenarioScalarK:
    """TOML schema of [scenario] with a scalar inertia scale."""

    inertia_scale: float = field(1.0, gt=0.0, max=10.0)
    motor_lag: float = field(0.0, unit="s", min=0.0, max=1.0)


@dataclass(frozen=True)
class _ScenarioVectorK:
    """TOML schema of [scenario] with a per-axis inertia scale."""

    inertia_scale: Vec3 = field(gt=0.0, max=10.0)
    motor_lag: float = field(0.0, unit="s", min=0.0, max=1.0)


@dataclass(frozen=True)
class MetricWindows:
    """Where the SPEC 13 metrics are evaluated.

    ``t_from``: start of the whole-run metrics [s]; ``window``: disturbance-rejection window [s];
    ``step_times``: reference steps whose overshoot/settling is reported (None = every step after
    ``t_from``, resolved by :class:`Mission`); ``settle_band``: settling band as a fraction of the step
    size; ``smooth_s``: centred moving-average width applied before the settling test [s].
    """

    t_from: float = field(2.0, unit="s", min=0.0, max=_TIME_LIM)
    window: tuple[float, float] = field((20.0, 40.0), unit="s", min=0.0, max=_TIME_LIM)
    step_times: tuple[float, ...] | None = field(None, unit="s", min=0.0, max=_TIME_LIM)
    settle_band: float = field(0.02, gt=0.0, max=1.0)
    smooth_s: float = field(0.5, unit="s", min=0.0, max=_TIME_LIM)


@dataclass(frozen=True)
class _MissionHeader:
    """TOML schema of the [mission] table."""

    name: str = field(doc="mission name")
    duration: float = field(unit="s", gt=0.0, max=_TIME_LIM)
    plant_rate_hz: float = field(unit="Hz", gt=0.0, max=_RATE_LIM)
    control_rate_hz: float = field(unit="Hz", gt=0.0, max=_RATE_LIM)
    airframe: str = field(doc="bundled airframe name or .toml path relative to the mission file")
    description: str = field("", doc="free text")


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
    description: str = ""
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
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise self._fail("mission.duration", "a finite number > 0 [s]", self.duration)
        for key in ("plant_rate_hz", "control_rate_hz"):
            rate = getattr(self, key)
            if not (math.isfinite(rate) and rate > 0.0):
                raise self._fail(f"mission.{key}", "a finite number > 0 [Hz]", rate)
        ratio = self.plant_rate_hz / self.control_rate_hz
        if ratio < 1.0 - 1e-9:
            raise self._fail(
                "mission.control_rate_hz", f"<= plant_rate_hz ({self.plant_rate_hz} Hz)", self.control_rate_hz
            )
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise self._fail(
                "mission.control_rate_hz",
                f"a divisor of plant_rate_hz ({self.plant_rate_hz} Hz): an integer number of plant steps per tick",
                self.control_rate_hz,
            )
        self._validate_initial()
        self._validate_steps()
        self._validate_scenario()
        self._validate_metrics()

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
        lag = self.scenario.motor_lag
        if not (math.isfinite(lag) and 0.0 <= lag <= 1.0):
            raise self._fail("scenario.motor_lag", "a number in [0, 1] [s]", lag)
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


# --------------------------------------------------------------------------------------------- loading
_TOP_KEYS = frozenset({"mission", "initial", "reference", "scenario", "metrics"})


def missions_dir() -> Path:
    """The folder of the missions shipped with the repository (``<repo>/missions``)."""
    return Path(__file__).resolve().parent.parent / "missions"


def bundled_missions() -> list[str]:
    """Names of the shipped missions (empty when the repository's missions folder is absent)."""
    d = missions_dir()
    return sorted(p.stem for p in d.glob("*.toml")) if d.is_dir() else []


def _resolve_mission_path(path: str | Path) -> Path:
    p = Path(path)
    if not p.exists() and p.suffix == "" and p.parent == Path(".") and str(p) in bundled_missions():
        return missions_dir() / f"{p}.toml"
    return p


def _require_table(doc: Mapping[str, Any], key: str, source: str) -> Mapping[str, Any]:
    if key not in doc:
        raise ConfigError(source, key, f"a [{key}] table", "missing key")
    v = doc[key]
    if not isinstance(v, Mapping):
        raise ConfigError(source, key, f"a [{key}] table", v)
    return v


def _array_of_tables(v: Any, source: str, key: str) -> list[Mapping[str, Any]]:
    if not isinstance(v, list) or not all(isinstance(x, Mapping) for x in v):
        raise ConfigError(source, key, f"an array of tables ([[{key}]])", v)
    return v


def _load_airframe(ref: str, base_dir: Path, source: str) -> Airframe:
    key = "mission.airframe"
    if not ref.endswith(".toml"):
        if ref not in bundled_airframes():
            raise ConfigError(source, key, f"a bundled airframe {bundled_airframes()} or a .toml path", ref)
        return load_airframe(ref)
    path = Path(ref)
    if not path.is_absolute():
        path = base_dir / path
    if not path.is_file():
        raise ConfigError(source, key, "an existing airframe .toml file (relative to the mission file)", ref)
    try:
        return load_airframe(path)
    except ConfigError as exc:
        raise ConfigError(source, key, f"a valid airframe file ({exc})") from None


def _load_steps(doc: Mapping[str, Any], source: str) -> tuple[RefStep, ...]:
    ref = _require_table(doc, "reference", source)
    check_keys(ref, {"step"}, source, "reference")
    if "step" not in ref:
        raise ConfigError(source, "reference.step", "at least one [[reference.step]] table", "missing key")
    tables = _array_of_tables(ref["step"], source, "reference.step")
    return tuple(from_table(RefStep, t, source, f"reference.step[{i}]") for i, t in enumerate(tables))


def _load_disturbance(table: Mapping[str, Any], source: str, prefix: str) -> DisturbanceSpec:
    kinds = sorted(DISTURBANCE_KINDS)
    if "kind" not in table:
        raise ConfigError(source, f"{prefix}.kind", f"one of {kinds}", "missing key")
    kind = table["kind"]
    if not isinstance(kind, str) or kind not in DISTURBANCE_KINDS:
        raise ConfigError(source, f"{prefix}.kind", f"one of {kinds}", kind)
    cls = DISTURBANCE_KINDS[kind]
    allowed = {f.name for f in dataclasses.fields(cls) if f.init} | {"kind"}
    check_keys(table, allowed, source, prefix)
    return from_table(cls, {k: v for k, v in table.items() if k != "kind"}, source, prefix)


def _load_scenario(doc: Mapping[str, Any], source: str) -> Scenario:
    if "scenario" not in doc:
        return Scenario()
    sc = _require_table(doc, "scenario", source)
    check_keys(sc, {"inertia_scale", "motor_lag", "disturbance"}, source, "scenario")
    scalars = {k: v for k, v in sc.items() if k != "disturbance"}
    k = scalars.get("inertia_scale", 1.0)
    if isinstance(k, list):
        parsed: _ScenarioScalarK | _ScenarioVectorK = from_table(_ScenarioVectorK, scalars, source, "scenario")
    elif isinstance(k, (int, float)) and not isinstance(k, bool):
        parsed = from_table(_ScenarioScalarK, scalars, source, "scenario")
    else:
        raise ConfigError(source, "scenario.inertia_scale", "a number or an array of 3 numbers in (0, 10]", k)
    tables = _array_of_tables(sc.get("disturbance", []), source, "scenario.disturbance")
    specs = tuple(_load_disturbance(t, source, f"scenario.disturbance[{i}]") for i, t in enumerate(tables))
    return Scenario(inertia_scale=parsed.inertia_scale, motor_lag=parsed.motor_lag, disturbances=specs)


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission file.

    ``path`` is a TOML file, or the bare name of a shipped mission (``"paper_steps"``, see
    :func:`bundled_missions`). Raises :class:`ConfigError` naming the file, the dotted key and the
    expectation for every malformed case.
    """
    p = _resolve_mission_path(path)
    source = str(p)
    doc = load_toml(p)
    check_keys(doc, _TOP_KEYS, source, "")
    header = from_table(_MissionHeader, _require_table(doc, "mission", source), source, "mission")
    airframe = _load_airframe(header.airframe, p.resolve().parent, source)
    initial = from_table(InitialState, _require_table(doc, "initial", source), source, "initial")
    steps = _load_steps(doc, source)
    scenario = _load_scenario(doc, source)
    metrics = MetricWindows()
    if "metrics" in doc:
        metrics = from_table(MetricWindows, _require_table(doc, "metrics", source), source, "metrics")
    return Mission(
        name=header.name,
        source=source,
        duration=header.duration,
        plant_rate_hz=header.plant_rate_hz,
        control_rate_hz=header.control_rate_hz,
        airframe=airframe,
        initial=initial,
        steps=steps,
        scenario=scenario,
        metrics=metrics,
        description=header.description,
    )
