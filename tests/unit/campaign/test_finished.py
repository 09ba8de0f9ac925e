"""Results gathered on the client's loop (fxt_offboard.campaign.runner.finished / gathered): in the
futures' order, a failed batch raises its error, and a cancelled one raises instead of standing in
for its rows."""

from __future__ import annotations

import threading

import pytest
from dask.distributed import Client

from fxt_offboard.campaign.runner import finished, gathered

_RELEASE = threading.Event()  # (an in-process cluster: its tasks see this module's objects)


def _held(x: int) -> int:
    _RELEASE.wait(120)
    return x


def _fails(x: int) -> int:
    raise ValueError(f"batch {x} failed")


@pytest.fixture(scope="module")
def client():
    with Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=":0") as c:
        yield c


def test_results_come_in_the_futures_order(client):
    futures = [client.submit(lambda v: v * v, i, pure=False) for i in range(6)]
    assert gathered(futures) == [i * i for i in range(6)]


def test_a_failed_batch_raises_its_error(client):
    with pytest.raises(ValueError, match="batch 3 failed"):
        gathered([client.submit(_fails, 3, pure=False)])


def test_a_cancelled_batch_raises_instead_of_standing_for_its_rows(client):
    _RELEASE.clear()
    fut = client.submit(_held, 1, pure=False)
    fut.cancel()
    try:
        with pytest.raises(BaseException) as err:
            list(finished([fut]))
        assert "Cancelled" in type(err.value).__name__
    finally:
        _RELEASE.set()


def test_an_interrupted_client_silences_dask_s_loggers_until_it_has_closed():
    import logging

    from fxt_offboard.campaign.runner import _quiet_teardown

    dask_child, ours = logging.getLogger("distributed.scheduler"), logging.getLogger("fxt_offboard.campaign")
    with _quiet_teardown() as silence:
        assert not dask_child.disabled
        silence()
        assert dask_child.disabled and logging.getLogger("tornado.application").disabled
        assert not ours.disabled
    assert not dask_child.disabled and not logging.getLogger("tornado.application").disabled
