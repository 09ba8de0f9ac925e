"""The README says what is true: its test command is what CI runs, its quick start sets up a venv,
it lists every disturbance kind's keys, and its Python and controller examples run as written."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from fxt_offboard.mission import DISTURBANCE_KINDS

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "README.md").read_text()


def _blocks(lang: str = "") -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", README, flags=re.S | re.M)


def _quick_start() -> list[str]:
    section = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [b.strip() for b in re.findall(r"^```\n(.*?)^```", section, flags=re.S | re.M)]


def test_ci_runs_exactly_the_readme_test_command():
    install, tests = _quick_start()
    ci = [ln for ln in (REPO / ".ci" / "run").read_text().splitlines()
          if ln and not ln.startswith(("#", "set ", "cd "))]
    # the plain install's check and the page test's browser first (README: "a plain install"),
    # then exactly the test command
    assert ci == ["bash .ci/plain-install", "bash .ci/browser", tests]
    assert "`.ci/plain-install`" in README and "`.ci/browser`" in README
    # and both commands set everything up themselves, in a virtual environment first
    for cmd in (install, tests):
        assert cmd.startswith("python3 -m venv .venv && . .venv/bin/activate && python3 -m pip install")
    assert install.endswith("fxt simulate paper_steps") and tests.endswith("python3 -m pytest -q")


def test_every_disturbance_kind_and_key_is_listed():
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `(\w+)` \| (.*) \|$", README, flags=re.M)}
    for kind, cls in DISTURBANCE_KINDS.items():
        assert kind in rows, kind
        for f in dataclasses.fields(cls):
            if f.init:
                assert f"`{f.name}`" in rows[kind], (kind, f.name)


@pytest.mark.slow
def test_the_notebook_example_runs_as_written(tmp_path, monkeypatch, capsys):
    # Given the README's Python example, in a fresh folder
    (code,) = [b for b in _blocks("python") if "from fxt_offboard import load_mission, simulate" in b]
    monkeypatch.chdir(tmp_path)
    # When it is run as written
    exec(compile(code, "README.md", "exec"), {})
    # Then it printed the table and wrote what it says
    out = capsys.readouterr().out
    assert "RMSE t>=2s" in out and "afxtdobc" in out and "'index.html'" in out
    assert (tmp_path / "series" / "bc.csv").is_file() and (tmp_path / "report" / "demo" / "index.html").is_file()


@pytest.mark.slow
def test_the_batch_example_runs_as_written(capsys):
    # Given the README's batch example / When run as written
    (code,) = [b for b in _blocks("python") if "fly_batch" in b]
    exec(compile(code, "README.md", "exec"), {})
    # Then it flew the nine runs it names, tagged and scored
    out = capsys.readouterr().out
    assert out.count("'mass':") == 9 and "'freq': 2.0" in out and "True" not in out


@pytest.mark.slow
def test_the_controller_example_flies_the_paper_mission(tmp_path, monkeypatch):
    # Given the README's controller, saved as my_pd.py
    (code,) = [b for b in _blocks("python") if "class PD" in b]
    (tmp_path / "my_pd.py").write_text(code)
    assert len(code.splitlines()) <= 32
    monkeypatch.chdir(tmp_path)
    import fxt_offboard

    # When the paper mission is simulated with it, by the name the README gives
    res = fxt_offboard.simulate("paper_steps", "my_pd.py:PD")
    m = res["my_pd.py:PD"]
    # Then it flies the whole mission, tracks the 1 m steps and holds within centimetres under the disturbances
    assert m["run"]["completed"] and res.logs["my_pd.py:PD"].meta.controller == "pd"
    assert all(m["rmse_window"][a] < 0.03 for a in ("x", "y", "z"))
    for step in m["steps"]:
        for a in ("x", "y", "z"):
            assert step["axes"][a]["settled"] and step["axes"][a]["settling_s"] < 10.0
    assert math.isfinite(m["effort"]["rotor_rms_dev"])
