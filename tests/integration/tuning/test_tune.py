"""fxt tune and fxt evaluate as a user runs them: a tiny study end to end on a short mission (the
tuned profile loads through the strict loader, its recorded objective is what its gains fly, and it
is never worse on its training set than the profile it started from), and a study killed mid-way
resumed from its SQLite file with every finished trial kept."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from fxt_offboard.campaign.runner import fly_specs
from fxt_offboard.campaign.spec import load_campaign
from fxt_offboard.control.gains import load_profile
from fxt_offboard.tuning.heartbeat import GRACE_PERIOD_S
from fxt_offboard.tuning.objective import objective, training_specs
from fxt_offboard.tuning.study import campaign_sha256

pytestmark = pytest.mark.slow

TINY = """
[campaign]
name = "tiny"
mission = "step_z"
controllers = ["bc"]
profiles = ["recommended"]
seed = 3
samples = 2
batch_size = 1
noise_seed = "per_run"

[[campaign.sample]]
key = "mission.scenario.mass_scale"
dist = "uniform"
low = 0.9
high = 1.1
"""


def _fxt(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxt_offboard.cli", *args], capture_output=True, text=True,
                          timeout=150, cwd=cwd)


def _finished(db: Path, name: str) -> list[optuna.trial.FrozenTrial]:
    study = optuna.load_study(study_name=name, storage=f"sqlite:///{db}")
    return study.get_trials(states=(TrialState.COMPLETE, TrialState.PRUNED))


def _most_in_flight(trials: list[optuna.trial.FrozenTrial]) -> int:
    """The most finished trials that were running at one moment (from their start and end times)."""
    spans = [(t.datetime_start, t.datetime_complete) for t in trials]
    return max(sum(1 for a, b in spans if a <= start < b) for start, _ in spans)


@pytest.mark.timeout(300)
def test_a_tiny_study_end_to_end_writes_a_profile_that_loads_and_flies_its_recorded_objective(tmp_path):
    (tmp_path / "tiny.toml").write_text(TINY)
    # When a tiny study is run and its profile evaluated, as a user would
    r = _fxt("tune", "bc", "--train", "tiny.toml", "--trials", "4", "--workers", "1", "--seed", "2", "--out", "out",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stderr.count("trial ") == 4 and "best" in r.stderr  # progress per trial
    out = tmp_path / "out"
    assert {p.name for p in out.iterdir()} >= {"tuned-bc.toml", "trials.json", "history.png", "importances.png"}
    trials = json.loads((out / "trials.json").read_text())
    assert len(trials) == 4 and trials[0]["user_attrs"]["origin"] == "the gains of recommended"
    # with at most workers + 1 trials in flight, though each trial is two batches (a trial that
    # ends makes room for one, not each batch)
    assert _most_in_flight(_finished(tmp_path / "tune.db", "bc-tiny")) <= 2
    # Then the profile loads through the strict loader, with its provenance
    prof = load_profile(out / "tuned-bc.toml")
    text = (out / "tuned-bc.toml").read_text()
    assert prof.name == "tuned-bc" and "#   command = fxt tune bc --train tiny.toml" in text
    # with what it does on the paper mission, against the profile it started from
    assert "#   paper_mission = paper_steps flown once in process: cost " in text
    assert "on the paper mission (paper_steps, one flight): cost " in r.stdout
    camp = load_campaign(tmp_path / "tiny.toml")
    assert f"#   training_campaign_sha256 = {campaign_sha256(camp)}" in text
    # and its file flies the objective it records, no worse than the profile it started from
    tuned = objective(fly_specs(camp, training_specs(camp, "bc", str(out / "tuned-bc.toml"))))
    start = objective(fly_specs(camp, training_specs(camp, "bc", "recommended")))
    assert f"#   objective = {tuned.value:.6g} " in text
    assert tuned.value <= start.value
    # When the held-out comparison is run on it
    r = _fxt("evaluate", "--test", "tiny.toml", "--profiles", "recommended", "out/tuned-bc.toml", "--controller", "bc",
             "--workers", "1", "--out", "ev", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    cells = json.loads((tmp_path / "ev" / "evaluation.json").read_text())["cells"]
    got = {(c["controller"], c["profile"]): c["value"] for c in cells}
    assert got == {("bc", "recommended"): start.value, ("bc", "tuned-bc"): tuned.value}
    assert "| bc | tuned-bc |" in r.stdout
    # and the two are compared scenario by scenario, with intervals
    (q,) = json.loads((tmp_path / "ev" / "evaluation.json").read_text())["paired"]["tiny"]["pairs"]
    assert (q["a"], q["b"], q["n"]) == ("bc/recommended", "bc/tuned-bc", start.runs)
    assert q["win_ci"][0] <= q["win_rate"] <= q["win_ci"][1] and q["diff_ci"][0] <= q["mean_diff"] <= q["diff_ci"][1]
    assert "paired on tiny: bc/" in r.stdout and "Paired on tiny" in (tmp_path / "ev" / "evaluation.md").read_text()
    # with a progress line per profile scored (-q: none)
    assert [ln.split(":")[0] for ln in r.stderr.splitlines() if "objective" in ln] == ["1/2", "2/2"], r.stderr
    # When the finished study is asked again, with a validation campaign of other draws
    (tmp_path / "val.toml").write_text(TINY.replace('name = "tiny"', 'name = "val"').replace("seed = 3", "seed = 4"))
    r = _fxt("tune", "bc", "--train", "tiny.toml", "--trials", "4", "--workers", "1", "--seed", "2", "--out", "sel",
             "--validate", "val.toml", "--top", "3", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "trial " not in r.stderr  # no trial flown again: the budget was spent
    # Then the written gains are those of the top-3 trial that flies the validation set best
    sel = json.loads((tmp_path / "sel" / "validation.json").read_text())
    top = sorted((t for t in trials if t["state"] == "COMPLETE"), key=lambda t: (t["value"], t["number"]))[:3]
    assert [c["trial"] for c in sel["candidates"]] == [t["number"] for t in top]
    val = load_campaign(tmp_path / "val.toml")
    chosen = min(sel["candidates"], key=lambda c: (c["value"], c["train_value"]))
    assert sel["chosen"] == chosen["trial"]
    flown = objective(fly_specs(val, training_specs(val, "bc", str(tmp_path / "sel" / "tuned-bc.toml"))))
    assert flown.value == chosen["value"]
    assert f"written #{chosen['trial']} " in r.stdout
    assert "#   selection = the best on campaign val " in (tmp_path / "sel" / "tuned-bc.toml").read_text()


@pytest.mark.timeout(300)
def test_a_study_killed_mid_way_resumes_from_sqlite_with_its_finished_trials_kept(tmp_path, age_heartbeats):
    (tmp_path / "tiny.toml").write_text(TINY)
    db = tmp_path / "tune.db"
    cmd = [sys.executable, "-m", "fxt_offboard.cli", "tune", "bc", "--train", "tiny.toml", "--workers", "1",
           "--in-flight", "1", "--storage", f"sqlite:///{db}", "--out", "out", "-q"]
    # Given a study of many trials killed (with its cluster) once a few have finished
    p = subprocess.Popen([*cmd, "--trials", "200"], cwd=tmp_path, start_new_session=True, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 150
        while time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.5)
            if db.exists() and len(_safe_finished(db)) >= 3:
                break
    finally:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=20)
    before = {t.number: (t.value, t.params) for t in _finished(db, "bc-tiny")}
    assert 3 <= len(before) < 200
    age_heartbeats(db, GRACE_PERIOD_S + 2)  # (and the grace period passed since its last beats)
    # When the same command is run again with a budget of two more trials
    r = subprocess.run([*cmd, "--trials", str(len(before) + 2)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=150)
    assert r.returncode == 0, r.stderr[-3000:]
    # Then the finished trials are kept as they were, two more are flown, none is left running
    after = _finished(db, "bc-tiny")
    assert len(after) == len(before) + 2
    assert {t.number: (t.value, t.params) for t in after if t.number in before} == before
    study = optuna.load_study(study_name="bc-tiny", storage=f"sqlite:///{db}")
    assert not study.get_trials(states=(TrialState.RUNNING,))
    assert f"{len(before) + 2} trials (2 flown now)" in r.stdout
    assert _most_in_flight(after) == 1  # (--in-flight 1)


def _safe_finished(db: Path) -> list:
    import sqlalchemy.exc

    try:
        return _finished(db, "bc-tiny")
    except KeyError:  # the study is not created yet
        return []
    except sqlalchemy.exc.IntegrityError:  # the schema being created by the tune process at this very moment
        return []


@pytest.mark.slow
def test_a_study_database_locked_mid_study_is_one_line_and_the_study_resumes(tmp_path):
    import sqlite3

    # Given a long study under way on SQLite
    (tmp_path / "tiny.toml").write_text(TINY)
    db = tmp_path / "study.db"
    cmd = [sys.executable, "-m", "fxt_offboard.cli", "tune", "bc", "--train", "tiny.toml", "--trials", "500",
           "--workers", "1", "--storage", f"sqlite:///{db}", "--out", "out"]
    p = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # (a progress line per trial told: read until two, a blocking read the test's timeout guards)
        told = []
        while len(told) < 2:
            line = p.stderr.readline()
            assert line, "the study ended first"
            told += [line] if line.startswith("trial") else []
        with sqlite3.connect(db, timeout=30) as con:
            done = con.execute("SELECT COUNT(*) FROM trials WHERE state IN ('COMPLETE', 'PRUNED')").fetchone()[0]
        assert done >= 2
        # When another process holds the database locked for longer than SQLite waits
        con = sqlite3.connect(db, isolation_level=None, timeout=30)
        con.execute("BEGIN EXCLUSIVE")
        try:
            _, err = p.communicate(timeout=120)
        finally:
            con.execute("ROLLBACK")
            con.close()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    # Then tune stops with one error line naming the database and how to resume, exit 2, no traceback
    assert p.returncode == 2 and "Traceback" not in err, err[-3000:]
    errors = [ln for ln in err.splitlines() if ln.startswith("fxt tune: error:")]
    assert len(errors) == 1 and str(db) in errors[0] and "run the same command again" in errors[0], err[-2000:]
    # and the trials told before the lock are kept in the study
    study = optuna.load_study(study_name="bc-tiny", storage=f"sqlite:///{db}")
    assert len(study.get_trials(states=(TrialState.COMPLETE, TrialState.PRUNED))) >= done


@pytest.mark.slow
def test_two_tunes_on_one_study_share_its_budget(tmp_path):
    # Given one study database and two fxt tune processes started on it at once, each asked for 6
    (tmp_path / "tiny.toml").write_text(TINY)
    db = tmp_path / "shared.db"
    cmd = [sys.executable, "-m", "fxt_offboard.cli", "tune", "bc", "--train", "tiny.toml", "--trials", "6",
           "--workers", "1", "--storage", f"sqlite:///{db}", "-q"]
    first = subprocess.run([*cmd, "--out", "a", "--trials", "1"], cwd=tmp_path, capture_output=True, text=True,
                           timeout=240)  # (the study made once, so that both open it)
    assert first.returncode == 0, first.stderr[-2000:]
    procs = [subprocess.Popen([*cmd, "--out", out], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for out in ("b", "c")]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    # When both have finished, Then the study holds the 6 trials asked for, not 12
    assert [p.returncode for p in procs] == [0, 0], [e[-1500:] for e in errs]
    study = optuna.load_study(study_name="bc-tiny", storage=f"sqlite:///{db}")
    done = study.get_trials(states=(TrialState.COMPLETE, TrialState.PRUNED))
    assert len(done) == 6, [t.state for t in study.trials]
