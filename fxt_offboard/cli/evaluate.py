"""``fxt evaluate --test CAMPAIGN.toml --profiles ...``: profiles scored with the tuning objective on
held-out campaigns (docs/tuning.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fxt_offboard.campaign.spec import load_campaign
from fxt_offboard.cli.common import UserError, add_command, controllers, output_dir, say

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    s = add_command(sub, "evaluate",
                    "Fly each test campaign's scenarios with every profile and controller and score them with the "
                    "objective of fxt tune; a profile named tuned-CONTROLLER is flown by its controller only. "
                    "Writes evaluation.md and evaluation.json into --out and prints the tables.",
                    "fxt evaluate --test tuning_test --test tuning_shifted \\\n"
                    "    --profiles paper recommended tuning/*/tuned-*.toml")
    s.add_argument("--test", action="append", required=True, metavar="CAMPAIGN",
                   help="a test campaign file or bundled name (repeat for several: one column each)")
    s.add_argument("--profiles", nargs="+", required=True, metavar="PROFILE", help="profile names or .toml paths")
    s.add_argument("--controller", default="all", help="'all' or a comma list of the built-in controllers")
    s.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: tuning/evaluation)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler; default: an embedded LocalCluster")
    s.add_argument("--workers", type=int, metavar="N", help="LocalCluster workers (default: one per core)")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # the campaign engine (Dask, numba) is imported here, not with the CLI: every other command
    # would pay for it at start-up
    from fxt_offboard.tuning.evaluate import (
        Cell,
        evaluate_profiles,
        markdown,
        paired_by_campaign,
        pairs,
        terminal_lines,
        write_evaluation,
    )

    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers: expected a number >= 1, got {args.workers}")
    ctrls = controllers(args.controller)
    if any(":" in c for c in ctrls):
        raise UserError("--controller: only the built-in controllers can be evaluated")
    camps = [load_campaign(t) for t in args.test]
    names = [c.name for c in camps]
    if len(set(names)) != len(names):
        raise UserError(f"--test: campaigns with the same name {names}; give each its own [campaign] name")
    pairs(args.profiles, ctrls)  # (a profile that does not load fails before any folder is made)
    out = output_dir(args.out or Path("tuning") / "evaluation", "--out")
    def progress(done: int, total: int, cell: Cell) -> None:
        print(f"{done}/{total}: {cell.controller} {cell.profile} on {cell.campaign}: objective "
              f"{cell.objective.value:.4g}", file=sys.stderr, flush=True)

    cells = evaluate_profiles(camps, args.profiles, ctrls, args.scheduler, args.workers,
                              progress=None if args.quiet else progress)
    by_camp = paired_by_campaign(cells, camps)
    files = write_evaluation(cells, names, out, by_camp)
    say(markdown(cells, names).rstrip("\n"))
    say(terminal_lines(by_camp).rstrip("\n"))
    say(", ".join(str(p) for p in files))
    return 0
