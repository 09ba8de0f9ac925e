"""Every command, run as a user runs it on the bundled inputs (stdout and stderr not a terminal, a
terminal 250 columns wide in COLUMNS): every line it prints fits 100 columns, none is a traceback,
and the commands that take more than a few seconds print progress lines on stderr (README,
"Output")."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fxt_offboard.cli.commands import COMMANDS

pytestmark = [pytest.mark.slow, pytest.mark.integration]

TINY = """
[campaign]
name = "tiny"
mission = "step_z"
controllers = ["afxtdobc", "bc"]
profiles = ["recommended"]
batch_size = 1

[[campaign.grid]]
key = "mission.scenario.mass_scale"
values = [0.95, 1.05]
"""

WIDTH = 100


def _fxt(cwd: Path, *args: str, expect: int = 0) -> tuple[list[str], list[str]]:
    env = {**os.environ, "COLUMNS": "250"}
    p = subprocess.run([sys.executable, "-m", "fxt_offboard.cli", *args], capture_output=True, text=True,
                       cwd=cwd, env=env, timeout=600, stdin=subprocess.DEVNULL)
    out, err = p.stdout.splitlines(), p.stderr.splitlines()
    assert p.returncode == expect, (args, p.returncode, p.stdout[-1500:], p.stderr[-1500:])
    assert "Traceback" not in p.stderr and "Traceback" not in p.stdout, (args, p.stderr[-3000:])
    wide = [ln for ln in out + err if len(ln) > WIDTH]
    assert not wide, (args, [f"{len(ln)}: {ln}" for ln in wide])
    return out, err


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help_fits_100_columns_on_a_wide_terminal(tmp_path, command):
    out, _ = _fxt(tmp_path, *([command] if command else []), "--help")
    assert len(out) > 5


def test_every_command_on_the_bundled_inputs_fits_100_columns(tmp_path):
    # in-process flights and the report
    _fxt(tmp_path, "simulate", "paper_steps")
    _fxt(tmp_path, "simulate", "hover", "--controller", "afxtdobc,bc", "--plot", "figs", "--csv", "csv")
    _, err = _fxt(tmp_path, "compare", "step_z", "--out", "report")
    assert err, "compare printed no progress"
    # over MAVLink (the SITL's and the offboard's lines come through run's output), then the logs
    _, err = _fxt(tmp_path, "run", "step_z", "--json", "run/step_z.json")
    assert any("%" in ln or "t =" in ln for ln in err), err[-5:]
    tlog = next((tmp_path / "run").glob("*.tlog")).relative_to(tmp_path)  # (as a user types them)
    ulg = next((tmp_path / "run").glob("*.ulg")).relative_to(tmp_path)
    _fxt(tmp_path, "replay", str(tlog))
    _, err = _fxt(tmp_path, "replay", str(tlog), "--plot", "plots", "--csv", "tables")
    assert err, "replay --plot printed no progress"
    _fxt(tmp_path, "replay", str(ulg), "--plot", "ulog-plots")
    _fxt(tmp_path, "replay", str(tlog), "--rerun")
    # campaigns, tuning and evaluation on a small campaign file
    (tmp_path / "tiny.toml").write_text(TINY)
    _, err = _fxt(tmp_path, "campaign", "tiny.toml", "--out", "camp", "--workers", "1")
    assert any("runs" in ln for ln in err), err
    _, err = _fxt(tmp_path, "tune", "bc", "--train", "tiny.toml", "--trials", "2", "--out", "tune", "--workers", "1")
    assert any("trial" in ln for ln in err), err
    _, err = _fxt(tmp_path, "evaluate", "--test", "tiny.toml", "--profiles", "recommended", "paper",
                  "--out", "eval", "--workers", "1")
    assert err, "evaluate printed no progress"


@pytest.mark.parametrize("argv", [
    ["simulate", "nothing_like_any_mission"],
    ["simulate", "hover", "--profile", "nothing_like_any_profile"],
    ["simulate", "hover", "--controller", "nothing_like_any_controller"],
    ["campaign", "nothing_like_any_campaign"],
    ["replay", "no/such/flight.tlog"],
    ["fly", "hover", "--connect", "bogus"],
])
def test_a_mistake_is_one_line_of_at_most_100_columns(tmp_path, argv):
    _, err = _fxt(tmp_path, *argv, expect=2)
    assert len([ln for ln in err if ln.strip()]) == 1, err
