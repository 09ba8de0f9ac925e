"""The tuning objective (fxt_offboard.tuning.objective) and the tuned profile file: the cost of a run
and of a set, identical for a given profile and seed, a written profile read back by the strict
loader, and bad input to fxt tune / fxt evaluate refused in one line with exit status 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from fxt_offboard.campaign.runner import fly_specs
from fxt_offboard.campaign.spec import load_campaign
from fxt_offboard.cli.main import main
from fxt_offboard.control.gains import bundled_profiles, load_profile, profile_path
from fxt_offboard.tuning.objective import FAILURE_COST, SAT_WEIGHT, objective, run_cost, training_specs
from fxt_offboard.tuning.profile_file import tuned_profile, write_profile
from fxt_offboard.tuning.study import prunes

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

ROW = {"outcome": "flown", "error": "", "rmse_window_x": 0.01, "rmse_window_y": 0.02, "rmse_window_z": 0.03,
       "rmse_window_yaw": 0.04, "effort_saturation_frac": 0.05}


def test_a_run_costs_its_mean_window_rmse_plus_saturation_and_a_failure_a_constant():
    assert run_cost(ROW) == pytest.approx(0.025 + SAT_WEIGHT * 0.05)
    assert run_cost({**ROW, "outcome": "lost_control"}) == FAILURE_COST
    assert run_cost({**ROW, "error": "mass_scale out of range"}) == FAILURE_COST
    assert run_cost({**ROW, "rmse_window_z": None}) == FAILURE_COST
    o = objective([ROW, {**ROW, "outcome": "lost_control"}])
    assert o.value == pytest.approx((run_cost(ROW) + FAILURE_COST) / 2) and o.failures == 1 and o.runs == 2
    assert o.rmse == pytest.approx(0.025) and o.saturation == pytest.approx(0.05)


@pytest.mark.slow
def test_the_objective_is_identical_for_a_given_profile_and_seed(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    camp = load_campaign(p)
    gains = {"baseline.position.a1": (2.0, 2.0, 2.0)}
    first = objective(fly_specs(camp, training_specs(camp, "bc", "recommended", gains)))
    again = objective(fly_specs(camp, training_specs(camp, "bc", "recommended", gains)))
    assert first == again and first.failures == 0
    # and it measures the flights: other noise seeds give another value
    other = load_campaign(_with(tmp_path, TINY.replace("seed = 3", "seed = 4")))
    assert objective(fly_specs(other, training_specs(other, "bc", "recommended", gains))).value != first.value


def _with(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "other.toml"
    p.write_text(text)
    return p


def test_a_written_tuned_profile_loads_through_the_strict_loader(tmp_path):
    rec = load_profile("recommended")
    prof = tuned_profile(rec, "tuned-bc", "bc gains tuned", {"baseline.attitude.a1": (20.5, 20.5, 7.25),
                                                              "baseline.position.a2": (3.125, 3.125, 3.125)})
    path = write_profile(tmp_path / "tuned-bc.toml", prof, {"command": "fxt tune bc ...", "seed": 1,
                                                             "training_campaign_sha256": "ab" * 32})
    assert load_profile(path) == prof
    text = path.read_text()
    assert "#   seed = 1" in text and "training_campaign_sha256 = abab" in text


@pytest.mark.parametrize("name", [n for n in bundled_profiles() if n.startswith("tuned-")])
def test_the_shipped_tuned_profiles_load_and_carry_their_provenance(name):
    prof = load_profile(name)
    assert prof.name == name
    text = profile_path(name).read_text()
    for key in ("command", "versions", "seed", "training_campaign_sha256", "objective"):
        assert f"#   {key} = " in text


@pytest.mark.parametrize("args, words", [
    (["tune", "pid", "--train", "{tiny}"], "unknown controller 'pid'"),
    (["tune", "bc", "--train", "{tiny}", "--storage", "nonsense"], "key 'storage'"),
    (["tune", "bc", "--train", "{tiny}", "--storage", "sqlite:////no/such/dir/x.db"], "reachable"),
    (["tune", "bc", "--train", "{tiny}", "--schema", "{bad}"], "bad.toml: key 'bc.gain[0].lo'"),
    (["tune", "bc", "--train", "{bad}"], "bad.toml"),
    (["evaluate", "--test", "{tiny}", "--profiles", "nosuch"], "profile"),
])
def test_bad_input_is_one_line_and_exit_status_2(tmp_path, monkeypatch, capsys, args, words):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(TINY)
    (tmp_path / "bad.toml").write_text('[bc]\n[[bc.gain]]\nkey = "baseline.position.a1"\nlo = 1.0\n')
    argv = [a.format(tiny=tmp_path / "tiny.toml", bad=tmp_path / "bad.toml") for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and "Traceback" not in err, err
    assert not (tmp_path / "tuning").exists()  # nothing written


def test_the_cvar10_risk_is_the_mean_of_the_worst_tenth_of_the_runs():
    # Given 20 runs of rising cost and one lost among them
    rows = [{**ROW, "rmse_window_x": 0.01 * (i + 1)} for i in range(19)] + [{**ROW, "outcome": "lost_control"}]
    costs = sorted(run_cost(r) for r in rows)
    o_mean, o_tail = objective(rows), objective(rows, "cvar10")
    # Then the mean is the mean of all, the risk the mean of the worst two (ceil(10 % of 20)): the lost run's
    assert o_mean.value == pytest.approx(sum(costs) / 20) and o_mean.risk == "mean"
    assert o_tail.value == pytest.approx((costs[-1] + costs[-2]) / 2) and costs[-1] == FAILURE_COST
    assert o_tail.mean == o_mean.value and o_mean.cvar10 == o_tail.value and o_tail.failures == 1
    # and a set smaller than ten runs is judged by its worst
    assert objective(rows[:5], "cvar10").value == pytest.approx(max(run_cost(r) for r in rows[:5]))
    with pytest.raises(ValueError, match="risk"):
        objective(rows, "worst")


def test_a_lost_run_prunes_its_trial_under_the_mean_risk_only():
    # Given a batch with a lost run and one flown to the end
    lost, flown = [{**ROW, "outcome": "lost_control"}, ROW], [ROW, ROW]
    # Then the mean risk ends that trial at once, and cvar10 flies it to the end (its tail needs every run)
    assert prunes("mean", lost) and not prunes("mean", flown)
    assert not prunes("cvar10", lost) and not prunes("cvar10", flown)
