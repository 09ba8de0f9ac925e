"""``fxt replay FILE.tlog``: summary of any tlog (ours, ArduPilot, PX4), plots, CSV; for ours also the
metrics; ``--to`` re-streams it, ``--rerun`` feeds it to a controller. ``fxt replay FILE.ulg``: the
summary, plots and CSV of a PX4 flight log (the SITL's or a real PX4's)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fxt_offboard.analysis import replay
from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog
from fxt_offboard.analysis.metrics import compute_metrics
from fxt_offboard.analysis.outcome import score_flight
from fxt_offboard.analysis.replay_csv import export_csv, export_named_arrays
from fxt_offboard.analysis.replay_ulog import (
    UlogError,
    export_ulog_csv,
    format_ulog_summary,
    is_ulog,
    read_ulog,
    summarize_ulog,
)
from fxt_offboard.analysis.rerun import rerun
from fxt_offboard.analysis.restream import restream_to_url
from fxt_offboard.analysis.results import Results, run_block
from fxt_offboard.base.config import ConfigError, no_such_file
from fxt_offboard.cli.common import (
    NOT_A_LOG_EXIT,
    RERUN_DIFFERS_EXIT,
    Progress,
    UserError,
    add_command,
    add_table_option,
    output_dir,
    output_file,
    say,
)
from fxt_offboard.mavlink.tlog import TlogContents, read_tlog
from fxt_offboard.mission import MetricWindows, Mission, load_mission, missions_dir

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    s = add_command(sub, "replay",
                    "Look inside any tlog (ours, ArduPilot's, PX4's): messages, rates, modes, arming, gaps; "
                    "plots and CSV tables; for our flights also the metrics. --to re-streams it to a ground "
                    "station, --rerun feeds our flight's states to a controller and compares its outputs. "
                    "A PX4 flight log (.ulg: the SITL's, or a real PX4's) gets its summary (topics, modes, "
                    "messages, parameters), plots and one CSV per topic.",
                    "fxt replay flight.tlog --plot plots/ --csv tables/ --json metrics.json\n"
                    "fxt replay runs/logs/2025-01-31/12_00_00.ulg --plot plots/")
    s.add_argument("tlog", metavar="FILE", help="a .tlog file, or a ULog (.ulg)")
    s.add_argument("--plot", type=Path, metavar="DIR", help="write PNG figures into this folder")
    s.add_argument("--csv", type=Path, metavar="DIR", help="write one CSV table per message type into this folder (our "
                                            "flights: also the internals with named columns)")
    s.add_argument("--json", type=Path, metavar="FILE", help="our flights: write the metrics as JSON")
    s.add_argument("--mission", metavar="MISSION",
                   help="our flights: the mission file for the metric windows (default: the bundled mission of that "
                        "name)")
    s.add_argument("--to", metavar="URL", help="re-stream the log to a MAVLink client: udpout:HOST:PORT")
    s.add_argument("--speed", default="1", help="re-stream speed: 1 (as recorded), N times faster, or max")
    s.add_argument("--rerun", action="store_true", help="our flights: feed the logged states into a controller "
                                                        "and compare its outputs with the logged ones")
    s.add_argument("--controller", metavar="NAME", help="with --rerun: controller (default: the one that flew)")
    s.add_argument("--profile", metavar="PROFILE", help="with --rerun: gain profile (default: the one that flew)")
    add_table_option(s)
    s.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    path = Path(args.tlog)
    if not path.exists():
        raise no_such_file(path, "tlog file")
    if path.is_dir():
        raise ConfigError(str(path), "", "a tlog file", "a directory")
    output_file(args.json, "--json")
    output_dir(args.plot, "--plot")
    output_dir(args.csv, "--csv")
    if is_ulog(path):
        return _ulog(args, path)
    contents = read_tlog(path)
    if contents.stats.frames == 0:
        print(f"fxt replay: error: {path}: not a tlog: no MAVLink frame in its {contents.stats.bytes_total:,} bytes "
              f"(a ULog is read by its header; exit {NOT_A_LOG_EXIT})", file=sys.stderr)
        return NOT_A_LOG_EXIT
    if args.to:
        return _restream(args, contents)
    if args.rerun:
        if not replay.fxt_meta(contents):
            raise UserError(f"{path} is not a flight of ours (no 'fxt meta' STATUSTEXTs): --rerun needs a tlog "
                            "recorded by fxt fly or fxt run")
        try:
            report = rerun(contents, args.controller, args.profile)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        print(report.format())
        return 0 if report.identical else RERUN_DIFFERS_EXIT
    summary = replay.summarize(contents)
    print(replay.format_summary(summary))
    ours, why_not = _our_flight(args, contents, path) if summary.get("is_fxt") else (None, "no 'fxt meta' STATUSTEXTs")
    if args.plot:
        # matplotlib costs about half a second of start-up: only --plot pays it
        from fxt_offboard.analysis.replay_plots import write_generic_plots

        note = (lambda text: None) if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
        note(f"drawing the figures into {args.plot} ...")
        paths = write_generic_plots(contents, args.plot, summary, on_figure=lambda p: note(f"  {p.name}"))
        if ours is not None:
            note("  the flight's own figures ...")
            paths += ours.plot(args.plot)
        say(f"{len(paths)} plots written to {args.plot}: {', '.join(p.name for p in paths)}")
    if args.csv:
        paths = export_csv(contents, args.csv) + export_named_arrays(contents, args.csv)
        print(f"{len(paths)} CSV tables written to {args.csv}")
    rc = _damage_report(path, contents)
    if args.json and ours is None and rc == 0:
        done = [w for w, on in (("--plot", args.plot), ("--csv", args.csv)) if on]
        print(f"fxt replay: error: {path} is not a flight of ours ({why_not}): no metrics, so --json {args.json} "
              f"was not written" + (f"; {' and '.join(done)} were" if done else "")
              + "; fxt replay prints the summary of any tlog", file=sys.stderr)
        return 2
    return rc


def _ulog(args: argparse.Namespace, path: Path) -> int:
    """A ULog: summary, --plot, --csv (no metrics: those come from our tlogs)."""
    for opt, on in (("--to", args.to), ("--rerun", args.rerun), ("--json", args.json)):
        if on:
            raise UserError(f"{opt} works on tlogs; {path} is a ULog (summary, --plot and --csv only): give the "
                            "flight's tlog")
    try:
        ulog = read_ulog(path)
    except UlogError as exc:
        raise UserError(str(exc)) from None
    print(format_ulog_summary(summarize_ulog(ulog, path)), end="")
    if args.plot:
        from fxt_offboard.analysis.replay_ulog_plots import write_ulog_plots  # matplotlib only for --plot

        paths = write_ulog_plots(ulog, args.plot)
        say(f"{len(paths)} plots written to {args.plot}: {', '.join(p.name for p in paths)}")
    if args.csv:
        paths = export_ulog_csv(ulog, args.csv)
        print(f"{len(paths)} CSV tables written to {args.csv}")
    return 0


def _our_flight(args: argparse.Namespace, contents: TlogContents, path: Path) -> tuple[Results | None, str]:
    """The flight record of one of our logs: metrics table and JSON; (results, why none)."""
    try:
        flog = flight_from_tlog(contents)
    except ValueError as exc:
        print(f"(no flight record: {exc})")
        return None, f"no flight record: {exc}"
    mission = _mission_for(args, flog.meta.mission)
    if mission is None:
        print(f"(mission {flog.meta.mission!r} is not a bundled one: metrics over the default windows of\n"
              f" docs/design.md §12; --mission FILE scores the flight over its own)")
    if mission is not None:
        flog, m, outcome = score_flight(flog, mission)
        m["run"] = run_block(flog, mission.duration, "the log ends early (interrupted, or the link was lost)",
                             outcome)
    else:
        m = compute_metrics(flog, MetricWindows())
    res = Results({flog.meta.controller: m}, {flog.meta.controller: flog}, mission, flog.meta.profile,
                  meta={"mission": flog.meta.mission, "source": str(path)})
    print(res.table(wide=args.wide), end="")
    if args.json:
        print(f"metrics written to {res.write_json(args.json)}")
    return res, ""


def _mission_for(args: argparse.Namespace, name: str) -> Mission | None:
    """The mission file given, else the bundled one of the flight's mission name, else None."""
    if args.mission:
        return load_mission(args.mission)
    cand = missions_dir() / f"{name}.toml"
    return load_mission(cand) if cand.exists() else None


def _damage_report(path: Path, contents: TlogContents) -> int:
    """Say what was skipped (a file with no MAVLink frame at all never gets here)."""
    st = contents.stats
    if st.bytes_skipped or st.truncated_tail or st.bad_crc:
        print(f"fxt replay: {path}: damaged log: {st.bytes_skipped} bytes skipped, {st.bad_crc} frames with a bad "
              f"CRC, {st.truncated_tail} bytes of truncated tail; all {st.frames} valid frames were used",
              file=sys.stderr)
    return 0


def _restream(args: argparse.Namespace, contents: TlogContents) -> int:
    try:
        speed = None if args.speed == "max" else float(args.speed)
    except ValueError:
        raise UserError(f"--speed {args.speed!r}: give 1, a number N, or max") from None
    prog = None if args.quiet else Progress(f"re-streaming {args.tlog}")
    try:
        stats = restream_to_url(contents, args.to, speed, progress=prog)
    except ValueError as exc:
        raise UserError(f"--to {args.to}: {exc}") from None
    print(f"re-streamed {stats.frames} frames ({stats.bytes} bytes) in {stats.wall_time:.2f} s"
          + (" (interrupted)" if stats.interrupted else ""))
    return 130 if stats.interrupted else 0
