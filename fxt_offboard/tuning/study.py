"""A tuning study (docs/tuning.md): Optuna's ask/tell over the tunable gains of one controller,
each trial the training campaign's runs with the trial's gains, flown as batches on the campaign
engine's Dask client with several trials in flight; the study in a database (SQLite by default,
any SQLAlchemy URL) so that an interrupted study resumes with every finished trial kept.

The budget is the number of finished trials (complete or pruned) in the study: a resumed study flies
only the rest. Under the mean risk, a trial with a run that was not flown (lost, diverged, refused)
is pruned at once (its other batches cancelled) with the objective of its runs so far as its value,
so the sampler still learns from it; under a tail risk every trial flies all its runs
(:func:`prunes`), since the tail of a part is not the tail of the whole. The first trial of a new
study is the training profile's own gains, when the search space can express them. Trials left
running by a killed process are failed by Optuna's heartbeat (:mod:`fxt_offboard.tuning.heartbeat`,
grace period 30 s).
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import optuna
from dask.distributed import Client, as_completed
from optuna.trial import TrialState
from sqlalchemy.exc import ArgumentError, SQLAlchemyError

from fxt_offboard.base.config import ConfigError
from fxt_offboard.campaign.spec import Campaign
from fxt_offboard.control.gains import Profile, load_profile, profile_path
from fxt_offboard.mission.loader import missions_dir
from fxt_offboard.tuning.heartbeat import HEARTBEAT_INTERVAL_S, Heartbeat, fail_stale, heartbeat_storage
from fxt_offboard.tuning.objective import FAILURE_COST, SAT_WEIGHT, objective, run_failed, submit_specs, training_specs
from fxt_offboard.tuning.schema import SearchSpace

__all__ = ["TuneConfig", "TrialReport", "TuneResult", "open_study", "run_study", "check_storage", "campaign_sha256",
           "SAMPLERS", "finished_trials", "prunes"]

log = logging.getLogger(__name__)

SAMPLERS = ("tpe", "cmaes")
_DONE = (TrialState.COMPLETE, TrialState.PRUNED)


@dataclass(frozen=True)
class TuneConfig:
    """What a study is: the controller, its search space, the training campaign, the budget."""

    controller: str
    space: SearchSpace
    campaign: Campaign
    trials: int = 200
    storage: str = "sqlite:///tune.db"
    study: str | None = None
    sampler: str = "tpe"
    seed: int = 0
    in_flight: int | None = None
    risk: str = "mean"  # the objective's risk (objective.RISKS)

    @property
    def study_name(self) -> str:
        return self.study or f"{self.controller}-{self.campaign.name}"

    @property
    def base_profile(self) -> str:
        """The profile every untuned key comes from: the training campaign's first."""
        return self.campaign.profiles[0]


@dataclass(frozen=True)
class TrialReport:
    """One finished trial, for progress output."""

    number: int
    state: str
    value: float | None
    best: float | None
    done: int
    total: int
    elapsed_s: float


@dataclass(frozen=True)
class TuneResult:
    study: optuna.Study
    finished: int
    flown: int
    wall_s: float


@dataclass
class _Pending:
    trial: optuna.Trial
    futures: list
    rows: list = field(default_factory=list)
    left: int = 0
    risk: str = "mean"


def _sampler(cfg: TuneConfig, n_existing: int) -> optuna.samplers.BaseSampler:
    seed = cfg.seed + n_existing  # a resumed study does not replay its first draws
    if cfg.sampler == "cmaes":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.samplers.CmaEsSampler(seed=seed, consider_pruned_trials=True)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)


def _storage(url: str) -> optuna.storages.RDBStorage:
    """The study database, its heartbeat on; a malformed, unsupported or unreachable URL is a ConfigError."""
    try:
        return heartbeat_storage(url)
    except ArgumentError as exc:
        raise ConfigError("", "storage", "a SQLAlchemy database URL (sqlite:///tune.db, postgresql://host/db)",
                          f"{url} ({_first_line(exc)})") from None
    except ImportError:
        raise ConfigError("", "storage", "a database whose Python driver is installed (sqlite:///tune.db needs "
                          "none; postgresql:// needs psycopg2)", url) from None
    except SQLAlchemyError as exc:
        raise ConfigError("", "storage", "a reachable, writable database", f"{url} ({_first_line(exc)})") from None


def check_storage(url: str) -> None:
    """Fail now, in one line, if ``url`` is not a database a study can live in."""
    _storage(url).remove_session()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def campaign_sha256(camp: Campaign) -> str:
    """SHA-256 of what a campaign flies, by content (the same in any checkout): the campaign file's
    text, then its mission's and profiles' files (bundled ones by their file)."""
    h = hashlib.sha256(camp.text.encode())
    mission = Path(camp.mission) if camp.mission.endswith(".toml") else missions_dir() / f"{camp.mission}.toml"
    for path in (mission, *(profile_path(p) for p in camp.profiles)):
        h.update(Path(path).read_bytes() if Path(path).is_file() else str(path).encode())
    return h.hexdigest()


def _identity(cfg: TuneConfig) -> dict[str, Any]:
    obj: dict[str, Any] = {"saturation_weight": SAT_WEIGHT, "failure_cost": FAILURE_COST}
    if cfg.risk != "mean":  # (a study made before the risk option is a mean one, and resumes as such)
        obj["risk"] = cfg.risk
    return {"controller": cfg.controller, "campaign": cfg.campaign.name,
            "campaign_sha256": campaign_sha256(cfg.campaign), "params": cfg.space.names(), "objective": obj}


def finished_trials(study: optuna.Study) -> int:
    """Trials complete or pruned (what the budget counts)."""
    return len(study.get_trials(deepcopy=False, states=_DONE))


def _room(study: optuna.Study, cfg: TuneConfig) -> bool:
    """Whether the budget has room for one more trial: the finished trials and the running ones of
    every process on the database count (two ``fxt tune`` on one study share its budget, not double
    it). A killed process's trials hold no room once they are stale: failed before the count is final."""
    def count() -> int:
        return len(study.get_trials(deepcopy=False, states=(*_DONE, TrialState.RUNNING)))

    if count() < cfg.trials:
        return True
    fail_stale(study)
    return count() < cfg.trials


def open_study(cfg: TuneConfig, base: Profile) -> optuna.Study:
    """Create or load the study (load: check it tunes the same controller on the same campaign)."""
    if cfg.sampler not in SAMPLERS:
        raise ConfigError("", "sampler", f"one of {list(SAMPLERS)}", cfg.sampler)
    storage = _storage(cfg.storage)
    x0 = cfg.space.base_params(base)
    names = [s.study_name for s in optuna.get_all_study_summaries(storage, include_best_trial=False)]
    n_existing = 0
    if cfg.study_name in names:
        probe = optuna.load_study(study_name=cfg.study_name, storage=storage)
        have = probe.user_attrs.get("identity")
        if have != _identity(cfg):
            raise ConfigError(cfg.storage, f"study {cfg.study_name}", "the same controller, training campaign and "
                              "search space (and --risk) as the stored study (or another --study name)", have)
        n_existing = len(probe.get_trials(deepcopy=False))
    study = optuna.create_study(study_name=cfg.study_name, storage=storage, direction="minimize",
                                sampler=_sampler(cfg, n_existing), load_if_exists=True)
    if n_existing == 0:
        study.set_user_attr("identity", _identity(cfg))
        study.set_user_attr("base_profile", cfg.base_profile)
        if x0 is not None:
            study.enqueue_trial(x0, user_attrs={"origin": f"the gains of {cfg.base_profile}"})
    fail_stale(study)
    return study


def _launch(cfg: TuneConfig, study: optuna.Study, base: Profile, client: Client, ac: as_completed,
            owner: dict, pending: dict, hb: Heartbeat) -> None:
    fail_stale(study)  # as Optuna's own loop does before each trial
    trial = hb.ask()
    params = {}
    for g in cfg.space.gains:
        for name, _ in g.params():
            params[name] = trial.suggest_float(name, g.low, g.high, log=g.scale == "log")
    specs = training_specs(cfg.campaign, cfg.controller, cfg.base_profile, cfg.space.overrides(params, base))
    futures = submit_specs(client, cfg.campaign, specs)
    pending[trial.number] = _Pending(trial, futures, left=len(futures), risk=cfg.risk)
    for f in futures:
        owner[f.key] = trial.number
        ac.add(f)


def _finish(study: optuna.Study, p: _Pending, pruned: bool) -> tuple[str, float]:
    """Tell the trial; "failed" if another process failed it as stale meanwhile (its beats stopped
    for the grace period), its result then dropped."""
    obj = objective(p.rows, p.risk)
    if pruned:
        for f in p.futures:
            f.cancel()
    try:
        for k, v in (("rmse", obj.rmse), ("saturation", obj.saturation), ("failures", obj.failures),
                     ("runs", obj.runs)):
            p.trial.set_user_attr(k, v)
        if pruned:
            p.trial.report(obj.value, 0)
            study.tell(p.trial, state=TrialState.PRUNED)
            return "pruned", obj.value
        study.tell(p.trial, obj.value)
    except optuna.exceptions.UpdateFinishedTrialError:
        log.warning("trial %d was failed as stale while it flew: its result is dropped", p.trial.number)
        return "failed", obj.value
    return "complete", obj.value


def trial_value(trial: optuna.trial.FrozenTrial) -> float:
    """A complete trial's objective (optuna's value is None only for a trial not complete)."""
    if trial.value is None:
        raise ValueError(f"trial {trial.number} ({trial.state.name}) has no objective value")
    return float(trial.value)


def _best(study: optuna.Study) -> float | None:
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return min((trial_value(t) for t in done), default=None)


def run_study(cfg: TuneConfig, client: Client, study: optuna.Study | None = None,
              progress: Callable[[TrialReport], None] | None = None) -> TuneResult:
    """Fly the remaining trials of ``study`` (default: :func:`open_study`) on ``client``; interrupted,
    its unfinished trials are failed. The budget is the study's, shared with any other process on
    the database (:func:`_room`): when only others' running trials stand between the study and its
    budget, it waits for them (a live process's finish, a killed one's go stale and leave room)."""
    base = load_profile(cfg.base_profile)
    study = open_study(cfg, base) if study is None else study
    n_flight = cfg.in_flight or (sum(client.nthreads().values()) + 1)
    # (results gathered on the client's loop, see runner.finished; errors handed to _collect, which
    # ignores those of a trial already pruned)
    ac = as_completed(with_results=True, raise_errors=False)
    owner: dict[str, int] = {}  # future key -> trial number
    pending: dict[int, _Pending] = {}  # trial number -> its flights
    t0, flown = time.perf_counter(), 0

    def launch() -> None:
        _launch(cfg, study, base, client, ac, owner, pending, hb)

    with Heartbeat(_storage(cfg.storage), study) as hb:
        try:
            while True:
                while len(pending) < n_flight and _room(study, cfg):
                    launch()
                for fut, rows in ac:
                    report = _collect(study, fut, rows, owner, pending, hb)
                    if report is not None:
                        flown += 1
                        if progress is not None:
                            progress(dataclasses.replace(report, done=finished_trials(study), total=cfg.trials,
                                                         elapsed_s=time.perf_counter() - t0))
                    while len(pending) < n_flight and _room(study, cfg):  # (a trial ends, not a batch)
                        launch()
                if finished_trials(study) >= cfg.trials or not study.get_trials(deepcopy=False,
                                                                                  states=(TrialState.RUNNING,)):
                    break
                time.sleep(HEARTBEAT_INTERVAL_S)  # others' running trials hold the rest of the budget
        finally:
            left = [f for p in pending.values() for f in p.futures]
            if left:
                client.cancel(left)  # (one call: each Future.cancel waits on the client's loop)
            for p in pending.values():
                study.tell(p.trial, state=TrialState.FAIL, skip_if_finished=True)
        fail_stale(study)  # a killed process's trials, once the grace period has passed
    return TuneResult(study, finished_trials(study), flown, time.perf_counter() - t0)


def prunes(risk: str, rows: Any) -> bool:
    """Whether a batch's rows end their trial early: under the mean risk, a run not flown (its cost
    already lifts the mean for good); under cvar10 never: the worst tenth of the runs flown so far
    is 10 (:data:`~fxt_offboard.tuning.objective.FAILURE_COST`) for every trial with a failure
    among its first ten runs, which leaves the sampler nothing to tell such trials apart (on the
    stratified training set 9 of the first 10 AFxTDOBC trials were pruned, each at exactly 10)."""
    return risk == "mean" and any(run_failed(r) for r in rows)


def _collect(study: optuna.Study, fut: Any, rows: Any, owner: dict, pending: dict,
             hb: Heartbeat) -> TrialReport | None:
    """One finished flight batch: its trial told once all its batches are in (or pruned at its
    first failed run); the trial's report, or None while it waits or when another process failed it
    as stale meanwhile (a failed trial leaves room for another in its place)."""
    p = pending.get(owner.pop(fut.key, -1))
    if p is None or fut.cancelled():
        return None
    if fut.status == "error":  # (as_completed hands the error over as (type, exception, traceback))
        _, exc, tb = rows
        raise exc.with_traceback(tb)
    p.rows.extend(rows)
    p.left -= 1
    bad = prunes(p.risk, rows)
    if not (bad or p.left == 0):
        return None
    del pending[p.trial.number]
    state, value = _finish(study, p, pruned=bad)
    hb.discard(p.trial)
    if state == "failed":
        return None
    return TrialReport(p.trial.number, state, value, _best(study), 0, 0, 0.0)
