"""Choosing the gains to ship: the study's best trial, or, with a validation campaign, the best on
it of the study's top trials (docs/tuning.md, "Selection").

An optimizer that keeps the best trial on the training scenarios ships gains at the edge of what
those scenarios tolerate; a scenario they never showed can then diverge, which costs a failure
(the objective's constant) where the profile it started from flies. Flying the ``top`` trials by
training objective again on scenarios of the same distribution that neither the study nor the test
uses, and keeping the best there, is the usual remedy (model selection on a validation set): it
costs ``top`` campaigns of runs and no trial of the budget.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import optuna
from dask.distributed import Client
from optuna.trial import TrialState

from fxt_offboard.campaign.spec import Campaign
from fxt_offboard.control.gains import Profile
from fxt_offboard.tuning.objective import score, submit
from fxt_offboard.tuning.profile_file import rounded
from fxt_offboard.tuning.study import TuneConfig, campaign_sha256, trial_value

__all__ = ["Candidate", "Selection", "top_trials", "select_on"]


@dataclass(frozen=True)
class Candidate:
    """One of the top trials, flown on the validation campaign (its gains rounded as written)."""

    trial: int
    train_value: float
    value: float
    failures: int
    runs: int


@dataclass(frozen=True)
class Selection:
    campaign: Campaign
    sha256: str
    candidates: tuple[Candidate, ...]
    chosen: Candidate

    def provenance(self) -> str:
        c = self.chosen
        others = ", ".join(f"#{x.trial} {x.value:.4g}" + (f" ({x.failures} failed)" if x.failures else "")
                           for x in self.candidates if x is not c)
        return (f"the best on campaign {self.campaign.name} ({shown_path(self.campaign.source)}, sha256 {self.sha256}) "
                f"of the top {len(self.candidates)} trials by training objective: #{c.trial}, {c.value:.6g} "
                f"over {c.runs} runs, {c.failures} failed; the others {others or 'none'}")

    def as_dict(self) -> dict:
        return {"campaign": self.campaign.name, "source": str(self.campaign.source), "sha256": self.sha256,
                "chosen": self.chosen.trial, "candidates": [vars(c) for c in self.candidates]}


def shown_path(path) -> str:
    """A campaign file as provenance names it: relative to the working folder when under it, a
    bundled one by its place in the package (``fxt_offboard/missions/...``) wherever it is
    installed, any other as given."""
    p = Path(path).resolve()
    package = Path(__file__).resolve().parents[1]
    if p.is_relative_to(Path.cwd().resolve()):
        return str(p.relative_to(Path.cwd().resolve()))
    if p.is_relative_to(package):
        return str(p.relative_to(package.parent))
    return str(path)


def top_trials(study: optuna.Study, top: int) -> list[optuna.trial.FrozenTrial]:
    """The ``top`` complete trials with the lowest training objective, one per set of rounded gains."""
    done = sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: (t.value, t.number))
    out, seen = [], set()
    for t in done:
        key = tuple(sorted(rounded(t.params).items()))
        if key not in seen:
            seen.add(key)
            out.append(t)
        if len(out) == top:
            break
    return out


def select_on(client: Client, cfg: TuneConfig, trials: list[optuna.trial.FrozenTrial], base: Profile,
              validation: Campaign) -> tuple[optuna.trial.FrozenTrial, Selection]:
    """Fly every trial's written gains on ``validation`` (all at once on the cluster); the trial with
    the lowest validation objective (ties: the lower training objective) and the record of the choice."""
    flights = [(t, submit(client, validation, cfg.controller, cfg.base_profile,
                          cfg.space.overrides(rounded(t.params), base))) for t in trials]
    cands = []
    for t, futures in flights:
        o, _ = score(futures, cfg.risk)
        cands.append(Candidate(t.number, trial_value(t), o.value, o.failures, o.runs))
    chosen = min(cands, key=lambda c: (c.value, c.train_value))
    trial = next(t for t in trials if t.number == chosen.trial)
    return trial, Selection(validation, campaign_sha256(validation), tuple(cands), chosen)
