"""The ``fxt`` command's entry point (``pyproject.toml``, ``python -m fxt_offboard.cli``): Ctrl-C at
any moment, also while the commands are being imported or the arguments parsed (the first second,
before :func:`fxt_offboard.cli.main.main` can catch it), is one line and exit status 130."""

from __future__ import annotations

import sys
from collections.abc import Sequence

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    try:
        from fxt_offboard.cli.main import main as run_command

        return run_command(argv)
    except KeyboardInterrupt:
        print("fxt: interrupted", file=sys.stderr)
        return 130
