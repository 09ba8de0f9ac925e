"""A campaign's figures (PNG, into the campaign folder): window RMSE per controller as box plots;
each numeric key the campaign varies against the window RMSE (medians per controller); settling
time against the step size on a log axis, with the logarithmic growth of an exponentially
converging law and a fixed-time bound drawn for reference; failure maps over two varied keys."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa

from fxt_offboard.analysis.figure import agg_figure
from fxt_offboard.campaign.rows import flown_mask, group_masks, window_pos_rmse
from fxt_offboard.campaign.summary import column

__all__ = ["campaign_plots"]

_AXES = ("x", "y", "z", "yaw")


def _ok(table: pa.Table) -> np.ndarray:
    return flown_mask(table)


def _box(table: pa.Table, out: Path) -> Path:
    groups, ok = group_masks(table), _ok(table)
    fig = agg_figure((14, 4))
    axs = fig.subplots(1, 4)
    for ax, a in zip(axs, _AXES):
        col = column(table, f"rmse_window_{a}")
        data = [col[sel & ok & np.isfinite(col)] for _, sel in groups]
        ax.boxplot([d if d.size else [math.nan] for d in data], showfliers=True)
        ax.set_xticks(range(1, len(groups) + 1), [g for g, _ in groups], rotation=30, fontsize=8)
        ax.set_title(f"window RMSE {a} [{'rad' if a == 'yaw' else 'm'}]")
        _log_if_positive(ax, np.concatenate(data) if data else np.array([]))
    fig.tight_layout()
    path = out / "rmse_window_box.png"
    fig.savefig(path, dpi=110)
    return path


def _log_if_positive(ax, values: np.ndarray) -> None:
    if np.any(values > 0.0):
        ax.set_yscale("log")


def _cases(table: pa.Table, keys: Sequence[str], x: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Panels: the combinations of the varied columns that take 2-4 values (other than ``x`` and
    the columns moving with it), e.g. which disturbance is on; one panel when there are none."""
    cols, seen = [], set()
    for k in keys:
        c = column(table, k)
        u = np.unique(c[np.isfinite(c)])
        if not 2 <= u.size <= 4:
            continue
        part = tuple(np.searchsorted(u, c[np.isfinite(c)]).tolist())
        flip = tuple(len(u) - 1 - p for p in part)
        if part in seen or flip in seen:  # moves with a column already taken (set by the same grid)
            continue
        seen.add(part)
        cols.append((k, c, u))
    panels = [("", np.ones(table.num_rows, dtype=bool))]
    for k, c, u in cols[:2]:
        name = ".".join(k.split(".")[-2:])
        panels = [(f"{lab} {name}={v:g}".strip(), sel & (c == v)) for lab, sel in panels for v in u]
    return [(lab, sel) for lab, sel in panels if sel.any()]


def _vs_keys(table: pa.Table, keys: Sequence[str], out: Path) -> list[Path]:
    groups, ok, y = group_masks(table), _ok(table), window_pos_rmse(table)
    paths = []
    for key in keys:
        x = column(table, key)
        if np.unique(x[np.isfinite(x)]).size < 3:
            continue
        panels = _cases(table, [k for k in keys if k != key], x)
        fig = agg_figure((5.5 * len(panels), 4))
        axs = fig.subplots(1, len(panels), squeeze=False)
        for ax, (label, case) in zip(axs[0], panels):
            for name, sel in groups:
                m = sel & ok & case & np.isfinite(x) & np.isfinite(y)
                xs = np.unique(x[m])
                if xs.size <= 16:  # a grid: the median per value
                    ax.plot(xs, [np.median(y[m & (x == v)]) for v in xs], "o-", label=name)
                else:
                    ax.plot(x[m], y[m], ".", alpha=0.5, label=name)
            ax.set_xlabel(key, fontsize=8)
            ax.set_ylabel("window position RMSE [m]")
            ax.set_title(label, fontsize=9)
            if np.all(x[np.isfinite(x)] > 0) and np.nanmax(x) / np.nanmin(x) > 20:
                ax.set_xscale("log")
            _log_if_positive(ax, y[ok & case & np.isfinite(y)])
            ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / f"rmse_vs_{_safe(key)}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in key).strip("_")


def _settled(table: pa.Table, key: str) -> np.ndarray:
    if key not in table.column_names:
        return np.ones(table.num_rows, dtype=bool)
    return np.array([v is True for v in table.column(key).to_pylist()], dtype=bool)


def _settling_columns(table: pa.Table) -> tuple[str, str]:
    """(time, settled) of the settling a figure shows: the raw 3-D error's (design §13.7), or the
    per-axis step metric's of design §13 in a table made before the raw one existed."""
    if "settling_raw_s_pos" in table.column_names:
        return "settling_raw_s_pos", "settled_raw_pos"
    return "settling_s_pos", "settled_pos"


def _settling_panel(ax, table, case, size, t, settled, bound_s, ylabel):
    """One profile and case: each controller's worst settling time per step size (a size where any
    run did not settle is left out), BC's logarithmic fit and the fixed-time bound."""
    ctrl = np.array(table.column("controller").to_pylist())
    shown = 0
    for name in dict.fromkeys(ctrl[case]):
        m = case & (ctrl == name) & np.isfinite(size)
        sizes = np.unique(size[m])
        worst = np.array([np.max(t[m & (size == s)]) if settled[m & (size == s)].all() else np.nan for s in sizes])
        line, = ax.plot(sizes, worst, "o-", label=name)
        fin = np.isfinite(worst)
        shown += int(fin.sum())
        if name == "bc" and fin.sum() >= 2:  # t = t0 + tau ln(e0): an exponential law's growth, fitted
            tau, t0 = np.polyfit(np.log(sizes[fin]), worst[fin], 1)
            ax.plot(sizes, t0 + tau * np.log(sizes), ":", color=line.get_color(),
                    label=f"bc fit {t0:.2f} + {tau:.2f} ln(e0) s")
    if bound_s is not None and math.isfinite(bound_s):
        ax.axhline(bound_s, color="k", ls="--", lw=1, label=f"fixed-time bound {bound_s:.2f} s")
    if shown:
        ax.set_xscale("log")
    else:  # (no size where every run settled: nothing to draw on a log scale)
        ax.text(0.5, 0.5, "no size where every run settled", transform=ax.transAxes, ha="center", fontsize=8)
    ax.set_xlabel("step size |e0| [m]")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)


def _settling(table: pa.Table, keys: Sequence[str], out: Path, bounds: dict[str, float | None]) -> Path | None:
    """Settling time against the step size: one column of panels per profile, one row per case
    (e.g. with and without the disturbance), the worst run per size and controller."""
    t_key, settled_key = _settling_columns(table)
    size, t = column(table, "step_size_pos"), column(table, t_key)
    if np.unique(size[np.isfinite(size)]).size < 3:
        return None
    ok, settled = _ok(table), _settled(table, settled_key)
    settled &= ok & np.isfinite(t)
    profiles = list(dict.fromkeys(table.column("profile").to_pylist()))
    prof = np.array(table.column("profile").to_pylist())
    cases = _cases(table, [k for k in keys if not k.startswith("mission.steps")], size)
    fig = agg_figure((5 * len(profiles), 3.8 * len(cases)))
    axs = fig.subplots(len(cases), len(profiles), squeeze=False, sharey=True)
    for i, (label, case) in enumerate(cases):
        for j, p in enumerate(profiles):
            _settling_panel(axs[i][j], table, case & (prof == p), size, t, settled, bounds.get(p),
                            "worst settling time [s]" + (", raw 3-D error" if t_key.startswith("settling_raw") else ""))
            axs[i][j].set_title(f"{p} {label}".strip(), fontsize=9)
    fig.tight_layout()
    path = out / "settling_vs_step.png"
    fig.savefig(path, dpi=100)
    return path


def _failure_maps(table: pa.Table, keys: Sequence[str], out: Path) -> Path | None:
    num = [k for k in keys if np.unique(column(table, k)[np.isfinite(column(table, k))]).size >= 3]
    div = ~_ok(table)
    if len(num) < 2 or not div.any():
        return None
    kx, ky = num[0], num[1]
    x, y = column(table, kx), column(table, ky)
    groups = group_masks(table)
    fig = agg_figure((3.5 * len(groups), 3.5))
    axs = fig.subplots(1, len(groups), squeeze=False)
    for ax, (name, sel) in zip(axs[0], groups):
        ax.plot(x[sel & ~div], y[sel & ~div], ".", color="0.6", ms=3, label="flown")
        ax.plot(x[sel & div], y[sel & div], "x", color="r", ms=5, label="failed")
        ax.set_title(f"{name}: {int((sel & div).sum())} failed", fontsize=9)
        ax.set_xlabel(kx, fontsize=7)
        ax.set_ylabel(ky, fontsize=7)
    axs[0][0].legend(fontsize=7)
    fig.tight_layout()
    path = out / "failure_map.png"
    fig.savefig(path, dpi=110)
    return path


def _win_rates(p: dict | None, out: Path) -> Path | None:
    """The first group's paired win rate against each other group, per stratum of each varied
    factor (:mod:`fxt_offboard.campaign.paired`), with its interval; None without strata."""
    if not p or not p["pairs"]:
        return None
    first = p["pairs"][0]["a"]
    mine = [q for q in p["pairs"] if q["a"] == first]
    names = [n for n, rows in mine[0]["strata"].items() if len(rows) >= 2]
    if not names:
        return None
    cols = min(4, len(names))
    rows_n = (len(names) + cols - 1) // cols
    fig = agg_figure((4.2 * cols, 3.3 * rows_n))
    axs = fig.subplots(rows_n, cols, squeeze=False)
    for ax, name in zip(axs.flat, names):
        for q in mine:
            st = q["strata"][name]
            x = [0.5 * (r["low"] + r["high"]) for r in st]
            y = [r["win_rate"] for r in st]
            lo = [r["win_rate"] - r["win_ci"][0] if r["win_ci"][0] is not None else 0.0 for r in st]
            hi = [r["win_ci"][1] - r["win_rate"] if r["win_ci"][1] is not None else 0.0 for r in st]
            ax.errorbar(x, y, yerr=[lo, hi], fmt="o-", capsize=3, label=f"vs {q['b']}")
        ax.axhline(0.5, color="0.5", lw=0.8, ls="--")
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel(".".join(name.split(".")[-2:]), fontsize=8)
        ax.set_ylabel(f"{first} wins", fontsize=8)
    for ax in list(axs.flat)[len(names):]:
        ax.set_visible(False)
    axs.flat[0].legend(fontsize=7)
    fig.tight_layout()
    path = out / "win_rate_by_factor.png"
    fig.savefig(path, dpi=110)
    return path


def campaign_plots(table: pa.Table, keys: Sequence[str], out: Path,
                   bounds: dict[str, float | None] | None = None, paired: dict | None = None) -> list[Path]:
    """Every figure this table supports; ``keys``: the columns the campaign varied; ``bounds``: the
    fixed-time bound to draw per profile; ``paired``: the summary's paired comparisons."""
    paths = [_box(table, out), *_vs_keys(table, keys, out)]
    for p in (_settling(table, keys, out, bounds or {}), _failure_maps(table, keys, out), _win_rates(paired, out)):
        if p is not None:
            paths.append(p)
    return paths
