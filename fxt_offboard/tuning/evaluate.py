"""The held-out comparison (``fxt evaluate``, docs/tuning.md "Results"): profiles flown on test
campaigns by the controllers, each scored with the tuning objective, on the campaign engine's Dask
client, and compared scenario by scenario (:mod:`fxt_offboard.campaign.paired`: win rates and
paired differences with their intervals, per stratum of each varied factor). A profile named
``tuned-<controller>`` is flown by its controller only; any other profile by every controller
asked for."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa

from fxt_offboard.base.text import COLUMNS, fit_lines
from fxt_offboard.campaign.paired import losses, paired, paired_markdown
from fxt_offboard.campaign.report import varied_columns
from fxt_offboard.campaign.runner import dask_client
from fxt_offboard.campaign.spec import Campaign
from fxt_offboard.control.controllers import CONTROLLERS
from fxt_offboard.control.gains import load_profile, profile_path
from fxt_offboard.tuning.objective import FAILURE_COST, RMSE_AXES, SAT_WEIGHT, Objective, score, submit

__all__ = ["Cell", "evaluate_profiles", "write_evaluation", "markdown", "pairs", "paired_by_campaign",
           "terminal_lines"]


@dataclass(frozen=True)
class Cell:
    """One controller and profile on one campaign."""

    controller: str
    profile: str
    campaign: str
    objective: Objective
    rows: tuple[dict, ...] = ()  # the campaign rows of its runs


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
            obj, rows = score(fs)
            cells.append(Cell(c, name, camp.name, obj, tuple(rows)))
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
    lines += ["", "The same, as the mean of the worst 10 % of each cell's runs (the cvar10 risk of `fxt tune`):", "",
              "| controller | profile | " + " | ".join(campaigns) + " |", "|---|---|" + "---|" * len(campaigns)]
    for ctrl, prof in keys:
        tail = [_fmt(o.cvar10) if (o := at.get((ctrl, prof, camp))) is not None else "-" for camp in campaigns]
        lines.append(f"| {ctrl} | {prof} | " + " | ".join(tail) + " |")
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


def paired_by_campaign(cells: Sequence[Cell], campaigns: Sequence[Campaign]) -> dict[str, dict | None]:
    """Each campaign's paired comparisons of its cells (every controller and profile), strata over
    the factors the campaign varies; None for a campaign with fewer than two cells."""
    out: dict[str, dict | None] = {}
    for camp in campaigns:
        mine = [c for c in cells if c.campaign == camp.name and c.rows]
        if len(mine) < 2:
            out[camp.name] = None
            continue
        rows = [{**r, "profile": c.profile} for c in mine for r in c.rows]  # (the profile by its name)
        keys = list(dict.fromkeys(k for r in rows for k in r))
        table = pa.Table.from_pylist([{k: r.get(k) for k in keys} for r in rows])
        out[camp.name] = paired(table, varied_columns(camp, table, first_key_only=True))
    return out


def _paired_markdown(by_camp: dict[str, dict | None]) -> list[str]:
    lines: list[str] = []
    for name, p in by_camp.items():
        if p:
            lines += paired_markdown(p, ["", f"Paired on {name}, scenario by scenario (score: window position RMSE; "
                                         "a run not flown loses to any flown one; [95 % bootstrap interval]):"])
    return lines


def terminal_lines(by_camp: dict[str, dict | None], width: int = COLUMNS) -> str:
    """The paired verdicts for a terminal: each campaign's ranking and where a law loses, within
    ``width`` (the tables are in evaluation.md)."""
    lines = []
    for name, p in by_camp.items():
        if p:
            lines.append(f"paired on {name}: {p['ranking']} (< only where the 95 % intervals of the difference "
                         "and of the win rate both exclude a tie)")
            lines += [f"  {x}" for x in losses(p)]
    return fit_lines("\n".join(lines), width) + "\n" if lines else ""


def write_evaluation(cells: Sequence[Cell], campaigns: Sequence[str], out: Path,
                     by_camp: dict[str, dict | None] | None = None) -> list[Path]:
    """``evaluation.json`` and ``evaluation.md`` into ``out`` (atomically); ``by_camp``: the paired
    comparisons of :func:`paired_by_campaign`."""
    data = {"schema": "fxt-offboard/evaluation/2", "campaigns": list(campaigns),
            "cells": [{"controller": c.controller, "profile": c.profile, "campaign": c.campaign,
                       **c.objective.as_dict()} for c in cells], "paired": by_camp or {}}
    written = []
    Path(out).mkdir(parents=True, exist_ok=True)
    md = markdown(cells, campaigns) + "".join(ln + "\n" for ln in _paired_markdown(by_camp or {}))
    for name, text in (("evaluation.json", json.dumps(data, indent=1)), ("evaluation.md", md)):
        tmp = Path(out) / (name + ".part")
        tmp.write_text(text)
        os.replace(tmp, Path(out) / name)
        written.append(Path(out) / name)
    return written
