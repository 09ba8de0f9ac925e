"""Suite-wide: every test under tests/integration/ carries the ``integration`` marker (by its path);
the compiled cores are put in numba's cache by two background processes as the session starts
(:mod:`fxt_offboard.sim.warm`), so that a clean checkout compiles them side by side, once."""

from __future__ import annotations

import sqlite3
import subprocess
from collections.abc import Callable
from datetime import datetime, timedelta
from pathlib import Path

import pytest

from fxt_offboard.sim.warm import start

INTEGRATION = Path(__file__).resolve().parent / "integration"
_WARMING = pytest.StashKey[list]()


def pytest_sessionstart(session: pytest.Session) -> None:
    session.config.stash[_WARMING] = start(2)


def pytest_sessionfinish(session: pytest.Session) -> None:
    for p in session.config.stash.get(_WARMING, []):
        try:
            p.wait(timeout=300)
        except subprocess.TimeoutExpired:
            p.kill()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if INTEGRATION in item.path.resolve().parents:
            item.add_marker(pytest.mark.integration)


@pytest.fixture
def age_heartbeats() -> Callable[[Path, float], None]:
    """``age(db, seconds)``: every trial heartbeat Optuna recorded in the SQLite file ``db`` made
    ``seconds`` older, as if that time had passed."""

    def age(db: Path, seconds: float) -> None:
        with sqlite3.connect(db) as con:
            rows = con.execute("SELECT trial_heartbeat_id, heartbeat FROM trial_heartbeats").fetchall()
            assert rows
            for hid, when in rows:
                then = datetime.fromisoformat(when) - timedelta(seconds=seconds)
                con.execute("UPDATE trial_heartbeats SET heartbeat = ? WHERE trial_heartbeat_id = ?",
                            (then.isoformat(sep=" "), hid))

    return age
