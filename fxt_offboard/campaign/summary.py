"""What a campaign's table says, per controller and profile: median, 5th and 95th percentiles of the
chosen metrics over the runs that were flown, the runs that were not, by outcome (lost control,
diverged, refused: :mod:`fxt_offboard.analysis.outcome`), and the rotor saturation
(``summary.json``, ``summary.md``)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from fxt_offboard.analysis.outcome import DIVERGED, FLOWN, LOST, REFUSED
from fxt_offboard.base.text import COLUMNS, fit_lines
from fxt_offboard.campaign.paired import losses, pair_rows, paired, paired_markdown
from fxt_offboard.campaign.rows import column, profile_label

__all__ = ["summarize", "write_summary", "summary_rows", "terminal_text", "SUMMARY_METRICS", "column", "LEGEND"]

#: what a summary table's cells are
LEGEND = ("Cells: median [5th, 95th percentile] over the runs flown; lost: runs that lost control (attitude "
          "past the failure detector's limit, far off the path, ground contact at speed), div: diverged, "
          "ref: could not be flown.")

#: the metrics the summary reports (columns of runs.parquet)
SUMMARY_METRICS = ("rmse_window_x", "rmse_window_y", "rmse_window_z", "rmse_window_yaw", "rmse_x", "rmse_y",
                   "rmse_z", "settling_s_x", "settling_s_z", "overshoot_pct_x", "effort_saturation_frac")


def _stats(x: np.ndarray) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"median": None, "p5": None, "p95": None, "n": 0}
    p5, med, p95 = np.percentile(x, [5, 50, 95])
    return {"median": float(med), "p5": float(p5), "p95": float(p95), "n": int(x.size)}


def summarize(table: pa.Table, metrics: Sequence[str] = SUMMARY_METRICS, factors: Sequence[str] = ()) -> dict[str, Any]:
    """``{"groups": [{controller, profile, runs, outcomes: {kind: count}, failure_rate, saturation_mean,
    <metric>: stats}], "paired": ...}``; the metrics over the runs flown, ``failure_rate`` the fraction
    that was not, ``paired`` the scenario-by-scenario comparisons of :mod:`fxt_offboard.campaign.paired`
    (strata over ``factors``, the varied columns)."""
    ctrl = table.column("controller").to_pylist()
    prof = table.column("profile").to_pylist()
    kinds = np.array(table.column("outcome").to_pylist(), dtype=object)
    div = kinds != FLOWN
    cols = {m: column(table, m) for m in metrics}
    sat = column(table, "effort_saturation_frac")
    groups = []
    for key in dict.fromkeys(zip(ctrl, prof)):
        sel = np.array([(c, p) == key for c, p in zip(ctrl, prof)])
        ok = sel & ~div
        g: dict[str, Any] = {"controller": key[0], "profile": key[1], "runs": int(sel.sum()),
                             "outcomes": {k: int((kinds[sel] == k).sum()) for k in (FLOWN, LOST, DIVERGED, REFUSED)},
                             "failure_rate": float(div[sel].mean()) if sel.any() else None,
                             "saturation_mean": float(np.nanmean(sat[ok])) if np.isfinite(sat[ok]).any() else None}
        for m in metrics:
            g[m] = _stats(cols[m][ok])
        groups.append(g)
    return {"schema": "fxt-offboard/campaign-summary/2", "runs": table.num_rows, "groups": groups,
            "paired": paired(table, factors) if len(groups) > 1 else None}


#: what the paired comparison's cells are
_PAIRED_LEGEND = ("Paired: each scenario (the same draw and noise) flown by both; score: window position RMSE, a run "
                  "not flown loses to any flown one; first wins: share of scenarios (a tie, within 2 %, counts half); "
                  "mean diff: over the scenarios both flew; [95 % bootstrap interval]; ranking: < only where the "
                  "difference's interval excludes 0 and the win rate's excludes 50 %, else ~.")

#: the columns of a summary row before its metrics
_HEAD = ("controller", "profile", "runs", "lost", "div", "ref", "saturation")
_FIRST = len(_HEAD)


def _cell(s: dict, scale: float = 1.0) -> str:
    if not s or s.get("median") is None:
        return "-"
    return f"{s['median'] * scale:.4g} [{s['p5'] * scale:.3g}, {s['p95'] * scale:.3g}]"


def summary_rows(summary: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the summary table: one row per controller and profile, median [p5, p95]
    per metric that any group has."""
    ms = [m for m in SUMMARY_METRICS if any(g[m]["n"] for g in summary["groups"])]
    header = [*_HEAD, *ms]
    rows = []
    for g in summary["groups"]:
        sat, oc = g["saturation_mean"], g["outcomes"]
        rows.append([g["controller"], profile_label(g["profile"]), str(g["runs"]), str(oc[LOST]), str(oc[DIVERGED]),
                     str(oc[REFUSED]), "-" if sat is None else f"{100 * sat:.2f} %", *(_cell(g[m]) for m in ms)])
    return header, rows


def markdown(summary: dict[str, Any], title: str) -> str:
    """The summary as a Markdown table (median [p5, p95] per metric)."""
    header, rows = summary_rows(summary)
    lines = [f"# {title}", "", f"{summary['runs']} runs. {LEGEND}", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    p = summary.get("paired")
    if p:
        lines += paired_markdown(p, ["", "## Paired comparisons", "", _PAIRED_LEGEND])
    return "\n".join(lines) + "\n"


def terminal_text(summary: dict[str, Any], title: str, width: int = COLUMNS) -> str:
    """The summary for a terminal, every line within ``width``: the runs, failures and saturation per
    controller and profile, then one row per metric with the groups as columns, in as many sections
    as the groups need (the Markdown table of :func:`markdown` is one row per group, as wide as the
    metrics make it)."""
    header, rows = summary_rows(summary)
    lines = [f"{title}: {summary['runs']} runs", ""]
    firsts = [header[:_FIRST], *(r[:_FIRST] for r in rows)]
    w = [max(len(r[i]) for r in firsts) for i in range(_FIRST)]
    lines += ["  ".join(c.ljust(w[i]) if i < 2 else c.rjust(w[i]) for i, c in enumerate(r)).rstrip() for r in firsts]
    metrics = header[_FIRST:]
    if metrics:
        labels = [f"{r[0]}/{r[1]}" for r in rows]
        name_w = max(len(m) for m in metrics)
        col_w = [max(len(lab), *(len(r[_FIRST + j]) for j in range(len(metrics)))) for lab, r in zip(labels, rows)]
        start = 0
        while start < len(rows):
            end, used = start, name_w
            while end < len(rows) and (end == start or used + 2 + col_w[end] <= width):
                used += 2 + col_w[end]
                end += 1
            lines += ["", "  ".join([" " * name_w, *(labels[i].ljust(col_w[i]) for i in range(start, end))]).rstrip()]
            for j, m in enumerate(metrics):
                lines.append("  ".join([m.ljust(name_w), *(rows[i][_FIRST + j].ljust(col_w[i])
                                                           for i in range(start, end))]).rstrip())
            start = end
    p = summary.get("paired")
    if p:
        ph, pr = pair_rows(p)
        lines += ["", f"Paired, scenario by scenario: {p['ranking']}"]
        w = [max(len(r[i]) for r in [ph, *pr]) for i in range(len(ph))]
        lines += ["  ".join(c.ljust(w[i]) if i < 2 else c.rjust(w[i]) for i, c in enumerate(r)).rstrip()
                  for r in [ph, *pr]]
        lines += losses(p)
    lines += ["", LEGEND]
    if p:
        lines.append(_PAIRED_LEGEND)
    return fit_lines("\n".join(lines), width) + "\n"


def write_summary(table: pa.Table, out: Path, title: str, factors: Sequence[str] = ()) -> dict[str, Any]:
    """``summary.json`` and ``summary.md`` into ``out`` (each written atomically)."""
    s = summarize(table, factors=factors)
    for name, text in (("summary.json", json.dumps(s, indent=1)), ("summary.md", markdown(s, title))):
        tmp = out / (name + ".part")
        tmp.write_text(text)
        os.replace(tmp, out / name)
    return s
