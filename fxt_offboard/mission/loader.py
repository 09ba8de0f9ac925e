"""Loading mission files: strict TOML into a validated :class:`~fxt_offboard.mission.mission.Mission`;
every malformed case is one :class:`~fxt_offboard.base.config.ConfigError` naming the file, the
dotted key and what was expected."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fxt_offboard.base.airframe import Airframe, airframe_path, bundled_airframes, load_airframe
from fxt_offboard.base.config import ConfigError, check_keys, field, from_table, load_toml, not_found
from fxt_offboard.mission.disturbance_specs import DISTURBANCE_KINDS, DisturbanceSpec
from fxt_offboard.mission.limits import MAX_STEPS, RATE_LIMIT_HZ, TIME_LIMIT_S
from fxt_offboard.mission.loss import LossLimits
from fxt_offboard.mission.mission import InitialState, MetricWindows, Mission, RefStep, Scenario, Sensors

__all__ = ["load_mission", "bundled_missions", "missions_dir", "mission_files"]

Vec3 = tuple[float, float, float]


# --------------------------------------------------------------------------------------------- TOML schemas
@dataclass(frozen=True)
class _ScenarioScalarK:
    """TOML schema of [scenario] with a scalar inertia scale."""

    inertia_scale: float = field(1.0, gt=0.0, max=10.0)
    motor_lag: float = field(0.0, unit="s", min=0.0, max=1.0)
    mass_scale: float = field(1.0, gt=0.0, max=10.0)


@dataclass(frozen=True)
class _ScenarioVectorK:
    """TOML schema of [scenario] with a per-axis inertia scale."""

    inertia_scale: Vec3 = field(gt=0.0, max=10.0)
    motor_lag: float = field(0.0, unit="s", min=0.0, max=1.0)
    mass_scale: float = field(1.0, gt=0.0, max=10.0)


@dataclass(frozen=True)
class _MissionHeader:
    """TOML schema of the [mission] table."""

    name: str = field(doc="mission name")
    duration: float = field(unit="s", gt=0.0, max=TIME_LIMIT_S)
    plant_rate_hz: float = field(unit="Hz", gt=0.0, max=RATE_LIMIT_HZ)
    control_rate_hz: float = field(unit="Hz", gt=0.0, max=RATE_LIMIT_HZ)
    airframe: str = field(doc="bundled airframe name or .toml path relative to the mission file")
    description: str = field("", doc="free text")
    autopilot_rate_hz: float | None = field(None, unit="Hz", gt=0.0, max=RATE_LIMIT_HZ,
                                            doc="the SITL autopilot's own loop rate (unset: the control rate)")



_TOP_KEYS = frozenset({"mission", "initial", "reference", "scenario", "metrics", "outcome"})


def missions_dir() -> Path:
    """The folder of the missions installed with the package (``fxt_offboard/missions``; a checkout's
    ``missions/`` links to it)."""
    return Path(__file__).resolve().parents[1] / "missions"


def bundled_missions() -> list[str]:
    """Names of the bundled missions."""
    d = missions_dir()
    return sorted(p.stem for p in d.glob("*.toml")) if d.is_dir() else []


def _resolve_mission_path(path: str | os.PathLike[str]) -> Path:
    """A mission file's path, or the bundled file of a mission name; a name that is neither raises a
    ConfigError listing the bundled missions (and the closest of them)."""
    p = Path(path)
    if p.exists() or p.parent != Path("."):
        return p
    names = bundled_missions()
    if p.suffix == "" and str(p) in names:
        return missions_dir() / f"{p}.toml"
    if p.suffix in ("", ".toml"):
        raise not_found("mission", str(p), names)
    return p


def mission_files(path: str | os.PathLike[str]) -> tuple[Path, ...]:
    """The files a mission flies from: its own and its airframe's (what a digest of the mission must
    cover: an edit of either changes the flight). The mission is read, not validated; one that does
    not name a readable airframe gives its own file only (loading it names the problem)."""
    p = _resolve_mission_path(path)
    try:
        header = load_toml(p).get("mission")
        ref = header.get("airframe") if isinstance(header, Mapping) else None
        if not isinstance(ref, str):
            return (p,)
        frame = _airframe_file(ref, p.parent)
    except ConfigError:
        return (p,)
    return (p, frame) if frame.is_file() else (p,)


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


def _airframe_file(ref: str, base_dir: Path) -> Path:
    """The file a mission's ``airframe`` names: a bundled one, or a .toml path relative to the
    mission's folder (``base_dir``)."""
    if not ref.endswith(".toml"):
        return airframe_path(ref)
    path = Path(ref)
    return path if path.is_absolute() else base_dir / path


def _load_airframe(ref: str, base_dir: Path, source: str) -> Airframe:
    key = "mission.airframe"
    if not ref.endswith(".toml"):
        if ref not in bundled_airframes():
            raise ConfigError(source, key, f"a bundled airframe {bundled_airframes()} or a .toml path", ref)
        return load_airframe(ref)
    path = _airframe_file(ref, base_dir)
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
    if len(tables) > MAX_STEPS:
        raise ConfigError(source, "reference.step", f"at most {MAX_STEPS:,} steps", f"{len(tables):,} steps")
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
    check_keys(sc, {"inertia_scale", "mass_scale", "motor_lag", "disturbance", "sensors"}, source, "scenario")
    scalars = {k: v for k, v in sc.items() if k not in ("disturbance", "sensors")}
    sensors = from_table(Sensors, sc["sensors"], source, "scenario.sensors") if "sensors" in sc else Sensors()
    k = scalars.get("inertia_scale", 1.0)
    if isinstance(k, list):
        parsed: _ScenarioScalarK | _ScenarioVectorK = from_table(_ScenarioVectorK, scalars, source, "scenario")
    elif isinstance(k, (int, float)) and not isinstance(k, bool):
        parsed = from_table(_ScenarioScalarK, scalars, source, "scenario")
    else:
        raise ConfigError(source, "scenario.inertia_scale", "a number or an array of 3 numbers in (0, 10]", k)
    tables = _array_of_tables(sc.get("disturbance", []), source, "scenario.disturbance")
    specs = tuple(_load_disturbance(t, source, f"scenario.disturbance[{i}]") for i, t in enumerate(tables))
    return Scenario(inertia_scale=parsed.inertia_scale, motor_lag=parsed.motor_lag, mass_scale=parsed.mass_scale,
                    disturbances=specs, sensors=sensors)


def load_mission(path: str | os.PathLike[str]) -> Mission:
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
    outcome = LossLimits()
    if "outcome" in doc:
        outcome = from_table(LossLimits, _require_table(doc, "outcome", source), source, "outcome")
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
        outcome=outcome,
        description=header.description,
        autopilot_rate_hz=header.autopilot_rate_hz,
    )
