"""The tuning objective (docs/tuning.md "The objective"), the same for every controller, and the
flights it is computed from: a campaign's scenarios flown by one controller with one profile (and
a trial's gains as ``profile.*`` keys), as batches of the campaign engine on a Dask client.

Per run: the mean of the window RMSE of x, y, z (m) and yaw (rad) plus ``SAT_WEIGHT`` times the
fraction of rotor samples at a rotor limit; a run that diverged, could not be flown or has no
finite window RMSE costs ``FAILURE_COST`` (a run flown to the end keeps its own cost, even above it).
The objective is the mean over the runs (risk ``mean``), or with risk ``cvar10`` the mean of the
worst 10 % of them (the conditional value at risk at 90 %, at least one run): a profile is then
judged by the scenarios it flies worst, a lost run among them costing ``FAILURE_COST``, so that a
better mean cannot be bought with a worse tail (docs/tuning.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from dask.distributed import Client, Future

from fxt_offboard.analysis.outcome import FLOWN
from fxt_offboard.campaign.runner import fly_specs, gathered
from fxt_offboard.campaign.spec import Campaign, RunSpec, batches, expand

__all__ = ["FAILURE_COST", "SAT_WEIGHT", "RMSE_AXES", "RISKS", "Objective", "run_cost", "run_failed", "objective",
           "training_specs", "submit_specs", "submit", "score", "evaluate", "cvar"]

#: cost of a run that diverged or could not be flown (about 500 times a good run's)
FAILURE_COST = 10.0
#: penalty per unit of the fraction of rotor samples at a rotor limit (m, rad): a rotor at a limit
#: 10 % of the time costs as much as 50 mm of RMSE, so that the optimizer does not buy accuracy with
#: saturation, which leaves no authority for a scenario it has not seen (docs/tuning.md)
SAT_WEIGHT = 0.5
#: the window RMSE columns averaged per run
RMSE_AXES = ("rmse_window_x", "rmse_window_y", "rmse_window_z", "rmse_window_yaw")
#: what the objective's value is: the mean run cost, or the mean of the worst 10 % of the runs
RISKS = ("mean", "cvar10")
_TAIL = 0.10


@dataclass(frozen=True)
class Objective:
    """The objective over a set of runs and what it is made of: mean window RMSE per axis and of the
    four (over the runs flown to the end), mean saturation fraction, failures; ``mean`` and
    ``cvar10`` are both risks' values, ``value`` the one of ``risk``."""

    value: float
    runs: int
    failures: int
    rmse: float
    rmse_axes: dict[str, float]
    saturation: float
    mean: float = math.nan
    cvar10: float = math.nan
    risk: str = "mean"

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _finite(row: Mapping[str, Any], key: str) -> float | None:
    v = row.get(key)
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def run_failed(row: Mapping[str, Any]) -> bool:
    return row.get("outcome") != FLOWN or bool(row.get("error")) or any(_finite(row, k) is None for k in RMSE_AXES)


def run_cost(row: Mapping[str, Any]) -> float:
    """One run's cost from its campaign row (see the module docstring)."""
    if run_failed(row):
        return FAILURE_COST
    rmse = sum(_finite(row, k) or 0.0 for k in RMSE_AXES) / len(RMSE_AXES)  # (all finite: not failed)
    return rmse + SAT_WEIGHT * (_finite(row, "effort_saturation_frac") or 0.0)


def cvar(costs: Sequence[float], tail: float = _TAIL) -> float:
    """The mean of the worst ``tail`` share of ``costs`` (at least one)."""
    worst = sorted(costs, reverse=True)[:max(1, math.ceil(tail * len(costs)))]
    return sum(worst) / len(worst)


def objective(rows: Sequence[Mapping[str, Any]], risk: str = "mean") -> Objective:
    """The objective of a set of runs (their campaign rows) under ``risk`` (:data:`RISKS`)."""
    if not rows:
        raise ValueError("no runs to score")
    if risk not in RISKS:
        raise ValueError(f"risk {risk!r}: expected one of {list(RISKS)}")
    ok = [r for r in rows if not run_failed(r)]
    costs = [run_cost(r) for r in rows]
    mean, tail = sum(costs) / len(costs), cvar(costs)
    axes = {k: (sum(_finite(r, k) or 0.0 for r in ok) / len(ok) if ok else math.nan) for k in RMSE_AXES}
    rmse = sum(axes.values()) / len(axes) if ok else math.nan
    sat = sum(_finite(r, "effort_saturation_frac") or 0.0 for r in ok) / len(ok) if ok else math.nan
    return Objective(mean if risk == "mean" else tail, len(rows), len(rows) - len(ok), rmse, axes, sat, mean, tail,
                     risk)


def training_specs(camp: Campaign, controller: str, profile: str,
                   gains: Mapping[str, Any] | None = None) -> list[RunSpec]:
    """Every scenario of ``camp`` flown by ``controller`` with ``profile`` (a bundled name or a path)
    and ``gains`` (dotted profile keys without the ``profile.`` prefix) on top."""
    one = dataclasses.replace(camp, controllers=(controller,), profiles=(profile,))
    extra = tuple((f"profile.{k}", v) for k, v in (gains or {}).items())
    return [dataclasses.replace(s, values=s.values + extra) for s in expand(one)]


def submit_specs(client: Client, camp: Campaign, specs: Sequence[RunSpec]) -> list[Future]:
    """The runs as tasks of ``camp.batch_size`` runs (the campaign engine's :func:`fly_specs`)."""
    return [client.submit(fly_specs, camp, part, pure=False, retries=2) for part in batches(specs, camp.batch_size)]


def submit(client: Client, camp: Campaign, controller: str, profile: str,
           gains: Mapping[str, Any] | None = None) -> list[Future]:
    """``camp``'s scenarios flown by one controller and profile (and gains), as tasks; :func:`score`
    them (submit several first to fly them at once)."""
    return submit_specs(client, camp, training_specs(camp, controller, profile, gains))


def score(futures: Sequence[Future], risk: str = "mean") -> tuple[Objective, list[dict]]:
    """The objective and the rows of submitted runs, when they have flown."""
    rows = [r for batch in gathered(futures) for r in batch]
    return objective(rows, risk), rows


def evaluate(client: Client, camp: Campaign, controller: str, profile: str,
             gains: Mapping[str, Any] | None = None, risk: str = "mean") -> tuple[Objective, list[dict]]:
    """Fly ``camp``'s scenarios with one controller and profile; the objective and the rows."""
    return score(submit(client, camp, controller, profile, gains), risk)
