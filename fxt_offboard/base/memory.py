"""How much memory this machine can still give, so that a run too large for it is refused in one
line before its arrays are allocated (rather than failing inside numpy, or swapping for minutes).

Linux's own estimate, ``MemAvailable`` in ``/proc/meminfo`` (free memory plus the page cache it can
reclaim); elsewhere, or when it cannot be read, no limit is assumed.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["available_bytes", "gib"]

_MEMINFO = Path("/proc/meminfo")


def available_bytes(meminfo: Path = _MEMINFO) -> int | None:
    """The memory available for new allocations [bytes] (``MemAvailable``), or None if unknown."""
    try:
        text = meminfo.read_text()
    except OSError:
        return None
    for line in text.splitlines():
        name, _, rest = line.partition(":")
        if name == "MemAvailable":
            parts = rest.split()
            if parts and parts[0].isdigit():
                return int(parts[0]) * (1024 if parts[1:] == ["kB"] else 1)
    return None


def gib(n: float) -> str:
    """A byte count in GiB for a message (``10.6 GiB``)."""
    return f"{n / 2**30:.1f} GiB"
