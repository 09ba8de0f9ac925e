"""The tlog writer: cheap appends, a bounded loss window (see the package docstring)."""

from __future__ import annotations

import atexit
import logging
import math
import os
import threading
import time
import weakref
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fxt_offboard.mavlink.tlog.format import (
    MAGIC_V1,
    MAGIC_V2,
)
from fxt_offboard.mavlink.tlog.format import TS as _TS

__all__ = ['TlogWriter', 'TlogClosedError']

log = logging.getLogger(__name__)


class TlogClosedError(ValueError):
    """Raised when writing to a :class:`TlogWriter` that has been closed."""


class TlogWriter:
    """Append-only tlog writer with a bounded loss window.

    ``write`` costs about a microsecond: it packs the timestamp, appends the entry to an in-memory
    queue and only occasionally looks at the clock. Pending entries go to the OS (one ``write``
    system call) when ``flush_interval_s`` of ``clock`` time has passed since the last flush,
    on :meth:`flush` and on :meth:`close`; a background thread (``background=True``) flushes an idle
    writer after ``flush_interval_s`` of real time. A SIGKILL therefore loses at most about the last
    ``flush_interval_s`` of frames (the file stays a valid tlog: every flush writes whole entries).
    ``fsync=True`` extends that to power loss. ``write`` may be called from several threads.

    Args:
        path: file to create (or extend with ``append=True``).
        flush_interval_s: the loss window [s] (> 0).
        clock: wall clock in seconds since the epoch, for timestamps and the flush policy.
        append: extend an existing file instead of truncating it.
        background: start the idle-flush thread.
        fsync: ``os.fsync`` after every flush (survives power loss; slow on some disks).
        check_every: with explicit ``time_us``, consult ``clock`` every this many writes.
        disable_on_error: a failed write to the file (a full disk, a vanished mount) stops the
            logging instead of raising: the error is kept in :attr:`error`, one warning is logged,
            later entries are dropped, and everything flushed before stays in the file. A flight
            goes on without its log, as PX4's logger stops and the vehicle flies on.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        flush_interval_s: float = 0.5,
        clock: Callable[[], float] = time.time,
        *,
        append: bool = False,
        background: bool = True,
        fsync: bool = False,
        check_every: int = 32,
        disable_on_error: bool = False,
    ) -> None:
        if not (flush_interval_s > 0.0 and math.isfinite(flush_interval_s)):
            raise ValueError(f"flush_interval_s must be a positive number, got {flush_interval_s!r}")
        if check_every < 1:
            raise ValueError(f"check_every must be >= 1, got {check_every!r}")
        self.path = Path(path)
        self.flush_interval_s = float(flush_interval_s)
        self._clock = clock
        self._fsync = fsync
        self._check_every = int(check_every)
        self._countdown = self._check_every
        self._disable_on_error = bool(disable_on_error)
        self.error: OSError | None = None  # the write failure that stopped the logging
        self._fh = open(self.path, "ab" if append else "wb", buffering=0)  # noqa: SIM115 -- held for the writer's life, closed in close()
        self._queue: deque[bytes] = deque()
        self._io_lock = threading.Lock()
        self._closed = False
        self.frames_written = 0  # entries accepted by write()
        self.bytes_flushed = 0  # bytes handed to the OS so far
        self._last_flush = self._clock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        _OPEN_WRITERS.add(self)
        if background:
            self._thread = threading.Thread(target=_idle_flusher, args=(weakref.ref(self), self._stop,
                                                                        self.flush_interval_s),
                                            name=f"tlog-flush:{self.path.name}", daemon=True)
            self._thread.start()

    # -- hot path --------------------------------------------------------------------------------

    def write(self, frame: bytes | bytearray | memoryview, time_us: int | None = None) -> None:
        """Append one raw MAVLink frame, stamped ``time_us`` [us since the epoch] (None: ``clock()`` now).

        Raises:
            TlogClosedError: the writer was closed.
            ValueError: ``frame`` does not start with a MAVLink 1/2 magic byte.
        """
        if self._closed:
            raise TlogClosedError(f"write to closed tlog writer {self.path}")
        if self.error is not None:
            return  # logging stopped after a failed write
        if not frame or (frame[0] != MAGIC_V2 and frame[0] != MAGIC_V1):
            raise ValueError("not a MAVLink frame (first byte must be 0xFD or 0xFE)")
        if time_us is None:
            now = self._clock()
            time_us = int(now * 1e6)
            self._queue.append(_TS.pack(time_us) + frame)
            self.frames_written += 1
            since = now - self._last_flush
            if since >= self.flush_interval_s or since < 0.0:  # due, or the clock was set back
                self._flush_at(now)
            return
        self._queue.append(_TS.pack(time_us) + frame)
        self.frames_written += 1
        self._countdown -= 1
        if self._countdown <= 0:
            self._countdown = self._check_every
            now = self._clock()
            since = now - self._last_flush
            if since >= self.flush_interval_s or since < 0.0:
                self._flush_at(now)

    def write_msg(self, msg: Any, time_us: int | None = None) -> None:
        """Append a pymavlink message that has been packed (sent or received): its ``get_msgbuf()``."""
        buf = msg.get_msgbuf()
        if not buf:  # pymavlink leaves it empty (or None) until the message is packed
            raise ValueError(f"{msg.get_type()} has no frame bytes yet: pack it with a MAVLink instance first")
        self.write(buf, time_us)

    # -- flushing --------------------------------------------------------------------------------

    def _flush_at(self, now: float) -> None:
        self._last_flush = now
        self.flush()

    def flush(self) -> None:
        """Hand every pending entry to the OS now (and fsync if configured)."""
        with self._io_lock:
            q = self._queue
            n = len(q)
            if n == 0 or self._fh.closed:
                return
            # popleft is atomic: entries appended concurrently stay queued for the next flush
            data = b"".join([q.popleft() for _ in range(n)])
            try:
                self._write_all(data)
            except OSError as exc:
                if not self._disable_on_error:
                    raise
                self.error = exc
                q.clear()
                log.warning("tlog %s: write failed (%s): logging stopped, %d bytes kept", self.path,
                            exc.strerror or exc, self.bytes_flushed)

    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            done = self._fh.write(view)
            if done is None:  # non-blocking file: not expected for regular files
                continue
            view = view[done:]
            self.bytes_flushed += done
        if self._fsync:
            os.fsync(self._fh.fileno())

    # -- lifetime --------------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def pending(self) -> int:
        """Entries written but not yet handed to the OS."""
        return len(self._queue)

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._closed:
            return
        self._closed = True
        _OPEN_WRITERS.discard(self)
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        try:
            self.flush()
            if self._fsync and self.error is None:
                os.fsync(self._fh.fileno())
        finally:
            try:
                self._fh.close()
            except OSError as exc:
                if not self._disable_on_error:
                    raise
                self.error = self.error or exc

    def __del__(self) -> None:
        if not getattr(self, "_closed", True):
            try:
                self.close()
            except OSError:
                log.exception("closing %s on garbage collection failed", self.path)

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else f"{self.pending} pending"
        return f"TlogWriter({str(self.path)!r}, {self.frames_written} frames, {state})"


def _idle_flusher(ref: weakref.ReferenceType[TlogWriter], stop: threading.Event, interval: float) -> None:
    """Background loop: flush an idle writer every ``interval`` s (holds no strong reference)."""
    while not stop.wait(interval):
        w = ref()
        if w is None:
            return
        if w._queue:
            try:
                w.flush()
            except OSError:
                log.exception("background flush of %s failed", w.path)
        del w


_OPEN_WRITERS: weakref.WeakSet[TlogWriter] = weakref.WeakSet()


@atexit.register
def _close_open_writers() -> None:
    """Interpreter exit: flush and close writers the program forgot to close."""
    for w in list(_OPEN_WRITERS):
        try:
            w.close()
        except OSError:
            log.exception("closing %s at exit failed", w.path)
