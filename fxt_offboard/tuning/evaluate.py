"""The held-out comparison (``fxt evaluate``, docs/tuning.md "Results"): profiles flown on test
campaigns by the controllers, each scored with the tuning objective, on the campaign engine's Dask
client. A profile named ``tuned-<controller>`` is flown by its controller only; any other profile
by every controller asked for."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from fxt_offboard.campaign.runner import dask_client
from fxt_offboard.campaign.spec import Campaign
from fxt_offboard.control.controllers import CONTROLLERS
from fxt_offboard.control.gains import load_profile, profile_path
from fxt_offboard.tuning.objective import FAILURE_COST, RMSE_AXES, SAT_WEIGHT, Objective, score, submit

__all__ = ["Cell", "evaluate_profiles", "write_evaluation", "markdown", "pairs"]


@dataclass(frozen=True)
class Cell:
    """One controller and profile on one campaign."""

    controller: str
    profile: str
    campaign: str
    objective: Objective


def pairs(profiles: Sequence[str], controllers: Sequence[str]) -> list[tuple[str, str, str]]:
    """(controller, profile reference, profile name) to fly, grouped by controller in the given order."""
    named = []
    for ref in profiles:
        path = str(profile_path(ref))
        named.append((path if str(ref).endswith(".toml") else str(ref), load_profile(path).name))
    out = []
    for c in controllers:
        for ref, name in named:
            owner = name[len("tuned-"):] if name.startswith("tuned-") else None
            if owner is None or owner not in CONTROLLERS or owner == c:
                out.append((c, ref, name))
    return out


def evaluate_profiles(campaigns: Sequence[Campaign], profiles: Sequence[str], controllers: Sequence[str],
                      scheduler: str | None = None, workers: int | None = None,
                      progress: Callable[[int, int, Cell], None] | None = None) -> list[Cell]:
    """Every (controller, profile) of :func:`pairs` on every campaign, all submitted at once;
    ``progress(done, total, cell)`` as each cell is scored."""
    todo = pairs(profiles, controllers)
    with dask_client(scheduler, workers) as client:
        jobs = [(camp, c, name, submit(client, camp, c, ref)) for camp in campaigns for c, ref, name in todo]
        cells = []
        for camp, c, name, fs in jobs:
            cells.append(Cell(c, name, camp.name, score(fs)[0]))
            if progress is not None:
                progress(len(cells), len(jobs), cells[-1])
        return cells


def _fmt(x: float, scale: float = 1.0, digits: int = 4) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x * scale:.{digits}g}"


def markdown(cells: Sequence[Cell], campaigns: Sequence[str]) -> str:
    """Two tables: the objective per campaign, and the mean window RMSE per axis on each campaign."""
    keys = list(dict.fromkeys((c.controller, c.profile) for c in cells))
    at = {(c.controller, c.profile, c.campaign): c.objective for c in cells}
    lines = [f"Objective (mean over the runs of the mean window RMSE of x, y, z [m] and yaw [rad] plus {SAT_WEIGHT} x "
             f"rotor saturation; a failed run counts {FAILURE_COST:g}); failures in parentheses when any.", "",
             "| controller | profile | " + " | ".join(campaigns) + " |", "|---|---|" + "---|" * len(campaigns)]
    for ctrl, prof in keys:
        cells_txt = []
        for camp in campaigns:
            o = at.get((ctrl, prof, camp))
            cells_txt.append("-" if o is None else _fmt(o.value) + (f" ({o.failures})" if o.failures else ""))
        lines.append(f"| {ctrl} | {prof} | " + " | ".join(cells_txt) + " |")
    for camp in campaigns:
        lines += ["", f"Window RMSE on {camp}, mean over the runs flown to the end (x, y, z in mm, yaw in mrad; "
                  "mean: of the four), rotor saturation and failed runs:", "",
                  "| controller | profile | mean | x | y | z | yaw | saturation | failures |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for ctrl, prof in keys:
            o = at.get((ctrl, prof, camp))
            if o is not None:
                axes = " | ".join(_fmt(o.rmse_axes[k], 1e3, 3) for k in RMSE_AXES)
                lines.append(f"| {ctrl} | {prof} | {_fmt(o.rmse, 1e3, 3)} | {axes} | {_fmt(o.saturation, 100, 2)} % | "
                             f"{o.failures}/{o.runs} |")
    return "\n".join(lines) + "\n"


def write_evaluation(cells: Sequence[Cell], campaigns: Sequence[str], out: Path) -> list[Path]:
    """``evaluation.json`` and ``evaluation.md`` into ``out`` (atomically)."""
    data = {"schema": "fxt-offboard/evaluation/1", "campaigns": list(campaigns),
            "cells": [{"controller": c.controller, "profile": c.profile, "campaign": c.campaign,
                       **c.objective.as_dict()} for c in cells]}
    written = []
    Path(out).mkdir(parents=True, exist_ok=True)
    for name, text in (("evaluation.json", json.dumps(data, indent=1)), ("evaluation.md", markdown(cells, campaigns))):
        tmp = Path(out) / (name + ".part")
        tmp.write_text(text)
        os.replace(tmp, Path(out) / name)
        written.append(Path(out) / name)
    return written
