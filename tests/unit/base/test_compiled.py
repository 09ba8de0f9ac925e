"""The compiled cores' ground rules (fxt_offboard.base.compiled): math that rounds like CPython's in
compiled and interpreted code alike, and a cache that goes stale with any compiled source."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxt_offboard.base.compiled import COMPILED_SOURCES, compiled, hypot, jitable, source_stamp

# compiled as the cores are (which registers the jitable hypot with numba first), not cached
_hypot_c = compiled(lambda a, b: hypot(a, b), signature="float64(float64, float64)", cache=False)


@pytest.mark.parametrize("scale", [1e-300, 1e-3, 1.0, 1e5, 1e300])
def test_hypot_rounds_exactly_like_cpython_compiled_and_interpreted(scale):
    rng = np.random.default_rng(int(-math.log10(scale)) + 400)
    xs = rng.normal(0.0, scale, 20000)
    ys = rng.normal(0.0, scale, 20000) * rng.uniform(0.0, 2.0, 20000)
    for a, b in zip(xs.tolist(), ys.tolist()):
        ref = math.hypot(a, b)
        assert hypot(a, b) == ref and _hypot_c(a, b) == ref, (a, b)


def test_hypot_special_values():
    for a, b in ((0.0, 0.0), (3.0, 4.0), (math.inf, 1.0), (1.0, -math.inf), (5e-324, 5e-324), (1e308, 1e308)):
        assert hypot(a, b) == math.hypot(a, b) == _hypot_c(a, b)
    assert math.isnan(hypot(math.nan, 1.0)) and math.isnan(_hypot_c(1.0, math.nan))


def test_the_cache_stamp_changes_with_any_compiled_source(tmp_path):
    # Given a copy of the compiled sources
    folders = []
    for i, f in enumerate(COMPILED_SOURCES):
        dst = tmp_path / f"d{i}"
        shutil.copytree(f, dst, ignore=shutil.ignore_patterns("__pycache__"))
        folders.append(dst)
    before = source_stamp(folders)
    assert source_stamp(folders) == before
    # When one inlined law changes (not the file of any entry point)
    law = next(folders[1].glob("sig.py"))
    law.write_text(law.read_text() + "\n# edited\n")
    # Then the stamp every compiled core is cached under changes
    assert source_stamp(folders) != before


_LOAD_TRUTH = """
from fxt_offboard.plant import kernels as K
st = K.truth.load().stats
print(sum(st.cache_hits.values()), sum(st.cache_misses.values()))
"""


def _waiters(path) -> int:
    """Processes blocked on an flock of ``path`` (Linux's /proc/locks: ``->`` marks a waiter)."""
    ino = os.stat(path).st_ino
    return sum(1 for line in Path("/proc/locks").read_text().splitlines() if "->" in line and f":{ino} " in line)


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.skipif(not Path("/proc/locks").exists(), reason="reads Linux's /proc/locks")
def test_processes_starting_on_an_empty_cache_compile_a_core_once(tmp_path):
    import fcntl

    from fxt_offboard.plant import kernels as K

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    # Given the lock of a core held, and two processes started on an empty cache that both need it
    code = "from fxt_offboard.plant import kernels as K; print(K.truth.lock_path())"
    lock = subprocess.run([sys.executable, "-c", code],
                          env=env, capture_output=True, text=True, check=True).stdout.strip()
    Path(lock).parent.mkdir(exist_ok=True)
    with open(lock, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        procs = [subprocess.Popen([sys.executable, "-c", _LOAD_TRUTH], env=env, stdout=subprocess.PIPE, text=True)
                 for _ in range(2)]
        # Then both wait on the lock (neither ends while it is held)
        while _waiters(lock) < 2:
            for p in procs:
                with pytest.raises(subprocess.TimeoutExpired):
                    p.wait(timeout=0.02)  # (a process that ends here did not wait for the lock)
        fcntl.flock(f, fcntl.LOCK_UN)
    # When it is released: one compiles the core and writes the cache, the other loads what it wrote
    counts = sorted(tuple(map(int, p.communicate(timeout=100)[0].split())) for p in procs)
    assert counts == [(0, 1), (1, 0)], counts
    assert K.truth.lock_path().name.endswith("fxt_offboard.plant.kernels.truth_impl.lock")


def test_numba_still_has_the_cache_internals_the_stamp_relies_on():
    # Given the numba installed (pyproject.toml pins the releases checked)
    import re
    import tomllib

    import numba
    from numba.core import caching

    from fxt_offboard.base.compiled import cache_internals_missing

    pyproject = Path(__file__).resolve().parents[3] / "pyproject.toml"
    deps = tomllib.loads(pyproject.read_text())["project"]["dependencies"]
    pin = next(d for d in deps if d.startswith("numba"))
    low, high = re.fullmatch(r"numba>=([\d.]+),<([\d.]+)", pin).groups()
    version = tuple(int(p) for p in numba.__version__.split(".")[:2])
    # Then it is one of them and its private cache locators are where compiled.py patches them
    assert tuple(int(p) for p in low.split(".")) <= version < tuple(int(p) for p in high.split(".")), pin
    assert cache_internals_missing(caching) == "", (
        f"numba {numba.__version__} moved its cache internals; fxt_offboard/base/compiled.py needs a new way")


def test_a_numba_without_those_internals_is_named():
    # Given a caching module that lacks what the stamp needs
    import types

    from fxt_offboard.base.compiled import cache_internals_missing

    bare = types.SimpleNamespace(InTreeCacheLocator=type("InTree", (), {}))
    # Then every missing piece is named
    missing = cache_internals_missing(bare)
    for name in ("UserProvidedCacheLocator", "UserWideCacheLocator", "InTreeCacheLocator.from_function",
                 "CacheImpl._locator_classes"):
        assert name in missing


# -------------------------------------------------- functions compiled without reference counts
@jitable
def _new_array_undeclared(n):  # allocates, but is not declared to
    return np.zeros(n)[0]


@jitable
def _view_undeclared(a):  # returns a view, but is not declared to
    return a[1:]


@jitable(allocates=True)
def _new_array_declared(n):
    return np.zeros(n)[0] + 1.0


@jitable
def _sum_uncounted(a):  # reads an array its caller owns: no reference counts needed
    s = 0.0
    for v in a:
        s += v
    return s


def test_numba_still_has_the_target_option_for_functions_without_reference_counts():
    from numba.core.cpu import CPUTargetOptions

    assert hasattr(CPUTargetOptions, "_nrt"), "numba dropped _nrt: fxt_offboard/base/compiled.py needs a new way"


def test_a_function_that_allocates_or_returns_a_view_undeclared_does_not_compile():
    # Given jitable functions that allocate or return a view without saying so
    bad_new = compiled(lambda n: _new_array_undeclared(n), signature="float64(int64)", cache=False)
    bad_view = compiled(lambda a: _view_undeclared(a).sum(), signature="float64(float64[::1])", cache=False)
    # When compiled / Then numba refuses both (a view or an allocation would outlive its counts;
    # numba's allocation itself returns a new array, which is what it names)
    from numba.core.errors import NumbaError

    with pytest.raises(NumbaError, match="Only accept returning of array passed into the function"):
        bad_new.load()
    with pytest.raises(NumbaError, match="Only accept returning of array passed into the function"):
        bad_view.load()


def test_declared_allocations_and_uncounted_reads_compile_and_agree_with_python():
    core = compiled(lambda a, n: _sum_uncounted(a) + _new_array_declared(n), signature="float64(float64[::1], int64)",
                    cache=False)
    a = np.arange(5.0)
    assert core(a, 3) == _sum_uncounted(a) + _new_array_declared(3) == 11.0
