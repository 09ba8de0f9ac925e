"""The compiled cores give back every reference they take: after many calls from Python, each array
argument has the reference count it had, and numba's runtime has freed what it allocated
(functions compiled without reference counts, fxt_offboard/base/compiled.py)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from fxt_offboard.control import cascade as C
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import load_mission
from fxt_offboard.plant import kernels as K
from fxt_offboard.sim import engine as E
from fxt_offboard.sim.simulate import flight_arrays, make_controller


def _counts(*arrays: np.ndarray) -> list[int]:
    return [sys.getrefcount(a) for a in arrays]


@pytest.mark.parametrize("controller, profile", [("afxtdobc", "recommended"), ("esobc", "recommended"),
                                                 ("ftbc", "recommended"), ("bc", "recommended"),
                                                 ("afxtdobc", "saturation_aware"), ("afxtdobc", "paper")])
def test_a_controller_tick_and_a_flight_leave_every_count_as_it_was(controller, profile):
    # Given a built-in controller on the paper mission, its inputs measured at t = 0
    m = load_mission("paper_steps")
    ctrl = make_controller(controller, m.airframe, load_profile(profile))
    ctrl.reset()
    fa = flight_arrays(m)
    x, hist = fa.x0.copy(), fa.history()
    inp = np.empty(C.IN_SIZE)
    inp[C.IN_DT] = fa.dt
    E.measure_tick(x, 0, 0.0, fa.ref_t, fa.ref_v, fa.noise, fa.noisy, hist, fa.delay, inp)
    cp, cs, out = ctrl.cp, ctrl.cs, ctrl.output
    rows = np.empty((200, E.LOG_WIDTH))
    arrays = (cp, cs, inp, out, fa.pp, fa.dist, x, fa.ref_t, fa.ref_v, fa.noise, hist, rows)
    C.cascade_step(cp, cs, inp, out)  # (compiled or loaded before counting)
    E.fly_ticks(fa.pp, fa.dist, cp, cs, x, fa.ref_t, fa.ref_v, fa.noise, fa.noisy, hist, fa.delay, fa.dt, fa.h,
                fa.sub, 0, 1, out, rows)
    before = _counts(*arrays)
    # When the cascade ticks 50 times from Python and the compiled loop flies 200 ticks
    for _ in range(50):
        C.cascade_step(cp, cs, inp, out)
    E.fly_ticks(fa.pp, fa.dist, cp, cs, x, fa.ref_t, fa.ref_v, fa.noise, fa.noisy, hist, fa.delay, fa.dt, fa.h,
                fa.sub, 1, 201, out, rows)
    # Then no array holds a reference more
    assert _counts(*arrays) == before


def test_the_plant_cores_leave_every_count_as_it_was():
    m = load_mission("paper_steps")
    fa = flight_arrays(m)
    x = fa.x0.copy()
    u = np.full(4, 600.0)
    xd, out = np.empty(17), np.empty(12)
    K.advance(fa.pp, fa.dist, 0.0, x, u, fa.h, 4)
    K.truth(fa.pp, fa.dist, 0.0, x, u, xd, out)
    arrays = (fa.pp, fa.dist, x, u, xd, out)
    before = _counts(*arrays)
    for k in range(50):
        K.advance(fa.pp, fa.dist, k * 0.004, x, u, fa.h, 4)
        K.truth(fa.pp, fa.dist, k * 0.004, x, u, xd, out)
    assert _counts(*arrays) == before


# flights in a process of their own with numba's allocation counters on (NUMBA_NRT_STATS=1): each
# controller in process, compiled and stepped from Python, and a parallel batch (fly_group) on two
# threads; prints how many of numba's allocations were not freed
_FLY_COUNTED = """
from numba.core.runtime import rtsys
from fxt_offboard.analysis.batch import Run, fly_batch
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import load_mission
from fxt_offboard.sim.simulate import simulate
m = load_mission("step_z")
p = load_profile("recommended")
runs = [Run(m, c, p).varied({"mission.scenario.mass_scale": s}) for c in ("afxtdobc", "esobc", "ftbc", "bc")
        for s in (0.95, 1.05)]
def fly():
    for c in ("afxtdobc", "esobc", "ftbc", "bc"):
        simulate(m, c, p)
        simulate(m, c, p, engine="stepwise")
    fly_batch(runs, n_threads=2)
fly()  # (the cores loaded)
s0 = rtsys.get_allocation_stats()
fly()
s1 = rtsys.get_allocation_stats()
print((s1.alloc - s0.alloc) - (s1.free - s0.free), (s1.mi_alloc - s0.mi_alloc) - (s1.mi_free - s0.mi_free))
"""


def test_flights_free_everything_numba_allocated():
    env = {**os.environ, "NUMBA_NRT_STATS": "1"}
    p = subprocess.run([sys.executable, "-c", _FLY_COUNTED], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split()[-2:] == ["0", "0"], p.stdout
