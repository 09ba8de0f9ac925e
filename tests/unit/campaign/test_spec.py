"""Campaign files (fxt_offboard.campaign.spec): strict loading with file and dotted key, and the
deterministic expansion into runs."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from fxt_offboard.base.airframe import airframe_path
from fxt_offboard.base.config import ConfigError
from fxt_offboard.campaign.spec import batches, expand, load_campaign, n_runs
from fxt_offboard.cli.main import main
from fxt_offboard.control.gains import profile_path
from fxt_offboard.mission import load_mission

BASE = """
[campaign]
name = "t"
mission = "step_z"
controllers = ["afxtdobc", "bc"]
profiles = ["recommended", "paper"]
seed = 9
samples = 5

[[campaign.grid]]
key = "mission.steps[1].pos_enu"
directions = [[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]]
logspace = [0.1, 10.0, 3]
base = [0.0, 0.0, 20.0]

[[campaign.sample]]
key = "mission.scenario.motor_lag"
dist = "uniform"
low = 0.0
high = 0.03

[[campaign.sample]]
key = "profile.afxtdobc.position.k1"
dist = "choice"
values = [[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]
"""


def _load(tmp_path: Path, text: str = BASE) -> object:
    p = tmp_path / "c.toml"
    p.write_text(text)
    return load_campaign(p)


def test_expansion_is_deterministic_and_every_controller_flies_every_scenario(tmp_path):
    c = _load(tmp_path)
    runs = expand(c)
    assert len(runs) == n_runs(c) == 6 * 5 * 2 * 2
    assert runs == expand(_load(tmp_path))
    # the grid: magnitudes times unit directions plus the base
    steps = sorted({tuple(round(v, 9) for v in r.overrides["mission.steps[1].pos_enu"]) for r in runs})
    assert (0.1, 0.0, 20.0) in steps and (10.0, 0.0, 20.0) in steps
    assert (0.0, round(10 / math.sqrt(2), 9), round(20 + 10 / math.sqrt(2), 9)) in steps
    # each scenario: the same draws (and noise seed) for the 2 x 2 controllers and profiles
    by = {}
    for r in runs:
        by.setdefault(r.scenario, []).append(r)
    assert len(by) == 30 and all(len(v) == 4 and len({x.values for x in v}) == 1 for v in by.values())
    assert len({v[0].overrides["mission.scenario.sensors.seed"] for v in by.values()}) == 30
    lags = [v[0].overrides["mission.scenario.motor_lag"] for v in by.values()]
    assert all(0.0 <= x <= 0.03 for x in lags) and len(set(lags)) == 30
    # another seed, other draws; the batches cut the same runs in index order
    other = expand(_load(tmp_path, BASE.replace("seed = 9", "seed = 10")))
    assert [r.values for r in other] != [r.values for r in runs]
    assert [s for b in batches(runs, 7) for s in b] == runs


@pytest.mark.parametrize("old, new, key", [
    ('name = "t"', 'name = "t"\nbogus = 1', "campaign.bogus"),
    ('dist = "uniform"', 'dist = "beta"', "campaign.sample[0].dist"),
    ("low = 0.0\n", "", "campaign.sample[0].low"),
    ("high = 0.03", "high = -1.0", "campaign.sample[0].high"),
    ('key = "mission.scenario.motor_lag"', 'key = "scenario.motor_lag"', "campaign.sample[0].key"),
    ('key = "mission.scenario.motor_lag"', 'key = "mission.steps[1].pos_enu"', "campaign.sample[0].key"),
    ("logspace = [0.1, 10.0, 3]", "logspace = [0.0, 10.0, 3]", "campaign.grid[0].logspace"),
    ("logspace = [0.1, 10.0, 3]", "", "campaign.grid[0]"),
    ('controllers = ["afxtdobc", "bc"]', 'controllers = ["pid"]', "campaign.controllers"),
    ("samples = 5", "samples = 0", "campaign.samples"),
    ('values = [[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]', 'values = []', "campaign.sample[1].values"),
    # a range numpy cannot draw from
    ("low = 0.0\nhigh = 0.03", "low = -1e308\nhigh = 1e308", "campaign.sample[0].high"),
    # values the mission or a profile would refuse in every run: refused once, at load, naming the key
    ("high = 0.03", "high = 30.0", "key 'scenario.motor_lag': expected a number in [0, 1]"),
    ("base = [0.0, 0.0, 20.0]", "base = [0.0, 0.0, 1e9]", "key 'steps[1].pos_enu[2]'"),
    ('values = [[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]', 'values = [[0.5, 0.5, 0.5], [-1.0, 1.0, 1.0]]',
     "afxtdobc.position.k1"),
])
def test_malformed_campaigns_name_the_file_and_the_key(tmp_path, old, new, key):
    assert BASE.count(old) == 1
    with pytest.raises(ConfigError) as info:
        _load(tmp_path, BASE.replace(old, new))
    assert "c.toml" in str(info.value) and key in str(info.value)


def test_a_grid_beyond_the_missions_own_limit_is_refused_before_any_run(tmp_path, capsys):
    # Given a grid on the mission's duration far beyond what a mission file may hold (1e5 s)
    text = BASE.split("[[campaign.grid]]")[0] + '[[campaign.grid]]\nkey = "mission.duration"\nvalues = [1e9]\n'
    src = tmp_path / "long.toml"
    src.write_text(text)
    # When fxt campaign is asked to fly it, Then one line names the key and the limit, exit 2,
    # and no folder is made
    rc = main(["campaign", str(src), "--out", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "mission.duration" in err[0] and "100000" in err[0], err
    assert not (tmp_path / "out").exists()


def test_bad_files_and_values_are_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign\nname=")
    r = subprocess.run([sys.executable, "-m", "fxt_offboard.cli", "campaign", str(bad)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "bad.toml" in r.stderr and "Traceback" not in r.stderr


def test_the_digest_follows_what_the_inputs_fly_not_where_they_lie(tmp_path):
    # Given a campaign flying a mission file beside it on an airframe file beside that, with a
    # profile file, and a copy of all four in another folder
    mission_text = Path(load_mission("step_z").source).read_text().replace(
        'airframe = "paper_quad"', 'airframe = "frame.toml"')
    frame_text = airframe_path("paper_quad").read_text()
    profile_text = profile_path("recommended").read_text()
    text = BASE.replace('mission = "step_z"', 'mission = "m.toml"').replace(
        'profiles = ["recommended", "paper"]', 'profiles = ["p.toml", "paper"]')
    here, there = tmp_path / "here", tmp_path / "there" / "deeper"
    for d in (here, there):
        d.mkdir(parents=True)
        (d / "m.toml").write_text(mission_text)
        (d / "frame.toml").write_text(frame_text)
        (d / "p.toml").write_text(profile_text)
    first, moved = _load(here, text), _load(there, text)
    assert load_mission(here / "m.toml").airframe == load_mission("step_z").airframe
    # When each digest is taken, Then the two agree (a folder moved can still be resumed)
    assert first.mission != moved.mission and first.digest == moved.digest
    # and an edit of what is flown changes it: the mission, its airframe, a profile, the campaign
    edits = [("m.toml", "duration = ", "duration = 1"), ("frame.toml", "mass = 0.468", "mass = 0.600"),
             ("p.toml", "[", "# an edit\n[")]
    for name, old, new in edits:
        (there / name).write_text((here / name).read_text().replace(old, new, 1))
        assert _load(there, text).digest != first.digest, name
        (there / name).write_text((here / name).read_text())
    assert _load(there, text).digest == first.digest
    assert _load(here, text.replace("seed = 9", "seed = 10")).digest != first.digest


def test_the_digest_covers_the_bundled_files_a_run_reads(tmp_path, monkeypatch):
    import fxt_offboard.campaign.spec as spec

    # Given a campaign naming a bundled mission (on a bundled airframe) and bundled profiles
    camp = _load(tmp_path)
    before = camp.digest
    real = spec._content
    # When one of those bundled files reads differently, Then so does the digest
    for name in ("step_z.toml", "paper_quad.toml", "recommended.toml", "paper.toml"):
        monkeypatch.setattr(spec, "_content", lambda path, label, name=name: real(path, label) + (
            "+" if path.name == name else ""))
        assert camp.digest != before, name
    monkeypatch.undo()
    assert camp.digest == before
    # and another version of the package gives another digest
    monkeypatch.setattr(spec, "__version__", "0.0.0")
    assert camp.digest != before
