"""What every command shares: progress lines, argument conversions, the help layout, checks of
the paths a command will write, and the rule that a user's mistake is one line on stderr and exit
status 2 (:class:`UserError`, :class:`~fxt_offboard.base.config.ConfigError`)."""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path
from typing import overload

from fxt_offboard.base.config import ConfigError
from fxt_offboard.base.text import fit_lines
from fxt_offboard.cli.commands import COMMANDS, HelpFormatter, UserError
from fxt_offboard.control.controllers import CONTROLLERS
from fxt_offboard.control.gains import bundled_profiles
from fxt_offboard.control.registry import controller_names
from fxt_offboard.mavlink.ports import PortInUse, check_udp_bindable
from fxt_offboard.mission import Mission, load_mission
from fxt_offboard.sim.warm import ready

__all__ = ["Progress", "controllers", "load_mission_arg", "signing_key", "command_line", "UserError", "HelpFormatter",
           "add_command", "say", "cores_ready", "output_file", "output_dir", "add_table_option", "default_tlog",
           "port_free", "LOST_CONTROL_EXIT"]

RUNS_DIR = Path("runs")
"""Where ``fxt run`` and ``fxt fly`` keep their tlogs when neither --tlog nor --json says where."""


#: exit statuses beyond 0 (done), 2 (a mistake in the command or its inputs, one line) and 130
#: (interrupted), written once (README, "Exit status"); 5 is TAKEN_OVER_EXIT (offboard/pilot.py)
FLIGHT_FAILED_EXIT = 1  # fxt fly / fxt run: the flight could not be flown (no autopilot, link lost)
NOT_A_LOG_EXIT = 3  # fxt replay: the file holds no MAVLink frame and is no ULog
RERUN_DIFFERS_EXIT = 4  # fxt replay --rerun: the re-run does not reproduce the logged commands
LOST_CONTROL_EXIT = 6  # fxt fly / fxt run: the mission's loss rules fired (scored up to the loss)

def cores_ready(cores, quiet: bool) -> None:
    """Compile or load the compiled cores a command flies before it starts timing anything, saying
    so on stderr when they are being compiled (:func:`~fxt_offboard.base.compiled.ready`)."""
    ready(cores, None if quiet else (lambda text: print(text, file=sys.stderr, flush=True)))


def say(text: str, file=None, flush: bool = False) -> None:
    """Print ``text`` with its lines fitted to 100 columns (:func:`~fxt_offboard.base.text.fit_lines`)."""
    print(fit_lines(text), file=sys.stdout if file is None else file, flush=flush)


def add_command(sub, name: str, description: str, examples: str) -> argparse.ArgumentParser:
    """A sub-command whose ``--help`` shows its defaults and its examples (its summary in the
    top-level help is :data:`~fxt_offboard.cli.commands.COMMANDS`)."""
    return sub.add_parser(name, help=COMMANDS[name], description=textwrap.fill(description, width=79),
                          formatter_class=HelpFormatter,
                          epilog="example:\n" + "\n".join("  " + ln for ln in examples.strip().splitlines()))


def add_profile_option(s: argparse.ArgumentParser) -> None:
    """``--profile``, its help naming every bundled profile (one declaration for every command)."""
    s.add_argument("--profile", default="recommended",
                   help=f"gain profile: a bundled one ({', '.join(bundled_profiles())}) or a TOML path")


def add_table_option(s: argparse.ArgumentParser) -> None:
    s.add_argument("--wide", action="store_true",
                   help="print the metrics as one full row per controller (about 220 columns) instead of "
                        "sections that fit 100 columns")


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


@overload
def output_dir(path: Path, option: str) -> Path: ...
@overload
def output_dir(path: Path | None, option: str) -> Path | None: ...
def output_dir(path: Path | None, option: str) -> Path | None:
    """A folder a command will write into: created now (with its parents), so that a path that cannot
    be one fails before any work, in one line."""
    if path is None:
        return None
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UserError(f"{option} {p}: exists and is not a folder; give a folder path")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{option} {p}: cannot create the folder ({_why(exc)}); give a writable path") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise UserError(f"{option} {p}: the folder is not writable; give a writable path")
    return p


@overload
def output_file(path: Path, option: str) -> Path: ...
@overload
def output_file(path: Path | None, option: str) -> Path | None: ...
def output_file(path: Path | None, option: str) -> Path | None:
    """A file a command will write: its folder created now and checked writable; not a folder itself."""
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{option} {p}: is a folder; give a file path")
    output_dir(p.parent if str(p.parent) else Path("."), option)
    if p.exists() and not os.access(p, os.W_OK):
        raise UserError(f"{option} {p}: the file is not writable; give a writable path")
    return p


def default_tlog(mission_name: str, controller: str, json_path: Path | None, several: bool) -> Path:
    """Where a flight's tlog goes when --tlog does not say: next to --json (``out.json`` ->
    ``out.tlog``, ``out-CONTROLLER.tlog`` for several controllers), else
    ``runs/MISSION-CONTROLLER-YYYYmmdd-HHMMSS.tlog``."""
    tag = "".join(c if c.isalnum() or c in "-_" else "_" for c in controller)
    if json_path is not None:
        return json_path.with_name(f"{json_path.stem}-{tag}.tlog" if several else f"{json_path.stem}.tlog")
    return RUNS_DIR / f"{mission_name}-{tag}-{time.strftime('%Y%m%d-%H%M%S')}.tlog"


def port_free(host: str, port: int, option: str) -> None:
    """Fail in one line, naming the holder when known, if ``host:port`` cannot be bound for UDP."""
    try:
        check_udp_bindable(host, port)
    except PortInUse as exc:
        hint = "stop it" if exc.holder else "stop what uses it"
        raise UserError(f"{exc.strerror}: {hint}, or choose another port with {option}") from None


class Progress:
    """Progress on stderr: a rewritten line on a terminal, a few plain lines otherwise."""

    def __init__(self, label: str, stream=None):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty()
        self._last = -1

    def __call__(self, frac: float) -> None:
        pct = int(frac * 100)
        if self.tty:
            if pct != self._last:
                self.stream.write(f"\r{self.label}: {pct:3d} %")
                if pct >= 100:
                    self.stream.write("\n")
                self.stream.flush()
        elif pct // 25 != self._last // 25 or (pct >= 100 > self._last):
            self.stream.write(f"{self.label}: {pct} %\n")
            self.stream.flush()
        self._last = pct


def controllers(arg: str) -> list[str]:
    """``--controller``: ``all`` (the four built-ins) or a comma list of names: built-in, registered
    (entry points) or one's own as ``module:attr`` / ``file.py:attr`` (:mod:`fxt_offboard.control.registry`)."""
    try:
        return controller_names(arg, CONTROLLERS)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def load_mission_arg(args: argparse.Namespace) -> Mission:
    """The mission file of ``args.mission``, with ``--control-rate`` applied when given."""
    mission = load_mission(args.mission)
    if getattr(args, "control_rate", None) is not None:
        mission = replace(mission, control_rate_hz=float(args.control_rate))
    return mission


def check_lockstep_rates(mission: Mission, lockstep: bool) -> None:
    """In lockstep the offboard answers every tick of the autopilot's loop, so the two rates must
    be one (in real time each runs at its own, as with a real PX4)."""
    if lockstep and mission.control_rate_hz != mission.autopilot_loop_rate_hz:
        raise UserError(f"lockstep: the offboard answers every autopilot tick, so control_rate_hz "
                        f"({mission.control_rate_hz:g} Hz) must equal autopilot_rate_hz "
                        f"({mission.autopilot_loop_rate_hz:g} Hz) in {mission.source}; or fly --realtime")


def signing_key(args: argparse.Namespace) -> bytes | None:
    """``--signing-key FILE``: 32 raw bytes or a passphrase (None without the option)."""
    path: Path | None = getattr(args, "signing_key", None)
    if not path:
        return None
    from fxt_offboard.mavlink.signing import SigningError, load_key  # pymavlink's dialect: 25 ms of start-up

    try:
        return load_key(path)
    except SigningError as exc:
        raise ConfigError(str(path), "--signing-key", "32 raw bytes or a passphrase", str(exc)) from None


def command_line() -> str:
    """The command as typed (for reports)."""
    return " ".join(["fxt", *sys.argv[1:]])
