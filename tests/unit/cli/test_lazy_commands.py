"""Only the command being run is imported: ``fxt --help`` imports none of the nine, and a command
does not pay for the imports of the others (the SITL, Dask, Optuna, pymavlink's dialects)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from fxt_offboard.cli.commands import COMMANDS
from fxt_offboard.cli.main import build_parser

_PROBE = """
import sys
from fxt_offboard.cli.main import build_parser
build_parser(sys.argv[1:]).format_help()
print(" ".join(sorted(m for m in sys.modules if m.split(".")[0] in
                      ("fxt_offboard", "sitl", "distributed", "optuna", "pymavlink", "numba"))))
"""


def _imported(*argv: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, timeout=120,
                         check=True)
    return set(out.stdout.split())


def test_top_level_help_imports_no_command():
    mods = _imported("--help")
    assert not {f"fxt_offboard.cli.{name}" for name in COMMANDS} & mods
    assert not {"numba", "distributed", "optuna", "pymavlink", "sitl"} & {m.split(".")[0] for m in mods}


def test_a_command_imports_only_itself():
    mods = _imported("simulate", "paper_steps")
    assert "fxt_offboard.cli.simulate" in mods
    assert not {f"fxt_offboard.cli.{name}" for name in COMMANDS if name != "simulate"} & mods
    assert not {"distributed", "optuna", "sitl"} & {m.split(".")[0] for m in mods}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_summary_is_the_commands_own(name):
    """The top-level list and the full parser name each command with the same summary."""
    full = next(a for a in build_parser()._actions if a.dest == "command")
    lazy = next(a for a in build_parser(["--help"])._actions if a.dest == "command")
    helps = {a.dest: a.help for a in full._choices_actions}
    assert helps == {a.dest: a.help for a in lazy._choices_actions}
    assert helps[name] == COMMANDS[name]
