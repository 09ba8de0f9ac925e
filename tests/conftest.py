"""Suite-wide: every test under tests/integration/ carries the ``integration`` marker (by its path);
the compiled cores are put in numba's cache by two background processes as the session starts
(:mod:`fxt_offboard.sim.warm`), so that a clean checkout compiles them side by side, once."""

from __future__ import annotations

import subprocess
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
