"""A finished campaign folder's summary and figures (``summary.json``, ``summary.md``, PNGs), its
``command.txt`` (command, versions, the campaign's digest) and ``index.html`` (one self-contained
page of the summary and the figures)."""

from __future__ import annotations

import sys
from importlib import metadata
from pathlib import Path

import pyarrow as pa

from fxt_offboard.analysis.compare import versions
from fxt_offboard.analysis.html_report import table_html, write_page
from fxt_offboard.campaign.plots import campaign_plots
from fxt_offboard.campaign.runner import read_runs
from fxt_offboard.campaign.spec import Campaign, axis_keys
from fxt_offboard.campaign.summary import LEGEND, summary_rows, write_summary
from fxt_offboard.control.gains import load_profile

__all__ = ["campaign_report", "varied_columns", "position_fxt_bound"]


def varied_columns(camp: Campaign, table: pa.Table, first_key_only: bool = False) -> list[str]:
    """The table's columns of the keys the campaign grids or samples (vectors by component); with
    ``first_key_only``, one key per axis: the keys of one grid axis move together, and the paired
    strata of each would repeat the same verdict."""
    names = table.column_names
    out: list[str] = []
    for ax in (*camp.grid, *camp.sample):
        for key in axis_keys(ax)[:1] if first_key_only else axis_keys(ax):
            out.extend(n for n in names if n == key or n.startswith(key + "["))
    return out


def position_fxt_bound(profile: str) -> float | None:
    """Lemma 1's settling bound (2.10) of AFxTDOBC's position step (3.3), ``1/(K1 (1 - a)) + 1/(B1 (b - 1))``
    with ``a = p/q``, ``b = q/p``, the slowest axis: the fixed-time claim in its simplest form (the
    cascade's own bound adds the filter's and the inner loops'); None without AFxTDOBC gains."""
    prof = load_profile(profile)
    a, b = prof.common.p / prof.common.q, prof.common.q / prof.common.p
    if prof.afxtdobc is None:
        return None
    pos = prof.afxtdobc.position
    return max((1.0 / (k * (1.0 - a)) + 1.0 / (bb * (b - 1.0)) for k, bb in zip(pos.k1, pos.b1) if k > 0 and bb > 0),
               default=None)


def _command_text(camp: Campaign, command: str) -> str:
    lines = [command, "", "versions:"]
    lines += [f"  {k}: {v}" for k, v in versions().items()]
    for dist in ("dask", "distributed", "pyarrow", "numba"):
        try:
            lines.append(f"  {dist}: {metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            lines.append(f"  {dist}: not installed")
    lines += ["", f"campaign: {camp.source}", f"  digest (file and resolved inputs, sha256): {camp.digest}",
              f"  argv: {' '.join(sys.argv)}"]
    return "\n".join(lines) + "\n"


def campaign_report(camp: Campaign, out: Path, command: str | None = None) -> list[Path]:
    """Summary, figures, command.txt and index.html of the campaign in ``out``; returns the files
    written."""
    out = Path(out)
    table = read_runs(out)
    varied = varied_columns(camp, table)
    summary = write_summary(table, out, f"Campaign {camp.name}", varied_columns(camp, table, first_key_only=True))
    afx = any(c.lower() == "afxtdobc" for c in camp.controllers)
    bounds = {p: position_fxt_bound(p) if afx else None for p in camp.profiles}
    plots = campaign_plots(table, varied, out, bounds, summary.get("paired"))
    text = _command_text(camp, command or f"fxt campaign {camp.source}")
    (out / "command.txt").write_text(text)
    index = write_page(out, title=f"Campaign {camp.name}",
                       summary=f"{summary['runs']} runs. {camp.description}".strip(),
                       table=("summary", "Summary", table_html(*summary_rows(summary))), legend=LEGEND,
                       notes=[], images=plots, command_text=text)
    return [out / "summary.json", out / "summary.md", *plots, out / "command.txt", index]
