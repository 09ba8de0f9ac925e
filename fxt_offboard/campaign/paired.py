"""Paired comparisons of a campaign's groups (controller and profile): where each loses, not only
its mean (docs/campaigns.md, "Reading a comparison").

Every scenario of a campaign (one grid point and draw, the same noise) is flown by every group, so
two groups are compared scenario by scenario:

- the score of a run is its disturbance-window position RMSE, ``sqrt(x² + y² + z²)`` of
  ``rmse_window_x/y/z`` [m]; a run that was not flown (lost control, diverged, refused) scores
  worse than any flown run, and two such runs tie;
- ``win_rate``: the share of scenarios where the first group scores lower; a tie, scores within
  :data:`TIE_REL` of each other (or two runs not flown), counts half, so that two laws that differ
  by micrometres do not read as one winning two draws in three;
- ``mean_diff``: the mean of the first's score minus the second's over the scenarios both flew;
- each with a percentile-bootstrap 95 % interval over the scenarios (:data:`N_BOOT` resamples,
  seeded: the same table gives the same intervals);
- the win rate again per stratum of every varied factor: tertiles of its values (its values
  themselves when it has three or fewer).

The ranking orders the groups by median score and writes ``<`` between neighbours only where the
interval of their paired mean difference excludes 0 and that of the win rate excludes 50 % (both
on the same side), ``~`` where either does not.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pyarrow as pa

from fxt_offboard.campaign.rows import column, flown_mask, group_masks, window_pos_rmse

__all__ = ["paired", "scores", "ranking_line", "pair_rows", "losses", "strata_markdown", "paired_markdown",
           "N_BOOT", "CONFIDENCE", "SCORE", "TIE_REL"]

N_BOOT = 2000
CONFIDENCE = 0.95
TIE_REL = 0.02  # scores within 2 % of each other tie
SCORE = "window position RMSE [m]"
_BINS = 3


def scores(table: pa.Table) -> np.ndarray:
    """Each row's score (module docstring): +inf for a run that was not flown or has no window RMSE."""
    s = window_pos_rmse(table)
    s[~flown_mask(table) | ~np.isfinite(s)] = math.inf
    return s


def _by_scenario(values: np.ndarray, sel: np.ndarray, scen: np.ndarray, n_scen: int) -> np.ndarray:
    out = np.full(n_scen, math.nan)
    out[scen[sel]] = values[sel]
    return out


def _interval(x: np.ndarray, rng: np.random.Generator) -> tuple[float | None, float | None]:
    """Percentile-bootstrap interval of the mean of ``x``."""
    if x.size < 2:
        return None, None
    means = x[rng.integers(0, x.size, (N_BOOT, x.size))].mean(axis=1)
    a = (1.0 - CONFIDENCE) / 2.0
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return float(lo), float(hi)


def _wins(sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        tie = (sa == sb) | (np.abs(sa - sb) <= TIE_REL * np.minimum(sa, sb))
    return np.where(tie, 0.5, (sa < sb).astype(float))


def _strata(x: np.ndarray) -> list[tuple[float, float, np.ndarray]]:
    """(low, high, members) of each stratum of a factor's per-scenario values."""
    ok = np.isfinite(x)
    vals = np.unique(x[ok])
    if vals.size == 0:
        return []
    if vals.size <= _BINS:
        return [(float(v), float(v), ok & (x == v)) for v in vals]
    edges = np.quantile(x[ok], np.linspace(0.0, 1.0, _BINS + 1))
    out = []
    for i in range(_BINS):
        lo, hi = float(edges[i]), float(edges[i + 1])
        m = ok & (x >= lo) & ((x < hi) if i < _BINS - 1 else (x <= hi))
        if m.any():
            out.append((lo, hi, m))
    return out


def _pair(sa: np.ndarray, sb: np.ndarray, factors: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, Any]:
    both = ~(np.isnan(sa) | np.isnan(sb))  # the scenarios both groups have (flown or not)
    w = _wins(sa[both], sb[both])
    flown = both & np.isfinite(sa) & np.isfinite(sb)
    d = sa[flown] - sb[flown]
    strata = {}
    for name, x in factors.items():
        rows = []
        for lo, hi, m in _strata(x):
            wm = _wins(sa[both & m], sb[both & m])
            ci = _interval(wm, rng)
            rows.append({"low": lo, "high": hi, "n": int(wm.size),
                         "win_rate": float(wm.mean()) if wm.size else None, "win_ci": list(ci)})
        strata[name] = rows
    return {"n": int(w.size), "n_both_flown": int(d.size),
            "win_rate": float(w.mean()) if w.size else None, "win_ci": list(_interval(w, rng)),
            "mean_diff": float(d.mean()) if d.size else None, "diff_ci": list(_interval(d, rng)),
            "strata": strata}


def ranking_line(medians: dict[str, float], pairs: Sequence[dict[str, Any]]) -> str:
    """The groups by median score, ``<`` between neighbours where the first is better by both
    intervals (the paired difference's below 0, the win rate's above 50 %), ``~`` elsewhere."""
    order = sorted(medians, key=lambda g: (medians[g], g))
    by = {(p["a"], p["b"]): p for p in pairs}

    def better(a: str, b: str) -> bool:
        p, flip = (by[(a, b)], False) if (a, b) in by else (by.get((b, a)), True)
        if p is None:
            return False
        d_lo, d_hi = p["diff_ci"]
        w_lo, w_hi = p.get("win_ci", [None, None])
        if flip:  # b against a: a is better where b's difference is above 0 and its win rate below 50 %
            return d_lo is not None and d_lo > 0.0 and (w_hi is None or w_hi < 0.5)
        return d_hi is not None and d_hi < 0.0 and (w_lo is None or w_lo > 0.5)

    parts = [order[0]] if order else []
    for a, b in itertools.pairwise(order):
        parts += ["<" if better(a, b) else "~", b]
    return " ".join(parts)


def paired(table: pa.Table, factors: Sequence[str] = (), seed: int = 0,
           score: Callable[[pa.Table], np.ndarray] = scores, score_name: str = SCORE) -> dict[str, Any]:
    """``{"score", "confidence", "pairs": [{a, b, n, win_rate, win_ci, mean_diff, diff_ci, strata}],
    "medians", "ranking"}`` over the table's groups (module docstring); ``score``: each row's score
    (lower is better, +inf for a run not flown), :func:`scores` by default."""
    rng = np.random.default_rng(seed)
    scen = np.array(table.column("scenario").to_pylist(), dtype=np.int64)
    n_scen = int(scen.max()) + 1 if scen.size else 0
    s = score(table)
    masks = group_masks(table)
    groups = [(name, _by_scenario(s, sel, scen, n_scen)) for name, sel in masks]
    first = masks[0][1] if masks else np.zeros(0, dtype=bool)
    fac = {f: _by_scenario(column(table, f), first, scen, n_scen) for f in factors}
    pairs = []
    for i, (a, sa) in enumerate(groups):
        for b, sb in groups[i + 1:]:
            pairs.append({"a": a, "b": b, **_pair(sa, sb, fac, rng)})
    medians = {}
    for name, sg in groups:
        v = sg[~np.isnan(sg)]
        medians[name] = float(np.median(v)) if v.size else math.inf
    return {"score": score_name, "confidence": CONFIDENCE, "bootstrap": N_BOOT, "pairs": pairs,
            "medians": {k: (v if math.isfinite(v) else None) for k, v in medians.items()},
            "ranking": ranking_line(medians, pairs)}


def _pct(v: float | None, ci: Sequence[float | None]) -> str:
    if v is None:
        return "-"
    lo, hi = ci
    return f"{100 * v:.0f} %" + (f" [{100 * lo:.0f}, {100 * hi:.0f}]" if lo is not None and hi is not None else "")


def _num(v: float | None, ci: Sequence[float | None]) -> str:
    if v is None:
        return "-"
    lo, hi = ci
    return f"{v:+.3g}" + (f" [{lo:+.3g}, {hi:+.3g}]" if lo is not None and hi is not None else "")


def pair_rows(p: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the pairs: who against whom, scenarios, the first's win rate and the paired
    mean difference of the score, each with its interval."""
    header = ["first", "second", "scenarios", "first wins", "mean diff [m] (first - second)"]
    return header, [[q["a"], q["b"], str(q["n"]), _pct(q["win_rate"], q["win_ci"]), _num(q["mean_diff"], q["diff_ci"])]
                    for q in p["pairs"]]


def losses(p: dict[str, Any]) -> list[str]:
    """Where a group loses although it may win overall: each stratum whose win-rate interval lies
    wholly on the other side of 50 % from the pair's overall win rate."""
    out = []
    for q in p["pairs"]:
        if q["win_rate"] is None:
            continue
        a_leads = q["win_rate"] >= 0.5
        for name, rows in q["strata"].items():
            for r in rows:
                lo, hi = r["win_ci"]
                if lo is None or hi is None:
                    continue
                if (a_leads and hi < 0.5) or (not a_leads and lo > 0.5):
                    span = f"{r['low']:.3g}" if r["low"] == r["high"] else f"{r['low']:.3g}-{r['high']:.3g}"
                    winner, loser = (q["b"], q["a"]) if a_leads else (q["a"], q["b"])
                    rate = 1.0 - r["win_rate"] if a_leads else r["win_rate"]
                    out.append(f"{loser} loses to {winner} where {name} is {span}: {winner} wins "
                               f"{100 * rate:.0f} % of {r['n']}")
    return out


def paired_markdown(p: dict[str, Any], intro: Sequence[str]) -> list[str]:
    """The Markdown of one set of paired comparisons after the ``intro`` lines: the ranking, the
    pairs' table, where a law loses and the win rates by factor."""
    ph, pr = pair_rows(p)
    lines = [*intro, "", f"Ranking: {p['ranking']}", "", "| " + " | ".join(ph) + " |", "|" + "---|" * len(ph)]
    lines += ["| " + " | ".join(r) + " |" for r in pr]
    lost = losses(p)
    if lost:
        lines += ["", "Where a law loses:", ""] + [f"- {x}" for x in lost]
    return lines + strata_markdown(p)


def strata_markdown(p: dict[str, Any]) -> list[str]:
    """One Markdown table per factor: the first group's win rate per stratum, a row per pair."""
    lines: list[str] = []
    if not p["pairs"]:
        return lines
    for name in p["pairs"][0]["strata"]:
        bins = p["pairs"][0]["strata"][name]
        if len(bins) < 2:
            continue
        heads = [f"{b['low']:.3g}" if b["low"] == b["high"] else f"{b['low']:.3g}-{b['high']:.3g}" for b in bins]
        lines += ["", f"Win rate of the first by `{name}`:", "", "| first | second | " + " | ".join(heads) + " |",
                  "|---|---|" + "---|" * len(heads)]
        for q in p["pairs"]:
            cells = [_pct(r["win_rate"], r["win_ci"]) for r in q["strata"][name]]
            lines.append(f"| {q['a']} | {q['b']} | " + " | ".join(cells) + " |")
    return lines
