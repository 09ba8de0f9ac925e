"""A mistyped name (mission, controller, profile, campaign) is one line of at most 100 columns,
exit 2, naming the closest name, or else what there is (or where to see it: the lists of bundled
missions and campaigns do not fit one line); a mission given where a campaign is expected says so."""

from __future__ import annotations

import pytest

from fxt_offboard.base.config import did_you_mean
from fxt_offboard.cli.main import main
from fxt_offboard.mission import load_mission

pytestmark = pytest.mark.timeout(120)


def test_the_closest_name_is_suggested_and_only_a_close_one():
    assert did_you_mean("paper_step", ["hover", "paper_steps", "step_z"]) == "did you mean 'paper_steps'?"
    assert did_you_mean("zzzz", ["hover", "paper_steps"]) == ""


@pytest.mark.parametrize(("argv", "says"), [
    (["simulate", "paper_step", "-q"], ["no mission", "'paper_step'", "did you mean 'paper_steps'?"]),
    (["simulate", "paper_step.toml", "-q"], ["did you mean 'paper_steps'?"]),
    (["simulate", "xyzzy", "-q"], ["no mission", "'xyzzy'", "(--help lists them)"]),
    (["simulate", "x" * 200, "-q"], ["no mission", "'xxxxxxxxxxxxxxxxxxxxx...'"]),
    (["simulate", "hover", "--controller", "afxdobc", "-q"], ["did you mean 'afxtdobc'?"]),
    (["simulate", "hover", "--controller", "pid", "-q"], ["'pid'", "afxtdobc, esobc, ftbc, bc, module:attr"]),
    (["simulate", "hover", "--profile", "recomended", "-q"], ["did you mean 'recommended'?"]),
    (["campaign", "robustnes", "-q"], ["did you mean 'robustness'?"]),
    (["campaign", "nothing_like_it", "-q"], ["no campaign", "(--help lists them)"]),
    (["tune", "esbc", "--train", "tuning_train"], ["did you mean 'esobc'?"]),
    (["tune", "pid", "--train", "tuning_train"], ["'pid'", "afxtdobc, esobc, ftbc, bc"]),
])
def test_a_mistyped_name_is_one_line_with_the_closest(tmp_path, monkeypatch, capsys, argv, says):
    monkeypatch.chdir(tmp_path)
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert all(s in err[0] for s in says), err[0]
    assert len(err[0]) <= 100, err[0]
    assert not list(tmp_path.iterdir())  # (refused before anything was written)


def test_a_mission_given_to_campaign_says_it_is_a_mission(tmp_path, capsys):
    rc = main(["campaign", load_mission("hover").source, "--out", str(tmp_path / "c"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "a mission file" in err[0] and "fxt simulate" in err[0], err
    assert not (tmp_path / "c").exists()
