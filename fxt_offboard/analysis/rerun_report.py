"""The report of a controller rerun (:func:`fxt_offboard.analysis.rerun.rerun`): one
:class:`SignalDiff` per compared signal, the whole :class:`RerunReport` and its text form."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from fxt_offboard.base.text import fit_lines

__all__ = ["RerunReport", "SignalDiff", "compare_signal", "RTOL", "ATOL"]

RTOL = 1e-6  # float32 precision of the messages: equal when within RTOL relative ...
ATOL = 1e-6  # ... or ATOL absolute


@dataclass
class SignalDiff:
    """One compared signal: the rerun against the log over the ticks both have.

    ``max_abs`` / ``rms`` are over all components of the ticks where both values are numbers
    (NaN when there is none); ``nan_mismatch`` counts ticks where exactly one side is NaN.
    ``first_diff_*`` locate the first tick beyond float32 precision, with the two values of the
    component that differs most there.
    """

    name: str
    source: str  # "setpoint" (what was sent) or "FXT" (the logged internals)
    unit: str
    components: int
    ticks: int  # ticks compared
    max_abs: float = 0.0
    rms: float = 0.0
    differing_ticks: int = 0
    nan_mismatch: int = 0
    first_diff_index: int | None = None  # index of the tick in the compared ticks
    first_diff_t: float | None = None  # mission time of that tick [s]
    first_diff_component: int | None = None
    first_diff_rerun: float | None = None
    first_diff_logged: float | None = None
    max_abs_component: list[float] = field(default_factory=list)

    @property
    def identical(self) -> bool:
        """Every compared tick within float32 precision (and at least one tick compared)."""
        return self.ticks > 0 and self.differing_ticks == 0

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "identical": self.identical}


@dataclass
class RerunReport:
    """Outcome of :func:`rerun`; :meth:`format` renders it, :attr:`identical` sums it up."""

    path: str | None
    controller: str  # what the rerun ran
    profile: str
    logged_controller: str  # what flew
    logged_profile: str
    output: str
    control_dt: float
    airframe: str
    references: str  # where the references came from
    odometry_ticks: int  # distinct ODOMETRY ticks in the log
    steps: int  # controller steps fed
    skipped_ticks: int  # ODOMETRY ticks the offboard never answered (not fed)
    repeated_ticks: int  # ticks answered more than once (fed that many times)
    resent_setpoints: int  # setpoints sent again unchanged (lockstep resend after a lost answer; not steps)
    unmatched: dict[str, int]  # logged ticks with no rerun counterpart, per message
    signals: list[SignalDiff]
    t_first: float = math.nan  # mission time of the first / last fed tick [s]
    t_last: float = math.nan
    invalid_steps: int = 0  # rerun ticks the controller rejected (NaN policy)
    warnings: list[str] = field(default_factory=list)

    @property
    def same_controller(self) -> bool:
        return self.controller == self.logged_controller.lower() and self.profile == self.logged_profile

    @property
    def identical(self) -> bool:
        """True when every signal matches the log to float32 precision at every tick."""
        return bool(self.signals) and all(s.identical for s in self.signals) and not any(self.unmatched.values())

    @property
    def differing(self) -> list[SignalDiff]:
        return [s for s in self.signals if not s.identical]

    def signal(self, name: str) -> SignalDiff:
        for s in self.signals:
            if s.name == name:
                return s
        raise KeyError(f"no signal {name!r}; have {[s.name for s in self.signals]}")

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["signals"] = [s.as_dict() for s in self.signals]
        d.update(identical=self.identical, same_controller=self.same_controller)
        return d

    def format(self) -> str:
        lines = []
        src = self.path or "<tlog>"
        lines.append(f"rerun of {src}")
        lines.append(f"  flown with : {self.logged_controller} / profile {self.logged_profile}, output {self.output}, "
                     f"control_dt {self.control_dt * 1e3:g} ms, airframe {self.airframe}")
        if self.same_controller:
            lines.append(f"  rerun with : {self.controller} / profile {self.profile} (the controller that flew)")
        else:
            what = []
            if self.controller != self.logged_controller.lower():
                what.append(f"controller {self.controller} instead of {self.logged_controller}")
            if self.profile != self.logged_profile:
                what.append(f"profile {self.profile} instead of {self.logged_profile}")
            lines.append(f"  rerun with : {self.controller} / profile {self.profile} -- a DIFFERENT controller:")
            lines += [f"               {w}" for w in what]
            lines.append("               fed the recorded states open loop: the differences show how it would")
            lines.append("               have commanded the same flight")
        extra = []
        if self.skipped_ticks:
            extra.append(f"{self.skipped_ticks} unanswered ticks skipped")
        if self.repeated_ticks:
            extra.append(f"{self.repeated_ticks} ticks fed more than once")
        if self.resent_setpoints:
            extra.append(f"{self.resent_setpoints} setpoints resent unchanged, not steps")
        if self.invalid_steps:
            extra.append(f"{self.invalid_steps} steps rejected by the controller")
        lines.append(f"  fed        : {self.steps} steps over {self.odometry_ticks} ODOMETRY ticks, "
                     f"t = {self.t_first:.3f} .. {self.t_last:.3f} s" + (f" ({', '.join(extra)})" if extra else ""))
        lines.append(f"  references : {self.references}")
        lines.append("")
        hdr = (f"  {'signal':<18} {'source':<8} {'unit':<8} {'ticks':>6} {'max|diff|':>11} {'rms diff':>11} "
               f"{'differ':>6}  result")
        lines.append(hdr)
        lines.append("  " + "-" * (len(hdr) + 10))
        for s in self.signals:
            first = ""
            if s.ticks == 0:
                res = "NOT COMPARED"
            elif s.identical:
                res = "identical"
            else:
                res = "DIFFERENT"
                first = f"t={s.first_diff_t:.3f}s"
                if s.first_diff_component is not None and s.components > 1:
                    first += f" [{s.first_diff_component}]"
                first += f" rerun {_num(s.first_diff_rerun, 7)} log {_num(s.first_diff_logged, 7)}"
            nan = f"{s.nan_mismatch} ticks NaN vs a number" if s.nan_mismatch else ""
            lines.append(f"  {s.name:<18} {s.source:<8} {s.unit:<8} {s.ticks:>6} {_num(s.max_abs):>11} "
                         f"{_num(s.rms):>11} {s.differing_ticks:>6}  {res}")
            if first or nan:
                detail = "; ".join(x for x in (f"first difference: {first}" if first else "", nan) if x)
                lines.append(f"  {'':<18} {detail}")
        lines.append("")
        for k, v in self.unmatched.items():
            if v:
                lines.append(f"  ! {v} logged {k} ticks have no rerun counterpart")
        for w in self.warnings:
            lines.append(f"  ! {w}")
        if self.identical:
            lines.append("RESULT: IDENTICAL -- the rerun reproduces every logged output to float32 precision "
                         f"({len(self.signals)} signals)")
        else:
            names = ", ".join(s.name for s in self.differing) or "unmatched ticks"
            why = "as expected for a different controller/profile" if not self.same_controller else \
                "the controller that flew does not reproduce its own log"
            lines.append(f"RESULT: DIFFERENT ({why}) -- {len(self.differing)} of {len(self.signals)} signals "
                         "differ:")
            lines.append(f"  {names}")
            if self.same_controller and self.references.startswith("logged"):
                lines.append("  hint: the logged references are float32; if the mission's are not exactly "
                             "representable (e.g. yaw pi/4), pass mission= for the ones the offboard used")
        return fit_lines("\n".join(lines))

    def __str__(self) -> str:
        return self.format()


def _num(v: float | None, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if v == 0:
        return "0"
    return f"{v:.{digits}g}"


# ------------------------------------------------------------------------------------ compare


def compare_signal(name: str, source: str, unit: str, rerun_v: np.ndarray, logged_v: np.ndarray, t: np.ndarray,
             scale: float = 1.0) -> SignalDiff:
    """Compare (N, k) arrays (message units; ``scale`` converts differences to ``unit``)."""
    r = np.asarray(rerun_v, dtype=np.float64)
    g = np.asarray(logged_v, dtype=np.float64)
    if r.ndim == 1:
        r = r[:, None]
        g = g[:, None]
    n, k = r.shape
    out = SignalDiff(name, source, unit, k, n)
    if n == 0:
        out.max_abs = out.rms = math.nan
        return out
    rn, gn = np.isnan(r), np.isnan(g)
    with np.errstate(invalid="ignore"):
        eq = (r == g) | (rn & gn)  # exact (also equal infinities), or both NaN
        d = np.where(eq, 0.0, np.abs(r - g))
    nanmis = rn ^ gn
    tol = np.maximum(ATOL, RTOL * np.maximum(np.abs(np.where(rn, 0.0, r)), np.abs(np.where(gn, 0.0, g))))
    with np.errstate(invalid="ignore"):
        bad = ~eq & ~(d <= tol)  # NaN differences (one side NaN, inf - inf) are differences
    num = np.isfinite(d)
    dd = np.where(num, d, 0.0)
    cnt = int(num.sum())
    out.max_abs = float(dd.max()) * scale if cnt else math.nan
    out.rms = float(math.sqrt(float((dd ** 2).sum()) / cnt)) * scale if cnt else math.nan
    out.max_abs_component = [float(x) * scale if num[:, j].any() else math.nan for j, x in enumerate(dd.max(axis=0))]
    bad_tick = bad.any(axis=1)
    out.differing_ticks = int(bad_tick.sum())
    out.nan_mismatch = int(nanmis.any(axis=1).sum())
    if out.differing_ticks:
        i = int(np.flatnonzero(bad_tick)[0])
        row = np.where(bad[i], np.where(num[i], d[i], np.inf), -1.0)
        j = int(np.argmax(row))
        out.first_diff_index = i
        out.first_diff_t = float(t[i])
        out.first_diff_component = j
        out.first_diff_rerun = float(r[i, j]) * scale
        out.first_diff_logged = float(g[i, j]) * scale
    return out
