"""Type names for the arguments of the compiled cores and the functions they inline (annotations
only: numba compiles by the types it is called with and ignores these)."""

from __future__ import annotations

from typing import Protocol, TypeAlias

import numpy as np
import numpy.typing as npt

__all__ = ["F64", "Floats", "FloatBuf"]

#: a float64 array (the cores take C-contiguous ones, :data:`fxt_offboard.base.compiled.A1` ...)
F64: TypeAlias = npt.NDArray[np.float64]


class Floats(Protocol):
    """Floats read by index: a float64 array when compiled, a tuple, list or array from Python."""

    def __getitem__(self, i: int, /) -> float: ...


class FloatBuf(Floats, Protocol):
    """Floats written by index: a core's outputs, its state and its ``err`` flag (an array, or a
    list from Python)."""

    def __setitem__(self, i: int, v: float, /) -> None: ...
