"""Campaign files: a base mission, the controllers and profiles, and a sampling plan, loaded strictly
from TOML (every error names the file, the dotted key and what was expected), and the plan expanded
into runs (docs/campaigns.md).

```toml
[campaign]
name = "robustness"
mission = "paper_steps"                 # a bundled name or a .toml path (relative to this file)
controllers = ["afxtdobc", "esobc", "ftbc", "bc"]
profiles = ["recommended"]              # bundled names or .toml paths
seed = 1                                # every sampled value and noise seed derives from it
samples = 500                           # random draws of the [[campaign.sample]] keys per grid point
batch_size = 16                         # runs per task sent to a worker
noise_seed = "per_run"                  # or "fixed": scenario.sensors.seed as in the mission

[[campaign.grid]]                       # every combination of the grids (a cartesian product)
key = "mission.scenario.disturbances[1].freq_scale"
values = [0.5, 1.0, 2.0]                # or logspace / linspace = [lo, hi, n]; with directions = [[x, y, z], ...]
                                        # each magnitude times each unit direction (plus base = [x, y, z])

[[campaign.sample]]                     # one draw per run and key
key = "mission.scenario.mass_scale"
dist = "uniform"                        # uniform, normal (mean, std), loguniform, choice (values)
low = 0.8
high = 1.2
size = 1                                # 3: a vector of independent draws (per-axis inertia)
```

The keys are those of :meth:`fxt_offboard.analysis.batch.Run.varied` (``mission.*`` and
``profile.*``, checked by the mission and profile schemas). A scenario (grid point and draw) is the
same for every controller and profile, so they are compared on the same flights.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from fxt_offboard import __version__
from fxt_offboard.base.config import (
    ConfigError,
    check_keys,
    field,
    from_table,
    load_toml,
    not_found,
    replaced,
    split_keys,
)
from fxt_offboard.control.controllers import CONTROLLERS
from fxt_offboard.control.gains import load_profile, profile_path
from fxt_offboard.mission.loader import load_mission, mission_files, missions_dir

__all__ = ["Campaign", "GridAxis", "SampleAxis", "RunSpec", "load_campaign", "expand", "campaigns_dir",
           "bundled_campaigns", "DISTRIBUTIONS"]

DISTRIBUTIONS = ("uniform", "normal", "loguniform", "choice")
_MAX_RUNS = 1_000_000
_T = TypeVar("_T")


@dataclass(frozen=True)
class GridAxis:
    """One ``[[campaign.grid]]``: the values a key takes, all of them (``values``: as the key takes
    them, numbers, strings or arrays)."""

    key: str | None = field(None, doc="dotted key of the run (mission.* or profile.*)")
    keys: tuple[str, ...] | None = field(None, doc="several keys moving together: each value a row of one per key "
                                                   "(values), or the same number times each of factors")
    factors: tuple[float, ...] | None = field(None, doc="with keys and logspace/linspace: the per-key multipliers")
    logspace: tuple[float, float, int] | None = field(None, doc="[lo, hi, n]: n values log-spaced")
    linspace: tuple[float, float, int] | None = field(None, doc="[lo, hi, n]: n values evenly spaced")
    directions: tuple[tuple[float, float, float], ...] | None = field(None, doc="unit directions times each magnitude")
    base: tuple[float, float, float] | None = field(None, doc="added to each direction-times-magnitude vector")
    values: tuple | None = None  # read by _axis, not by the schema


@dataclass(frozen=True)
class SampleAxis:
    """One ``[[campaign.sample]]``: a seeded distribution a key is drawn from, once per run."""

    key: str = field(doc="dotted key of the run (mission.* or profile.*)")
    dist: str = field(choices=DISTRIBUTIONS)
    low: float | None = field(None)
    high: float | None = field(None)
    mean: float | None = field(None)
    std: float | None = field(None, min=0.0)
    size: int = field(1, doc="1: a number; n: a vector of n independent draws", min=1, max=16)
    values: tuple | None = None  # choice: the values to choose from (read by _axis)


@dataclass(frozen=True)
class _Header:
    name: str = field(doc="campaign name")
    mission: str = field(doc="bundled mission name or .toml path relative to the campaign file")
    controllers: tuple[str, ...] = field(doc="controller names")
    profiles: tuple[str, ...] = field(("recommended",), doc="profile names or .toml paths")
    seed: int = field(0, min=0, max=2 ** 63 - 1)
    samples: int = field(1, doc="draws per grid point", min=1, max=_MAX_RUNS)
    batch_size: int = field(16, doc="runs per task", min=1, max=4096)
    noise_seed: str = field("per_run", choices=("per_run", "fixed"))
    description: str = field("")


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file."""

    name: str
    source: str
    mission: str  # resolved: a bundled name or an absolute path
    controllers: tuple[str, ...]
    profiles: tuple[str, ...]  # resolved likewise
    seed: int
    samples: int
    batch_size: int
    noise_seed: str
    grid: tuple[GridAxis, ...]
    sample: tuple[SampleAxis, ...]
    description: str = ""
    text: str = ""  # the file as read (its hash identifies a campaign's results)

    @property
    def digest(self) -> str:
        """SHA-256 of the campaign's meaning: what ``--resume`` checks. The package's version, the
        file's text, then every file a run reads by its content (the mission, its airframe and each
        profile, bundled or not: where the folder holding them lies does not change what they fly,
        an edit of any does); an input that names no file (a profile that does not exist) by its
        name."""
        parts = [f"fxt-offboard {__version__}", self.text]
        for path in mission_files(self.mission):
            parts.append(_content(path, self.mission))
        for prof in self.profiles:
            try:
                parts.append(_content(profile_path(prof), prof))
            except ConfigError:
                parts.append(prof)
        return hashlib.sha256(json.dumps(parts).encode()).hexdigest()


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: its index, scenario index (shared by the controllers and profiles
    flying it), controller, profile and the dotted-key values it sets."""

    index: int
    scenario: int
    controller: str
    profile: str
    values: tuple[tuple[str, Any], ...]

    @property
    def overrides(self) -> dict[str, Any]:
        return dict(self.values)


def _content(path: Path, name: str) -> str:
    """A file's SHA-256 (its name, when it cannot be read)."""
    try:
        return f"sha256:{hashlib.sha256(path.read_bytes()).hexdigest()}"
    except OSError:
        return name


def campaigns_dir() -> Path:
    """The folder of the bundled campaigns (``fxt_offboard/missions/campaigns``)."""
    return missions_dir() / "campaigns"


def bundled_campaigns() -> list[str]:
    """Names of the bundled campaigns."""
    d = campaigns_dir()
    return sorted(f.stem for f in d.glob("*.toml")) if d.is_dir() else []


def _resolve(ref: str, base: Path) -> str:
    if ref.endswith(".toml"):
        p = Path(ref)
        return str(p if p.is_absolute() else (base / p).resolve())
    return ref


def _axis(cls, table: Mapping[str, Any], source: str, prefix: str):
    """A grid or sample table: the schema's keys strictly, ``values`` as given (a non-empty array of
    numbers, strings, booleans or arrays of numbers: the run's key checks them)."""
    rest = {k: v for k, v in table.items() if k != "values"}
    ax = from_table(cls, rest, source, prefix)
    if "values" not in table:
        return ax
    vals = table["values"]
    ok = isinstance(vals, list) and vals and all(
        isinstance(v, (int, float, str, bool)) or (isinstance(v, list) and all(isinstance(x, (int, float)) for x in v))
        for v in vals)
    if not ok:
        raise ConfigError(source, f"{prefix}.values", "a non-empty array of numbers, strings or arrays of numbers",
                          vals)
    return dataclasses.replace(ax, values=tuple(vals))


def _grid_values(ax: GridAxis, source: str, key: str) -> list:
    forms = [f for f in ("values", "logspace", "linspace") if getattr(ax, f) is not None]
    if len(forms) != 1:
        raise ConfigError(source, key, "exactly one of values, logspace, linspace", forms or "none")
    vals: list[Any]
    if ax.values is not None:
        vals = list(ax.values)
        if not vals:
            raise ConfigError(source, f"{key}.values", "at least one value", vals)
    else:
        lo, hi, n = getattr(ax, forms[0])
        if not (n >= 1 and lo < hi if n > 1 else n >= 1) or (forms[0] == "logspace" and not lo > 0.0):
            raise ConfigError(source, f"{key}.{forms[0]}", "[lo, hi, n] with lo < hi, n >= 1 (lo > 0 for logspace)",
                              [lo, hi, n])
        vals = (np.geomspace(lo, hi, int(n)) if forms[0] == "logspace" else np.linspace(lo, hi, int(n))).tolist()
    if ax.directions is not None:
        base = ax.base or (0.0, 0.0, 0.0)
        out: list[Any] = []
        for d in ax.directions:
            norm = math.sqrt(sum(c * c for c in d))
            if not norm > 0.0:
                raise ConfigError(source, f"{key}.directions", "non-zero directions", d)
            for mag in vals:
                if isinstance(mag, (list, tuple)):
                    raise ConfigError(source, f"{key}.values", "magnitudes (numbers) with directions", mag)
                out.append([base[i] + mag * d[i] / norm for i in range(3)])
        vals = out
    elif ax.base is not None:
        raise ConfigError(source, f"{key}.base", "base only with directions", ax.base)
    if ax.keys is not None:
        n = len(ax.keys)
        if ax.factors is not None:
            if len(ax.factors) != n or ax.values is not None:
                raise ConfigError(source, f"{key}.factors", f"{n} numbers (one per key), with logspace or linspace",
                                  ax.factors)
            vals = [tuple(v * f for f in ax.factors) for v in vals]
        elif not all(isinstance(v, list) and len(v) == n for v in vals):
            raise ConfigError(source, f"{key}.values", f"rows of {n} values (one per key) or factors", vals)
        else:
            vals = [tuple(v) for v in vals]
    return vals


def axis_keys(ax) -> tuple[str, ...]:
    """The key or keys an axis sets."""
    return ax.keys if getattr(ax, "keys", None) is not None else (ax.key,)


def _check_sample(ax: SampleAxis, source: str, key: str) -> None:
    need = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "normal": ("mean", "std"),
            "choice": ("values",)}[ax.dist]
    for name in need:
        if getattr(ax, name) is None:
            raise ConfigError(source, f"{key}.{name}", f"a value (dist = {ax.dist!r} needs {', '.join(need)})",
                              "missing key")
    low, high = ax.low, ax.high
    if ax.dist in ("uniform", "loguniform") and low is not None and high is not None and not low < high:
        raise ConfigError(source, f"{key}.high", f"> low ({low})", high)
    if ax.dist == "uniform" and low is not None and high is not None and not math.isfinite(high - low):
        raise ConfigError(source, f"{key}.high", "a range high - low that is a finite number", high)
    if ax.dist == "loguniform" and low is not None and not low > 0.0:
        raise ConfigError(source, f"{key}.low", "> 0 for loguniform", low)
    if ax.dist == "choice" and not ax.values:
        raise ConfigError(source, f"{key}.values", "at least one value", ax.values)


def load_campaign(path: str | Path) -> Campaign:
    """Load and validate a campaign file (a path, or the name of a bundled one)."""
    p = Path(path)
    if not p.exists() and p.parent == Path(".") and p.suffix in ("", ".toml"):
        if p.suffix == "" and (campaigns_dir() / f"{p}.toml").is_file():
            p = campaigns_dir() / f"{p}.toml"
        else:
            raise not_found("campaign", str(p), bundled_campaigns())
    source = str(p)
    doc = load_toml(p)
    if "campaign" not in doc and "mission" in doc:
        raise ConfigError(source, "", "a campaign file (a [campaign] table)", "a mission file",
                          hint="fly it with fxt simulate, or name it in a campaign's mission key")
    check_keys(doc, {"campaign"}, source, "")
    top = doc.get("campaign")
    if not isinstance(top, Mapping):
        raise ConfigError(source, "campaign", "a [campaign] table", top if top is not None else "missing key")
    header = from_table(_Header, {k: v for k, v in top.items() if k not in ("grid", "sample")}, source, "campaign")
    check_keys(top, set(_Header.__dataclass_fields__) | {"grid", "sample"}, source, "campaign")
    grids: list[GridAxis] = []
    samples: list[SampleAxis] = []
    seen: dict[str, str] = {}
    for kind, cls, out in (("grid", GridAxis, grids), ("sample", SampleAxis, samples)):
        tables = top.get(kind, [])
        if not isinstance(tables, list) or not all(isinstance(t, Mapping) for t in tables):
            raise ConfigError(source, f"campaign.{kind}", f"an array of tables ([[campaign.{kind}]])", tables)
        for i, t in enumerate(tables):
            prefix = f"campaign.{kind}[{i}]"
            ax = _axis(cls, t, source, prefix)
            if (getattr(ax, "keys", None) is None) == (ax.key is None):
                raise ConfigError(source, f"{prefix}.key", "a key (or, in a grid, keys)", "both or neither")
            for k in axis_keys(ax):
                if not k.startswith(("mission.", "profile.")):
                    raise ConfigError(source, f"{prefix}.key", "a key under 'mission.' or 'profile.'", k)
                if k in seen:
                    raise ConfigError(source, f"{prefix}.key", f"a key not already set by {seen[k]}", k)
                seen[k] = prefix
            out.append(ax)
    for i, ax in enumerate(grids):
        _grid_values(ax, source, f"campaign.grid[{i}]")  # (raises on a malformed grid)
    for i, ax in enumerate(samples):
        _check_sample(ax, source, f"campaign.sample[{i}]")
    unknown = [c for c in header.controllers if c.lower() not in CONTROLLERS and ":" not in c]
    if unknown or not header.controllers:
        raise ConfigError(source, "campaign.controllers", f"names from {list(CONTROLLERS)} (or module:attr)",
                          unknown or [])
    base = p.resolve().parent
    camp = Campaign(header.name, source, _resolve(header.mission, base), tuple(header.controllers),
                    tuple(_resolve(pr, base) for pr in header.profiles), header.seed, header.samples,
                    header.batch_size, header.noise_seed, tuple(grids), tuple(samples), header.description,
                    p.read_text(encoding="utf-8"))
    n = n_runs(camp)
    if n > _MAX_RUNS:
        raise ConfigError(source, "campaign", f"at most {_MAX_RUNS} runs", n)
    _check_ends(camp)
    return camp


def _ends(camp: Campaign) -> list[dict[str, Any]]:
    """The campaign's two corners: every axis at its first value (grid), low (uniform and loguniform),
    mean (normal) or first choice, then every axis at its last, high, mean or last choice."""
    corners: list[dict[str, Any]] = [{}, {}]
    for i, ax in enumerate(camp.grid):
        vals = _grid_values(ax, camp.source, f"campaign.grid[{i}]")
        for corner, v in zip(corners, (vals[0], vals[-1])):
            corner.update(zip(ax.keys, v) if ax.keys is not None else ((axis_keys(ax)[0], v),))
    for sx in camp.sample:
        if sx.dist == "choice":
            choices = _given(sx.values, sx, "values")
            pair: tuple[Any, Any] = (choices[0], choices[-1])
        elif sx.dist == "normal":
            pair = (sx.mean, sx.mean)
        else:
            pair = (sx.low, sx.high)
        for corner, v in zip(corners, pair):
            corner[sx.key] = v if sx.size == 1 or sx.dist == "choice" else [v] * sx.size
    return corners


def _check_ends(camp: Campaign) -> None:
    """The mission and every profile take the campaign's two corners (:func:`_ends`), as the runs
    will (``Run.varied``): a value out of a key's range (a grid on ``mission.duration = 1e9``) is
    refused here, in one line, not by every run on the cluster."""
    if not camp.grid and not camp.sample:
        return
    mission = load_mission(camp.mission)
    profiles = [load_profile(p) for p in camp.profiles]
    for corner in _ends(camp):
        try:
            parts = split_keys(corner, ("mission", "profile"))
            replaced(mission, parts["mission"], mission.source)
            for prof in profiles:
                replaced(prof, parts["profile"])
        except ConfigError as exc:
            raise ConfigError(camp.source, "campaign", "grid and sample values the mission and profiles take",
                              hint=str(exc)) from None


def _grid_points(camp: Campaign) -> list[tuple[tuple[str, Any], ...]]:
    axes: list[list[tuple[tuple[str, Any], ...]]] = []
    for i, ax in enumerate(camp.grid):
        vals = _grid_values(ax, camp.source, f"campaign.grid[{i}]")
        if ax.keys is None:
            axes.append([((axis_keys(ax)[0], v),) for v in vals])
        else:
            axes.append([tuple(zip(ax.keys, row)) for row in vals])
    return [tuple(kv for part in c for kv in part) for c in itertools.product(*axes)] if axes else [()]


def n_runs(camp: Campaign) -> int:
    n_grid = 1
    for i, ax in enumerate(camp.grid):
        n_grid *= len(_grid_values(ax, camp.source, f"campaign.grid[{i}]"))
    return n_grid * camp.samples * len(camp.controllers) * len(camp.profiles)


def _given(v: _T | None, ax: SampleAxis, name: str) -> _T:
    """A parameter of a sample axis (load_campaign has refused an axis without it)."""
    if v is None:
        raise ValueError(f"sample axis {ax.key}: dist = {ax.dist!r} without {name}")
    return v


def _draw(ax: SampleAxis, rng: np.random.Generator) -> Any:
    n = ax.size
    if ax.dist == "uniform":
        v = rng.uniform(_given(ax.low, ax, "low"), _given(ax.high, ax, "high"), n)
    elif ax.dist == "loguniform":
        v = np.exp(rng.uniform(math.log(_given(ax.low, ax, "low")), math.log(_given(ax.high, ax, "high")), n))
    elif ax.dist == "normal":
        v = rng.normal(_given(ax.mean, ax, "mean"), _given(ax.std, ax, "std"), n)
    else:
        choices = _given(ax.values, ax, "values")
        picks = [choices[int(i)] for i in rng.integers(0, len(choices), n)]
        return picks[0] if n == 1 else picks
    vals = [float(x) for x in v]
    return vals[0] if n == 1 else vals


def _frozen(v: Any) -> Any:
    return tuple(_frozen(x) for x in v) if isinstance(v, (list, tuple)) else v


def scenario_seed(camp: Campaign, scenario: int) -> int:
    """The seed of one scenario's draws and noise (the campaign seed and the scenario index)."""
    return int(np.random.SeedSequence([camp.seed, scenario]).generate_state(2, np.uint64)[0] >> np.uint64(1))


def expand(camp: Campaign) -> list[RunSpec]:
    """Every run, in index order: scenarios (grid points times draws) outermost, then profiles,
    then controllers, so that each scenario is flown by every controller and profile."""
    runs: list[RunSpec] = []
    scenario = 0
    for point in _grid_points(camp):
        for _ in range(camp.samples):
            seed = scenario_seed(camp, scenario)
            rng = np.random.default_rng(seed)
            values = [(k, _frozen(v)) for k, v in (*point, *((ax.key, _draw(ax, rng)) for ax in camp.sample))]
            if camp.noise_seed == "per_run":
                values.append(("mission.scenario.sensors.seed", seed))
            for prof in camp.profiles:
                for ctrl in camp.controllers:
                    runs.append(RunSpec(len(runs), scenario, ctrl, prof, tuple(values)))
            scenario += 1
    return runs


def batches(runs: Sequence[RunSpec], size: int) -> list[list[RunSpec]]:
    """The runs cut into tasks of ``size`` in index order (batch ``i`` holds runs ``i*size ...``)."""
    return [list(runs[i:i + size]) for i in range(0, len(runs), size)]
