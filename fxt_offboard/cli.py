"""``fxt``: the command-line entry point. Thin: parse arguments, wire library objects, print."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from fxt_offboard import __version__
from fxt_offboard.config import ConfigError

__all__ = ["main"]

log = logging.getLogger("fxt")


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


def _controllers(arg: str) -> list[str]:
    from fxt_offboard.control.controllers import CONTROLLERS

    names = list(CONTROLLERS) if arg == "all" else [s.strip().lower() for s in arg.split(",") if s.strip()]
    bad = [n for n in names if n not in CONTROLLERS]
    if bad or not names:
        raise ConfigError("", "--controller", f"'all' or a comma list of {list(CONTROLLERS)}", arg)
    return names


def cmd_simulate(args: argparse.Namespace) -> int:
    from fxt_offboard.control.gains import load_profile
    from fxt_offboard.metrics import compute_metrics
    from fxt_offboard.mission import load_mission
    from fxt_offboard.report import metrics_table, write_json
    from fxt_offboard.simulate import simulate

    mission = load_mission(args.mission)
    if args.control_rate is not None:
        mission = replace(mission, control_rate_hz=float(args.control_rate))
    profile = load_profile(args.profile)
    names = _controllers(args.controller)
    logs, results = {}, {}
    for name in names:
        label = f"{name} on {mission.name}"
        flog = simulate(mission, name, profile, progress=None if args.quiet else Progress(label))
        logs[name] = flog
        results[name] = compute_metrics(flog, mission.metrics)
    print(f"mission {mission.name} ({mission.source}), profile {profile.name}, "
          f"plant {mission.plant_rate_hz:g} Hz RK4, control {mission.control_rate_hz:g} Hz")
    print(metrics_table(results, step_stat="mean"))
    if args.json:
        path = write_json(args.json, results, {
            "mission": mission.name,
            "mission_file": str(mission.source),
            "profile": profile.name,
            "plant_rate_hz": mission.plant_rate_hz,
            "control_rate_hz": mission.control_rate_hz,
            "command": " ".join(["fxt", *sys.argv[1:]]),
        })
        print(f"metrics written to {path}")
    if args.plot:
        from fxt_offboard.plots import write_plots

        paths = write_plots(logs, args.plot)
        print(f"{len(paths)} plots written to {args.plot}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fxt", description=__doc__)
    p.add_argument("--version", action="version", version=f"fxt-offboard {__version__}")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="fly a mission in one process (no MAVLink) and print metrics")
    s.add_argument("mission", help="mission TOML file (see missions/)")
    s.add_argument("--controller", default="all", help="afxtdobc, esobc, ftbc, bc, a comma list, or all")
    s.add_argument("--profile", default="recommended", help="gain profile: paper, recommended, or a TOML path")
    s.add_argument("--json", type=Path, help="write the metrics as JSON (docs/json-schema.md)")
    s.add_argument("--plot", type=Path, help="write PNG figures into this folder")
    s.add_argument("--control-rate", type=float, help="override the mission's control rate [Hz]")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    s.set_defaults(func=cmd_simulate)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING - 10 * min(args.verbose, 2), format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"fxt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fxt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
