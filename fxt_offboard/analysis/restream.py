"""Re-send a recorded tlog over a link with its original timing: a headless ``mavplayback``.

Every selected frame goes out as one datagram (its raw bytes, unchanged: sequence numbers, system
and component ids and signatures stay as recorded) at its due time

    due_i = wall_start + rel_i / speed,

where ``rel_i`` is the frame's log time relative to the first selected frame. The schedule is
anchored at the start, never frame to frame, so lateness (a slow receiver, a coarse sleep) does
not accumulate: a late frame goes out at once and the next ones are due at their own times again.
``speed=None`` sends as fast as possible. A timestamp that steps backwards (a clock set back while
recording) counts as no time at all: the frame follows the previous one immediately and the
timing goes on from there.

Waiting uses the ``clock`` (``now()`` / ``sleep(s)``): the default wall clock
(:class:`~fxt_offboard.base.clock.WallClock` with ``spin_s = DEFAULT_SPIN_S``) sleeps coarsely and
spins for the last millisecond, so frames leave within tens of microseconds of their
due time on an idle machine. Sleeps are cut into slices of at most ``max_sleep`` seconds so that
``should_stop`` is polled during long gaps in the log. Ctrl-C (``KeyboardInterrupt``) ends the
replay cleanly: the returned :class:`RestreamStats` says how far it got (``interrupted=True``).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass

import numpy as np

from fxt_offboard.base.clock import Clock, RealTimePacer, WallClock
from fxt_offboard.mavlink.tlog import TlogContents, read_tlog
from fxt_offboard.mavlink.transport import UdpEndpoint, endpoint_from_url

__all__ = ["restream", "restream_to_url", "RestreamStats", "relative_times", "DEFAULT_SPIN_S", "DEFAULT_MAX_SLEEP_S"]

log = logging.getLogger(__name__)

DEFAULT_SPIN_S = 0.001  # the default WallClock spins this long at the end of every sleep (coarse sleep overshoot)
DEFAULT_MAX_SLEEP_S = 0.1  # longest single sleep, so should_stop is polled during gaps
_DUE_EPS = 1e-7  # a frame this close to its due time is due (no sleep request for rounding residue)


@dataclass
class RestreamStats:
    """What a replay did. Times in seconds; ``lag`` = how late a frame left against its due time."""

    frames_total: int = 0  # frames selected for sending
    frames_sent: int = 0
    bytes_sent: int = 0
    wall_time: float = 0.0  # from the first frame's departure to the end
    log_duration: float = 0.0  # log time spanned by the selected frames
    log_time_sent: float = 0.0  # log time reached (relative to the first selected frame)
    speed: float | None = 1.0
    lag_max: float = 0.0  # 0 when not paced (speed None)
    lag_mean: float = 0.0
    late_frames: int = 0  # frames that left more than 1 ms after their due time
    backward_jumps: int = 0  # timestamps that stepped back (sent without delay)
    interrupted: bool = False  # Ctrl-C
    stopped: bool = False  # should_stop() returned True

    @property
    def frames(self) -> int:
        """Alias of ``frames_sent``."""
        return self.frames_sent

    @property
    def bytes(self) -> int:
        """Alias of ``bytes_sent``."""
        return self.bytes_sent

    @property
    def completed(self) -> bool:
        return self.frames_sent == self.frames_total and not (self.interrupted or self.stopped)

    def as_dict(self) -> dict:
        return {**asdict(self), "completed": self.completed}

    def format(self) -> str:
        pace = "as fast as possible" if self.speed is None else f"speed x{self.speed:g}"
        state = "complete" if self.completed else ("interrupted" if self.interrupted else
                                                   "stopped" if self.stopped else "incomplete")
        s = (f"restream {state}: {self.frames_sent}/{self.frames_total} frames, {self.bytes_sent} bytes, "
             f"{self.log_time_sent:.3f}/{self.log_duration:.3f} s of log in {self.wall_time:.3f} s wall ({pace})")
        if self.speed is not None and self.frames_sent:
            s += f"; lag max {self.lag_max * 1e3:.2f} ms, mean {self.lag_mean * 1e3:.3f} ms"
            if self.late_frames:
                s += f", {self.late_frames} frames > 1 ms late"
        if self.backward_jumps:
            s += f"; {self.backward_jumps} backward timestamp steps"
        return s


def relative_times(time_us: np.ndarray) -> tuple[np.ndarray, int]:
    """Log times [us, int64] relative to the first entry, with backward steps counted as zero time.

    Returns (relative times, number of backward steps). Exact integer arithmetic: for a log with
    non-decreasing timestamps this is just ``time_us - time_us[0]``.
    """
    t = np.asarray(time_us).astype(np.int64)
    if len(t) == 0:
        return np.zeros(0, dtype=np.int64), 0
    d = np.diff(t)
    back = int(np.count_nonzero(d < 0))
    rel = np.zeros(len(t), dtype=np.int64)
    np.cumsum(np.maximum(d, 0), out=rel[1:])
    return rel, back


def _selection(contents: TlogContents, sysid: int | None, compid: int | None,
               types: Iterable[str] | str | None, start: float | None, end: float | None,
               rel: np.ndarray) -> np.ndarray:
    idx = contents.select(types, sysid, compid)
    if start is not None or end is not None:
        r = rel[idx]
        m = np.ones(len(idx), dtype=bool)
        if start is not None:
            m &= r >= int(round(start * 1e6))
        if end is not None:
            m &= r <= int(round(end * 1e6))
        idx = idx[m]
    return idx


def _wait_until(pacer: RealTimePacer, due: float, max_sleep: float,
                should_stop: Callable[[], bool] | None) -> float | None:
    """Sleep until simulated (log) time ``due`` is due; the lateness [s] then, None when stopped."""
    rem = pacer.remaining(due)
    while rem > _DUE_EPS:
        pacer.clock.sleep(min(rem, max_sleep))
        if should_stop is not None and rem > max_sleep and should_stop():
            return None
        rem = pacer.remaining(due)
    return -rem if rem < 0.0 else 0.0


def restream(
    contents: TlogContents | str | os.PathLike[str],
    send: Callable[[bytes], None],
    speed: float | None = 1.0,
    clock: Clock | None = None,
    progress: Callable[[float], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    start: float | None = None,
    end: float | None = None,
    *,
    sysid: int | None = None,
    compid: int | None = None,
    types: Iterable[str] | str | None = None,
    max_sleep: float = DEFAULT_MAX_SLEEP_S,
) -> RestreamStats:
    """Send every frame of a tlog (file order) through ``send`` with its recorded timing / ``speed``.

    Args:
        contents: a :func:`read_tlog` result or a tlog path.
        send: called with each frame's raw bytes (one MAVLink frame per call).
        speed: replay speed factor (2.0: twice as fast); None: no pacing at all.
        clock: a :class:`~fxt_offboard.base.clock.Clock`; default a wall clock that spins the last
            ``DEFAULT_SPIN_S`` of every sleep.
        progress: called with the fraction of selected frames sent (0..1), at most once per percent,
            and with 1.0 at the end of a complete replay.
        should_stop: polled before every frame and during sleeps; True ends the replay
            (``stopped=True``).
        start, end: time window [s of log time, relative to the log's first frame], inclusive.
        sysid, compid: only frames from this system / component.
        types: only these message types (names, as :meth:`TlogContents.select`).
        max_sleep: longest single ``clock.sleep`` [s] (should_stop is polled in between).

    Returns:
        :class:`RestreamStats`; on Ctrl-C the stats of the frames sent so far, ``interrupted=True``.

    Raises:
        ValueError: ``speed`` not a positive number (or None), a bad window or ``max_sleep``.
    """
    if speed is not None and not (isinstance(speed, (int, float)) and speed > 0 and math.isfinite(speed)):
        raise ValueError(f"speed must be a positive number or None, got {speed!r}")
    if not (max_sleep > 0 and math.isfinite(max_sleep)):
        raise ValueError(f"max_sleep must be a positive number, got {max_sleep!r}")
    if start is not None and end is not None and end < start:
        raise ValueError(f"empty time window: end {end} < start {start}")
    if not isinstance(contents, TlogContents):
        contents = read_tlog(contents)
    clock = clock if clock is not None else WallClock(spin_s=DEFAULT_SPIN_S)

    rel_all, _ = relative_times(contents.time_us)
    idx = _selection(contents, sysid, compid, types, start, end, rel_all)
    n = len(idx)
    stats = RestreamStats(frames_total=n, speed=None if speed is None else float(speed))
    if n == 0:
        log.info("restream: no frames selected")
        if progress is not None:
            progress(1.0)
        return stats
    # the selection's own relative times (a backward step inside it is zero time)
    rel_us, stats.backward_jumps = relative_times(contents.time_us[idx])
    stats.log_duration = float(rel_us[-1]) * 1e-6
    rel_s = (rel_us.astype(np.float64) * 1e-6).tolist()
    offs = contents.offset[idx].tolist()
    lens = contents.length[idx].tolist()
    data = contents.data
    pacer = RealTimePacer(clock, 0.0 if speed is None else float(speed))
    lag_sum = 0.0
    pct_next = 1
    pacer.anchor(0.0)
    try:
        for i in range(n):
            if should_stop is not None and should_stop():
                stats.stopped = True
                break
            if speed is not None:
                lag = _wait_until(pacer, rel_s[i], max_sleep, should_stop)
                if lag is None:
                    stats.stopped = True
                    break
                lag_sum += lag
                stats.lag_max = max(stats.lag_max, lag)
                if lag > 1e-3:
                    stats.late_frames += 1
            frame = data[offs[i]:offs[i] + lens[i]]
            send(frame)
            stats.frames_sent += 1
            stats.bytes_sent += len(frame)
            stats.log_time_sent = rel_s[i]
            if progress is not None and (i + 1) * 100 >= pct_next * n:
                pct_next = (i + 1) * 100 // n + 1
                progress((i + 1) / n)
    except KeyboardInterrupt:
        stats.interrupted = True
        log.warning("restream interrupted after %d of %d frames", stats.frames_sent, n)
    stats.wall_time = max(0.0, clock.now() - pacer.wall0)
    if speed is not None and stats.frames_sent:
        stats.lag_mean = lag_sum / stats.frames_sent
    return stats


def _to_first_talker(ep: UdpEndpoint) -> Callable[[bytes], None]:
    """A send for a listening endpoint: frames go to whoever talked first (dropped until then)."""
    def send(frame: bytes) -> None:
        if ep.peer is None:
            ep.recv_all()  # adopt the first talker
        ep.send(frame)
    return send


def restream_to_url(
    contents: TlogContents | str | os.PathLike[str],
    url: str,
    speed: float | None = 1.0,
    **kwargs,
) -> RestreamStats:
    """:func:`restream` to a UDP address given as a connection URL (``udpout:HOST:PORT``), socket closed
    afterwards. ``udpin:HOST:PORT`` listens instead and sends to whoever talks first (frames before
    that are dropped, as on a link with nobody listening). ``kwargs`` go to :func:`restream`."""
    ep = endpoint_from_url(url)
    try:
        send: Callable[[bytes], None] = ep.send
        if isinstance(ep, UdpEndpoint) and ep.remote is None:
            send = _to_first_talker(ep)
        return restream(contents, send, speed, **kwargs)
    finally:
        ep.close()
