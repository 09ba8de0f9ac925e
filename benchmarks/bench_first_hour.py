"""What a new user waits for, measured against its goal (on demand: ``python3 benchmarks/bench_first_hour.py``):

1. start-up: ``fxt --help`` (goal 0.5 s) and a one-controller ``fxt simulate paper_steps -q`` process
   with the cores cached (goal 1.5 s), median of ``--repeat`` runs;
2. the first run after an install: ``fxt simulate paper_steps`` on an empty numba cache (a
   temporary ``NUMBA_CACHE_DIR``) against the same run warm (goal: within 10 s of it);
3. lockstep: the whole ``fxt run paper_steps`` (two processes, start-up to metrics) quiet (goal 3 s)
   and beside one CPU hog (goal 2x quiet), with the CPU seconds of its processes;
4. campaign throughput: runs of the 100 s paper mission per minute with the embedded LocalCluster
   (goal 1,500 on 2 cores), from ``fxt campaign``'s own line.

Every figure is printed with the load average beside it; on a busy machine the figures are of that
machine. Each command runs as a user runs it (``python -m fxt_offboard.cli``), in a temporary folder.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

FXT = [sys.executable, "-m", "fxt_offboard.cli"]
HOG = "while True: pass"
CAMPAIGN = """
[campaign]
name = "paper_throughput"
mission = "paper_steps"
controllers = ["afxtdobc", "esobc", "ftbc", "bc"]
profiles = ["recommended"]
seed = 1
samples = {samples}
batch_size = 50

[[campaign.sample]]
key = "mission.scenario.mass_scale"
dist = "uniform"
low = 0.9
high = 1.1
"""


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load {one:.1f}/{five:.1f}"


def _timed(cmd: list[str], cwd: Path, env: dict[str, str] | None = None) -> tuple[float, float, str]:
    """(wall s, CPU s of the process and its children, stdout+stderr)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"bench_first_hour: {' '.join(cmd[2:])} failed ({p.returncode}): {p.stderr[-500:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, p.stdout + p.stderr


def _median(cmd: list[str], cwd: Path, n: int) -> tuple[float, float]:
    runs = [_timed(cmd, cwd) for _ in range(n)]
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


@contextlib.contextmanager
def _hogs(n: int) -> Iterator[None]:
    procs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(n)]
    try:
        time.sleep(0.5)
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def _line(what: str, value: str, goal: str, ok: bool) -> None:
    print(f"{what:<44} {value:>16}  goal {goal:<14} {'met' if ok else 'NOT MET':<8} ({_load()})", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs per figure (median; default 5)")
    ap.add_argument("--samples", type=int, default=250, help="campaign samples (x4 controllers; default 250)")
    ap.add_argument("--skip-cold", action="store_true", help="skip the empty-cache run (about 20 s)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="fxt-first-hour-") as tmp:
        cwd = Path(tmp)
        _timed([*FXT, "simulate", "paper_steps", "-q"], cwd)  # (the cores cached, the files in the page cache)
        wall, _ = _median([*FXT, "--help"], cwd, args.repeat)
        _line("fxt --help", f"{wall:.2f} s", "<= 0.5 s", wall <= 0.5)
        one = [*FXT, "simulate", "paper_steps", "-q", "--controller", "afxtdobc"]
        warm_one, _ = _median(one, cwd, args.repeat)
        _line("fxt simulate paper_steps, one controller", f"{warm_one:.2f} s", "<= 1.5 s", warm_one <= 1.5)
        if not args.skip_cold:
            warm, _ = _median([*FXT, "simulate", "paper_steps", "-q"], cwd, args.repeat)
            with tempfile.TemporaryDirectory(prefix="fxt-cold-cache-") as cache:
                env = {**os.environ, "NUMBA_CACHE_DIR": cache}
                cold, _, _ = _timed([*FXT, "simulate", "paper_steps", "-q"], cwd, env)
            gap = cold - warm
            _line("first fxt simulate paper_steps: cold - warm", f"{gap:.1f} s", "<= 10 s", gap <= 10.0)
            print(f"{'':<44} (cold {cold:.1f} s, warm {warm:.2f} s)")
        run = [*FXT, "run", "paper_steps", "-q", "--json", "run.json"]
        quiet, cpu_q = _median(run, cwd, args.repeat)
        _line("fxt run paper_steps (lockstep), quiet", f"{quiet:.2f} s", "<= 3 s", quiet <= 3.0)
        with _hogs(1):
            busy, cpu_b = _median(run, cwd, args.repeat)
        _line("  beside one CPU hog", f"{busy / quiet:.2f}x", "<= 2x", busy / quiet <= 2.0)
        print(f"{'':<44} ({busy:.2f} s; CPU of its processes {cpu_q:.1f} s quiet, {cpu_b:.1f} s with the hog)")
        (cwd / "c.toml").write_text(CAMPAIGN.format(samples=args.samples))
        _, _, out = _timed([*FXT, "campaign", "c.toml", "--out", "camp", "-q"], cwd)
        m = re.search(r"([\d.]+) runs/min", out)
        rate = float(m.group(1)) if m else float("nan")
        _line(f"fxt campaign, {4 * args.samples} paper missions", f"{rate:.0f} runs/min", ">= 1,500", rate >= 1500)
    return 0


if __name__ == "__main__":
    sys.exit(main())
