"""``fxt campaign CAMPAIGN.toml``: thousands of flights on Dask, one table (docs/campaigns.md)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from fxt_offboard.campaign.spec import bundled_campaigns, load_campaign
from fxt_offboard.cli.common import UserError, add_command, command_line, cores_ready, output_dir, say

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    s = add_command(sub, "campaign",
                    "Fly a campaign file's runs (a base mission, controllers, profiles, grids and seeded "
                    "distributions over the scenario and the gains) as batches on Dask workers, an embedded "
                    "LocalCluster by default; write runs.parquet, summary.md/json and figures into the folder. "
                    "A killed campaign resumes with --resume (finished batches are kept).",
                    "fxt campaign missions/campaigns/robustness.toml --out campaigns/robustness\n"
                    "fxt campaign robustness --scheduler tcp://10.0.0.5:8786")
    s.add_argument("campaign", help=f"campaign TOML file, or a bundled name ({', '.join(bundled_campaigns())})")
    s.add_argument("--out", type=Path, metavar="DIR", help="campaign folder (default: campaigns/NAME)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://host:8786); default: an embedded "
                                                         "LocalCluster")
    s.add_argument("--workers", type=int, metavar="N", help="LocalCluster workers (default: one per core)")
    s.add_argument("--resume", action="store_true", help="keep the folder's finished batches, fly the rest")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    s.set_defaults(func=run)


class _Progress:
    """Runs done, runs/s and the time left: a rewritten line on a terminal, otherwise the first
    batch's line, then a line every :data:`LINE_EVERY_S` seconds (and the last)."""

    LINE_EVERY_S = 5.0

    def __init__(self, quiet: bool):
        self.quiet, self.tty = quiet, sys.stderr.isatty()
        self._said = -math.inf

    def __call__(self, done: int, total: int, secs: float) -> None:
        if self.quiet:
            return
        rate = done / secs if secs > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else float("inf")
        text = f"{done}/{total} runs, {rate:.1f} runs/s, {eta:.0f} s left"
        if self.tty:
            print(f"\r{text}   ", end="", file=sys.stderr, flush=True)
        elif secs - self._said >= self.LINE_EVERY_S or done == total:
            self._said = secs
            print(text, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    # Dask and pyplot are imported here, not with the CLI: every other `fxt` command would pay
    # about a second of start-up for them
    from fxt_offboard.campaign.report import campaign_report
    from fxt_offboard.campaign.runner import RUNS, run_campaign
    from fxt_offboard.campaign.summary import terminal_text

    camp = load_campaign(args.campaign)
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers: expected a number >= 1, got {args.workers}")
    out = output_dir(args.out or Path("campaigns") / camp.name, "--out")
    prog = _Progress(args.quiet)
    if args.scheduler is None:  # an embedded cluster's workers then load what this process compiled
        from fxt_offboard.sim.parallel import fly_group

        cores_ready((fly_group,), args.quiet)
    try:
        res = run_campaign(camp, out, scheduler=args.scheduler, workers=args.workers, resume=args.resume,
                           progress=prog, on_dashboard=None if args.quiet else
                           (lambda link: print(f"Dask dashboard: {link}", file=sys.stderr)))
    except KeyboardInterrupt:
        if prog.tty and not args.quiet:
            print(file=sys.stderr)
        print(f"fxt campaign: interrupted, finished batches kept; the rest: fxt campaign {args.campaign} "
              f"--out {out} --resume", file=sys.stderr)
        return 130
    if prog.tty and not args.quiet:
        print(file=sys.stderr)
    files = campaign_report(camp, out, command_line())
    if res.batches_flown:
        flown = (f"{res.runs} runs ({res.batches_flown} batches flown, {res.batches_reused} kept) in "
                 f"{res.wall_s:.1f} s, {res.runs_per_minute:.0f} runs/min")
    else:
        flown = f"nothing to fly: all {res.runs} runs were in the folder ({res.batches_reused} batches kept)"
    say(f"{camp.name}: {flown}; {out / RUNS}, " + ", ".join(p.name for p in files))
    print()
    print(terminal_text(json.loads((out / "summary.json").read_text()), f"Campaign {camp.name}"), end="")
    return 0
