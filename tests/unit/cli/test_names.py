"""A mistyped name (mission, controller, profile, campaign) is one line, exit 2, listing what there
is and the closest name; a mission given where a campaign is expected says so."""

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
    (["simulate", "paper_step", "-q"], ["did you mean 'paper_steps'?", "hover", "step_z"]),
    (["simulate", "paper_step.toml", "-q"], ["did you mean 'paper_steps'?"]),
    (["simulate", "hover", "--controller", "afxdobc", "-q"], ["did you mean 'afxtdobc'?", "module:attr"]),
    (["simulate", "hover", "--profile", "recomended", "-q"], ["did you mean 'recommended'?", "saturation_aware"]),
    (["campaign", "robustnes", "-q"], ["did you mean 'robustness'?", "fxt_settling"]),
    (["tune", "esbc", "--train", "tuning_train"], ["did you mean 'esobc'?"]),
])
def test_a_mistyped_name_is_one_line_with_the_closest(tmp_path, monkeypatch, capsys, argv, says):
    monkeypatch.chdir(tmp_path)
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert all(s in err[0] for s in says), err[0]
    assert not list(tmp_path.iterdir())  # (refused before anything was written)


def test_a_mission_given_to_campaign_says_it_is_a_mission(tmp_path, capsys):
    rc = main(["campaign", load_mission("hover").source, "--out", str(tmp_path / "c"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "a mission file" in err[0] and "fxt simulate" in err[0], err
    assert not (tmp_path / "c").exists()
