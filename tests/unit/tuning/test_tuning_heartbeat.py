"""Stale trials by Optuna's heartbeat (fxt_offboard.tuning.heartbeat): a trial in flight keeps
beating past the grace period and stays running; one whose process stopped beating is failed by
optuna.storages.fail_stale_trials once the grace period has passed; a trial is beaten before it
runs, so no moment of a kill leaves a running trial that can never be failed."""

from __future__ import annotations

import optuna
from optuna.trial import TrialState

from fxt_offboard.tuning.heartbeat import GRACE_PERIOD_S, HEARTBEAT_INTERVAL_S, Heartbeat, fail_stale, heartbeat_storage


def _states(study: optuna.Study) -> dict[int, str]:
    return {t.number: t.state.name for t in study.get_trials(deepcopy=False)}


def test_a_live_trial_keeps_running_and_a_dead_ones_is_failed_after_the_grace_period(tmp_path, age_heartbeats):
    url = f"sqlite:///{tmp_path / 'hb.db'}"
    storage = heartbeat_storage(url)
    study = optuna.create_study(study_name="s", storage=storage)
    study.enqueue_trial({"x": 0.5})
    with Heartbeat(storage, study) as hb:
        # Given a trial in flight here, asked from the queue
        live = hb.ask()
        # and a trial of a process killed right after asking it (its beats stop)
        with Heartbeat(heartbeat_storage(url), study) as dead:
            gone = dead.ask()
        # and another trial in flight here, a fresh draw
        fresh = hb.ask()
        assert (live.number, gone.number, fresh.number) == (0, 1, 2)
        assert live.suggest_float("x", 0.0, 1.0) == 0.5 and 0.0 <= fresh.suggest_float("x", 0.0, 1.0) <= 1.0
        # When the grace period has passed (every beat recorded so far made older than it, in the
        # database, instead of waiting), the live trials beaten since as the thread beats them
        age_heartbeats(tmp_path / "hb.db", GRACE_PERIOD_S + 2 * HEARTBEAT_INTERVAL_S)
        assert hb.beat()
        # and a study on the same database checks for stale trials
        other = optuna.load_study(study_name="s", storage=heartbeat_storage(url))
        fail_stale(other)
        # Then the dead process's trial is failed and the live ones still run
        assert _states(other) == {gone.number: "FAIL", live.number: "RUNNING", fresh.number: "RUNNING"}
        study.tell(live, 1.0)
        study.tell(fresh, 2.0)
        hb.discard(live)
        hb.discard(fresh)
    assert _states(study) == {gone.number: "FAIL", live.number: "COMPLETE", fresh.number: "COMPLETE"}
    assert not study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
