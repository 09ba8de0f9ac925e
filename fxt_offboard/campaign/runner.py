"""Running a campaign on Dask: batches of runs as tasks (the batch API on the workers), each
finished batch written at once and atomically as a Parquet file, a manifest that ``--resume``
checks, and the whole table assembled at the end (docs/campaigns.md).

Determinism: every sampled value and noise seed derives from the campaign seed and the run's
scenario index (:func:`fxt_offboard.campaign.spec.expand`), and a run's numbers do not depend on
the batch or the worker that flew it, so the table is the same with any number of workers, on an
embedded ``LocalCluster`` or on a cluster, and again when rerun or resumed. A run that cannot be
flown (a sampled value out of range) is a row with outcome ``refused`` (and ``error``
for the first), never a lost batch.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import CancelledError
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from dask.distributed import Client, Future, LocalCluster, as_completed

from fxt_offboard.analysis.batch import Run, fly_batch
from fxt_offboard.base.config import ConfigError
from fxt_offboard.campaign import worker_setup
from fxt_offboard.campaign.rows import profile_label, row_of
from fxt_offboard.campaign.spec import Campaign, RunSpec, batches, expand
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import load_mission

__all__ = ["CampaignResult", "run_campaign", "fly_specs", "read_runs", "MANIFEST", "RUNS"]

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
LOCK = ".lock"  # held (flock) by the process flying the folder, its pid inside
RUNS = "runs.parquet"
BATCH_DIR = "batches"
ProgressFn = Callable[[int, int, float], None]  # (runs done, runs in all, seconds so far)


@dataclass(frozen=True)
class CampaignResult:
    out: Path
    runs: int
    batches_flown: int
    batches_reused: int
    wall_s: float
    dashboard: str | None
    runs_flown: int = 0  # the runs of the batches flown now (a resume keeps the others)

    @property
    def runs_per_minute(self) -> float:
        """The rate of the runs flown now (kept ones are not flown: 0 when nothing was)."""
        if not self.runs_flown:
            return 0.0
        return 60.0 * self.runs_flown / self.wall_s if self.wall_s > 0 else float("inf")


def fly_specs(camp: Campaign, specs: list[RunSpec]) -> list[dict]:
    """One task, on a worker: the rows of ``specs`` (one thread: a worker is one core)."""
    mission = load_mission(camp.mission)
    profiles = {p: load_profile(p) for p in {s.profile for s in specs}}
    runs, ok, rows = [], [], {}
    for s in specs:
        try:
            runs.append(Run(mission, s.controller, profiles[s.profile], profile_name=profile_label(s.profile),
                            tags={"run": s.index}).varied(s.overrides))
            ok.append(s)
        except (ConfigError, ValueError) as exc:
            rows[s.index] = row_of(s, None, None, 0.0, 0, error=str(exc))
    if runs:
        res = fly_batch(runs, n_threads=1)
        for s, r in zip(ok, res):
            rows[s.index] = row_of(s, r.metrics, r.outcome, r.flown_s, r.invalid_ticks)
    return [rows[s.index] for s in specs]


def _write_atomic(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(path.name + ".part")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def _table(rows: list[dict]) -> pa.Table:
    cols: dict[str, None] = {}
    for r in rows:
        cols.update(dict.fromkeys(r))
    return pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows])


def _manifest(camp: Campaign, n_runs: int, n_batches: int) -> dict:
    return {"schema": "fxt-offboard/campaign/1", "campaign": camp.name, "source": camp.source,
            "digest": camp.digest, "runs": n_runs, "batch_size": camp.batch_size, "batches": n_batches}


def _prepare(camp: Campaign, out: Path, n_runs: int, parts: list[list[RunSpec]], resume: bool) -> set[int]:
    """The batches already done (resume), after checking the folder belongs to this campaign: a batch
    file is kept when it can be read and holds exactly its batch's runs (a file copied over another,
    or cut short, is flown again)."""
    n_batches = len(parts)
    (out / BATCH_DIR).mkdir(parents=True, exist_ok=True)
    man_path = out / MANIFEST
    want = _manifest(camp, n_runs, n_batches)
    if man_path.exists():
        try:
            have = json.loads(man_path.read_text())
        except (OSError, ValueError) as exc:
            raise ConfigError(str(man_path), "", "a readable campaign manifest", str(exc)) from None
        if not resume:
            raise ConfigError(str(out), "", "an empty folder or --resume (it holds a campaign)", "a campaign folder")
        if have.get("digest") != want["digest"] or have.get("batch_size") != want["batch_size"]:
            raise ConfigError(str(man_path), "digest", "the same campaign file and inputs as the folder's",
                              "a different campaign")
    tmp = man_path.with_name(MANIFEST + ".part")
    tmp.write_text(json.dumps(want, indent=1))
    os.replace(tmp, man_path)
    done = set()
    for i in range(n_batches):
        p = _batch_path(out, i)
        if p.exists():
            try:
                runs = pq.read_table(p, columns=["run"]).column("run").to_pylist()
            except (OSError, pa.ArrowException, KeyError):
                log.warning("%s is damaged: flying it again", p)
                continue
            if runs != [spec.index for spec in parts[i]]:
                log.warning("%s holds runs %s, not its batch's %d-%d: flying it again", p,
                            f"{runs[:3]}{'...' if len(runs) > 3 else ''}", parts[i][0].index, parts[i][-1].index)
                continue
            done.add(i)
    return done


@contextlib.contextmanager
def _folder_lock(out: Path) -> Iterator[None]:
    """The folder's lock for the whole campaign: a second ``fxt campaign`` on it (which would fly
    the same batches again) is refused in one ConfigError naming the process that flies it."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / LOCK, "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            raise ConfigError(str(out), "", "a campaign folder no other fxt campaign is flying",
                              f"being flown by pid {holder}") from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _batch_path(out: Path, i: int) -> Path:
    return out / BATCH_DIR / f"batch-{i:06d}.parquet"


#: the loggers of dask and its event loop, whose shutdown noise an interrupted run would print
TEARDOWN_LOGGERS = ("distributed", "tornado", "asyncio")


@contextlib.contextmanager
def _quiet_teardown() -> Iterator[Callable[[], None]]:
    """Yields ``silence``: it disables :data:`TEARDOWN_LOGGERS` (and their children) until the
    block ends. An interrupted run calls it before its cluster closes: a result still being
    fetched, or a scheduler that loses a key it was asked for, then logs errors and tracebacks that
    say nothing to the user, who has been told the run was interrupted."""
    silenced: list[logging.Logger] = []

    def silence() -> None:
        names = [*TEARDOWN_LOGGERS, *logging.root.manager.loggerDict]
        for name in names:
            logger = logging.getLogger(name)
            if name.split(".")[0] in TEARDOWN_LOGGERS and not logger.disabled:
                logger.disabled = True
                silenced.append(logger)

    try:
        yield silence
    finally:
        for logger in silenced:
            logger.disabled = False


@contextlib.contextmanager
def _client(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    if scheduler:
        with Client(scheduler, timeout="20s") as client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR, preload=[worker_setup.__name__]) as cluster, \
            Client(cluster) as client:
        yield client


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    """A client of the cluster at ``scheduler``, or of an embedded LocalCluster of ``workers``
    single-threaded worker processes (default: one per core). Interrupted (Ctrl-C), it closes
    without dask's own shutdown logs (:func:`_quiet_teardown`, still on while the client closes)."""
    with _quiet_teardown() as silence, _client(scheduler, workers) as client:
        try:
            yield client
        except KeyboardInterrupt:
            silence()
            raise


def finished(futures: Iterable[Future]) -> Iterator[tuple[Future, Any]]:
    """``(future, result)`` as each finishes; a failed or cancelled one raises.

    Gathered by ``as_completed`` on the client's loop, so that a Ctrl-C lands in a plain wait,
    never in ``Future.result``'s ``sync``: distributed 2026.11 runs that one's cancel callback
    before it has a future and logs a NameError traceback."""
    for fut, result in as_completed(futures, with_results=True):
        if fut.cancelled():  # (as_completed hands a cancelled future's error over as its result)
            raise result if isinstance(result, BaseException) else CancelledError(fut.key)
        yield fut, result


def gathered(futures: Sequence[Future]) -> list:
    """The futures' results, in their order, once all have finished (see :func:`finished`)."""
    got = dict(finished(futures))
    return [got[f] for f in futures]


def run_campaign(camp: Campaign, out: Path, scheduler: str | None = None, workers: int | None = None,
                 resume: bool = False, progress: ProgressFn | None = None,
                 on_dashboard: Callable[[str], None] | None = None) -> CampaignResult:
    """Fly every run of ``camp`` into ``out`` (batch files, manifest, ``runs.parquet``), holding the
    folder's lock (:func:`_folder_lock`) throughout."""
    out = Path(out)
    with _folder_lock(out):
        return _fly_campaign(camp, out, scheduler, workers, resume, progress, on_dashboard)


def _fly_campaign(camp: Campaign, out: Path, scheduler: str | None, workers: int | None, resume: bool,
                  progress: ProgressFn | None, on_dashboard: Callable[[str], None] | None) -> CampaignResult:
    specs = expand(camp)
    parts = batches(specs, camp.batch_size)
    done = _prepare(camp, out, len(specs), parts, resume)
    todo = [i for i in range(len(parts)) if i not in done]
    t0 = time.perf_counter()
    n_done = sum(len(parts[i]) for i in done)
    dashboard = None
    if todo:
        with dask_client(scheduler, workers) as client:
            dashboard = getattr(client, "dashboard_link", None)
            if dashboard and on_dashboard is not None:
                on_dashboard(dashboard)
            digest = camp.digest[:12]
            futures = {client.submit(fly_specs, camp, parts[i], pure=False, retries=3, key=f"batch-{i}-{digest}"): i
                       for i in todo}
            for fut, rows in finished(futures):
                i = futures[fut]
                _write_atomic(_table(rows), _batch_path(out, i))
                n_done += len(parts[i])
                if progress is not None:
                    progress(n_done, len(specs), time.perf_counter() - t0)
    table = read_batches(out, len(parts))
    _write_atomic(table, out / RUNS)
    wall = time.perf_counter() - t0
    return CampaignResult(out, len(specs), len(todo), len(done), wall, dashboard,
                          runs_flown=sum(len(parts[i]) for i in todo))


def read_batches(out: Path, n_batches: int) -> pa.Table:
    """Every batch file in run order, one table."""
    tables = [pq.read_table(_batch_path(out, i)) for i in range(n_batches)]
    try:
        table = pa.concat_tables(tables, promote_options="default")
    except pa.ArrowException as exc:  # (a batch file of another column type, written by something else)
        raise ConfigError(str(out / BATCH_DIR), "", "batch files of one schema (as the campaign writes them)",
                          str(exc).splitlines()[0][:160]) from None
    return table.sort_by("run")


def read_runs(out: Path) -> pa.Table:
    """A finished campaign's ``runs.parquet``."""
    return pq.read_table(Path(out) / RUNS)
