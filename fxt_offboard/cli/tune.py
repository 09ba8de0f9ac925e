"""``fxt tune CONTROLLER --train CAMPAIGN.toml``: Optuna over a controller's tunable gains, each
trial a batch of training runs on Dask, the best gains written as a profile (docs/tuning.md)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from fxt_offboard.base.config import ConfigError
from fxt_offboard.campaign.spec import load_campaign
from fxt_offboard.cli.common import UserError, add_command, command_line, output_dir, say
from fxt_offboard.control.controllers import CONTROLLERS
from fxt_offboard.control.registry import unknown_controller
from fxt_offboard.tuning.schema import load_schema

__all__ = ["add_parser", "run"]

SAMPLERS = ("tpe", "cmaes")  # fxt_offboard.tuning.study.SAMPLERS (imported with Optuna only when tuning)


def add_parser(sub) -> None:
    s = add_command(sub, "tune",
                    "Search the tunable gains of one controller (fxt_offboard/control/tunable.toml) with Optuna "
                    "(TPE, or CMA-ES), each trial the training campaign's runs with the trial's gains, flown as "
                    "batches on Dask with several trials in flight. The study lives in a database (SQLite by "
                    "default): run the same command again to resume it. Writes tuned-CONTROLLER.toml with its "
                    "provenance, trials.json, history.png and importances.png into --out.",
                    "fxt tune afxtdobc --train missions/campaigns/tuning_train.toml --trials 200 --workers 2\n"
                    "fxt tune bc --train tuning_train --storage postgresql://host/studies --scheduler tcp://host:8786")
    s.add_argument("controller", help=f"one of {', '.join(CONTROLLERS)}")
    s.add_argument("--train", required=True, metavar="CAMPAIGN", help="training campaign file (or a bundled name); "
                                                                        "its first profile gives the untuned keys")
    s.add_argument("--validate", metavar="CAMPAIGN",
                   help="write the best of the --top trials on this validation campaign (a file or a bundled name) "
                        "instead of the best trial")
    s.add_argument("--top", type=int, default=10, metavar="K", help="trials flown on --validate")
    s.add_argument("--trials", type=int, default=200, metavar="N", help="finished trials the study should hold")
    s.add_argument("--storage", default="sqlite:///tune.db", metavar="URL", help="study database (SQLAlchemy URL)")
    s.add_argument("--study", metavar="NAME", help="study name (default: CONTROLLER-CAMPAIGN)")
    s.add_argument("--sampler", choices=SAMPLERS, default="tpe", help="Optuna sampler")
    s.add_argument("--seed", type=int, default=0, metavar="S", help="sampler seed")
    s.add_argument("--risk", choices=("mean", "cvar10"), default="mean",
                   help="the objective: the mean run cost, or the mean of the worst 10 %% of the runs (a lost "
                        "run among them counts as a failure); part of the study's identity")
    s.add_argument("--schema", type=Path, metavar="FILE", help="tunable-gain schema (default: the bundled one)")
    s.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: tuning/CONTROLLER)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler; default: an embedded LocalCluster")
    s.add_argument("--workers", type=int, metavar="N", help="LocalCluster workers (default: one per core)")
    s.add_argument("--in-flight", type=int, metavar="N", help="trials flown at once (default: workers + 1)")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    s.set_defaults(func=run)


def _progress(quiet: bool):
    def report(r) -> None:
        if quiet:
            return
        best = "-" if r.best is None else f"{r.best:.5g}"
        print(f"trial {r.number:4d} {r.state:8s} {r.value:.5g}  best {best}  [{r.done}/{r.total}, "
              f"{r.elapsed_s:.0f} s]", file=sys.stderr, flush=True)
    return report


def _check(args: argparse.Namespace) -> None:
    if args.controller.lower() not in CONTROLLERS:
        raise UserError(unknown_controller(args.controller, list(CONTROLLERS), own=False))
    for opt in ("trials", "workers", "in_flight", "top"):
        v = getattr(args, opt)
        if v is not None and v < 1:
            raise UserError(f"--{opt.replace('_', '-')}: expected a number >= 1, got {v}")
    if args.seed < 0:
        raise UserError(f"--seed: expected a number >= 0, got {args.seed}")


def run(args: argparse.Namespace) -> int:
    from fxt_offboard.tuning.study import TuneConfig, check_storage
    from fxt_offboard.tuning.tune import PAPER_MISSION, tune

    _check(args)
    ctrl = args.controller.lower()
    camp = load_campaign(args.train)
    if not camp.profiles or camp.profiles[0].lower() in CONTROLLERS:
        raise ConfigError(camp.source, "campaign.profiles", "a base profile", list(camp.profiles))
    cfg = TuneConfig(ctrl, load_schema(ctrl, args.schema), camp, args.trials, args.storage, args.study,
                     args.sampler, args.seed, args.in_flight, args.risk)
    validation = load_campaign(args.validate) if args.validate else None
    from optuna.exceptions import StorageInternalError
    from sqlalchemy.exc import SQLAlchemyError

    check_storage(args.storage)
    out = output_dir(args.out or Path("tuning") / ctrl, "--out")
    logging.getLogger("optuna").setLevel(logging.WARNING)  # (the trials are reported below, one line each)
    try:
        res = tune(cfg, out, args.scheduler, args.workers, command_line(), _progress(args.quiet), validation,
                   args.top)
    except (StorageInternalError, SQLAlchemyError) as exc:
        cause = exc.__cause__ or exc
        raise UserError(f"--storage {args.storage}: the study database stopped answering mid-study "
                        f"({type(cause).__name__}: {str(cause).splitlines()[0][:120]}); the trials told so far "
                        "are kept: run the same command again to resume") from None
    o = res.objective
    if res.selection is not None:
        sel = res.selection
        say(f"validation on {sel.campaign.name}: " + ", ".join(
            f"#{c.trial} {c.value:.5g}" + (f" ({c.failures} failed)" if c.failures else "") for c in sel.candidates)
            + f"; written #{sel.chosen.trial}")
    say(f"{ctrl}: {res.finished} trials ({res.flown} flown now) in {res.wall_s:.0f} s; written #{res.best_trial} "
          f"(objective {res.best_value:.5g}), its gains as written {o.value:.5g} (window RMSE {o.rmse:.4g}, saturation "
          f"{100 * o.saturation:.2f} %, {o.failures} failures)")
    if res.paper is not None:
        say(f"on the paper mission ({PAPER_MISSION}, one flight): cost {res.paper['tuned']:.5g}, profile "
            f"{cfg.base_profile} {res.paper['base']:.5g}" + (" (worse)" if res.paper["tuned"] > res.paper["base"]
                                                               else ""))
    say(", ".join(str(p) for p in res.files))
    return 0
