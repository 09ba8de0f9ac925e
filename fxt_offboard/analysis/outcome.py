"""A run's outcome, the same for every way of flying (docs/design.md §13.6).

``flown``: the run covered its mission within :class:`~fxt_offboard.mission.loss.LossLimits`;
``lost_control``: a loss rule fired (attitude beyond PX4's failure-detector limits for the trigger
time, far from the reference path for too long, ground contact at speed); ``diverged``: the
simulator stopped the run (a state that is not finite or beyond 10 km) before any rule fired;
``refused``: the run could not be flown at all (a sampled value out of range, a failed batch).
The record of a run that was not flown ends at the event: what follows it is never scored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fxt_offboard.analysis.metrics import compute_metrics
from fxt_offboard.mission.loss import LossLimits, ground_reason, path_reason, tilt_reason
from fxt_offboard.sim.flightlog import FlightLog

if TYPE_CHECKING:
    from fxt_offboard.mission.mission import Mission

__all__ = ["Outcome", "FLOWN", "LOST", "DIVERGED", "REFUSED", "OUTCOMES", "detect_outcome", "scored_part",
           "score_flight"]

FLOWN, LOST, DIVERGED, REFUSED = "flown", "lost_control", "diverged", "refused"
#: every outcome, best first
OUTCOMES = (FLOWN, LOST, DIVERGED, REFUSED)


@dataclass(frozen=True)
class Outcome:
    """How a run ended: ``kind`` (one of :data:`OUTCOMES`), when [s of mission time] and why."""

    kind: str = FLOWN
    t_s: float | None = None
    reason: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in OUTCOMES:
            raise ValueError(f"outcome {self.kind!r}: expected one of {list(OUTCOMES)}")

    @property
    def flown(self) -> bool:
        return self.kind == FLOWN

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "t_s": self.t_s, "reason": self.reason}

    def describe(self) -> str:
        """One phrase: ``lost_control at 23.40 s: roll 154 deg beyond 60 deg for 0.3 s``."""
        if self.flown:
            return FLOWN
        at = f" at {self.t_s:.2f} s" if self.t_s is not None else ""
        return f"{self.kind}{at}" + (f": {self.reason}" if self.reason else "")


def _first_held(cond: np.ndarray, t: np.ndarray, hold_s: float) -> int | None:
    """The first sample at which ``cond`` has been true for ``hold_s`` without a break (counted from
    the first true sample of the stretch, as PX4's hysteresis counts), or None."""
    idx = np.flatnonzero(cond)
    if idx.size == 0:
        return None
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = idx[np.r_[0, breaks + 1]]
    ends = idx[np.r_[breaks, idx.size - 1]]
    k = np.searchsorted(t, t[starts] + hold_s - 1e-9)
    ok = np.flatnonzero(k <= ends)
    return int(k[ok[0]]) if ok.size else None


def path_distance(flog: FlightLog) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] of each sample from the reference path, and the length [m] of the path's
    segment there: the segment from the previous reference point to the current one (a point
    before the first change of reference)."""
    ref = flog.pos_ref
    n = len(ref)
    if n == 0:
        return np.zeros(0), np.zeros(0)
    changed = np.zeros(n, dtype=bool)
    changed[1:] = np.any(ref[1:] != ref[:-1], axis=1)
    prev_of_seg = np.vstack([ref[:1], ref[np.flatnonzero(changed) - 1]])
    a = prev_of_seg[np.cumsum(changed)]
    ab = ref - a
    ap = flog.pos - a
    den = np.einsum("ij,ij->i", ab, ab)
    moved = den > 0.0
    u = np.zeros(n)
    u[moved] = np.clip(np.einsum("ij,ij->i", ap[moved], ab[moved]) / den[moved], 0.0, 1.0)
    r = ap - u[:, None] * ab
    return np.sqrt(np.einsum("ij,ij->i", r, r)), np.sqrt(den)


def detect_outcome(flog: FlightLog, limits: LossLimits, stopped: bool = False) -> Outcome:
    """The outcome of a flight record: the earliest loss rule of ``limits`` that fired, else
    ``diverged`` when the simulator ``stopped`` the run (or its last state is not finite), else
    ``flown``."""
    t = flog.t
    n = len(t)
    events: list[tuple[int, str]] = []
    if n:
        for name, axis, lim, hold in (("roll", 0, limits.roll_deg, limits.roll_ttri_s),
                                      ("pitch", 1, limits.pitch_deg, limits.pitch_ttri_s)):
            if lim > 0.0:
                ang = np.abs(flog.euler[:, axis])
                k = _first_held(ang > np.radians(lim), t, hold)
                if k is not None:
                    events.append((k, tilt_reason(name, math.degrees(float(ang[k])), lim, hold)))
        dist, seg = path_distance(flog)
        bound = limits.path_error_m + limits.path_error_frac * seg
        k = _first_held(dist > bound, t, limits.path_error_s)
        if k is not None:
            events.append((k, path_reason(float(dist[k]), limits.path_error_s, float(bound[k]))))
        speed = np.sqrt(np.einsum("ij,ij->i", flog.vel, flog.vel))
        hit = np.flatnonzero((flog.pos[:, 2] <= limits.ground_z_m) & (speed > limits.ground_speed_m_s))
        if hit.size:
            k = int(hit[0])
            events.append((k, ground_reason(float(speed[k]))))
    if events:
        k, why = min(events, key=lambda e: e[0])
        return Outcome(LOST, float(t[k]), why)
    finite = n > 0 and bool(np.all(np.isfinite(flog.pos[-1])))
    if stopped or (n and not finite):
        return Outcome(DIVERGED, float(t[-1]) if n else None,
                       "the state left the flight envelope (not finite, or beyond 10 km)")
    return Outcome()


def scored_part(flog: FlightLog, outcome: Outcome) -> FlightLog:
    """The part of ``flog`` that is scored: all of it for a flown run, up to and including the
    event's sample otherwise."""
    if outcome.flown or outcome.t_s is None or not len(flog):
        return flog
    n = int(np.searchsorted(flog.t, outcome.t_s, side="right"))
    return flog if n >= len(flog) else flog.head(max(n, 1))


def score_flight(flog: FlightLog, mission: Mission, stopped: bool = False) -> tuple[FlightLog, dict, Outcome]:
    """A flight's outcome under ``mission.outcome``, the part of its record that is scored and that
    part's metrics (the mission's windows): what every way of flying reports."""
    outcome = detect_outcome(flog, mission.outcome, stopped)
    part = scored_part(flog, outcome)
    return part, compute_metrics(part, mission.metrics), outcome
