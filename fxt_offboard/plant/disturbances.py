"""External disturbance models for the plant (docs/design.md §2.3, the paper's (4.1)).

Every model maps time to a 6-tuple ``(fx, fy, fz, mx, my, mz)``: a force in the inertial frame
(paper frame, z up) in N and a moment about the body axes (x forward, y left, z up) in N m.
Models compose by summation (:class:`Composite`). They are pure functions of time: no state,
no I/O. Each model describes itself as rows of the plant's disturbance table (:meth:`table`), which
the compiled plant evaluates at every RK4 stage (:func:`fxt_offboard.plant.kernels.disturbance_at`);
:meth:`value` evaluates the same table from Python.

Moment amplitudes may be given in the paper's *normalized* units (rad/s^2, the tau_ext of (2.6));
they are then applied as the body torque ``J0 * d`` with the airframe's nominal inertia J0
(docs/design.md §2.3, deviation D16). ``literal`` means the numbers are N m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fxt_offboard.plant.kernels import DIST_COLS, DIST_CONSTANT, DIST_SINUSOID, DIST_STEP, disturbance_at

__all__ = [
    "Disturbance",
    "NoDisturbance",
    "Constant",
    "Step",
    "Sinusoid",
    "Composite",
    "ZERO6",
]

ZERO6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
Vec3 = tuple[float, float, float]


class Disturbance:
    """Interface: ``value(t)`` -> (fx, fy, fz [N, inertial], mx, my, mz [N m, body])."""

    def rows(self) -> list[tuple[float, ...]]:
        """The model as rows of the plant's disturbance table (``DIST_COLS`` floats each)."""
        raise NotImplementedError

    def table(self) -> np.ndarray:
        """(rows, DIST_COLS) float array for :func:`fxt_offboard.plant.kernels.disturbance_at`."""
        return np.array(self.rows(), dtype=np.float64).reshape(-1, DIST_COLS)

    def value(self, t: float) -> tuple[float, float, float, float, float, float]:
        fx, fy, fz, mx, my, mz = (float(v) for v in disturbance_at(self.table(), float(t), 0.0))
        return fx, fy, fz, mx, my, mz

    def values(self, t: np.ndarray) -> np.ndarray:
        """Vectorized :meth:`value`: times (N,) -> (N, 6)."""
        table = self.table()
        return np.array([disturbance_at(table, float(s), 0.0) for s in np.asarray(t, dtype=float)]).reshape(-1, 6)

    @property
    def onset(self) -> float:
        """Earliest time at which the model can be non-zero [s] (for metric windows)."""
        return 0.0

    @property
    def kind(self) -> str:
        """'force', 'moment' or 'both' (what the model acts on)."""
        return "both"


class NoDisturbance(Disturbance):
    def rows(self) -> list[tuple[float, ...]]:
        return []


def _row(kind: float, target: str, v: Vec3, freq: Vec3 = (0.0, 0.0, 0.0), phase: Vec3 = (0.0, 0.0, 0.0),
         offset: Vec3 = (0.0, 0.0, 0.0), t_on: float = -math.inf, t_off: float = math.inf,
         since_onset: bool = False) -> tuple[float, ...]:
    return (kind, 0.0 if target == "force" else 1.0, *map(float, v), *map(float, freq), *map(float, phase),
            *map(float, offset), float(t_on), float(t_off), 1.0 if since_onset else 0.0)


def _check_target(target: str) -> None:
    if target not in ("force", "moment"):
        raise ValueError(f"disturbance target must be 'force' or 'moment', got {target!r}")


@dataclass(frozen=True)
class Constant(Disturbance):
    """Always-on constant force [N] or moment [N m]."""

    target: str
    vec: Vec3

    def __post_init__(self) -> None:
        _check_target(self.target)

    def rows(self) -> list[tuple[float, ...]]:
        return [_row(DIST_CONSTANT, self.target, self.vec)]

    @property
    def kind(self) -> str:
        return self.target


@dataclass(frozen=True)
class Step(Disturbance):
    """``vec`` applied for ``t_on <= t < t_off`` (t_off = inf: stays on)."""

    target: str
    vec: Vec3
    t_on: float
    t_off: float = math.inf

    def __post_init__(self) -> None:
        _check_target(self.target)
        if not self.t_off > self.t_on:
            raise ValueError("step disturbance needs t_off > t_on")

    def rows(self) -> list[tuple[float, ...]]:
        return [_row(DIST_STEP, self.target, self.vec, t_on=self.t_on, t_off=self.t_off)]

    @property
    def onset(self) -> float:
        return self.t_on

    @property
    def kind(self) -> str:
        return self.target


@dataclass(frozen=True)
class Sinusoid(Disturbance):
    """Per axis ``amp_i sin(2 pi f_i tau + phase_i) + offset_i``, switched on at ``t_on`` (unit step H).

    ``tau = t`` with ``time_base = "absolute"`` (the paper's (4.1) as printed: the sinusoid jumps on at
    onset) or ``tau = t - t_on`` with ``time_base = "onset"`` (docs/design.md §2.3, deviation D17).
    """

    target: str
    amp: Vec3
    freq_hz: Vec3
    phase_rad: Vec3 = (0.0, 0.0, 0.0)
    offset: Vec3 = (0.0, 0.0, 0.0)
    t_on: float = 0.0
    time_base: str = "absolute"

    def __post_init__(self) -> None:
        _check_target(self.target)
        if self.time_base not in ("absolute", "onset"):
            raise ValueError("time_base must be 'absolute' or 'onset'")

    def rows(self) -> list[tuple[float, ...]]:
        return [_row(DIST_SINUSOID, self.target, self.amp, self.freq_hz, self.phase_rad, self.offset, t_on=self.t_on,
                     since_onset=self.time_base == "onset")]

    @property
    def onset(self) -> float:
        return self.t_on

    @property
    def kind(self) -> str:
        return self.target


class Composite(Disturbance):
    """Sum of several models."""

    def __init__(self, parts: Sequence[Disturbance]):
        self.parts = tuple(parts)

    def rows(self) -> list[tuple[float, ...]]:
        return [r for d in self.parts for r in d.rows()]

    @property
    def onset(self) -> float:
        return min((d.onset for d in self.parts), default=0.0)

    @property
    def kind(self) -> str:
        kinds = {d.kind for d in self.parts}
        return kinds.pop() if len(kinds) == 1 else "both"


def paper_force(t_on: float = 15.0, phase_x: float = 2.0 * math.pi, phase_y: float = 2.0 * math.pi,
                time_base: str = "absolute", scale: float = 1.0, freq_scale: float = 1.0) -> Sinusoid:
    """(4.1) force: H(t-15) [cos(4 pi t + 2 pi), sin(4 pi t + 2 pi), sin(4 pi t)] N, amplitudes
    times ``scale`` and the 2 Hz times ``freq_scale`` (1 is the paper).

    The printed 2 pi phases are no-ops, so F_y == F_z (deviation D15, kept literal; phases exposed).
    cos(x) is written as sin(x + pi/2).
    """
    f = 2.0 * freq_scale
    return Sinusoid("force", (scale, scale, scale), (f, f, f), (phase_x + math.pi / 2, phase_y, 0.0),
                    t_on=t_on, time_base=time_base)


def paper_moment(inertia: Vec3, t_on: float = 10.0, mode: str = "normalized",
                 time_base: str = "absolute", scale: float = 1.0, freq_scale: float = 1.0) -> Sinusoid:
    """(4.1) moment: H(t-10) [0.3 sin(pi t/3), 0.3 cos(pi t/3), 0.5 sin(pi t/3 + pi/3)].

    ``mode="normalized"`` (default, docs/design.md §2.3, deviation D16): rad/s^2 applied as J0 * d_eta [N m];
    ``mode="literal"``: the numbers as N m (infeasible: all four controllers diverge). Amplitudes
    times ``scale``, frequency times ``freq_scale`` (1 is the paper).
    """
    amp = (0.3 * scale, 0.3 * scale, 0.5 * scale)
    if mode == "normalized":
        amp = (amp[0] * inertia[0], amp[1] * inertia[1], amp[2] * inertia[2])
    elif mode != "literal":
        raise ValueError("moment mode must be 'normalized' or 'literal'")
    f = freq_scale / 6.0  # pi/3 rad/s
    return Sinusoid("moment", amp, (f, f, f), (0.0, math.pi / 2, math.pi / 3), t_on=t_on, time_base=time_base)
