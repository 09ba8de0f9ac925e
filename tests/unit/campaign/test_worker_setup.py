"""The worker preload: a heartbeat that fails while the cluster is being closed stays quiet; one that
fails while the worker runs (a scheduler really lost) is still logged."""

from __future__ import annotations

import enum
import logging
from types import SimpleNamespace

from fxt_offboard.campaign.worker_setup import HEARTBEAT_FAILED, _ClosingHeartbeat


class Status(enum.Enum):  # the names of distributed.core.Status that matter here
    running = "running"
    closing = "closing"
    closed = "closed"


def _record(msg: str) -> logging.LogRecord:
    return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, msg, None, None)


def test_a_closing_workers_heartbeat_failure_is_dropped_and_a_running_ones_kept():
    worker = SimpleNamespace(status=Status.running)
    f = _ClosingHeartbeat(worker)
    assert f.filter(_record(f"{HEARTBEAT_FAILED}."))
    for status in (Status.closing, Status.closed):
        worker.status = status
        assert not f.filter(_record(f"{HEARTBEAT_FAILED}."))
        assert f.filter(_record("Compute Failed"))  # (everything else is kept)


def test_the_message_is_the_one_this_dask_logs():
    import inspect

    import distributed.worker

    assert HEARTBEAT_FAILED in inspect.getsource(distributed.worker)
    from distributed.core import Status as DaskStatus

    assert {"running", "paused", "closing", "closed"} <= set(DaskStatus.__members__)
