"""Text for a terminal: every line a command prints fits :data:`COLUMNS` (README, "Output")."""

from __future__ import annotations

import textwrap

__all__ = ["COLUMNS", "fit_lines", "short_path"]

#: the widest line a command prints (tables wider than this only with --wide)
COLUMNS = 100


def fit_lines(text: str, width: int = COLUMNS) -> str:
    """``text`` with every line longer than ``width`` wrapped at spaces, its continuation lines
    indented four more than the line (a word longer than a line, such as a path, is kept whole)."""
    out: list[str] = []
    for line in text.split("\n"):
        if len(line) <= width:
            out.append(line)
            continue
        indent = " " * (len(line) - len(line.lstrip(" ")))
        out.extend(textwrap.wrap(line, width=width, subsequent_indent=indent + "    ",
                                 break_long_words=False, break_on_hyphens=False, drop_whitespace=True)
                   or [line])
    return "\n".join(out)


def short_path(path: str, limit: int = 40) -> str:
    """``path`` as a message names it: whole up to ``limit`` characters, else its head and its end
    (the file name) around ``...``, so that the message stays one line."""
    if len(path) <= limit:
        return path
    tail = max(limit - 18, 8)
    return f"{path[:limit - tail - 3]}...{path[-tail:]}"
