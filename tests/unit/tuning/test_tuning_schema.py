"""The tunable-gain schema (fxt_offboard.tuning.schema): the bundled one covers the four controllers
and can express profile R, a malformed one is refused naming the file and the dotted key, and a
trial's parameters become the profile keys they stand for."""

from __future__ import annotations

import pytest

from fxt_offboard.base.config import ConfigError, replaced
from fxt_offboard.control.controllers import CONTROLLERS
from fxt_offboard.control.gains import load_profile
from fxt_offboard.tuning.schema import load_schema, schema_path

GOOD = """
[bc]
[[bc.gain]]
key = "baseline.attitude.a1"
axes = "xy_z"
low = 2.0
high = 60.0
scale = "log"

[[bc.gain]]
key = "ftbc.alpha"
axes = "scalar"
low = 0.3
high = 0.9
scale = "linear"
"""


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_the_bundled_schema_covers_every_controller_and_can_express_profile_r(controller):
    space = load_schema(controller)
    rec = load_profile("recommended")
    x0 = space.base_params(rec)
    # the first trial of every study is profile R's own gains, written back exactly
    assert x0 is not None and set(x0) == set(space.names())
    assert replaced(rec, space.overrides(x0, rec)) == rec
    # every controller tunes only keys of its own law (and the baselines' shared loop gains)
    own = {"afxtdobc": ("afxtdobc.",), "bc": ("baseline.",), "ftbc": ("baseline.", "ftbc."),
           "esobc": ("baseline.", "esobc.")}[controller]
    assert all(g.key.startswith(own) for g in space.gains)


def test_a_trial_fills_the_axes_its_groups_stand_for(tmp_path):
    rec = load_profile("recommended")
    (tmp_path / "s.toml").write_text(GOOD)
    space = load_schema("bc", tmp_path / "s.toml")
    assert space.names() == ["baseline.attitude.a1:xy", "baseline.attitude.a1:z", "ftbc.alpha"]
    over = space.overrides({"baseline.attitude.a1:xy": 20.0, "baseline.attitude.a1:z": 5.0, "ftbc.alpha": 0.7}, rec)
    assert over == {"baseline.attitude.a1": (20.0, 20.0, 5.0), "ftbc.alpha": 0.7}


@pytest.mark.parametrize("old, new, key", [
    ("[bc]\n[[bc.gain]]", "[pid]\n[[pid.gain]]", "pid"),
    ('scale = "log"', 'scle = "log"', "bc.gain[0].scle"),
    ('key = "baseline.attitude.a1"', 'key = "baseline.attitude.a9"', "bc.gain[0].key"),
    ('axes = "xy_z"', 'axes = "scalar"', "bc.gain[0].axes"),
    ('axes = "xy_z"', 'axes = "xz"', "bc.gain[0].axes"),
    ("high = 0.9", "high = 1.5", "bc.gain[1].high"),    # ftbc.alpha < 1
    ("low = 2.0", "low = 80.0", "bc.gain[0].high"),     # low >= high
    ('scale = "linear"', 'scale = "cubic"', "bc.gain[1].scale"),
])
def test_a_malformed_schema_names_the_file_and_the_dotted_key(tmp_path, old, new, key):
    assert GOOD.count(old) == 1
    p = tmp_path / "schema.toml"
    p.write_text(GOOD.replace(old, new))
    with pytest.raises(ConfigError) as info:
        load_schema("bc", p)
    assert str(p) in str(info.value) and f"'{key}" in str(info.value)


def test_a_controller_missing_from_the_schema_is_refused(tmp_path):
    p = tmp_path / "schema.toml"
    p.write_text(GOOD)
    with pytest.raises(ConfigError, match="afxtdobc"):
        load_schema("afxtdobc", p)
    assert schema_path().is_file()


def test_a_stored_study_is_resumed_only_for_the_same_controller_and_campaign(tmp_path):
    import optuna

    from fxt_offboard.campaign.spec import load_campaign
    from fxt_offboard.tuning.study import TuneConfig, open_study

    camp = load_campaign("tuning_train")
    rec = load_profile("recommended")
    url = f"sqlite:///{tmp_path / 't.db'}"
    cfg = TuneConfig("bc", load_schema("bc"), camp, storage=url, study="s", sampler="cmaes")
    study = open_study(cfg, rec)
    # CMA-ES when asked for, and the first trial waiting is profile R's own gains
    assert isinstance(study.sampler, optuna.samplers.CmaEsSampler)
    (first,) = study.get_trials(states=(optuna.trial.TrialState.WAITING,))
    assert first.system_attrs["fixed_params"] == load_schema("bc").base_params(rec)
    # the same study again is loaded; another controller under its name is refused
    assert open_study(cfg, rec).study_name == "s"
    other = TuneConfig("esobc", load_schema("esobc"), camp, storage=url, study="s")
    with pytest.raises(ConfigError, match="the same controller, training campaign and search space"):
        open_study(other, rec)
    # and so is the same controller under another risk: a study's trials are of one objective
    import dataclasses

    with pytest.raises(ConfigError, match="the same controller, training campaign and search space"):
        open_study(dataclasses.replace(cfg, risk="cvar10"), rec)
