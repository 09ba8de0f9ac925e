"""Ctrl-C while the commands are still being imported (the first second of any fxt command) is one
line and exit 130, as during a command (fxt_offboard/cli/launch.py)."""

from __future__ import annotations

import importlib.abc
import sys

import pytest

from fxt_offboard.cli import launch

pytestmark = pytest.mark.timeout(60)


class _InterruptedImport(importlib.abc.MetaPathFinder):
    """Ctrl-C arriving while ``fxt_offboard.cli.main`` is imported."""

    def find_spec(self, name, path=None, target=None):
        if name == "fxt_offboard.cli.main":
            raise KeyboardInterrupt
        return None


def test_ctrl_c_while_the_commands_are_imported_is_one_line_and_130(monkeypatch, capsys):
    monkeypatch.delitem(sys.modules, "fxt_offboard.cli.main", raising=False)
    monkeypatch.setattr(sys, "meta_path", [_InterruptedImport(), *sys.meta_path])
    rc = launch.main(["simulate", "hover", "-q"])
    captured = capsys.readouterr()
    assert rc == 130 and captured.err == "fxt: interrupted\n" and captured.out == ""


def test_the_entry_point_runs_the_command(capsys):
    assert launch.main(["simulate", "hover", "--controller", "bc", "-q"]) == 0
    assert "bc" in capsys.readouterr().out
