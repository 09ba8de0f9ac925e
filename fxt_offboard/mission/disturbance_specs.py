"""The ``[[scenario.disturbance]]`` tables of a mission: one frozen dataclass per ``kind``, each
building the plant's disturbance model (docs/design.md §2.3)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from fxt_offboard.base.airframe import Airframe
from fxt_offboard.base.config import field
from fxt_offboard.mission.limits import TIME_LIMIT_S
from fxt_offboard.plant.disturbances import Constant, Disturbance, Sinusoid, Step, paper_force, paper_moment

__all__ = [
    "DisturbanceSpec",
    "PaperForceSpec",
    "PaperMomentSpec",
    "ConstantSpec",
    "StepSpec",
    "SinusoidSpec",
    "DISTURBANCE_KINDS",
]

Vec3 = tuple[float, float, float]

_DIST_LIM = 1e4  # N, N m or rad/s^2
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_TIME_BASES = ("absolute", "onset")
_TARGETS = ("force", "moment")
_MOMENT_UNITS = ("newton_metre", "normalized")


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
    """The (4.1) force H(t - onset) [cos(4 pi t + phase_x), sin(4 pi t + phase_y), sin(4 pi t)] N,
    times ``scale``, at ``freq_scale`` times the printed 2 Hz.

    See docs/design.md §2.3.
    """

    kind: str = dataclasses.field(default="paper_force", init=False)
    onset: float = field(15.0, unit="s", min=0.0, max=TIME_LIMIT_S)
    phase_x_rad: float = field(2.0 * math.pi, unit="rad", min=-1e3, max=1e3)
    phase_y_rad: float = field(2.0 * math.pi, unit="rad", min=-1e3, max=1e3)
    time_base: str = field("absolute", choices=_TIME_BASES)
    scale: float = field(1.0, doc="amplitude factor", min=0.0, max=100.0)
    freq_scale: float = field(1.0, doc="frequency factor", min=0.0, max=100.0)

    def build(self, airframe: Airframe) -> Disturbance:
        return paper_force(self.onset, self.phase_x_rad, self.phase_y_rad, self.time_base, self.scale,
                           self.freq_scale)


@dataclass(frozen=True)
class PaperMomentSpec(DisturbanceSpec):
    """The (4.1) moment H(t - onset) [0.3 sin(pi t/3), 0.3 cos(pi t/3), 0.5 sin(pi t/3 + pi/3)],
    times ``scale``, at ``freq_scale`` times the printed frequency.

    ``moment_mode = "normalized"`` (docs/design.md §2.3, deviation D16): rad/s^2 applied as J0 * d [N m];
    ``"literal"``: the numbers as N m (stress option).
    """

    kind: str = dataclasses.field(default="paper_moment", init=False)
    onset: float = field(10.0, unit="s", min=0.0, max=TIME_LIMIT_S)
    moment_mode: str = field("normalized", choices=("normalized", "literal"))
    time_base: str = field("absolute", choices=_TIME_BASES)
    scale: float = field(1.0, doc="amplitude factor", min=0.0, max=100.0)
    freq_scale: float = field(1.0, doc="frequency factor", min=0.0, max=100.0)

    def build(self, airframe: Airframe) -> Disturbance:
        return paper_moment(airframe.inertia, self.onset, self.moment_mode, self.time_base, self.scale,
                            self.freq_scale)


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
    onset: float = field(unit="s", min=0.0, max=TIME_LIMIT_S)
    until: float | None = field(None, unit="s", min=0.0, max=TIME_LIMIT_S)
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

    ``tau = t`` (``time_base = "absolute"``) or ``t - onset`` (``"onset"``), as in docs/design.md
    §2.3 and deviation D17.
    With ``units = "normalized"`` (moments only) amplitude and offset are rad/s^2, times J0.
    """

    kind: str = dataclasses.field(default="sinusoid", init=False)
    target: str = field(choices=_TARGETS)
    amplitude: Vec3 = field(unit="N | N m | rad/s^2", min=-_DIST_LIM, max=_DIST_LIM)
    freq_hz: Vec3 = field(unit="Hz", min=0.0, max=1e3)
    phase_rad: Vec3 = field(_ZERO3, unit="rad", min=-1e3, max=1e3)
    offset: Vec3 = field(_ZERO3, unit="N | N m | rad/s^2", min=-_DIST_LIM, max=_DIST_LIM)
    onset: float = field(0.0, unit="s", min=0.0, max=TIME_LIMIT_S)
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
