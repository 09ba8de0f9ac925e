"""``fxt simulate MISSION``: fly the mission in one process (no MAVLink) and print the metrics."""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

from fxt_offboard.analysis.study import simulate
from fxt_offboard.cli.common import (
    Progress,
    UserError,
    add_command,
    add_profile_option,
    add_table_option,
    command_line,
    controllers,
    cores_ready,
    load_mission_arg,
    output_dir,
    output_file,
    say,
)
from fxt_offboard.control.gains import load_profile
from fxt_offboard.sim.simulate import FLIGHT_CORES

__all__ = ["add_parser", "run", "write_outputs"]


def add_parser(sub) -> None:
    s = add_command(sub, "simulate",
                    "Fly a mission in this process with one or more controllers and print their metrics.",
                    "fxt simulate paper_steps --controller afxtdobc,bc --plot figs/ --csv series/")
    s.add_argument("mission", help="mission TOML file, or a bundled name (paper_steps, hover, step_z, "
                                   "constant_disturbance)")
    s.add_argument("--controller", metavar="NAMES", default="all",
                   help="afxtdobc, esobc, ftbc, bc, a comma list, all (the four), or your own "
                        "(module:attr, file.py:attr)")
    add_profile_option(s)
    s.add_argument("--json", type=Path, metavar="FILE", help="write the metrics as JSON (docs/json-schema.md)")
    s.add_argument("--plot", type=Path, metavar="DIR", help="write PNG figures into this folder")
    s.add_argument("--csv", type=Path, metavar="DIR",
                   help="write each controller's per-tick flight log as CSV into this folder")
    s.add_argument("--parquet", type=Path, metavar="DIR", help="the same as Parquet (needs pyarrow)")
    s.add_argument("--control-rate", type=float, metavar="HZ", help="override the mission's control rate [Hz]")
    add_table_option(s)
    s.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    s.set_defaults(func=run)


def _check_parquet(args: argparse.Namespace) -> None:
    if getattr(args, "parquet", None) is None:
        return
    if importlib.util.find_spec("pyarrow") is None:  # an optional dependency
        raise UserError("--parquet needs pyarrow: python3 -m pip install pyarrow (or use --csv)")


def write_outputs(res, args: argparse.Namespace, **json_extra) -> None:
    """--json, --plot, --csv, --parquet of a :class:`Results`, saying exactly what was written."""
    if args.json:
        print(f"metrics written to {res.write_json(args.json, command=command_line(), **json_extra)}")
    if getattr(args, "plot", None):
        paths = res.plot(args.plot)
        say(f"{len(paths)} plots written to {args.plot}: {', '.join(p.name for p in paths)}")
    for fmt in ("csv", "parquet"):
        folder = getattr(args, fmt, None)
        if folder:
            paths = res.export(folder, fmt)
            say(f"{len(paths)} {fmt.upper()} flight logs written to {folder}: {', '.join(p.name for p in paths)}")


def run(args: argparse.Namespace) -> int:
    mission = load_mission_arg(args)
    profile = load_profile(args.profile)
    names = controllers(args.controller)
    output_file(args.json, "--json")
    for opt in ("plot", "csv", "parquet"):
        output_dir(getattr(args, opt), f"--{opt}")
    _check_parquet(args)
    cores_ready(FLIGHT_CORES, args.quiet)
    res = simulate(mission, names, profile,
                   progress=None if args.quiet else (lambda name: Progress(f"{name} on {mission.name}")))
    if res.interrupted:
        print(file=sys.stderr)
    print(res.header())
    print(res.table(wide=args.wide), end="")
    write_outputs(res, args)
    if res.interrupted:
        done = ", ".join(res) or "none"
        print(f"fxt simulate: interrupted while flying {res.interrupted}; finished: {done}", file=sys.stderr)
        return 130
    return 0
