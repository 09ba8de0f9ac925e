"""``fxt compare MISSION``: the comparative study as a report folder (Markdown, JSON, PNGs,
index.html)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fxt_offboard.analysis import study
from fxt_offboard.cli.common import (
    Progress,
    add_command,
    add_profile_option,
    add_table_option,
    command_line,
    controllers,
    cores_ready,
    load_mission_arg,
    output_dir,
    say,
)
from fxt_offboard.control.gains import load_profile
from fxt_offboard.sim.simulate import FLIGHT_CORES

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    s = add_command(sub, "compare",
                    "Fly every controller on a mission and write a report folder: metrics.md, metrics.json, "
                    "the figures, command.txt and index.html (one self-contained page to open in a browser).",
                    "fxt compare paper_steps --profile paper --out report/paper")
    s.add_argument("mission", help="mission TOML file, or a bundled name (paper_steps, hover, step_z, "
                                   "constant_disturbance)")
    add_profile_option(s)
    s.add_argument("--controller", metavar="NAMES", default="all",
                   help="afxtdobc, esobc, ftbc, bc, a comma list, all (the four), or your own "
                        "(module:attr, file.py:attr)")
    s.add_argument("--out", type=Path, metavar="DIR", help="report folder (default: report/MISSION-PROFILE)")
    s.add_argument("--control-rate", type=float, metavar="HZ", help="override the mission's control rate [Hz]")
    s.add_argument("--no-plots", action="store_true", help="tables only")
    add_table_option(s)
    s.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    mission = load_mission_arg(args)
    profile = load_profile(args.profile)
    names = controllers(args.controller)
    out = output_dir(args.out or Path("report") / f"{mission.name}-{profile.name}", "--out")
    cores_ready(FLIGHT_CORES, args.quiet)
    res = study.simulate(mission, names, profile,
                         progress=None if args.quiet else (lambda name: Progress(f"{name} on {mission.name}")))
    if res.interrupted:
        print(file=sys.stderr)
    print(res.header())
    print(res.table(wide=args.wide), end="")
    study.compare(res, out, profile=args.profile, plots=not args.no_plots, command=command_line())
    files = [p.name for p in res.report_files]
    say(f"report written to {out}/ ({len(files)} files: {', '.join(files)}); open {out / 'index.html'}")
    if res.interrupted:
        print(f"fxt compare: interrupted while flying {res.interrupted}; the report holds "
            f"{', '.join(res) or 'no controller'}", file=sys.stderr)
        return 130
    return 0
