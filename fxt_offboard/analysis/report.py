"""Tables and the JSON file of the per-controller metrics (docs/design.md §13 metrics, laid out like
docs/paper_steps-paper.md).

``results`` everywhere is ``{controller name: compute_metrics(...) dict}`` in display order
(:func:`fxt_offboard.analysis.metrics.compute_metrics`). The JSON layout is documented in docs/json-schema.md.
"""

from __future__ import annotations

import json
import logging
import math
import platform
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fxt_offboard import __version__
from fxt_offboard.analysis.metrics import AXES

__all__ = ["SCHEMA", "metrics_rows", "metrics_table", "metrics_markdown", "write_json", "to_jsonable",
           "settling_cells", "worst_convergence", "MISSING", "NEVER", "STEP_STATS"]

log = logging.getLogger(__name__)

SCHEMA = "fxt-offboard/metrics/1"
"""Value of the top-level ``schema`` key of the metrics JSON (docs/json-schema.md)."""
MISSING = "-"
"""Cell text for a value that does not apply."""
NEVER = "never"
"""Cell text for an observer that never enters the convergence band."""


# --------------------------------------------------------------------------------------------------
# cell formatting


def _num(v: float | None, fmt: str) -> str:
    return MISSING if v is None else format(v, fmt)


def _axes(d: Mapping[str, Any] | None, fmt: str, keys: tuple[str, ...] = AXES) -> str:
    """``a/b/c/d`` of a per-axis dict (the style of docs/results.md)."""
    if d is None:
        return MISSING
    return "/".join(_num(d.get(k), fmt) for k in keys)


STEP_STATS: dict[str, Callable[[list[float]], float]] = {"worst": max, "mean": lambda v: sum(v) / len(v)}
"""How the settling times of several steps are combined in a table cell. ``worst`` (default) is the
largest; ``mean`` is the average over the steps, which is what the tables of docs/paper_steps-*.md show."""


def settling_cells(m: Mapping[str, Any], step_stat: str) -> tuple[str, ...]:
    """Per axis the ``step_stat`` of ``settling_s`` over the steps, ``*`` when any step of that axis
    did not settle."""
    stat = STEP_STATS[step_stat]
    cells = []
    for a in AXES:
        vals = [s["axes"][a] for s in m.get("steps", []) if s["axes"][a]["settling_s"] is not None]
        if not vals:
            cells.append(MISSING)
            continue
        star = "*" if any(v["settled"] is False for v in vals) else ""
        cells.append(f"{stat([v['settling_s'] for v in vals]):.2f}{star}")
    return tuple(cells)


def _settling(m: Mapping[str, Any], step_stat: str) -> str:
    return "/".join(settling_cells(m, step_stat))


def _max_overshoot(m: Mapping[str, Any]) -> str:
    """Per axis the largest overshoot over the steps [%]."""
    cells = []
    for a in AXES:
        vals = [s["axes"][a]["overshoot_pct"] for s in m.get("steps", [])]
        vals = [v for v in vals if v is not None]
        cells.append(f"{max(vals):.0f}" if vals else MISSING)
    return "/".join(cells)


def _effort(m: Mapping[str, Any]) -> str:
    e = m.get("effort") or {}
    sat = e.get("saturation_frac")
    sat_s = MISSING if sat is None else f"{100.0 * sat:.1f}%"
    return f"{_num(e.get('rotor_rms_dev'), '.0f')} / {_num(e.get('mean_abs_domega_dt'), '.0f')} / {sat_s}"


def _observer_error(m: Mapping[str, Any]) -> str:
    """Relative RMS estimation error in the window, translational/rotational (all axes)."""
    ob = m.get("observer")
    if ob is None:
        return MISSING
    parts = []
    for kind in ("trans", "rot"):
        o = ob.get(kind)
        parts.append(MISSING if o is None else _num(o["rel_rms_error_window"].get("all"), ".2f"))
    return "/".join(parts)


def worst_convergence(o: Mapping[str, Any] | None) -> str:
    """Slowest axis of the 20 % convergence time; ``never`` if a disturbed axis never converges."""
    if o is None or o.get("onset_s") is None:
        return MISSING
    times = []
    for axis, amp in o["amplitude"].items():
        if amp is None or amp <= 0.0:
            continue
        c = o["convergence_s"].get(axis)
        if c is None:
            return NEVER
        times.append(c)
    return f"{max(times):.2f}" if times else MISSING


def _convergence(m: Mapping[str, Any]) -> str:
    """``trans/rot <= T_ob`` convergence times against the fixed-time bound (docs/design.md §7.3, §13)."""
    ob = m.get("observer")
    if ob is None:
        return MISSING
    cells = f"{worst_convergence(ob.get('trans'))}/{worst_convergence(ob.get('rot'))}"
    bound = ob.get("t_ob_bound")
    return cells if bound is None else f"{cells} (T_ob {bound:.2f})"


def _timing(m: Mapping[str, Any]) -> str:
    tm = m.get("timing") or {}
    rtf = tm.get("real_time_factor")
    return f"{_num(tm.get('wall_time_s'), '.2f')} / {MISSING if rtf is None else format(rtf, '.1f') + 'x'}"


def _t_from_label(results: Mapping[str, Mapping[str, Any]]) -> tuple[str, str]:
    """Column labels with the actual t_from and window of the first result (defaults 2 s, 20-40 s:
    docs/design.md §12)."""
    for m in results.values():
        p = m.get("params") or {}
        if "t_from" in p and "window" in p:
            w0, w1 = p["window"]
            return f"t>={p['t_from']:g}s", f"{w0:g}-{w1:g}s"
    return "t>=t_from", "window"


def _columns(step_stat: str, timing: bool) -> tuple[tuple[str, Callable[[Mapping[str, Any]], str]], ...]:
    """(header template, cell function) of every column after the controller name; the wall time's
    column last, only with ``timing`` (a machine's figure, not the flight's)."""
    cols: tuple[tuple[str, Callable[[Mapping[str, Any]], str]], ...] = (
        ("RMSE {tf} x/y/z/yaw", lambda m: _axes(m.get("rmse"), ".3f")),
        ("RMSE {win}", lambda m: _axes(m.get("rmse_window"), ".3f")),
        ("max|e| {win}", lambda m: _axes(m.get("max_abs_window"), ".3f")),
        ("IAE {tf}", lambda m: _axes(m.get("iae"), ".2f")),
        ("settle {band:g}% [s] ({stat})", lambda m: _settling(m, step_stat)),
        ("max OS %", _max_overshoot),
        ("rotor dev / |dOm/dt| / sat", _effort),
        ("obs err tr/rot", _observer_error),
        ("obs conv tr/rot [s]", _convergence),
    )
    return cols + ((("wall [s] / RTF", _timing),) if timing else ())


def _band_label(results: Mapping[str, Mapping[str, Any]]) -> float:
    for m in results.values():
        band = (m.get("params") or {}).get("settle_band")
        if band is not None:
            return 100.0 * band
    return 2.0


def metrics_rows(results: Mapping[str, Mapping[str, Any]], step_stat: str = "worst",
                 timing: bool = True) -> tuple[list[str], list[list[str]]]:
    """Header and one row of cell strings per controller (shared by the text and Markdown tables).

    Columns (those of docs/paper_steps-paper.md): RMSE over t >= t_from x/y/z/yaw [m, rad]; RMSE and max
    |error| in the window; IAE over t >= t_from [m s, rad s]; 2 % settling time [s] per axis combined over the steps by
    ``step_stat`` (:data:`STEP_STATS`), ``*`` when a step never settled; largest overshoot [%];
    rotor RMS deviation from hover [rad/s] / mean |dOmega/dt| [rad/s^2] / saturated ticks [%]; observer
    relative RMS error in the window (trans/rot, all axes); slowest-axis 20 % convergence time
    (trans/rot) [s] with the T_ob bound; wall time [s] and real-time factor (with ``timing``).
    """
    if step_stat not in STEP_STATS:
        raise ValueError(f"step_stat must be one of {sorted(STEP_STATS)}, got {step_stat!r}")
    tf, win = _t_from_label(results)
    labels = {"tf": tf, "win": win, "band": _band_label(results), "stat": step_stat}
    columns = _columns(step_stat, timing)
    header = ["controller"] + [label.format(**labels) for label, _ in columns]
    rows = [[str(name)] + [cell(m) for _, cell in columns] for name, m in results.items()]
    return header, rows


def metrics_table(results: Mapping[str, Mapping[str, Any]], step_stat: str = "worst") -> str:
    """Plain-text fixed-width table, one row per controller (columns as :func:`metrics_rows`)."""
    header, rows = metrics_rows(results, step_stat)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in rows]
    out.append("* = never settles inside the band after that step; '-' = not applicable")
    return "\n".join(out) + "\n"


def _md(cell: str) -> str:
    return cell.replace("|", "\\|").replace("*", "\\*")


def metrics_markdown(results: Mapping[str, Mapping[str, Any]], step_stat: str = "worst",
                     timing: bool = True) -> str:
    """The same table as :func:`metrics_table` in GitHub Markdown (``*`` and ``|`` escaped)."""
    header, rows = metrics_rows(results, step_stat, timing)
    out = ["| " + " | ".join(_md(c) for c in header) + " |",
           "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(_md(c) for c in r) + " |" for r in rows]
    out.append("")
    out.append("\\* = never settles inside the band after that step; - = not applicable")
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------------------------------
# JSON


def to_jsonable(obj: Any) -> Any:
    """Recursively convert numpy scalars/arrays, tuples and Paths to JSON types; non-finite floats to None."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"not JSON-serializable: {type(obj).__name__}")


def write_json(path: str | Path, results: Mapping[str, Mapping[str, Any]], meta: Mapping[str, Any]) -> Path:
    """Write the metrics file of schema ``fxt-offboard/metrics/1`` (docs/json-schema.md).

    ``meta`` supplies ``mission`` and ``profile``; any other key (and the items of an ``extra``
    mapping) goes to the top-level ``extra`` object. Output is strict JSON (no NaN), UTF-8,
    indented, keys in insertion order. Returns the path written.
    """
    path = Path(path)
    extra: dict[str, Any] = {}
    for k, v in meta.items():
        if k in ("mission", "profile"):
            continue
        if k == "extra" and isinstance(v, Mapping):
            extra.update(v)
        else:
            extra[k] = v
    doc = {
        "schema": SCHEMA,
        "mission": meta.get("mission"),
        "profile": meta.get("profile"),
        "generated_by": {
            "fxt_offboard": __version__,
            "python": platform.python_version(),
            "numpy": np.__version__,
        },
        "extra": extra,
        "controllers": {str(name): m for name, m in results.items()},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", encoding="utf-8") as fh:
        json.dump(to_jsonable(doc), fh, indent=2, allow_nan=False)
        fh.write("\n")
    log.info("wrote metrics of %d controller(s) to %s", len(results), path)
    return path
