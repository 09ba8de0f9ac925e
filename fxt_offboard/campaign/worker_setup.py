"""Dask's worker preload for the embedded ``LocalCluster`` (``dask_setup``, Dask's own preload
mechanism): Ctrl-C in a terminal reaches every process of its group, the workers included; the
client process ends the campaign (it keeps the finished batches and says how to resume) and closes
the cluster, so a worker ignores SIGINT instead of printing its own traceback."""

from __future__ import annotations

import signal
from typing import Any

__all__ = ["dask_setup"]


def dask_setup(worker: Any) -> None:
    """Run by Dask in each worker process as it starts (its event loop runs in the main thread)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
