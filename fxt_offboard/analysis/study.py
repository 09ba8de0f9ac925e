"""The Python API behind ``fxt simulate`` and ``fxt compare`` (re-exported by :mod:`fxt_offboard`)::

    from fxt_offboard import load_mission, simulate, compare

    res = simulate(load_mission("paper_steps"), ["afxtdobc", "bc"])
    print(res.table())                  # what fxt simulate prints
    res["bc"]["rmse_window"]            # every number of docs/json-schema.md
    compare(res, "report/demo")         # the report folder of fxt compare, index.html included

Both return :class:`~fxt_offboard.analysis.results.Results`. Missions, profiles and controllers
are accepted as objects or by name (a bundled name or a file path; controller names as for
``--controller``, one's own included: :mod:`fxt_offboard.control.registry`).

Interrupting (Ctrl-C) keeps what is done: the results hold the controllers that had finished and
name the one that was being flown in ``interrupted``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from fxt_offboard.analysis.compare import write_report
from fxt_offboard.analysis.outcome import score_flight
from fxt_offboard.analysis.results import Results, run_block
from fxt_offboard.control.controllers import CONTROLLERS
from fxt_offboard.control.gains import Profile, bundled_profiles, load_profile, profile_path
from fxt_offboard.control.registry import controller_names
from fxt_offboard.mission import Mission, load_mission
from fxt_offboard.sim.simulate import check_flight_memory
from fxt_offboard.sim.simulate import simulate as simulate_one

__all__ = ["simulate", "compare", "score_tlog", "as_mission", "as_profile", "as_controllers"]

log = logging.getLogger(__name__)

ProgressFactory = Callable[[str], Callable[[float], None] | None]


def as_mission(mission: Mission | str | os.PathLike[str], control_rate: float | None = None) -> Mission:
    """A mission object, file path or bundled name as a :class:`Mission` (``control_rate`` overrides its rate)."""
    m = mission if isinstance(mission, Mission) else load_mission(mission)
    return replace(m, control_rate_hz=float(control_rate)) if control_rate is not None else m


def as_profile(profile: Profile | str | os.PathLike[str]) -> Profile:
    """A profile object, bundled name (``recommended``, ``paper``) or TOML path as a :class:`Profile`."""
    return profile if isinstance(profile, Profile) else load_profile(profile)


def as_controllers(controllers: str | Sequence[str]) -> list[str]:
    """``"all"``, ``"a,b"`` or a list of names, checked (ValueError for one that resolves to nothing)."""
    if isinstance(controllers, str):
        return controller_names(controllers, CONTROLLERS)
    return [n for c in controllers for n in controller_names(c, CONTROLLERS)]


def simulate(mission: Mission | str | os.PathLike[str], controllers: str | Sequence[str] = "all",
             profile: Profile | str | os.PathLike[str] = "recommended", *, control_rate: float | None = None,
             progress: ProgressFactory | None = None) -> Results:
    """Fly every controller through the mission in process (docs/design.md §11 loop, §13 metrics).

    ``progress(name)`` may return a callable taking the fraction flown. Ctrl-C ends the run after
    the controllers that finished (``Results.interrupted`` names the one that did not).
    """
    m = as_mission(mission, control_rate)
    prof = as_profile(profile)
    names = as_controllers(controllers)
    check_flight_memory(m, flights=len(names))  # (every controller's log is kept)
    res = Results({}, {}, m, prof.name)
    for name in names:
        try:
            flog = simulate_one(m, name, prof, progress=progress(name) if progress else None)
        except KeyboardInterrupt:
            res.interrupted = name
            log.warning("interrupted while flying %s; keeping the %d controller(s) that finished", name, len(res))
            break
        n_planned = int(round(m.duration / m.control_dt))
        flog, metrics, outcome = score_flight(flog, m, stopped=len(flog) < n_planned)
        metrics["run"] = run_block(flog, m.duration, outcome=outcome)
        if not outcome.flown:
            log.info("%s: %s", name, outcome.describe())
        res.logs[name] = flog
        res.metrics[name] = metrics
    return res


def compare(mission: Results | Mission | str | os.PathLike[str], out: str | os.PathLike[str] | None = None,
            controllers: str | Sequence[str] = "all", profile: Profile | str | os.PathLike[str] | None = None, *,
            plots: bool = True, command: str | None = None, control_rate: float | None = None,
            progress: ProgressFactory | None = None) -> Results:
    """The comparative study as a report folder (:mod:`fxt_offboard.analysis.compare`): fly the
    controllers (or take the flights of a :class:`Results`), write ``out`` (default
    ``report/MISSION-PROFILE``) and return the results; ``results.report_files`` lists the files.

    ``profile`` (default ``recommended``) is the one to fly with; with a :class:`Results` it only
    names the file whose SHA-256 goes into command.txt (default: the bundled profile it names).
    """
    if isinstance(mission, Results):
        res = mission
    else:
        res = simulate(mission, controllers, profile if profile is not None else "recommended",
                       control_rate=control_rate, progress=progress)
    src = profile if profile is not None else (res.profile if res.profile in bundled_profiles() else None)
    prof_file = profile_path(src) if isinstance(src, (str, os.PathLike)) else None
    name = res.mission.name if res.mission is not None else "flights"
    out_dir = Path(out) if out is not None else Path("report") / f"{name}-{res.profile}"
    cmd = command or f"fxt_offboard.compare({name!r}, {str(out_dir)!r})"
    res.report_files = write_report(res, out_dir, cmd, profile_file=prof_file, plots=plots)
    return res


def score_tlog(tlog: str | os.PathLike[str], mission: Mission, name: str | None = None, *,
               completed: bool | None = None, reason: str | None = None,
               wall_time: float | None = None) -> Results:
    """The metrics of one of our MAVLink flights from its tlog (``fxt run``, ``fxt fly``), keyed by
    ``name`` (default: the controller that flew), with the mission's windows; the ``run`` block
    says whether it covered the mission (``completed=False``: the flight said it did not, e.g. it
    was interrupted, whatever the log's length) and ``wall_time`` [s] replaces the timing.

    Raises:
        ValueError: the tlog holds no flight record (no metadata, no flight ticks).
    """
    # (imported here: the MAVLink layer it reads with costs a simulate-only process about 0.05 s)
    from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog

    flog, m, outcome = score_flight(flight_from_tlog(tlog), mission)
    if wall_time is not None:
        flog.meta.extra["wall_time_run"] = wall_time
        m["timing"]["wall_time_s"] = wall_time
        m["timing"]["real_time_factor"] = flog.duration / wall_time if wall_time > 0 else None
    run = run_block(flog, mission.duration, reason or "the log ends early", outcome)
    if completed is False and run["completed"]:
        run.update(completed=False, reason=reason or "did not complete")
    m["run"] = run
    key = name or flog.meta.controller
    return Results({key: m}, {key: flog}, mission, flog.meta.profile)
