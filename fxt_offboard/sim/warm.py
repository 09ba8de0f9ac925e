"""Fill numba's disk cache with every compiled core ahead of use, on two processes at once.

A clean install compiles the cores at their first use, one after the other: about 20 s of one
core's time, most of it the controller cascade (docs/results.md, "Speed"). Two processes that take
the cores in different orders compile them side by side; the cross-process lock of
:mod:`fxt_offboard.base.compiled` keeps them (and any other process started meanwhile, such as a
LocalCluster's workers) from compiling a core twice. With a filled cache each process only loads.

:func:`ready` compiles or loads the cores a command flies before it times anything, announcing
a compile and, for a loop's first run, starting one helper process that compiles the plant's
cores while the command's own process compiles the cascade (a first ``fxt simulate`` 10-15 s
over a warm one instead of about 19). ``python -m fxt_offboard.sim.warm`` fills the cache and
waits; :func:`start` does it in the background (the test suite starts it first thing, so that
the flights of its first tests load the cores instead of compiling them one by one).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

from fxt_offboard.base.compiled import Compiled, jit_disabled, locks_available
from fxt_offboard.control import cascade as C
from fxt_offboard.plant import kernels as K
from fxt_offboard.sim import engine as E
from fxt_offboard.sim import parallel as P

__all__ = ["CORES", "ORDERS", "HELPER_CORES", "LINKING", "load", "start", "start_helper", "ready", "COMPILE_NOTE"]

#: every compiled core by name
CORES: dict[str, Compiled] = {
    "cascade": C.cascade_step, "derivatives": K.derivatives, "advance": K.advance, "truth": K.truth,
    "measure": E.measure_tick, "record": E.record_tick, "fly_ticks": E.fly_ticks, "fly_group": P.fly_group,
}

#: the order each warming process takes them in: the first starts with the cascade (the longest,
#: about half of the total), the second with the plant and the two halves of a tick; the loops
#: that link them come last, each waiting on the lock of whatever it links that is still compiling
ORDERS: tuple[tuple[str, ...], ...] = (
    ("cascade", "fly_ticks", "fly_group"),
    ("advance", "derivatives", "truth", "measure", "record", "fly_group", "fly_ticks", "cascade"),
)


#: what a helper of :func:`ready` compiles beside a first run, which starts with the cascade
HELPER_CORES: tuple[str, ...] = ("advance", "derivatives", "truth", "measure", "record")
#: the loops that link the cascade and the plant: a first run of one is worth a helper
LINKING: tuple[Compiled[Any, Any], ...] = (E.fly_ticks, P.fly_group)

#: loading the cores from numba's cache takes well under this; a load still going then is a compile
ANNOUNCE_AFTER_S = 1.0
COMPILE_NOTE = "compiling the flight cores, once (10-15 s; later runs load them in under a second) ..."


def ready(cores: Iterable[Compiled[Any, Any]], announce: Callable[[str], object] | None = None,
          after_s: float = ANNOUNCE_AFTER_S, helper: bool = True) -> float:
    """Compile or load ``cores`` now, before any flight is timed (a run's wall time and real-time
    factor never include the compiler); ``announce(COMPILE_NOTE)`` once if that takes longer than
    ``after_s``, as it does only when they are compiled. Returns the seconds it took.

    When ``cores`` hold a loop that links the cascade and the plant (:data:`LINKING`), a load still
    going after ``after_s`` (a compile) also starts, with ``helper``, one background process that
    compiles the loop's plant cores and tick halves (:data:`HELPER_CORES`) while this one compiles
    the cascade; the cores' locks keep the two from compiling one twice (no helper without them).
    Once this process has every core, the helper has nothing left that it needs: it is stopped."""
    cores = list(cores)
    t0 = time.perf_counter()
    guard = threading.Lock()
    state: dict[str, Any] = {"done": False, "helper": None}
    wants_helper = helper and locks_available() and any(c in LINKING for c in cores)

    def compiling() -> None:
        with guard:  # (the helper first: a caller told of the compile then finds it decided)
            if wants_helper and not state["done"] and not jit_disabled():
                state["helper"] = start_helper()
        if announce is not None:
            announce(COMPILE_NOTE)

    timer = threading.Timer(after_s, compiling)
    timer.daemon = True
    timer.start()
    try:
        for core in cores:
            core.load()
    finally:
        timer.cancel()
        with guard:
            state["done"] = True
        if state["helper"] is not None:
            # (done or interrupted: whatever the helper was compiling, this process has or no
            # longer needs; a core it leaves half compiled is not cached)
            state["helper"].terminate()
            state["helper"].wait()
    return time.perf_counter() - t0


def start_helper() -> subprocess.Popen:
    """A background process compiling (or loading) :data:`HELPER_CORES`."""
    return subprocess.Popen([sys.executable, "-m", "fxt_offboard.sim.warm", "--cores", ",".join(HELPER_CORES)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def load(names=tuple(CORES)) -> None:
    """Compile or load ``names`` in this process, in this order."""
    for name in names:
        CORES[name].load()


def start(processes: int = 2) -> list[subprocess.Popen]:
    """Warm the cache in ``processes`` background processes (none under ``NUMBA_DISABLE_JIT``);
    the caller waits for them, or not."""
    if jit_disabled():
        return []
    return [subprocess.Popen([sys.executable, "-m", "fxt_offboard.sim.warm", "--order", str(i % len(ORDERS))],
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
            for i in range(processes)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fxt_offboard.sim.warm", description=__doc__.splitlines()[0])
    one = ap.add_mutually_exclusive_group()
    one.add_argument("--order", type=int, choices=range(len(ORDERS)), default=None,
                    help="take the cores in this one order, in this process (default: all orders, one process each)")
    one.add_argument("--cores", metavar="NAMES", default=None,
                    help=f"these cores (comma list of {', '.join(CORES)}), in this order, in this process")
    args = ap.parse_args(argv)
    if args.cores is not None:
        names = [n.strip() for n in args.cores.split(",") if n.strip()]
        unknown = [n for n in names if n not in CORES]
        if unknown or not names:
            what = f"unknown {', '.join(unknown)}" if unknown else "none given"
            ap.error(f"--cores: {what} (the cores are listed by --help)")
        load(names)
        return 0
    if args.order is None:
        codes = [p.wait() for p in start(len(ORDERS))]
        return max(codes, default=0)
    load(ORDERS[args.order])
    return 0


if __name__ == "__main__":
    sys.exit(main())
