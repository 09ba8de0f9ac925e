"""Many flights in one call, scored: the batch API that campaigns and tuning build on.

A :class:`Run` is one flight: a mission (its scenario holds the initial state, the mass and
inertia scales, the motor lag and the disturbances with their amplitudes, frequencies, phases and
onsets), a controller and a gain profile. :meth:`Run.varied` derives a run by dotted keys
(``"mission.scenario.mass_scale"``, ``"mission.scenario.disturbances[1].freq_scale"``,
``"mission.initial.pos_enu"``, ``"profile.afxtdobc.position.k1"``), checked as strictly as the
files they come from.

:func:`fly_batch` flies runs of the built-in controllers in groups on parallel threads
(:func:`fxt_offboard.sim.parallel.fly_group`): each run goes through the same compiled loop as
:func:`~fxt_offboard.sim.simulate.simulate`, so its log and metrics are those of the single run,
bit for bit, whatever the group or the number of threads. Runs of other controllers are flown one
by one. Per-run logs are kept only on request (a 100 s run at 250 Hz is 11 MB of log).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from fxt_offboard.analysis.outcome import DIVERGED, Outcome, score_flight
from fxt_offboard.base.config import replaced, split_keys
from fxt_offboard.control import cascade as C
from fxt_offboard.control.controllers import CONTROLLERS, controller_params
from fxt_offboard.control.gains import Profile
from fxt_offboard.mission import Mission
from fxt_offboard.plant import kernels as K
from fxt_offboard.sim import engine as E
from fxt_offboard.sim.flightlog import FlightLog
from fxt_offboard.sim.parallel import available_threads, fly_group, threads
from fxt_offboard.sim.simulate import (
    FlightArrays,
    check_flight_memory,
    flight_arrays,
    flight_bytes,
    flight_meta,
    simulate,
)

__all__ = ["Run", "RunResult", "BatchResult", "fly_batch", "DEFAULT_GROUP"]

log = logging.getLogger(__name__)

#: runs per group and thread: enough to keep every thread busy when some runs stop early, few
#: enough that the group's logs stay small (4 x 2 threads x 11 MB for the 100 s paper mission)
DEFAULT_GROUP = 4


@dataclass(frozen=True)
class Run:
    """One flight of a batch; ``tags`` are free labels carried into its result (sampled values,
    a scenario index)."""

    mission: Mission
    controller: str
    profile: Profile
    profile_name: str | None = None
    tags: Mapping[str, Any] = field(default_factory=dict)

    def varied(self, overrides: Mapping[str, Any], **tags: Any) -> Run:
        """This run with dotted keys changed: ``mission.<key>`` or ``profile.<key>`` (see
        :func:`fxt_offboard.base.config.replaced`); ``tags`` are added to the run's tags."""
        parts = split_keys(overrides, ("mission", "profile"))
        mission, profile = parts["mission"], parts["profile"]
        return Run(replaced(self.mission, mission, self.mission.source) if mission else self.mission,
                   self.controller, replaced(self.profile, profile) if profile else self.profile,
                   self.profile_name, {**self.tags, **tags})


@dataclass(frozen=True)
class RunResult:
    """One run's result: the metrics of :func:`~fxt_offboard.analysis.metrics.compute_metrics` over
    the scored part of its record (``timing.wall_time_s`` is None: runs share their group's
    threads), its :class:`~fxt_offboard.analysis.outcome.Outcome`, the simulated time it was
    scored over, the ticks the NaN policy rejected, and its log (the scored part) when asked for."""

    index: int
    run: Run
    metrics: dict
    outcome: Outcome
    flown_s: float
    invalid_ticks: int
    log: FlightLog | None = None

    @property
    def diverged(self) -> bool:
        """The simulator stopped the run (a state not finite or beyond 10 km)."""
        return self.outcome.kind == DIVERGED


@dataclass(frozen=True)
class BatchResult:
    """Every run's result in input order, the wall time and the threads used."""

    results: tuple[RunResult, ...]
    wall_time_s: float
    threads: int

    @property
    def runs_per_minute(self) -> float:
        return 60.0 * len(self.results) / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def __len__(self) -> int:
        return len(self.results)

    def __iter__(self):
        return iter(self.results)

    def __getitem__(self, i: int) -> RunResult:
        return self.results[i]


ProgressFn = Callable[[int, int], None]


def fly_batch(runs: Sequence[Run], logs: bool = False, n_threads: int | None = None, group_size: int | None = None,
              progress: ProgressFn | None = None) -> BatchResult:
    """Fly every run and score it; ``n_threads`` defaults to numba's (the machine's cores),
    ``group_size`` to :data:`DEFAULT_GROUP` runs per thread; ``progress(done, total)`` after each group."""
    runs = list(runs)
    n_threads = available_threads() if n_threads is None else int(n_threads)
    size = max(1, (DEFAULT_GROUP if group_size is None else int(group_size)) * n_threads)
    results: list[RunResult | None] = [None] * len(runs)
    builtin = [i for i, r in enumerate(runs) if r.controller.lower() in CONTROLLERS]
    others = [i for i, r in enumerate(runs) if r.controller.lower() not in CONTROLLERS]
    wall0 = time.perf_counter()
    done = 0
    with threads(n_threads):
        for g in range(0, len(builtin), size):
            idx = builtin[g:g + size]
            for i, res in zip(idx, _fly_group([runs[i] for i in idx], logs)):
                results[i] = RunResult(i, *res)
            done += len(idx)
            if progress is not None:
                progress(done, len(runs))
    for i in others:
        results[i] = _fly_one(i, runs[i], logs)
        done += 1
        if progress is not None:
            progress(done, len(runs))
    flown = [r for r in results if r is not None]  # (every index was flown above)
    return BatchResult(tuple(flown), time.perf_counter() - wall0, n_threads)


def _fly_one(i: int, run: Run, logs: bool) -> RunResult:
    flog = simulate(run.mission, run.controller, run.profile, profile_name=run.profile_name)
    flog.meta = dataclasses.replace(flog.meta, wall_time=None)  # as for the runs of a group
    n_planned = int(round(run.mission.duration / run.mission.control_dt))
    part, metrics, outcome = score_flight(flog, run.mission, stopped=len(flog) < n_planned)
    return RunResult(i, run, metrics, outcome, len(part) * run.mission.control_dt,
                     int(flog.meta.extra.get("invalid_ticks", 0)), part if logs else None)


class _GroupArgs(NamedTuple):
    """:func:`fly_group`'s arguments but the log and ``flown``: row ``i`` of each is run ``i``'s."""

    pp: np.ndarray
    dist: np.ndarray
    cp: np.ndarray
    cs: np.ndarray
    x: np.ndarray
    ref_t: np.ndarray
    ref_v: np.ndarray
    noise: np.ndarray
    noisy: np.ndarray
    hist: np.ndarray
    d: np.ndarray
    dt: np.ndarray
    h: np.ndarray
    sub: np.ndarray
    n_ticks: np.ndarray
    out: np.ndarray


def _stack(arrays: list[FlightArrays], params: list[np.ndarray]) -> _GroupArgs:
    """One group's arguments of :func:`fly_group` (tables padded to the group's longest)."""
    n = len(arrays)
    n_rows = max(1, max(a.dist.shape[0] for a in arrays))
    n_refs = max(a.ref_t.shape[0] for a in arrays)
    dist = np.zeros((n, n_rows, K.DIST_COLS))
    dist[:, :, 0] = K.DIST_NONE
    ref_t = np.full((n, n_refs), math.inf)
    ref_v = np.zeros((n, n_refs, E.REF_COLS))
    n_noise = max(a.noise.shape[0] for a in arrays)
    noise = np.zeros((n, n_noise, 12))
    hist = np.zeros((n, max(a.delay for a in arrays) + 1, len(arrays[0].x0)))
    for i, a in enumerate(arrays):
        dist[i, :a.dist.shape[0]] = a.dist
        ref_t[i, :a.ref_t.shape[0]] = a.ref_t
        ref_v[i, :a.ref_t.shape[0]] = a.ref_v
        noise[i, :a.noise.shape[0]] = a.noise
    return _GroupArgs(np.stack([a.pp for a in arrays]), dist, np.stack(params), np.zeros((n, C.CS_SIZE)),
                      np.stack([a.x0 for a in arrays]), ref_t, ref_v, noise, np.array([a.noisy for a in arrays]),
                      hist, np.array([a.delay for a in arrays], dtype=np.int64), np.array([a.dt for a in arrays]),
                      np.array([a.h for a in arrays]), np.array([a.sub for a in arrays], dtype=np.int64),
                      np.array([a.n_ticks for a in arrays], dtype=np.int64), np.full((n, C.OUT_SIZE), math.nan))


def _fly_group(runs: list[Run], logs: bool):
    # the group's logs are allocated at once, each as long as its longest run's
    check_flight_memory(max((r.mission for r in runs), key=flight_bytes), flights=len(runs))
    arrays = [flight_arrays(r.mission) for r in runs]
    made = [controller_params(r.controller, r.mission.airframe, r.profile) for r in runs]
    args = _stack(arrays, [cp for cp, _ in made])
    cs = args.cs
    log_rows = np.empty((len(runs), max(a.n_ticks for a in arrays), E.LOG_WIDTH))
    flown = np.zeros(len(runs), dtype=np.int64)
    fly_group(*args, log_rows, flown)
    for i, (run, a, (_, t_ob)) in enumerate(zip(runs, arrays, made)):
        n = int(flown[i])
        invalid = int(cs[i, C.CS_INVALID])
        name = run.controller.lower()
        meta = flight_meta(run.mission, name, run.profile_name or run.profile.name, t_ob, invalid, None)
        flog = FlightLog.from_array(meta, log_rows[i, :n])
        part, metrics, outcome = score_flight(flog, run.mission, stopped=n < a.n_ticks)
        if not outcome.flown:
            log.info("run %s (%s): %s", run.tags or i, name, outcome.describe())
        yield (run, metrics, outcome, len(part) * a.dt, invalid, part if logs else None)
