"""The result of flying one or more controllers on a mission: what ``fxt simulate``, ``fxt compare``,
``fxt run`` and ``fxt fly`` print, and what the Python API returns.

:class:`Results` maps controller names to the metrics dicts of
:func:`~fxt_offboard.analysis.metrics.compute_metrics` (docs/design.md §13, every key in
docs/json-schema.md) and keeps the flight logs they came from, so the same object gives the table,
the JSON file, the figures and the per-tick time series.
"""

from __future__ import annotations

import textwrap
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fxt_offboard.analysis.flight_table import write_flight_tables
from fxt_offboard.analysis.html_report import metrics_html
from fxt_offboard.analysis.outcome import Outcome
from fxt_offboard.analysis.report import metrics_markdown, write_json
from fxt_offboard.analysis.tables import DEFAULT_WIDTH, format_table, periodic_disturbance
from fxt_offboard.mission import Mission, missions_dir
from fxt_offboard.sim.flightlog import FlightLog

__all__ = ["Results", "run_block"]


def run_block(flog: FlightLog, planned_s: float | None, reason: str | None = None,
              outcome: Outcome | None = None) -> dict[str, Any]:
    """The ``run`` object of a controller's metrics (docs/json-schema.md): whether the flight covered
    the whole mission, and its ``outcome`` (:mod:`fxt_offboard.analysis.outcome`). The record of a
    flight that covers it ends one control period before ``planned_s`` in lockstep; in real time the
    last state the offboard recorded can be up to two periods older than its clock (the state on its
    way over the link, the autopilot's tick), so a record ending within 2.5 periods of the plan
    covers it. ``reason`` says why one did not (interrupted, link lost); a run that was not flown
    gives the outcome's."""
    dt = float(flog.meta.control_dt)
    t_end = float(flog.t[-1]) + dt if len(flog) else 0.0
    completed = None if planned_s is None else bool(t_end >= float(planned_s) - 2.5 * dt)
    if outcome is not None and not outcome.flown:
        completed, reason = False, outcome.describe()
    block: dict[str, Any] = {"completed": completed, "t_end_s": t_end,
                             "duration_planned_s": None if planned_s is None else float(planned_s),
                             "reason": None if completed else reason}
    if outcome is not None:
        block["outcome"] = outcome.as_dict()
    return block


@dataclass(eq=False)
class Results(Mapping[str, dict]):
    """Metrics per controller, in the order flown, with their flight logs (``logs``).

    ``interrupted``: the controller that was being flown when the run was interrupted (Ctrl-C):
    the results hold the controllers that had finished. ``meta``: more keys for the JSON file's
    ``extra``. ``report_files``: what :func:`~fxt_offboard.analysis.study.compare` wrote.
    """

    metrics: dict[str, dict]
    logs: dict[str, FlightLog] = field(default_factory=dict)
    mission: Mission | None = None
    profile: str = ""
    interrupted: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    report_files: list[Path] = field(default_factory=list)

    # ------------------------------------------------------------------ mapping
    def __getitem__(self, name: str) -> dict:
        return self.metrics[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.metrics)

    def __len__(self) -> int:
        return len(self.metrics)

    # ------------------------------------------------------------------ text
    def header(self) -> str:
        """Mission, profile and rates, on one line where they fit 100 columns."""
        m = self.mission
        if m is None:
            return f"profile {self.profile}"
        src = Path(m.source)
        shown = f"bundled {src.name}" if src.resolve().parent == missions_dir() else str(src)
        return textwrap.fill(f"mission {m.name} ({shown}), profile {self.profile}, plant {m.plant_rate_hz:g} Hz "
                             f"RK4, control {m.control_rate_hz:g} Hz", width=DEFAULT_WIDTH, subsequent_indent="  ",
                             break_on_hyphens=False, break_long_words=False)

    def table(self, wide: bool = False, width: int = DEFAULT_WIDTH) -> str:
        """The metrics table the commands print (:func:`~fxt_offboard.analysis.tables.format_table`)."""
        periodic = periodic_disturbance(self.mission) if self.mission is not None else None
        return format_table(self.metrics, wide=wide, width=width, periodic=periodic)

    def markdown(self) -> str:
        return metrics_markdown(self.metrics, step_stat="mean")

    def __str__(self) -> str:
        return self.header() + "\n" + self.table()

    def _repr_html_(self) -> str:  # notebooks
        return metrics_html(self.metrics)

    # ------------------------------------------------------------------ files
    def json_meta(self, **extra: Any) -> dict[str, Any]:
        """The ``meta`` of :func:`~fxt_offboard.analysis.report.write_json`: mission, profile, rates,
        ``interrupted`` when it was, and ``extra``."""
        m = self.mission
        meta: dict[str, Any] = {"mission": m.name if m is not None else self.meta.get("mission"),
                                "profile": self.profile}
        if m is not None:
            meta.update({"mission_file": str(m.source), "plant_rate_hz": m.plant_rate_hz,
                         "control_rate_hz": m.control_rate_hz})
        meta.update({k: v for k, v in self.meta.items() if k != "mission"})
        meta.update(extra)
        if self.interrupted is not None:
            meta["interrupted"] = self.interrupted
        return meta

    def write_json(self, path: str | Path, **extra: Any) -> Path:
        """The metrics file (schema ``fxt-offboard/metrics/1``, docs/json-schema.md)."""
        return write_json(path, self.metrics, self.json_meta(**extra))

    def plot(self, out_dir: str | Path) -> list[Path]:
        """The figures of :func:`~fxt_offboard.analysis.plots.write_plots`; returns the paths written."""
        # matplotlib costs about half a second of start-up: only plotting pays it
        from fxt_offboard.analysis.plots import write_plots

        return write_plots(self.logs, out_dir, self.mission.metrics if self.mission is not None else None)

    def export(self, out_dir: str | Path, fmt: str = "csv") -> list[Path]:
        """The per-tick flight log of every controller as ``<out_dir>/<controller>.csv`` (or
        ``.parquet``), named unit-suffixed columns (:mod:`fxt_offboard.analysis.flight_table`)."""
        return write_flight_tables(self.logs, out_dir, fmt)
