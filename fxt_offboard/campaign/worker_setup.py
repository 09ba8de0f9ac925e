"""Dask's worker preload for the embedded ``LocalCluster`` (``dask_setup``, Dask's own preload
mechanism):

* Ctrl-C in a terminal reaches every process of its group, the workers included; the client
  process ends the campaign (it keeps the finished batches and says how to resume) and closes the
  cluster, so a worker ignores SIGINT instead of printing its own traceback;
* when the campaign is over the cluster is closed while a worker's heartbeat may be in flight; on
  a loaded machine that heartbeat then fails on the closed stream and Dask logs it with a
  traceback at ERROR. A worker that is no longer running keeps that record to itself (a heartbeat
  failing while the worker runs, a scheduler really lost, is still logged)."""

from __future__ import annotations

import logging
import signal
from typing import Any

__all__ = ["dask_setup"]

HEARTBEAT_FAILED = "Failed to communicate with scheduler during heartbeat"


class _ClosingHeartbeat(logging.Filter):
    """Drops the heartbeat failure of a worker that is closing or closed."""

    def __init__(self, worker: Any) -> None:
        super().__init__()
        self.worker = worker

    def filter(self, record: logging.LogRecord) -> bool:
        if not record.getMessage().startswith(HEARTBEAT_FAILED):
            return True
        return getattr(getattr(self.worker, "status", None), "name", "running") in ("running", "paused")


def dask_setup(worker: Any) -> None:
    """Run by Dask in each worker process as it starts (its event loop runs in the main thread)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.getLogger("distributed.worker").addFilter(_ClosingHeartbeat(worker))
