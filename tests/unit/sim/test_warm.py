"""The cache warm-up (fxt_offboard.sim.warm) knows every compiled core, and one of its processes
alone loads them all (the other only shares the work)."""

from __future__ import annotations

# every module that defines a core of the package, imported for its cores alone
import fxt_offboard.analysis.batch
import fxt_offboard.plant.dynamics
import fxt_offboard.sim.simulate  # noqa: F401 -- imported for its cores (above)
from fxt_offboard.base.compiled import _NUMBA
from fxt_offboard.sim.warm import CORES, ORDERS


def test_the_warm_up_names_every_core_with_a_signature():
    ours = {c for c in _NUMBA.cores if c.signature and c.__module__.split(".")[0] in ("fxt_offboard", "sitl")}
    assert ours == set(CORES.values())


def test_the_last_order_alone_fills_the_cache():
    assert set(ORDERS[-1]) == set(CORES)
