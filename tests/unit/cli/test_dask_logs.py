"""Dask's loggers follow fxt's -v (fxt_offboard/cli/main.py): WARNING by default, INFO with -v,
DEBUG with -vv, and a level the user set in Dask's own variable is kept."""

from __future__ import annotations

import logging

import distributed  # noqa: F401 (imported already, as in a command that runs on Dask)
import pytest

from fxt_offboard.cli.main import _dask_log_level


@pytest.mark.parametrize(("verbose", "user", "want"), [
    (0, None, logging.WARNING), (1, None, logging.INFO), (2, None, logging.DEBUG), (0, "error", logging.ERROR),
])
def test_dask_logs_follow_the_verbosity_unless_the_user_chose(monkeypatch, verbose, user, want):
    logger = logging.getLogger("distributed")
    monkeypatch.setattr(logger, "level", logger.level)  # (restored after the test)
    monkeypatch.setenv("DASK_LOGGING__DISTRIBUTED", user or "")  # (so that the variable is restored after)
    if user is None:
        monkeypatch.delenv("DASK_LOGGING__DISTRIBUTED")
    _dask_log_level(verbose)
    assert logger.getEffectiveLevel() == want
