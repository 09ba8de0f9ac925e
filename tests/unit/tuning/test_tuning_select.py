"""How a tuned profile's provenance names a campaign file: relative to the working folder under
it, a bundled one by its place in the package from anywhere, any other as given."""

from __future__ import annotations

from fxt_offboard.campaign.spec import campaigns_dir
from fxt_offboard.tuning.select import shown_path


def test_a_bundled_campaign_is_named_by_its_place_in_the_package_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert shown_path(campaigns_dir() / "tuning_test.toml") == "fxt_offboard/missions/campaigns/tuning_test.toml"


def test_a_file_under_the_working_folder_is_relative_and_any_other_as_given(tmp_path, monkeypatch):
    (tmp_path / "mine").mkdir()
    monkeypatch.chdir(tmp_path / "mine")
    assert shown_path(tmp_path / "mine" / "train.toml") == "train.toml"
    assert shown_path(tmp_path / "other.toml") == str(tmp_path / "other.toml")
