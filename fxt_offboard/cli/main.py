"""Fly a quadrotor with fixed-time control (AFxTDOBC) and the paper's three baselines, compare them,
and replay what was flown:

  simulate  fly a mission in this process and print the metrics (the quickest start)
  compare   the same, as a report folder: tables, figures, index.html
  campaign  thousands of flights over a sampled envelope, on Dask, one Parquet table
  tune      tune a controller's gains on a training campaign (Optuna, trials on Dask)
  evaluate  score profiles on held-out campaigns with the tuning objective
  sitl      serve the bundled PX4-like autopilot over MAVLink/UDP
  fly       fly a mission over MAVLink against that SITL (or a PX4), like a companion computer
  run       sitl + fly as two processes in one command, metrics from the recorded tlog
  replay    look inside any tlog: summary, plots, CSV, metrics of our flights, re-stream, re-run

Missions are TOML files or the bundled names (paper_steps, hover, step_z, constant_disturbance).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import logging
import os
import sys
import textwrap
from collections.abc import Sequence

from fxt_offboard import __version__
from fxt_offboard.base.config import ConfigError
from fxt_offboard.base.text import fit_lines
from fxt_offboard.cli.commands import COMMANDS, HelpFormatter, UserError
from fxt_offboard.mission.loader import bundled_missions

__all__ = ["main", "build_parser"]

_EXAMPLES = """examples:
  fxt simulate paper_steps                      the paper's mission, all four controllers
  fxt simulate paper_steps --controller afxtdobc,bc --plot figs/
  fxt compare paper_steps --out report/         report/index.html to open in a browser
  fxt run step_z --controller afxtdobc          over MAVLink: SITL and offboard in one command
  fxt replay runs/step_z-afxtdobc-*.tlog --plot plots/

Ctrl-C: simulate and compare keep (and print) the controllers that finished; run and fly land the
vehicle, keep the tlog and report the flight as incomplete. Exit status: 0 done, 1 (fly, run) the
flight could not be flown, 2 a mistake in the command or its files (one line on stderr), 3 (replay)
not a log, 4 (replay --rerun) the re-run differs, 5 (fly, run) the vehicle was taken from the
offboard by a pilot, a ground station or a failsafe, 130 interrupted.
"""


def _description() -> str:
    """The module's first paragraph (the commands are listed once, by argparse, below it) and the
    bundled missions, all of them."""
    first = (__doc__ or "").split("\n\n")[0].rstrip(":")
    missions = textwrap.fill(f"Missions are TOML files or the bundled names ({', '.join(bundled_missions())}); "
                             "fxt COMMAND --help for each command.", width=99)
    return f"{first}.\n\n{missions}"


def _command_in(argv: Sequence[str]) -> str | None:
    """The command named on the line: the first word that is not one of the top-level options
    (which take no value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser, or (given the command line) one in which only the command it names is
    imported and built in full; the other commands are listed by their summaries."""
    chosen = None if argv is None else _command_in(argv)
    p = argparse.ArgumentParser(prog="fxt", description=_description(), epilog=_EXAMPLES,
                                formatter_class=HelpFormatter)
    p.add_argument("--version", action="version", version=f"fxt-offboard {__version__}")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv: debug)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, summary in COMMANDS.items():
        if argv is None or name == chosen:
            importlib.import_module(f"fxt_offboard.cli.{name}").add_parser(sub)
        else:
            sub.add_parser(name, help=summary)
    return p


class _Fitted(logging.Formatter):
    """Log lines fitted to 100 columns, as every line a command prints (README, "Output")."""

    def format(self, record: logging.LogRecord) -> str:
        return fit_lines(super().format(record))


def _os_error(exc: OSError) -> str:
    name = errno.errorcode.get(exc.errno or 0, "")
    what = exc.strerror or str(exc)
    where = f"{exc.filename}: " if exc.filename else ""
    hint = {errno.ENOSPC: "free some space", errno.EACCES: "give a writable path",
            errno.EROFS: "give a writable path", errno.ENOENT: "check the path"}.get(exc.errno or 0, "")
    return f"{where}{what}{f' ({name})' if name else ''}{f': {hint}' if hint else ''}"


def _dask_log_level(verbose: int) -> None:
    """Dask's own loggers at WARNING, INFO with -v, DEBUG with -vv (Dask sets ``distributed`` to
    INFO when it is imported, and its records reach the handler configured here): through Dask's
    configuration, read when ``distributed`` is imported in this process and in the workers it
    starts (``DASK_LOGGING__DISTRIBUTED``; a value the user set is kept), and on the logger itself
    when it is imported already."""
    level = ("warning", "info", "debug")[min(verbose, 2)]
    chosen = os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", level).upper()
    if "distributed" in sys.modules and chosen in logging.getLevelNamesMapping():
        logging.getLogger("distributed").setLevel(chosen)


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    handler = logging.StreamHandler()
    handler.setFormatter(_Fitted("%(levelname)s %(name)s: %(message)s"))
    logging.basicConfig(level=logging.WARNING - 10 * min(args.verbose, 2), handlers=[handler])
    _dask_log_level(args.verbose)
    prog = f"fxt {args.command}"
    try:
        return args.func(args)
    except (ConfigError, UserError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, a file that vanished or became unwritable while working
        print(f"{prog}: error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
