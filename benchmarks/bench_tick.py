"""Where a compiled tick goes, this code against an earlier revision, measured in the same run (on
demand: ``python3 benchmarks/bench_tick.py [--baseline-rev REV]``).

For the 100 s paper mission (1 kHz RK4 plant, 250 Hz control, recommended profile, 25,000 ticks)
and each built-in controller, microseconds per tick of:

* the whole compiled loop (:func:`fxt_offboard.sim.engine.fly_ticks`: measure, controller tick,
  log row, four RK4 steps);
* the controller cascade alone (:data:`fxt_offboard.control.cascade.cascade_step` on one input);
* the log row and the plant (:func:`fxt_offboard.sim.engine.record_tick`), and the four RK4 steps
  alone (:data:`fxt_offboard.plant.kernels.advance`);

then the milliseconds a run of a batch takes in one process on one thread (``fly_batch``: the
loop, the log's columns, the metrics), each as baseline -> this code and their ratio (this code's
time over the baseline's: 0.5x is twice as fast). The two
trees run alternately, ``--rounds`` times, each in a fresh process (the baseline from a temporary
git worktree with its own numba cache); the best of each is printed beside the load average.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("afxtdobc", "esobc", "ftbc", "bc")
BASELINE_REV = "3dd622e"  # the last commit whose compiled functions all kept numba's reference counts
FIELDS = ("loop", "cascade", "record", "advance", "batch_run_ms")

# run in each tree: prints "loop cascade record advance batch_run_ms" for one controller
_PROBE = r'''
import sys, time
import numba
import numpy as np
from fxt_offboard.control import cascade as C
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import load_mission
from fxt_offboard.plant import kernels as K
from fxt_offboard.sim import engine as E
from fxt_offboard.sim import simulate as S
from fxt_offboard.analysis.batch import Run, fly_batch

name = sys.argv[1]
mission = load_mission("paper_steps")
profile = load_profile("recommended")
ctrl = S.make_controller(name, mission.airframe, profile)
ctrl.reset()
fa = S.flight_arrays(mission)
n = fa.n_ticks
rows = np.empty((n, E.LOG_WIDTH))
casc, rec, adv = C.cascade_step.load(), E.record_tick.load(), K.advance.load()
E.fly_ticks.load()


@numba.njit
def cascade_only(cp, cs, inp, out, n):
    for _ in range(n):
        casc(cp, cs, inp, out)


@numba.njit
def record_only(pp, dist, x, h, sub, inp, out, rows, scratch, dt, n):
    for k in range(n):
        rec(pp, dist, x, k * dt, h, sub, inp, out, rows[k], scratch)


@numba.njit
def advance_only(pp, dist, x, h, sub, u, dt, n):
    for k in range(n):
        adv(pp, dist, k * dt, x, u, h, sub)


def best_us(f, reps=5):
    b = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        b = min(b, time.perf_counter() - t0)
    return b / n * 1e6


def whole():
    ctrl.reset()
    flown = E.fly_ticks(fa.pp, fa.dist, ctrl.cp, ctrl.cs, fa.x0.copy(), fa.ref_t, fa.ref_v, fa.noise, fa.noisy,
                        fa.history(), fa.delay, fa.dt, fa.h, fa.sub, 0, n, ctrl.output, rows)
    assert flown == n, f"the run stopped at tick {flown} of {n}"


inp = np.empty(C.IN_SIZE)
inp[C.IN_DT] = fa.dt
E.measure_tick(fa.x0.copy(), 0, 0.0, fa.ref_t, fa.ref_v, fa.noise, fa.noisy, fa.history(), fa.delay, inp)
out = ctrl.output.copy()
scratch = np.empty(E.SCRATCH)
u = np.full(4, float(ctrl.cp[C.CP_HOVER]))
cs0 = ctrl.cs.copy()
cascade_only(ctrl.cp, cs0.copy(), inp, out, 10)
record_only(fa.pp, fa.dist, fa.x0.copy(), fa.h, fa.sub, inp, out, rows, scratch, fa.dt, 10)
advance_only(fa.pp, fa.dist, fa.x0.copy(), fa.h, fa.sub, u, fa.dt, 10)
loop = best_us(whole)
cascade = best_us(lambda: cascade_only(ctrl.cp, cs0.copy(), inp, out, n))
record = best_us(lambda: record_only(fa.pp, fa.dist, fa.x0.copy(), fa.h, fa.sub, inp, out, rows, scratch, fa.dt, n))
advance = best_us(lambda: advance_only(fa.pp, fa.dist, fa.x0.copy(), fa.h, fa.sub, u, fa.dt, n))
base = Run(mission, name, profile)
runs = [base.varied({"mission.scenario.mass_scale": 0.9 + 0.2 * i / 19}) for i in range(20)]
fly_batch(runs[:1], n_threads=1)
batch = min(fly_batch(runs, n_threads=1).wall_time_s for _ in range(2)) / len(runs) * 1e3
print(loop, cascade, record, advance, batch)
'''


@contextlib.contextmanager
def baseline_tree(rev: str) -> Iterator[Path]:
    """A temporary git worktree of ``rev`` (removed afterwards)."""
    with tempfile.TemporaryDirectory() as d:
        wt = Path(d) / "baseline"
        r = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), rev],
                           capture_output=True, text=True, check=False)
        if r.returncode != 0:
            raise SystemExit(f"bench_tick: no worktree of {rev}: {r.stderr.strip()}")
        try:
            yield wt
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                           capture_output=True, check=False)


def probe(tree: Path, controller: str) -> list[float]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # (each tree its own cache)
    env.update(PYTHONPATH=str(tree), NUMBA_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-c", _PROBE, controller], cwd=tree, env=env, capture_output=True,
                       text=True, check=False)
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["(no output)"])[-1][:60]
        raise SystemExit(f"bench_tick: the probe failed in {tree.name}: {last}")
    return [float(v) for v in p.stdout.split()[-len(FIELDS):]]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-rev", default=BASELINE_REV,
                    help=f"git revision to compare with (default {BASELINE_REV})")
    ap.add_argument("--rounds", type=int, default=3, help="alternate rounds per tree (best of; default 3)")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS), help="comma list (default: all four)")
    args = ap.parse_args()
    print(f"compiled tick, this code against {args.baseline_rev}; load {os.getloadavg()[0]:.2f} at the start")
    print(f"{'':8s}" + "".join(f"{h:>18s}" for h in ("loop us", "cascade us", "log+plant us", "4 RK4 us",
                                                    "batch ms/run")))
    with baseline_tree(args.baseline_rev) as old:
        for c in args.controllers.split(","):
            new_b = [float("inf")] * len(FIELDS)
            old_b = [float("inf")] * len(FIELDS)
            for _ in range(args.rounds):
                old_b = [min(a, b) for a, b in zip(old_b, probe(old, c))]
                new_b = [min(a, b) for a, b in zip(new_b, probe(ROOT, c))]
            cells = "".join(f" {o:5.1f}->{n:5.1f} {n / o:4.2f}" for o, n in zip(old_b, new_b))
            print(f"{c:8s}{cells}")
    print(f"(baseline -> this code, this code's time over the baseline's; load {os.getloadavg()[0]:.2f} "
          "at the end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
