"""Controllers beyond the four built-ins of :mod:`fxt_offboard.control.controllers`: found by name
wherever a controller name is accepted (``fxt simulate``, ``fxt fly``, ``fxt run``, ``fxt replay
--rerun``, the Python API).

A name that is not built in is looked up

1. in the entry-point group :data:`ENTRY_POINT_GROUP` of the installed distributions, e.g. in a
   plug-in's ``pyproject.toml``::

       [project.entry-points."fxt_offboard.controllers"]
       pd = "my_package.control:PD"

2. as a spec ``module:attr`` (an importable module) or ``path/to/file.py:attr`` (a file, relative
   to the working directory).

What it names is a factory called as ``factory(airframe, profile)`` (a class whose ``__init__``
takes those two is one) returning the controller. The controller needs only ``step(t, state, ref,
dt) -> Command`` (the types of :mod:`fxt_offboard.control.controllers`, paper frames, SI);
``reset()``, ``name``, ``status`` (a ``ControllerStatus``: the internals the logs and the tlog
carry, NaN where it has none), ``t_ob_bound`` and ``invalid_ticks`` are optional. The
:class:`ExternalController` around it supplies what is missing and applies the NaN policy of the
built-ins (docs/design.md §11): a non-finite input or command never reaches the rotors, the last
valid command (hover before the first) is repeated with ``valid = False``.

The look-up keeps no state: nothing is registered at run time, so every process (the SITL's
offboard child of ``fxt run`` too) finds the same controllers.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import math
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

from fxt_offboard.base.airframe import Airframe
from fxt_offboard.base.config import did_you_mean

__all__ = ["ENTRY_POINT_GROUP", "ExternalController", "registered_controllers", "resolve_factory", "unknown_controller",
           "build_external", "is_spec", "controller_names"]

ENTRY_POINT_GROUP = "fxt_offboard.controllers"
"""The entry-point group where installed distributions announce their controllers."""


def registered_controllers() -> dict[str, metadata.EntryPoint]:
    """Controllers announced in :data:`ENTRY_POINT_GROUP` by the installed distributions, by name."""
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def is_spec(name: str) -> bool:
    """``module:attr`` or ``file.py:attr``."""
    head, sep, attr = name.rpartition(":")
    return bool(sep and head and attr.isidentifier())


def controller_names(arg: str, builtins: tuple[str, ...]) -> list[str]:
    """A ``--controller`` argument as names: ``all`` is the ``builtins`` (``CONTROLLERS``);
    otherwise a comma list, built-in names case-insensitive, the others (registered names, specs) as
    given and checked to resolve.

    Raises:
        ValueError: an empty list or a name that resolves to nothing.
    """
    if arg.strip().lower() == "all":
        return list(builtins)
    names = []
    for part in arg.split(","):
        s = part.strip()
        if not s:
            continue
        if s.lower() in builtins:
            names.append(s.lower())
            continue
        resolve_factory(s, builtins)
        names.append(s)
    if not names:
        raise ValueError("no controller named")
    return names


def _load_file(path: Path) -> Any:
    if not path.is_file():
        raise ValueError(f"controller file {str(path)!r} does not exist")
    spec = importlib.util.spec_from_file_location(f"fxt_controller_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise ValueError(f"controller file {str(path)!r} cannot be imported (not a Python file?)")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def unknown_controller(name: str, known: list[str], own: bool) -> str:
    """``unknown controller 'NAME'``: the closest known name, or the known names when they fit one
    line (``own``: and that one's own law is named as module:attr)."""
    hint = did_you_mean(name.lower(), known)
    shown = name if len(name) <= 16 else name[:13] + "..."
    if hint:
        return f"unknown controller {shown!r}; {hint}"
    names = ", ".join([*known, *(["module:attr"] if own else [])])
    return f"unknown controller {shown!r} ({names if len(names) <= 40 else '--help lists them'})"


def resolve_factory(name: str, builtins: tuple[str, ...] = ()) -> tuple[Callable[..., Any], str]:
    """The factory behind a controller name that is not built in, and the name to show for it.

    Raises:
        ValueError: neither registered nor a loadable ``module:attr`` / ``file.py:attr`` spec (the
            message lists what there is).
    """
    eps = registered_controllers()
    if name in eps:
        return eps[name].load(), name
    if not is_spec(name):
        raise ValueError(unknown_controller(name, [*builtins, *sorted(eps)], own=True))
    head, _, attr = name.rpartition(":")
    if head.endswith(".py"):
        module = _load_file(Path(head))
    else:
        try:
            module = importlib.import_module(head)
        except ImportError as exc:
            raise ValueError(f"controller {name!r}: cannot import module {head!r} ({exc})") from None
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise ValueError(f"controller {name!r}: {head} has no callable {attr!r}")
    return factory, attr.lower()


def _finite(cmd: Any) -> bool:
    return math.isfinite(sum((*cmd.rotor, cmd.thrust, *cmd.torque, *cmd.rate_sp, cmd.thrust_sp)))


class ExternalController:
    """A controller from outside this package, with the interface the simulator, the offboard and
    the rerun read (``name``, ``profile``, ``status``, ``t_ob_bound``, ``invalid_ticks``, ``reset``,
    ``step``) whatever of it the wrapped object lacks."""

    def __init__(self, inner: Any, name: str, airframe: Airframe, profile: Any, status_type: type,
                 command_type: type):
        if not callable(getattr(inner, "step", None)):
            raise ValueError(f"controller {name!r}: the factory returned a {type(inner).__name__}, which has "
                             f"no step(t, state, ref, dt) method")
        self.inner = inner
        own = getattr(inner, "name", None)
        self.name = own if isinstance(own, str) and own else name
        self.airframe = airframe
        self.profile = profile
        self._status_type = status_type
        self._default_status = status_type()
        w, tw = airframe.hover_omega, airframe.mass * airframe.gravity
        self._hover = command_type(tw, (0.0, 0.0, 0.0), (w, w, w, w), (0.0, 0.0, 0.0), tw, False, False)
        self._rejected = 0
        self._last = None

    @property
    def status(self) -> Any:
        s = getattr(self.inner, "status", None)
        return s if isinstance(s, self._status_type) else self._default_status

    @property
    def t_ob_bound(self) -> float | None:
        v = getattr(self.inner, "t_ob_bound", None)
        return float(v) if isinstance(v, (int, float)) else None

    @property
    def invalid_ticks(self) -> int:
        return int(getattr(self.inner, "invalid_ticks", 0)) + self._rejected

    def reset(self) -> None:
        if callable(getattr(self.inner, "reset", None)):
            self.inner.reset()
        self._last = None

    def _reject(self) -> Any:
        self._rejected += 1
        return dataclasses.replace(self._last if self._last is not None else self._hover, valid=False)

    def step(self, t: float, state: Any, ref: Any, dt: float) -> Any:
        vals = (*state.pos, *state.vel, *state.euler, *state.omega, *ref.pos, *ref.vel, ref.yaw, ref.yaw_rate, dt)
        if not math.isfinite(sum(vals)) or not dt > 0.0:
            return self._reject()
        cmd = self.inner.step(t, state, ref, dt)
        if not _finite(cmd):
            return self._reject()
        if cmd.valid:
            self._last = cmd
        return cmd


def build_external(name: str, airframe: Airframe, profile: Any, status_type: type, command_type: type,
                   builtins: tuple[str, ...] = ()) -> ExternalController:
    """The controller a name that is not built in stands for, built for ``airframe`` and ``profile``
    (``status_type`` and ``command_type``: the built-ins' ``ControllerStatus`` and ``Command``)."""
    factory, shown = resolve_factory(name, builtins)
    return ExternalController(factory(airframe, profile), shown, airframe, profile, status_type, command_type)
