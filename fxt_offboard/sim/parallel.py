"""Many runs at once: :func:`fly_group` flies a group of runs in parallel threads (numba
``prange``), each exactly as :func:`fxt_offboard.sim.engine.fly_ticks` flies one, so a run's
numbers do not depend on the group it was in or on the number of threads."""

from __future__ import annotations

from contextlib import contextmanager

import numba
from numba import prange

from fxt_offboard.base.compiled import A1, A2, A3, compiled
from fxt_offboard.sim.engine import fly, link_cores

__all__ = ["fly_group", "available_threads", "threads"]

_I1 = "int64[::1]"


# a signature, as every core has: compiled when loaded (under the cross-process lock), not at a first call
@compiled(signature=f"void({A2}, {A3}, {A2}, {A2}, {A2}, {A2}, {A3}, {A3}, boolean[::1], {A3}, {_I1}, {A1}, {A1}, "
                    f"{_I1}, {_I1}, {A2}, {A3}, {_I1})", parallel=True, prepare=link_cores)
def fly_group(pp, dist, cp, cs, x, ref_t, ref_v, noise, noisy, hist, d, dt, h, sub, n_ticks, out, log, flown):
    """Whole runs ``i`` of a group in parallel: row ``i`` of every argument is one run's
    :func:`fly_ticks` argument (tables padded: disturbance rows of kind ``DIST_NONE``, reference
    times ``+inf``); ``flown[i]`` the ticks it flew."""
    for i in prange(pp.shape[0]):
        flown[i] = fly(pp[i], dist[i], cp[i], cs[i], x[i], ref_t[i], ref_v[i], noise[i], noisy[i], hist[i], d[i], dt[i],
                       h[i], sub[i], 0, n_ticks[i], out[i], log[i])


def available_threads() -> int:
    """The threads a group may use (numba's pool: the machine's cores unless NUMBA_NUM_THREADS says less)."""
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # set from the environment at import


@contextmanager
def threads(n: int):
    """Fly groups on ``n`` threads inside the block."""
    if not 1 <= n <= available_threads():
        raise ValueError(f"threads must be in 1..{available_threads()}, got {n}")
    old = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield n
    finally:
        numba.set_num_threads(old)
