"""One table row per run: every value the run set and every metric, flat and typed for Parquet.

Columns: ``run`` (index), ``scenario``, ``controller``, ``profile``; each set key by its dotted name
(vectors split as ``key[0]``, ``key[1]``, ...); ``outcome`` (``flown``, ``lost_control``,
``diverged``, ``refused``: :mod:`fxt_offboard.analysis.outcome`), ``outcome_t_s`` and
``outcome_reason`` (when and why a run was not flown), ``error`` (why a run could not be flown, else
empty), ``flown_s`` (the simulated time scored), ``invalid_ticks``; the metrics of
:func:`~fxt_offboard.analysis.metrics.compute_metrics` flattened with ``_`` (``rmse_window_x``,
``effort_saturation_frac``, ...), per reference step aggregated over the steps (``settling_s_x``:
the longest, ``overshoot_pct_x``: the largest, ``settled_x``: every step settled), and for the
first step of the position as a whole (``step_size_pos``, the norm of its x, y, z sizes;
``settling_s_pos``, the last axis to settle; ``overshoot_pct_pos``, the largest axis overshoot), and
the same step on the raw 3-D error against the airframe's minimum time (``t_min_s_pos``,
``settling_raw_s_pos``, ``settled_raw_pos``, ``overshoot_raw_pct_pos``, ``settling_ratio_pos``:
docs/design.md §13.7).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from fxt_offboard.analysis.outcome import FLOWN, REFUSED, Outcome
from fxt_offboard.campaign.spec import RunSpec

__all__ = ["row_of", "flat_metrics", "AXES", "flown_mask", "column", "group_masks", "profile_label",
           "window_pos_rmse"]

AXES = ("x", "y", "z", "yaw")
_SKIP = ("controller", "profile", "params", "timing", "steps", "run")


def _num(v: Any) -> float | None:
    """A number as a float; None (a null in the table) for no value or NaN."""
    if (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)) or (
            isinstance(v, float) and math.isinf(v)):
        return float(v)
    return None


def _flatten(prefix: str, d: Mapping[str, Any], out: dict[str, Any]) -> None:
    for k, v in d.items():
        name = f"{prefix}_{k}" if prefix else str(k)
        if isinstance(v, Mapping):
            if k == "convergence_s_bands":
                continue  # the 20 % band (convergence_s) is kept; the finer bands are in the JSON
            _flatten(name, v, out)
        elif isinstance(v, bool):
            out[name] = v
        elif v is None or isinstance(v, (int, float)):
            out[name] = _num(v)


def flat_metrics(m: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics dict of one run as flat columns (see the module docstring)."""
    out: dict[str, Any] = {}
    _flatten("", {k: v for k, v in m.items() if k not in _SKIP}, out)
    steps = m.get("steps") or []
    for a in AXES:
        axes = [s["axes"][a] for s in steps if s["axes"][a].get("settling_s") is not None
                or s["axes"][a].get("settled") is not None]
        settle = [ax["settling_s"] for ax in axes if ax.get("settling_s") is not None]
        over = [ax["overshoot_pct"] for ax in axes if ax.get("overshoot_pct") is not None]
        out[f"settling_s_{a}"] = max(settle) if settle else None
        out[f"overshoot_pct_{a}"] = max(over) if over else None
        out[f"settled_{a}"] = bool(axes) and all(bool(ax.get("settled")) for ax in axes)
    # the position step as one: its size (norm over x, y, z) and when all its axes settled
    sizes = [abs(s["axes"][a]["size"] or 0.0) for s in steps[:1] for a in ("x", "y", "z")]
    out["step_size_pos"] = math.sqrt(sum(v * v for v in sizes)) if sizes else None
    moved = [a for a in ("x", "y", "z") if steps and abs(steps[0]["axes"][a]["size"] or 0.0) > 0.0]
    first = [steps[0]["axes"][a] for a in moved]
    out["settled_pos"] = bool(first) and all(bool(ax.get("settled")) for ax in first)
    out["settling_s_pos"] = (max(ax["settling_s"] for ax in first)
                             if first and all(ax.get("settling_s") is not None for ax in first) else None)
    out["overshoot_pct_pos"] = max((ax["overshoot_pct"] or 0.0 for ax in first), default=None)
    # the same step on the raw 3-D error, against the airframe's minimum time (docs/design.md §13.7)
    pos = (steps[0].get("pos") if steps else None) or {}
    out["t_min_s_pos"] = _num(pos.get("t_min_s"))
    out["settling_raw_s_pos"] = _num(pos.get("settling_raw_s"))
    out["settled_raw_pos"] = bool(pos.get("settled_raw", False))
    out["overshoot_raw_pct_pos"] = _num(pos.get("overshoot_raw_pct"))
    out["settling_ratio_pos"] = _num(pos.get("ratio"))
    out["sim_time_s"] = _num((m.get("timing") or {}).get("sim_time_s"))
    return out


def _values(spec: RunSpec) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, v in spec.values:
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                out[f"{key}[{i}]"] = _num(x)
        elif isinstance(v, (str, bool)):
            out[key] = v
        elif key.endswith(".seed"):
            out[key] = int(v)
        else:
            out[key] = _num(v)  # every number a float, so that every batch file has the same schema
    return out


def row_of(spec: RunSpec, metrics: Mapping[str, Any] | None, outcome: Outcome | None, flown_s: float,
           invalid_ticks: int, error: str = "") -> dict[str, Any]:
    """The table row of one run (``metrics`` None for a run that could not be flown: ``error`` says
    why, and its outcome is ``refused``)."""
    if error or outcome is None:
        outcome = Outcome(REFUSED, None, error or "not flown")
    row: dict[str, Any] = {"run": spec.index, "scenario": spec.scenario, "controller": spec.controller,
                           "profile": spec.profile}
    row.update(_values(spec))
    row.update({"outcome": outcome.kind, "outcome_t_s": outcome.t_s, "outcome_reason": outcome.reason or "",
                "error": error, "flown_s": float(flown_s), "invalid_ticks": int(invalid_ticks)})
    if metrics is not None:
        row.update(flat_metrics(metrics))
    return row


def flown_mask(table: pa.Table) -> np.ndarray:
    """True for the rows of runs that were flown (outcome ``flown``)."""
    return np.array([o == FLOWN for o in table.column("outcome").to_pylist()], dtype=bool)


def column(table: pa.Table, name: str) -> np.ndarray:
    """A column as a float array (NaN for nulls); all NaN when the table lacks it."""
    if name not in table.column_names:
        return np.full(table.num_rows, math.nan)
    return np.array([math.nan if v is None else float(v) for v in table.column(name).to_pylist()])


def profile_label(p: str) -> str:
    """A profile as tables name it: a bundled name, or a file's stem."""
    return Path(p).stem if p.endswith(".toml") else p


def group_masks(table: pa.Table) -> list[tuple[str, np.ndarray]]:
    """(label, row mask) of each controller and profile, in table order; the label is the
    controller, with ``/profile`` when the table has several profiles."""
    ctrl = table.column("controller").to_pylist()
    prof = table.column("profile").to_pylist()
    multi = len(set(prof)) > 1
    out = []
    for key in dict.fromkeys(zip(ctrl, prof)):
        sel = np.array([(c, p) == key for c, p in zip(ctrl, prof)])
        out.append((f"{key[0]}/{profile_label(key[1])}" if multi else key[0], sel))
    return out


def window_pos_rmse(table: pa.Table) -> np.ndarray:
    """Each row's disturbance-window position RMSE, ``sqrt(x² + y² + z²)`` of ``rmse_window_x/y/z`` [m]."""
    x, y, z = (column(table, f"rmse_window_{a}") for a in "xyz")
    return np.sqrt(x * x + y * y + z * z)
