"""The ``fxt`` commands, named once: each one's module (``fxt_offboard.cli.NAME``) and the summary
the top-level help lists. Only the command being run is imported (``fxt --help`` imports none), so
a command starts without the imports of the other eight (docs/benchmarks.md, start-up)."""

from __future__ import annotations

import argparse
import shutil

from fxt_offboard.base.text import COLUMNS as MAX_COLUMNS

__all__ = ["COMMANDS", "HelpFormatter", "MAX_COLUMNS", "UserError"]

#: name -> summary, in the order ``fxt --help`` lists them
COMMANDS: dict[str, str] = {
    "simulate": "fly a mission in one process (no MAVLink) and print metrics",
    "compare": "every controller on a mission: a report folder with index.html",
    "campaign": "many flights on Dask: a sampled envelope, one Parquet table",
    "tune": "tune a controller's gains on a training campaign (Optuna on Dask)",
    "evaluate": "score profiles on held-out campaigns with the tuning objective",
    "sitl": "serve the bundled SITL autopilot on MAVLink/UDP",
    "fly": "fly a mission over MAVLink with one controller, then print its metrics",
    "run": "launch the SITL and the offboard, fly, print metrics from the tlog",
    "replay": "summarize, plot, export, re-stream or re-run a tlog (ours or any), or a ULog",
}


class UserError(Exception):
    """A mistake of the user's, said in one line naming what to do (printed as ``fxt CMD: error: ...``,
    exit status 2)."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """``--help`` with every default that says something (not None, not an off switch) and the
    description and examples (the epilog) as written, at most :data:`MAX_COLUMNS` wide however wide
    the terminal."""

    def __init__(self, prog: str, indent_increment: int = 2, max_help_position: int = 24,
                 width: int | None = None) -> None:
        columns = shutil.get_terminal_size().columns - 2 if width is None else width
        super().__init__(prog, indent_increment, max_help_position, min(columns, MAX_COLUMNS))

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        quiet = action.default in (None, False, 0, argparse.SUPPRESS) or isinstance(action.default, bool)
        if "%(default)" in text or quiet or not action.option_strings:
            return text
        return text + " (default: %(default)s)"
