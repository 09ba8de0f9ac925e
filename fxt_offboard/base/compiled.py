"""How the compiled cores are compiled: numba's nopython mode, cached on disk, NumPy's error model
(a float division by zero gives inf or nan, as in the arrays, instead of raising).

Every law and the plant are written once, in the subset of Python numba compiles. Entry points
of the compiled cores are decorated with :func:`compiled`; the functions they call with
:func:`jitable`, which leaves them plain Python functions when called from Python (the rotations,
used everywhere) and compiles them into the cores. numba is imported, and a core compiled or
loaded from its disk cache, at the core's first call; real-time processes load theirs up front
(:func:`load_all`). ``NUMBA_DISABLE_JIT=1`` runs everything as plain Python, without numba.

Processes that start together on an empty cache (a LocalCluster's workers, the SITL and the
offboard, :mod:`fxt_offboard.sim.warm`) do not compile a core twice: a core is compiled or loaded
under an exclusive file lock of its own, so a second process waits for the first and loads what it
wrote, or compiles another core meanwhile.

Caching: numba judges a cached core fresh by the file of its entry point only, although the
functions it inlines live in other files; an edited law would then keep running in its old
compiled form. So the cores' cache entries carry one stamp for every source file that can be
compiled into them (:data:`COMPILED_SOURCES`): any change there recompiles them.

Reference counts: numba counts the references to every array a compiled function receives,
slices or creates, with an atomic increment and decrement each, and it cannot drop the pairs at a
call from one function to another. In the flight loop they were about a third of a tick
(docs/design.md §17). A :func:`jitable` function that neither allocates an array nor returns one
only reads and writes arrays its callers own, so it is compiled without them (the ``_nrt=False``
option, as numba's ``register_jitable`` documents it). numba refuses such a function that
allocates or returns an array it did not receive; it does not check the rest, which these rules
keep: functions that allocate are declared ``@jitable(allocates=True)`` and keep the counts; a
function that returns a view of an argument is declared ``@jitable(inline=True)`` and compiled
into its callers' bodies; no function without counts returns an argument or a tuple holding an
array, nor receives an array from a counted function (the count handed over would never be given
back, and the array never freed). tests/unit/sim/test_reference_counts.py checks the cores:
reference counts after many calls, and nothing numba allocated left after flights.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Generic, ParamSpec, TypeVar, overload

try:
    import fcntl
except ImportError:  # not on Windows: cores are then compiled without the cross-process lock
    fcntl = None  # type: ignore[assignment]  # the module's stand-in where there is none

__all__ = ["compiled", "jitable", "Compiled", "load_all", "jit_disabled", "locks_available", "hypot",
           "COMPILED_SOURCES", "source_stamp", "cache_internals_missing", "A1", "A2", "A3"]

# array types of the compiled entry points (C-contiguous float64)
A1 = "float64[::1]"
A2 = "float64[:, ::1]"
A3 = "float64[:, :, ::1]"

OPTIONS: dict[str, Any] = {"cache": True, "error_model": "numpy"}
_LOG = logging.getLogger(__name__)

_ROOT = Path(__file__).resolve().parents[2]
#: the folders whose Python files make up the compiled cores (entry points and what they inline)
COMPILED_SOURCES = tuple(_ROOT / p for p in ("fxt_offboard/base", "fxt_offboard/control", "fxt_offboard/sim",
                                             "fxt_offboard/plant"))


P = ParamSpec("P")
R = TypeVar("R")
F = TypeVar("F", bound=Callable[..., Any])


def source_stamp(folders: Iterable[str | os.PathLike[str]] = COMPILED_SOURCES) -> str:
    """SHA-256 over the names and contents of the Python files in ``folders``."""
    h = hashlib.sha256()
    for folder in folders:
        for f in sorted(Path(folder).glob("*.py")):
            h.update(str(f.relative_to(_ROOT) if f.is_relative_to(_ROOT) else f.name).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def locks_available() -> bool:
    """Whether cores are compiled under cross-process locks (not on Windows)."""
    return fcntl is not None


def jit_disabled() -> bool:
    """True under ``NUMBA_DISABLE_JIT=1``: every core runs as plain Python."""
    return os.environ.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0")


def _ours(py_file: str) -> bool:
    p = Path(py_file).resolve()
    return any(p.parent == folder for folder in COMPILED_SOURCES)


_LOCATORS = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")


def cache_internals_missing(caching: object) -> str:
    """What of numba's cache machinery the stamped locators need is missing in this numba (empty
    when all is there). numba has no public way to tell its cache that a core depends on more
    files than its own, so the stamp subclasses three locator classes of ``numba.core.caching``
    and puts them first in ``CacheImpl._locator_classes``, both private; ``pyproject.toml`` pins
    numba to the releases checked (docs/design.md §17), and a test fails on one that moved them."""
    missing = [name for name in _LOCATORS if not isinstance(getattr(caching, name, None), type)]
    missing += [f"{name}.{meth}" for name in _LOCATORS if name not in missing
                for meth in ("from_function", "get_source_stamp")
                if not callable(getattr(getattr(caching, name), meth, None))]
    if not isinstance(getattr(getattr(caching, "CacheImpl", None), "_locator_classes", None), list):
        missing.append("CacheImpl._locator_classes")
    return ", ".join(missing)


class _Numba:
    """numba, imported and set up at the first load of a core (importing it costs ~0.5 s, which
    a command that only reads a mission file or a log should not pay)."""

    # numba's register_jitable, set up with njit: with reference counts, without where it can,
    # and inlined into the caller
    _register_counted: Callable[[Callable[..., Any]], object]
    _register_uncounted: Callable[[Callable[..., Any]], object]
    _register_inline: Callable[[Callable[..., Any]], object]

    def __init__(self) -> None:
        self.njit: Callable[..., Any] | None = None
        self.stamp = ""
        # jitable functions not yet registered with numba: (function, allocates, inline)
        self.pending: list[tuple[Callable[..., Any], bool, bool]] = []
        self.cores: list[Compiled[Any, Any]] = []
        self.uncounted = False  # whether numba can compile a function without reference counts

    def get(self) -> Callable[..., Any]:
        if self.njit is None:
            self._setup()
        while self.pending:
            func, allocates, inline = self.pending.pop()
            if inline:
                self._register_inline(func)
            else:
                (self._register_counted if allocates else self._register_uncounted)(func)
        assert self.njit is not None  # set by _setup
        return self.njit

    def _setup(self) -> None:
        from numba import njit
        from numba.core import caching
        from numba.extending import register_jitable

        stamp = self.stamp = source_stamp()

        class Stamped:
            """numba judges a cached core fresh by its entry point's file only: ours carry one stamp
            for every source file that can be compiled into them."""

            def get_source_stamp(self) -> str:
                return stamp

            @classmethod
            def from_function(cls, py_func: Callable[..., Any], py_file: str) -> Any:
                if not _ours(py_file):
                    return None
                # the locator classes below put numba's own after this mixin in the MRO
                return super().from_function(py_func, py_file)  # type: ignore[misc]  # (see above)

        missing = cache_internals_missing(caching)
        if missing:
            import numba

            _LOG.warning("numba %s has moved %s: the cores are cached by numba's own rule (an edited "
                         "source file recompiles only the cores defined in it)", numba.__version__, missing)
        else:
            class UserProvided(Stamped, caching.UserProvidedCacheLocator):
                """``NUMBA_CACHE_DIR``, when set."""

            class InTree(Stamped, caching.InTreeCacheLocator):
                """Next to the sources (``__pycache__``), where writable."""

            class UserWide(Stamped, caching.UserWideCacheLocator):
                """The user's cache folder, where the package's own folder is read-only."""

            caching.CacheImpl._locator_classes[0:0] = [UserProvided, InTree, UserWide]
        from numba.core.cpu import CPUTargetOptions

        # (explicit both ways: a callee inherits the option from its caller unless it sets its own;
        # no wrappers: a jitable function is only ever called from compiled code, and compiling a
        # Python and a C entry for each of them was about a tenth of a cold compile)
        bare = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}
        self._register_counted = register_jitable(_nrt=True, **bare)
        # (a fresh decorator each time: numba's pops its "inline" option at its first use)
        self._register_inline = lambda f: register_jitable(inline="always", _nrt=True, **bare)(f)
        self.uncounted = hasattr(CPUTargetOptions, "_nrt")
        if self.uncounted:
            self._register_uncounted = register_jitable(_nrt=False, **bare)
        else:
            import numba

            _LOG.warning("numba %s has no _nrt target option: every compiled function keeps its "
                         "reference counts (slower, same results)", numba.__version__)
            self._register_uncounted = self._register_counted
        self.njit = njit


_NUMBA = _Numba()


class Compiled(Generic[P, R]):
    """A compiled core: the Python function, compiled (or loaded from numba's disk cache) at its
    first call or at :meth:`load`; a plain call of the function under ``NUMBA_DISABLE_JIT=1``.
    Typed as the function it compiles: a call takes and returns what the function does."""

    def __init__(self, func: Callable[P, R], signature: str | None, options: dict[str, Any],
                 prepare: Callable[[], object] | None = None) -> None:
        self.py_func = func
        self.signature = signature
        self.options = {**OPTIONS, **options}
        self.prepare = prepare
        self.__name__ = func.__name__
        self.__qualname__ = func.__qualname__
        self.__module__ = func.__module__
        self.__doc__ = func.__doc__
        self.__wrapped__ = func
        self._run: Callable[P, R] | None = None
        _NUMBA.cores.append(self)

    def load(self) -> Callable[P, R]:
        """The callable that runs the core (compiling or loading the cached signature now)."""
        if self._run is None:
            if jit_disabled():
                self._run = self.py_func
            else:
                njit = _NUMBA.get()
                if self.prepare is not None:
                    self.prepare()  # the cores this one links, each under its own lock, before this one's
                options = dict(self.options)
                if not options.pop("allocates", True) and _NUMBA.uncounted:
                    options["_nrt"] = False  # (see the module's docstring)
                with self._locked():
                    self._run = (njit(self.signature, **options) if self.signature
                                 else njit(**options))(self.py_func)
        return self._run

    def lock_path(self) -> Path:
        """The file locked while this core is compiled or loaded (one per core, source stamp and
        cache folder)."""
        _NUMBA.get()  # (the source stamp)
        where = hashlib.sha256(f"{_NUMBA.stamp}{os.environ.get('NUMBA_CACHE_DIR', '')}".encode()).hexdigest()
        return (Path(tempfile.gettempdir()) / f"fxt-offboard-numba-{os.getuid()}"
                / f"{where[:16]}-{self.__module__}.{self.__qualname__}.lock")

    @contextmanager
    def _locked(self) -> Iterator[None]:
        """Held while the core is compiled or loaded: one process compiles, the others then load."""
        if fcntl is None:
            yield
            return
        path = self.lock_path()
        try:
            path.parent.mkdir(exist_ok=True)
            f = open(path, "a")  # noqa: SIM115 -- opened in the try for its OSError, closed by the with below
        except OSError as exc:  # an unwritable temporary folder: compile unlocked, as before
            _LOG.debug("compiling %s without a lock (%s)", self, exc)
            yield
            return
        with f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def __call__(self, *args: P.args, **kwargs: P.kwargs) -> R:
        run = self._run
        if run is None:
            run = self.load()
        return run(*args, **kwargs)

    def __repr__(self) -> str:
        return f"<compiled {self.__module__}.{self.__qualname__}>"


@overload
def compiled(func: Callable[P, R], signature: str | None = None, prepare: Callable[[], object] | None = None,
             **options: Any) -> Compiled[P, R]: ...
@overload
def compiled(func: None = None, signature: str | None = None, prepare: Callable[[], object] | None = None,
             **options: Any) -> Callable[[Callable[P, R]], Compiled[P, R]]: ...
def compiled(func: Callable[P, R] | None = None, signature: str | None = None,
             prepare: Callable[[], object] | None = None,
             **options: Any) -> Compiled[P, R] | Callable[[Callable[P, R]], Compiled[P, R]]:
    """``@compiled`` / ``compiled(func, signature=...)``: a numba nopython core with the project's
    options, compiled when first called (:class:`Compiled`); ``allocates=False`` for a core that
    neither allocates nor returns a view (compiled without reference counts, as a :func:`jitable`).
    Give a ``signature`` to cores that a real-time loop calls, and load them before the loop starts
    (:func:`load_all`). ``prepare`` runs once before the core is compiled (see
    :func:`fxt_offboard.sim.engine.link_cores`)."""
    if func is None:
        return lambda f: Compiled(f, signature, options, prepare)
    return Compiled(func, signature, options, prepare)


def load_all() -> int:
    """Compile or load every core with a signature defined so far (a real-time process calls this
    before its first tick, so that no tick waits for the compiler); returns how many."""
    n = 0
    for core in list(_NUMBA.cores):
        if core.signature:
            core.load()
            n += 1
    return n


@overload
def jitable(func: F, *, allocates: bool = False, inline: bool = False) -> F: ...
@overload
def jitable(func: None = None, *, allocates: bool = False, inline: bool = False) -> Callable[[F], F]: ...
def jitable(func: F | None = None, *, allocates: bool = False,
            inline: bool = False) -> F | Callable[[F], F]:
    """``@jitable`` / ``@jitable(allocates=True)`` / ``@jitable(inline=True)``: a plain Python
    function that the compiled cores may call (numba compiles it into them). ``allocates``: it
    creates an array, and so keeps numba's reference counts (see the module's docstring).
    ``inline``: numba inlines it into each caller, as a function that returns a view of an
    argument must be (a view returned across a call to a function without counts would keep its
    array alive forever)."""
    def register(f: F) -> F:
        _NUMBA.pending.append((f, allocates, inline))
        return f

    return register if func is None else register(func)


# ---------------------------------------------------------------- math that must round like CPython's
_DBL_MIN = 2.2250738585072014e-308


@jitable
def _two_prod(a: float, b: float) -> tuple[float, float]:
    """Error-free product: ``a b = p + e`` exactly (Dekker's algorithm with Veltkamp splitting)."""
    p = a * b
    c = 134217729.0 * a
    ah = c - (c - a)
    al = a - ah
    c = 134217729.0 * b
    bh = c - (c - b)
    bl = b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


@jitable
def _norm2(x: float, y: float, mx: float) -> float:
    # CPython's vector_norm for two values: lossless scaling, squaring and summation, one correction
    _, e = math.frexp(mx)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x, y):
        v *= scale
        hi, lo = _two_prod(v, v)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_prod(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return h / scale


@jitable
def hypot(x: float, y: float) -> float:
    """``sqrt(x^2 + y^2)`` rounded exactly as CPython's ``math.hypot`` rounds it (the compiled
    ``math.hypot`` is the C library's, which differs in the last bit now and then, and the laws
    must give the same numbers compiled and interpreted)."""
    x, y = abs(x), abs(y)
    mx = x if x > y else y
    if mx == math.inf:
        return mx
    if x != x or y != y:
        return math.nan
    if mx == 0.0:
        return mx
    if mx < _DBL_MIN:  # subnormals: scale up first, as CPython does
        return _DBL_MIN * _norm2(x / _DBL_MIN, y / _DBL_MIN, mx / _DBL_MIN)
    return _norm2(x, y, mx)

