"""The metrics table as a terminal shows it: compact sections that fit a width (100 columns by
default), or the one full row per controller of :func:`~fxt_offboard.analysis.report.metrics_table`
(``--wide``); then a legend and, when a cell needs explaining (``*``, ``never``, an incomplete
flight), one note line each pointing to the reason (docs/results.md, "Reading the tables").

The numbers are those of :func:`~fxt_offboard.analysis.report.metrics_rows` (docs/design.md §13), printed
with the same digits; the compact form only splits each ``x/y/z/yaw`` cell into aligned columns and
stacks the column groups into sections that fit.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from fxt_offboard.analysis.metrics import AXES
from fxt_offboard.analysis.report import MISSING, NEVER, STEP_STATS, metrics_table, settling_cells, worst_convergence
from fxt_offboard.base.text import COLUMNS
from fxt_offboard.mission import Mission, PaperForceSpec, SinusoidSpec

__all__ = ["DEFAULT_WIDTH", "format_table", "compact_table", "table_notes", "legend", "Group",
           "incomplete_flights", "periodic_disturbance", "RESULTS_DOC"]

DEFAULT_WIDTH = COLUMNS
"""Columns the default table fits (an 80-column terminal wraps only the widest section)."""
RESULTS_DOC = "docs/results.md"
"""Where the notes under the table point."""
PAPER_FORCE_HZ = 2.0
"""Frequency of the (4.1) force, cos(4 pi t) (docs/design.md §2.3)."""
_GAP = "  "  # between column groups
_SUB = " "  # between the columns of a group


@dataclass(frozen=True)
class Group:
    """Columns under one title: ``subtitles`` and, per controller, one cell per subtitle."""

    title: str
    subtitles: tuple[str, ...]
    cells: tuple[tuple[str, ...], ...]

    def widths(self) -> list[int]:
        w = [max([len(s)] + [len(row[i]) for row in self.cells]) for i, s in enumerate(self.subtitles)]
        short = len(self.title) - (sum(w) + len(_SUB) * (len(w) - 1))
        for i in range(max(short, 0)):  # a title wider than its columns widens them all alike
            w[len(w) - 1 - i % len(w)] += 1
        return w

    @property
    def width(self) -> int:
        return sum(self.widths()) + len(_SUB) * (len(self.subtitles) - 1)


# ------------------------------------------------------------------------------------------- cells


def _n(v: float | None, fmt: str) -> str:
    return MISSING if v is None else format(v, fmt)


def _axes(d: Mapping[str, Any] | None, fmt: str) -> tuple[str, ...]:
    if d is None:
        return (MISSING,) * len(AXES)
    return tuple(_n(d.get(a), fmt) for a in AXES)


def _overshoot(m: Mapping[str, Any]) -> tuple[str, ...]:
    out = []
    for a in AXES:
        vals = [s["axes"][a]["overshoot_pct"] for s in m.get("steps", [])]
        vals = [v for v in vals if v is not None]
        out.append(f"{max(vals):.0f}" if vals else MISSING)
    return tuple(out)


def _effort(m: Mapping[str, Any]) -> tuple[str, ...]:
    e = m.get("effort") or {}
    sat = e.get("saturation_frac")
    return (_n(e.get("rotor_rms_dev"), ".0f"), _n(e.get("mean_abs_domega_dt"), ".0f"),
            MISSING if sat is None else f"{100.0 * sat:.1f}%")


def _observer(m: Mapping[str, Any]) -> tuple[str, ...]:
    ob = m.get("observer")
    if ob is None:
        return (MISSING,) * 5
    err = []
    for kind in ("trans", "rot"):
        o = ob.get(kind)
        err.append(MISSING if o is None else _n(o["rel_rms_error_window"].get("all"), ".2f"))
    conv = [worst_convergence(ob.get(kind)) for kind in ("trans", "rot")]
    return (*err, *conv, _n(ob.get("t_ob_bound"), ".2f"))


def _timing(m: Mapping[str, Any]) -> tuple[str, ...]:
    tm = m.get("timing") or {}
    rtf = tm.get("real_time_factor")
    return (_n(tm.get("wall_time_s"), ".2f"), MISSING if rtf is None else f"{rtf:.1f}x")


def _labels(results: Mapping[str, Mapping[str, Any]]) -> tuple[str, str, float]:
    for m in results.values():
        p = m.get("params") or {}
        if "t_from" in p and "window" in p:
            w0, w1 = p["window"]
            return f"t>={p['t_from']:g}s", f"{w0:g}-{w1:g}s", 100.0 * p.get("settle_band", 0.02)
    return "t>=t_from", "window", 2.0


def groups(results: Mapping[str, Mapping[str, Any]], step_stat: str = "mean") -> list[Group]:
    """The column groups of the compact table, in the order of the wide one."""
    tf, win, band = _labels(results)
    ms = list(results.values())
    axes = tuple(AXES)

    def g(title: str, subs: tuple[str, ...], cell: Callable[[Mapping[str, Any]], tuple[str, ...]]) -> Group:
        return Group(title, subs, tuple(cell(m) for m in ms))

    return [
        g(f"RMSE {tf}", axes, lambda m: _axes(m.get("rmse"), ".3f")),
        g(f"RMSE {win}", axes, lambda m: _axes(m.get("rmse_window"), ".3f")),
        g(f"max|e| {win}", axes, lambda m: _axes(m.get("max_abs_window"), ".3f")),
        g(f"IAE {tf}", axes, lambda m: _axes(m.get("iae"), ".2f")),
        g(f"settle {band:g}% [s] ({step_stat})", axes, lambda m: settling_cells(m, step_stat)),
        g("max OS %", axes, _overshoot),
        g("rotors", ("dev", "|dOm/dt|", "sat"), _effort),
        g("observer err / conv [s]", ("tr", "rot", "tr", "rot", "T_ob"), _observer),
        g("wall [s]", ("wall", "RTF"), _timing),
    ]


# ------------------------------------------------------------------------------------------- layout


def _names(results: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Each controller's name, ``(lost_control)`` or ``(diverged)`` after a run that was not flown
    and ``(incomplete)`` after one that did not cover the mission otherwise."""
    out = []
    for name, m in results.items():
        run = m.get("run") or {}
        kind = (run.get("outcome") or {}).get("kind", "flown")
        out.append(f"{name} ({kind})" if kind != "flown" else
                   f"{name} (incomplete)" if run.get("completed") is False else str(name))
    return out


def _sections(gs: Sequence[Group], first: int, width: int) -> list[list[Group]]:
    """Greedy packing of the groups into sections no wider than ``width`` (a group wider than the
    whole width gets a section of its own)."""
    out: list[list[Group]] = []
    used = width + 1
    for grp in gs:
        w = len(_GAP) + grp.width
        if out and used + w <= width:
            out[-1].append(grp)
            used += w
        else:
            out.append([grp])
            used = first + w
    return out


def _render(names: list[str], section: list[Group], first: int) -> list[str]:
    widths = [grp.widths() for grp in section]
    top = ["".ljust(first)]
    sub = ["controller".ljust(first)]
    rule = ["-" * first]
    for grp, w in zip(section, widths):
        span = grp.width
        top.append(grp.title.ljust(span))
        sub.append(_SUB.join(s.rjust(wi) for s, wi in zip(grp.subtitles, w)))
        rule.append("-" * span)
    lines = [_GAP.join(top).rstrip(), _GAP.join(sub).rstrip(), _GAP.join(rule)]
    for i, name in enumerate(names):
        cells = [name.ljust(first)]
        for grp, w in zip(section, widths):
            cells.append(_SUB.join(c.rjust(wi) for c, wi in zip(grp.cells[i], w)))
        lines.append(_GAP.join(cells).rstrip())
    return lines


def compact_table(results: Mapping[str, Mapping[str, Any]], step_stat: str = "mean",
                  width: int = DEFAULT_WIDTH) -> str:
    """Every column of the wide table, ``x/y/z/yaw`` cells split into aligned columns, stacked into
    sections that fit ``width`` columns (one row per controller in each section)."""
    if step_stat not in STEP_STATS:
        raise ValueError(f"step_stat must be one of {sorted(STEP_STATS)}, got {step_stat!r}")
    names = _names(results)
    first = max([len("controller")] + [len(n) for n in names])
    blocks = [_render(names, sec, first) for sec in _sections(groups(results, step_stat), first, width)]
    return "\n\n".join("\n".join(b) for b in blocks) + "\n"


# ------------------------------------------------------------------------------------------- legend, notes


def legend(results: Mapping[str, Mapping[str, Any]], width: int = DEFAULT_WIDTH) -> str:
    """What the columns mean and their units, wrapped to ``width``."""
    tf, win, band = _labels(results)
    text = (f"x, y, z [m], yaw [rad], IAE [m s, rad s], over {tf} or in the disturbance window {win}; "
            f"settle: until the 0.5 s mean error stays within {band:g} % of the step (* = never); OS: overshoot; "
            f"rotors: RMS from hover [rad/s], mean |dOmega/dt| [rad/s^2], samples at a limit; observer: relative "
            f"RMS error in the window, time to 20 % of the disturbance (never: not before the next event), "
            f"fixed-time bound T_ob; -\x00=\x00not\x00applicable")
    return "\n".join(textwrap.wrap(text, width=width)).replace("\x00", " ") + "\n"


def periodic_disturbance(mission: Mission) -> str | None:
    """The mission's fastest periodic disturbance of 1 Hz or more in words (``"2 Hz force"``), or None.

    The paper's (4.1) force is 2 Hz (docs/design.md §2.3); a ``sinusoid`` counts with its largest
    frequency. Slower ones (the (4.1) moment, 1/6 Hz) are within the observers' bandwidth.
    """
    best: tuple[float, str] | None = None
    for spec in mission.scenario.disturbances:
        if isinstance(spec, PaperForceSpec):
            cand = (PAPER_FORCE_HZ, "force")
        elif isinstance(spec, SinusoidSpec):
            cand = (max(spec.freq_hz), spec.target)
        else:
            continue
        if cand[0] >= 1.0 and (best is None or cand[0] > best[0]):
            best = cand
    return None if best is None else f"{best[0]:g} Hz {best[1]}"


def _by_kind(pairs: list[tuple[str, str]]) -> str:
    """``[(kind, name), ...]`` -> ``"z: a, b; y: c"`` (kinds in first-seen order)."""
    kinds: dict[str, list[str]] = {}
    for kind, name in pairs:
        kinds.setdefault(kind, []).append(name)
    return "; ".join(f"{k}: {', '.join(v)}" for k, v in kinds.items())


def _unsettled(results: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, str]]:
    return [(a, str(name)) for a in AXES for name, m in results.items()
            if any(s["axes"][a]["settled"] is False for s in m.get("steps", []))]


def _never(results: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, str]]:
    return [(kind, str(name)) for kind in ("trans", "rot") for name, m in results.items()
            if worst_convergence((m.get("observer") or {}).get(kind)) == NEVER]


def incomplete_flights(results: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """``name flew T of D s (reason)`` for every result whose ``run.completed`` is false."""
    out = []
    for name, m in results.items():
        run = m.get("run") or {}
        if run.get("completed") is False:
            flown, planned = run.get("t_end_s"), run.get("duration_planned_s")
            span = f" flew {flown:.1f} of {planned:g} s" if flown is not None and planned is not None else ""
            out.append(f"{name}{span}" + (f" ({run['reason']})" if run.get("reason") else ""))
    return out


def table_notes(results: Mapping[str, Mapping[str, Any]], periodic: str | None = None,
                width: int = DEFAULT_WIDTH) -> list[str]:
    """One note per kind of value that needs explaining, naming where and why (wrapped to ``width``
    only when many controllers are named).

    ``periodic``: the mission's periodic disturbance in words (``"2 Hz force"``) when it has one: it
    is what keeps an error outside the settling band and what an observer never converges to
    (docs/results.md, "Reading the tables").
    """
    notes = []
    uns = _unsettled(results)
    if uns:
        why = f"under the {periodic} it never stays in the band" if periodic else \
            "a residual oscillation or offset exceeds the band"
        notes.append(f"note: * ({_by_kind(uns)}): {why}, see {RESULTS_DOC}")
    nev = _never(results)
    if nev:
        why = f"a {periodic} is beyond its bandwidth" if periodic else \
            "the estimate never stays within 20 % of the disturbance"
        notes.append(f"note: never ({_by_kind(nev)}): {why}, see {RESULTS_DOC}")
    inc = incomplete_flights(results)
    if inc:
        notes.append(f"note: incomplete: {'; '.join(inc)}: the metrics cover what was flown")
    return [textwrap.fill(n, width=width, subsequent_indent="      ", break_on_hyphens=False) for n in notes]


def format_table(results: Mapping[str, Mapping[str, Any]], *, wide: bool = False, width: int = DEFAULT_WIDTH,
                 step_stat: str = "mean", periodic: str | None = None) -> str:
    """The table the commands print: compact (fits ``width``) or wide (one full row per controller),
    the legend, and the notes of :func:`table_notes`."""
    if not results:
        return "(no controller finished: nothing to tabulate)\n"
    if wide:
        body = metrics_table(results, step_stat=step_stat)
        if any((m.get("run") or {}).get("completed") is False for m in results.values()):
            marked = dict(zip(_names(results), results.values()))
            body = metrics_table(marked, step_stat=step_stat)
        text = body + legend(results, width=max(width, 160))
    else:
        text = compact_table(results, step_stat, width) + legend(results, width)
    notes = table_notes(results, periodic, width)
    return text + "".join(n + "\n" for n in notes)
