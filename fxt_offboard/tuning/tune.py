"""``fxt tune`` as a library call: run (or resume) the study on a Dask client of the campaign engine,
choose the gains (the best trial, or the best of the top trials on a validation campaign), then
write them as ``tuned-<controller>.toml`` with its provenance, the trials as JSON and Optuna's figures
(docs/tuning.md)."""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import optuna
from optuna.trial import TrialState

from fxt_offboard.analysis.study import simulate
from fxt_offboard.base.config import ConfigError
from fxt_offboard.campaign.rows import flat_metrics
from fxt_offboard.campaign.runner import dask_client
from fxt_offboard.campaign.spec import Campaign
from fxt_offboard.control.gains import Profile, load_profile
from fxt_offboard.tuning.objective import FAILURE_COST, SAT_WEIGHT, Objective, evaluate, run_cost
from fxt_offboard.tuning.plots import export_plots
from fxt_offboard.tuning.profile_file import package_versions, rounded, tuned_profile, write_profile
from fxt_offboard.tuning.select import Selection, select_on, shown_path, top_trials
from fxt_offboard.tuning.study import TrialReport, TuneConfig, campaign_sha256, open_study, run_study, trial_value

__all__ = ["tune", "TuneOutcome", "TRIALS"]

log = logging.getLogger(__name__)

TRIALS = "trials.json"
VALIDATION = "validation.json"
#: the mission every tuned profile is also reported on (the paper's own, docs/design.md §12)
PAPER_MISSION = "paper_steps"


@dataclass(frozen=True)
class TuneOutcome:
    profile: Path
    objective: Objective
    best_trial: int
    best_value: float
    finished: int
    flown: int
    wall_s: float
    files: tuple[Path, ...]
    selection: Selection | None = None
    paper: dict[str, float] | None = None  # the objective of one paper_steps flight: "tuned", "base"


def _write_json(data, path: Path) -> Path:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)
    return path


def _trials_json(study: optuna.Study, path: Path) -> Path:
    rows = [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params,
             "user_attrs": {k: v for k, v in t.user_attrs.items() if k not in ("host", "pid")},
             "duration_s": t.duration.total_seconds() if t.duration else None}
            for t in study.get_trials(deepcopy=False)]
    return _write_json(rows, path)


def paper_mission(controller: str, base: Profile, tuned: Profile) -> dict[str, float]:
    """The run cost (the objective's, of one run) of the paper mission flown in process with the
    tuned gains and with the profile they started from: what a tuned profile does where the paper
    flies (docs/tuning.md)."""
    out = {}
    for label, prof in (("tuned", tuned), ("base", base)):
        m = simulate(PAPER_MISSION, controller, prof)[controller]
        out[label] = run_cost({"outcome": m["run"]["outcome"]["kind"], **flat_metrics(m)})
    return out


def _provenance(cfg: TuneConfig, command: str, best: optuna.trial.FrozenTrial, obj: Objective,
                finished: int, sel: Selection | None, paper: dict[str, float]) -> dict:
    chosen = {"selection": sel.provenance()} if sel else {}
    return {"command": command or "(library call)", "versions": package_versions(), "seed": cfg.seed,
            "sampler": cfg.sampler, "study": f"{cfg.study_name} in {cfg.storage}",
            "trials": f"{finished} finished, written #{best.number} (objective {best.value:.6g})", **chosen,
            "training_campaign": f"{cfg.campaign.name} ({shown_path(cfg.campaign.source)})",
            "training_campaign_sha256": campaign_sha256(cfg.campaign),
            "base_profile": cfg.base_profile,
            "objective": f"{obj.value:.6g} (written gains, 4 significant digits: "
                         f"{'mean' if cfg.risk == 'mean' else 'mean of the worst 10 %'} over {obj.runs} runs of the "
                         f"mean window RMSE of x, y, z, yaw + {SAT_WEIGHT} x rotor saturation; failure "
                         f"{FAILURE_COST}; {obj.failures} failures; risk {cfg.risk}; mean {obj.mean:.6g}, worst 10 % "
                         f"{obj.cvar10:.6g})",
            "paper_mission": f"{PAPER_MISSION} flown once in process: cost {paper['tuned']:.6g} (profile "
                             f"{cfg.base_profile}: {paper['base']:.6g})"}


def tune(cfg: TuneConfig, out: Path, scheduler: str | None = None, workers: int | None = None, command: str = "",
         progress: Callable[[TrialReport], None] | None = None, validation: Campaign | None = None,
         top: int = 10) -> TuneOutcome:
    """Run the study and write its results into ``out``: the best trial's gains, or with
    ``validation`` those of the best on it of the ``top`` trials (:mod:`fxt_offboard.tuning.select`)."""
    base = load_profile(cfg.base_profile)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)  # (before the study: a folder that cannot be made fails first)
    study = open_study(cfg, base)  # (a bad storage URL or a foreign study fails before any cluster starts)
    with dask_client(scheduler, workers) as client:
        res = run_study(cfg, client, study, progress)
        study = res.study
        if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
            raise ConfigError(cfg.storage, f"study {cfg.study_name}", "at least one complete trial (every trial "
                              "failed or was pruned: widen or move the bounds of the search space)", "none")
        best, sel = study.best_trial, None
        if validation is not None:
            best, sel = select_on(client, cfg, top_trials(study, top), base, validation)
        gains = cfg.space.overrides(rounded(best.params), base)
        obj, _ = evaluate(client, cfg.campaign, cfg.controller, cfg.base_profile, gains, cfg.risk)
    name = f"tuned-{cfg.controller}"
    profile = tuned_profile(base, name, f"{cfg.controller} gains tuned on campaign {cfg.campaign.name} "
                            f"({res.finished} trials, objective {obj.value:.4g}) over profile {base.name}", gains)
    paper = paper_mission(cfg.controller, base, profile)
    path = write_profile(out / f"{name}.toml", profile, _provenance(cfg, command, best, obj, res.finished, sel,
                                                                    paper))
    files = (path, _trials_json(study, out / TRIALS), *export_plots(study, out))
    if sel is not None:
        files += (_write_json(sel.as_dict(), out / VALIDATION),)
    return TuneOutcome(path, obj, best.number, trial_value(best), res.finished, res.flown, res.wall_s, files, sel,
                       paper)
