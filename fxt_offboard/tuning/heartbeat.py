"""Stale trials, by Optuna's own heartbeat (docs/tuning.md, "Storage"): the study's storage is an
``optuna.storages.RDBStorage`` with a heartbeat interval and a grace period, and
``optuna.storages.fail_stale_trials`` fails the running trials whose heartbeat is older than the
grace period: those of a process that was killed, on this machine or another one sharing the
database.

Optuna beats the heart only inside ``Study.optimize`` (its ``_run_trial`` runs a thread from the
private ``optuna.storages._heartbeat`` around each trial); with ask-and-tell, as here, nothing
beats it (optuna issue #3293: heartbeat for ask-and-tell was discussed and not added; ``Study.ask``
warns instead). So :class:`Heartbeat` is the smallest driver on the storage's public methods: one
thread that calls ``record_heartbeat`` for every trial this process has in flight, every
:data:`HEARTBEAT_INTERVAL_S`.

Optuna never fails a running trial that has no beat at all, and ``Study.optimize`` records the
first one only after ``ask``: a process killed in between (milliseconds) leaves its trial running
for good. :meth:`Heartbeat.ask` closes that gap: it beats the queued (WAITING) trial that
``Study.ask`` is about to start, queueing one without parameters when the queue is empty (the
sampler then draws its parameters as for any trial), so that the trial is RUNNING only once it has
a beat. A process killed before the ask leaves a WAITING trial, which the next ask starts.

:data:`GRACE_PERIOD_S` = 30 s: a killed process's trials are failed once a study on the same
database checks 30-32 s after its last beat (when it is opened, before each trial it asks and when
it ends). A live process is failed only if it records no beat for 30 s, and then loses only that
trial (:func:`fxt_offboard.tuning.study.run_study` flies another in its place). The grace was 3 s:
four studies run at once on one SQLite file of a 2-core machine (eight Dask workers) then failed 494
trials of one live study as stale, one after another, because its beats waited behind the other
processes' writes for SQLite's lock longer than that. Failed trials do not count towards the
budget, and their gains are not flown again: the sampler draws new ones.
"""

from __future__ import annotations

import logging
import threading
import warnings
from types import TracebackType

import optuna
from optuna.trial import FrozenTrial, TrialState
from sqlalchemy.exc import SQLAlchemyError

__all__ = ["HEARTBEAT_INTERVAL_S", "GRACE_PERIOD_S", "heartbeat_storage", "fail_stale", "Heartbeat"]

log = logging.getLogger(__name__)

HEARTBEAT_INTERVAL_S = 1  # Optuna takes whole seconds
GRACE_PERIOD_S = 30  # seconds without a beat (a 3 s grace failed live trials: see the docstring)


def _stale(study: optuna.Study, trial: FrozenTrial) -> None:
    log.info("trial %d had no heartbeat for %d s (its process was killed or stalled): marked failed", trial.number,
             GRACE_PERIOD_S)


def heartbeat_storage(url: str) -> optuna.storages.RDBStorage:
    """The study database at ``url`` with the heartbeat on (Optuna's argument is experimental)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(url, heartbeat_interval=HEARTBEAT_INTERVAL_S, grace_period=GRACE_PERIOD_S,
                                          heartbeat_stale_trial_callback=_stale)


def fail_stale(study: optuna.Study) -> None:
    """``optuna.storages.fail_stale_trials`` (experimental in Optuna)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


class Heartbeat:
    """The heartbeat of the trials this process has in flight: ``with Heartbeat(storage, study) as hb``,
    then ``trial = hb.ask()`` instead of ``study.ask()`` and ``hb.discard(trial)`` once it is told."""

    def __init__(self, storage: optuna.storages.RDBStorage, study: optuna.Study) -> None:
        self._storage = storage
        self._study = study
        self._study_id = storage.get_study_id_from_name(study.study_name)
        self._ids: dict[int, int] = {}  # trial number -> trial id
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._failing = False  # (one warning per database outage, not one a second)
        self._thread = threading.Thread(target=self._beat, name="optuna-heartbeat", daemon=True)

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._stop.set()
        self._thread.join()

    def ask(self) -> optuna.Trial:
        """``study.ask()``, the trial beaten before it starts (see the module's docstring)."""
        study = self._study
        waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
        if not waiting:
            study.enqueue_trial({})
            waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
        self._add(waiting[0].number)
        with warnings.catch_warnings():  # "Heartbeat of storage is supposed to be used with Study.optimize"
            warnings.filterwarnings("ignore", message="Heartbeat of storage")
            trial = study.ask()
        if trial.number != waiting[0].number:  # another process started that one first
            self._discard(waiting[0].number)
            self._add(trial.number)
        return trial

    def discard(self, trial: optuna.Trial) -> None:
        self._discard(trial.number)

    def _add(self, number: int) -> None:
        trial_id = self._storage.get_trial_id_from_study_id_trial_number(self._study_id, number)
        self._storage.record_heartbeat(trial_id)
        with self._lock:
            self._ids[number] = trial_id

    def _discard(self, number: int) -> None:
        with self._lock:
            self._ids.pop(number, None)

    def beat(self) -> bool:
        """Record a heartbeat for every trial this process has in flight (what the thread does every
        :data:`HEARTBEAT_INTERVAL_S`); False when the database did not answer (logged once per outage)."""
        with self._lock:
            ids = list(self._ids.values())
        for trial_id in ids:
            try:
                self._storage.record_heartbeat(trial_id)
            except (SQLAlchemyError, optuna.exceptions.StorageInternalError) as exc:
                # a busy or unreachable database (Optuna wraps the driver's error): beat again next time
                if not self._failing:
                    cause = exc.__cause__ or exc
                    log.warning("heartbeats not recorded while the database does not answer: %s",
                                str(cause).splitlines()[0])
                self._failing = True
                return False
        self._failing = False
        return True

    def _beat(self) -> None:
        while not self._stop.wait(HEARTBEAT_INTERVAL_S):
            self.beat()
