"""The fast engine against the pure Python path, measured in the same run (on demand:
``python3 benchmarks/bench_engine.py``).

Prints, for the 100 s paper mission (1 kHz RK4 plant, 250 Hz control, recommended profile):

1. single run, each controller: wall time and real-time factor of ``simulate`` (best of
   ``--repeat``), next to the pure Python path;
2. batch, AFxTDOBC: runs per minute of ``fly_batch`` at N = 1, 16, 256, 1024 (runs differing in
   mass), next to the pure Python path flying runs in two processes at once (one per core);
3. lockstep over MAVLink: the whole ``fxt run`` (two processes: start-up, mission, landing), motors
   and rates outputs, next to the pure Python path's;
4. the cold compile: every core compiled from nothing (an empty numba cache), as a fresh checkout
   pays it once.

The pure Python path is the code before the engine (``--baseline-rev``, default the last commit
without it), checked out into a temporary git worktree and run from there; outside a git checkout
(or with ``--baseline-rev none``) it is this code with ``NUMBA_DISABLE_JIT=1``, the same source
interpreted, which is slower than the pre-engine code (flat arrays cost more than tuples when
interpreted), so the speed-ups it prints are larger than the honest ones.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE_REV = "5fd2d5f"  # the last commit before the compiled engine
CONTROLLERS = ("afxtdobc", "esobc", "ftbc", "bc")

# one run of the paper mission in a fresh interpreter, printing its wall time (works on both trees)
_ONE_RUN = """
import sys, time
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import load_mission
from fxt_offboard.sim.simulate import simulate
m = load_mission("missions/paper_steps.toml")
p = load_profile("recommended")
best = float("inf")
for _ in range(int(sys.argv[2])):
    t0 = time.perf_counter()
    simulate(m, sys.argv[1], p)
    best = min(best, time.perf_counter() - t0)
print(best)
"""


@contextlib.contextmanager
def baseline_tree(rev: str):
    """(directory, extra environment, label) of the pure Python path."""
    if rev != "none" and (ROOT / ".git").exists():
        with tempfile.TemporaryDirectory() as d:
            wt = Path(d) / "baseline"
            r = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), rev],
                               capture_output=True, text=True)
            if r.returncode == 0:
                try:
                    yield wt, {"PYTHONPATH": str(wt)}, f"pure Python (the code at {rev})"
                finally:
                    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                                   capture_output=True)
                return
            print(f"(no worktree of {rev}: {r.stderr.strip()}; falling back to NUMBA_DISABLE_JIT=1)")
    yield ROOT, {"NUMBA_DISABLE_JIT": "1"}, "pure Python (this code, NUMBA_DISABLE_JIT=1)"


def _run_py(tree: Path, env: dict, args: list[str], **kw) -> subprocess.CompletedProcess:
    e = {**os.environ, **env}
    return subprocess.run([sys.executable, *args], cwd=tree, env=e, capture_output=True, text=True, check=True, **kw)


def single(tree: Path, env: dict, label: str, repeat: int) -> float:
    """Section 1; returns the pure Python wall time of AFxTDOBC."""
    print("\n1. single run, 100 s paper mission, recommended profile")
    py_afx = 0.0
    for c in CONTROLLERS:
        fast = float(_run_py(ROOT, {}, ["-c", _ONE_RUN, c, str(repeat + 1)]).stdout.split()[-1])
        slow = float(_run_py(tree, env, ["-c", _ONE_RUN, c, "1"]).stdout.split()[-1])
        py_afx = slow if c == "afxtdobc" else py_afx
        print(f"   {c:9s} compiled {fast:6.3f} s ({100.0 / fast:7.0f}x real time)   {label}: {slow:6.2f} s "
              f"({100.0 / slow:5.1f}x)   speed-up {slow / fast:5.1f}x")
    return py_afx


def batch(tree: Path, env: dict, label: str, sizes: list[int]) -> None:
    from fxt_offboard.analysis.batch import Run, fly_batch
    from fxt_offboard.control.gains import load_profile
    from fxt_offboard.mission import load_mission

    print("\n2. batch, AFxTDOBC, runs differing in mass (0.9-1.1 m0), per-run metrics")
    t0 = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", _ONE_RUN, "afxtdobc", "1"], cwd=tree,
                              env={**os.environ, **env}, stdout=subprocess.DEVNULL) for _ in range(2)]
    for p in procs:
        p.wait()
    base_rpm = 2 * 60.0 / (time.perf_counter() - t0)
    print(f"   {label}, two processes at once: {base_rpm:6.1f} runs/min (start-up included)")
    base = Run(load_mission("paper_steps"), "afxtdobc", load_profile("recommended"))
    fly_batch([base])  # compile (or load) the parallel loop outside the timing
    for n in sizes:
        runs = [base.varied({"mission.scenario.mass_scale": 0.9 + 0.2 * i / max(1, n - 1)}) for i in range(n)]
        res = fly_batch(runs)
        print(f"   N = {n:5d}: {res.wall_time_s:7.2f} s, {res.runs_per_minute:7.0f} runs/min on {res.threads} threads "
              f"({res.runs_per_minute / base_rpm:5.1f}x)")


def lockstep(tree: Path, env: dict, label: str, outputs: list[str]) -> None:
    print("\n3. lockstep over MAVLink, the whole `fxt run` of the paper mission (AFxTDOBC); wall time and the"
          " CPU time of both processes (which a loaded machine inflates less)")
    for output in outputs:
        walls, cpus = {}, {}
        for name, (d, e) in (("fast", (ROOT, {})), ("python", (tree, env))):
            with tempfile.TemporaryDirectory() as tmp:
                r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                _run_py(d, e, ["-m", "fxt_offboard.cli", "run", "missions/paper_steps.toml", "--controller",
                               "afxtdobc", "--output", output, "--json", str(Path(tmp) / "r.json"), "-q"],
                        timeout=900)
                walls[name] = time.perf_counter() - t0
                r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpus[name] = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        print(f"   --output {output:6s}: {walls['fast']:6.2f} s ({100.0 / walls['fast']:5.1f}x, "
              f"cpu {cpus['fast']:5.2f} s)"
              f"   {label}: {walls['python']:6.2f} s ({100.0 / walls['python']:4.1f}x, cpu {cpus['python']:5.2f} s)"
              f"   speed-up {walls['python'] / walls['fast']:4.1f}x")


_COLD = """
import time
t0 = time.perf_counter()
from fxt_offboard.base.compiled import load_all
import fxt_offboard.sim.simulate, fxt_offboard.plant.dynamics
n = load_all()
t1 = time.perf_counter()
from fxt_offboard.analysis.batch import Run, fly_batch
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import load_mission
fly_batch([Run(load_mission("step_z"), "bc", load_profile("recommended"))])
print(n, t1 - t0, time.perf_counter() - t1)
"""


def cold_compile() -> None:
    print("\n4. cold compile (empty numba cache)")
    with tempfile.TemporaryDirectory() as d:
        n, cores, group = _run_py(ROOT, {"NUMBA_CACHE_DIR": d}, ["-c", _COLD]).stdout.split()
        t0 = time.perf_counter()
        _run_py(ROOT, {"NUMBA_CACHE_DIR": d}, ["-c", _COLD])
        warm = time.perf_counter() - t0
    print(f"   {n} cores with signatures in one process: {float(cores):5.1f} s; "
          f"then the first batch: {float(group):5.1f} s; "
          f"a later process loads them all from the cache: {warm:4.1f} s (interpreter start included)")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        _run_py(ROOT, {"NUMBA_CACHE_DIR": d}, ["-m", "fxt_offboard.sim.warm"])
        two = time.perf_counter() - t0
    print(f"   python -m fxt_offboard.sim.warm (two processes, interpreter starts included): {two:5.1f} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-rev", default=BASELINE_REV, help="git revision of the pure Python path, or none")
    ap.add_argument("--sizes", default="1,16,256,1024", help="batch sizes")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many compiled single runs")
    ap.add_argument("--outputs", default="motors,rates", help="lockstep outputs to time")
    ap.add_argument("--skip", default="", help="comma-separated sections to skip: single,batch,lockstep,cold")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    print(f"fast engine benchmark; machine load {os.getloadavg()[0]:.2f} at start; {os.cpu_count()} CPUs")
    with baseline_tree(args.baseline_rev) as (tree, env, label):
        if "single" not in skip:
            single(tree, env, label, args.repeat)
        if "batch" not in skip:
            batch(tree, env, label, [int(s) for s in args.sizes.split(",")])
        if "lockstep" not in skip:
            lockstep(tree, env, label, args.outputs.split(","))
    if "cold" not in skip:
        cold_compile()
    print(f"\nmachine load {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
