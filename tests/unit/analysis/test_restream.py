"""Re-sending a tlog with its recorded timing (fxt_offboard.analysis.restream).

Timing is checked against a fake clock that records every sleep request (no wall-clock sleeps);
the end-to-end test over real UDP is tests/integration/test_restream_udp.py.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fxt_offboard.analysis import restream as restream_mod
from fxt_offboard.analysis.restream import relative_times, restream, restream_to_url
from fxt_offboard.mavlink.tlog import TlogContents, TlogWriter, read_tlog

T0_US = 1_700_000_000_000_000  # first entry [us since the epoch]


class FakeClock:
    """Time moves only by sleeping; every request is recorded. ``overshoot`` oversleeps each call."""

    def __init__(self, t: float = 1000.0, overshoot: float = 0.0) -> None:
        self.t = t
        self.t_start = t
        self.overshoot = overshoot
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.t += s + self.overshoot


class Recorder:
    """A ``send`` that notes (clock time, frame) of every call."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.sent: list[tuple[float, bytes]] = []

    def __call__(self, frame: bytes) -> None:
        self.sent.append((self.clock.now(), frame))

    @property
    def times(self) -> np.ndarray:
        return np.array([t for t, _ in self.sent])


def _encoder(sysid: int, compid: int) -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def _frame(mav: mavlink2.MAVLink, k: int) -> bytes:
    if k % 3 == 0:
        msg = mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, 0, 0, 0)
    else:
        msg = mav.attitude_encode(k, 0.01 * k, -0.02 * k, 0.5, 0.0, 0.0, 0.0)
    return bytes(msg.pack(mav))


def write_log(path: Path, times_s: list[float], sources: list[tuple[int, int]] | None = None) -> TlogContents:
    """A tlog with one frame per time [s after T0] (round-robin over ``sources``)."""
    sources = sources or [(1, 1)]
    encs = {s: _encoder(*s) for s in sources}
    with TlogWriter(path, background=False) as w:
        for k, t in enumerate(times_s):
            w.write(_frame(encs[sources[k % len(sources)]], k), T0_US + int(round(t * 1e6)))
    contents = read_tlog(path)
    assert len(contents) == len(times_s) and contents.stats.clean
    return contents


@pytest.fixture
def jittery(tmp_path: Path) -> TlogContents:
    """60 frames over ~1.2 s from two sources, irregular gaps (some frames share a timestamp)."""
    rng = np.random.default_rng(7)
    gaps = rng.choice([0.0, 0.004, 0.013, 0.02, 0.05], size=59)
    times = np.concatenate([[0.0], np.cumsum(gaps)]).tolist()
    return write_log(tmp_path / "jittery.tlog", times, [(1, 1), (255, 190)])


def _rel(contents: TlogContents, idx=None) -> np.ndarray:
    t = contents.time_us.astype(np.int64)
    if idx is not None:
        t = t[idx]
    return (t - t[0]) * 1e-6


# ------------------------------------------------------------------------------------ timing


def test_paced_frames_leave_at_their_due_times(jittery: TlogContents) -> None:
    # Given a log with irregular gaps and a fake clock
    clock = FakeClock()
    rec = Recorder(clock)
    # When it is replayed at twice the recorded speed
    stats = restream(jittery, rec, speed=2.0, clock=clock)
    # Then every frame goes out, unchanged and in file order, at start + (log time) / 2
    assert [f for _, f in rec.sent] == [jittery.frame(i) for i in range(len(jittery))]
    np.testing.assert_allclose(rec.times - clock.t_start, _rel(jittery) / 2.0, rtol=0, atol=1e-9)
    # and the clock was asked to sleep only for real gaps (frames sharing a timestamp go back to back)
    assert len(clock.sleeps) == np.count_nonzero(np.diff(jittery.time_us.astype(np.int64)) > 0)
    assert all(s > 0 for s in clock.sleeps)
    assert stats.completed and stats.frames_sent == stats.frames_total == stats.frames == len(jittery)
    assert stats.bytes_sent == stats.bytes == sum(len(jittery.frame(i)) for i in range(len(jittery)))
    assert stats.log_duration == pytest.approx(_rel(jittery)[-1])
    assert stats.wall_time == pytest.approx(stats.log_duration / 2.0)
    assert stats.lag_max == pytest.approx(0.0, abs=1e-9) and stats.late_frames == 0


def test_schedule_is_anchored_at_the_start_so_oversleeping_does_not_accumulate(jittery: TlogContents) -> None:
    # Given a clock that oversleeps every request by 6 ms (a coarse OS timer; the log has 4 ms gaps)
    clock = FakeClock(overshoot=0.006)
    rec = Recorder(clock)
    # When the log is replayed at speed 1
    stats = restream(jittery, rec, speed=1.0, clock=clock)
    # Then no frame is later than one overshoot, however many sleeps came before it (no drift) ...
    late = rec.times - clock.t_start - _rel(jittery)
    assert len(clock.sleeps) > 30
    assert late.min() >= -1e-9
    assert late.max() <= 0.006 + 1e-9
    # ... the lateness is reported ...
    assert stats.lag_max == pytest.approx(late.max(), abs=1e-9)
    assert stats.late_frames == int(np.count_nonzero(late > 1e-3 + 1e-12))
    # ... and a frame due while the clock overslept leaves without a sleep request of its own
    assert len(clock.sleeps) < np.count_nonzero(np.diff(jittery.time_us.astype(np.int64)) > 0)


def test_a_slow_send_delays_only_the_frames_behind_it(jittery: TlogContents) -> None:
    # Given a send that takes 100 ms once (the 10th frame)
    clock = FakeClock()
    rec = Recorder(clock)

    def slow_send(frame: bytes) -> None:
        rec(frame)
        if len(rec.sent) == 10:
            clock.t += 0.1

    # When the log is replayed
    stats = restream(jittery, slow_send, speed=1.0, clock=clock)
    # Then the frames due during the stall go out at once, and later ones at their own time again
    due = clock.t_start + _rel(jittery)
    late = rec.times - due
    stall_end = rec.times[9] + 0.1
    after = due >= stall_end
    during = (due < stall_end) & (np.arange(len(due)) > 9)
    assert after.sum() > 10 and during.sum() >= 1
    np.testing.assert_allclose(late[after], 0.0, atol=1e-9)
    np.testing.assert_allclose(rec.times[during], stall_end, atol=1e-9)
    assert stats.lag_max == pytest.approx(stall_end - due[10])


def test_speed_none_sends_everything_without_sleeping(jittery: TlogContents) -> None:
    clock = FakeClock()
    rec = Recorder(clock)
    stats = restream(jittery, rec, speed=None, clock=clock)
    assert clock.sleeps == []
    assert len(rec.sent) == len(jittery) and stats.completed
    assert stats.speed is None and stats.lag_max == 0.0


def test_backward_timestamp_counts_as_no_time(tmp_path: Path) -> None:
    # Given a log whose clock steps back by 5 s after 0.3 s
    contents = write_log(tmp_path / "back.tlog", [0.0, 0.1, 0.3, -4.7, -4.6, -4.5])
    clock = FakeClock()
    rec = Recorder(clock)
    # When replayed
    stats = restream(contents, rec, speed=1.0, clock=clock)
    # Then the stepped-back frame follows at once and the timing resumes from it
    np.testing.assert_allclose(rec.times - clock.t_start, [0.0, 0.1, 0.3, 0.3, 0.4, 0.5], atol=1e-9)
    assert stats.backward_jumps == 1 and stats.log_duration == pytest.approx(0.5)
    rel, back = relative_times(contents.time_us)
    assert back == 1 and rel.tolist() == [0, 100_000, 300_000, 300_000, 400_000, 500_000]


# ------------------------------------------------------------------------------------ selection


def test_source_and_window_filters(jittery: TlogContents) -> None:
    # Given the two-source log, When only sysid 1 / compid 1 within [0.3, 0.9] s is replayed at speed 1
    clock = FakeClock()
    rec = Recorder(clock)
    stats = restream(jittery, rec, speed=1.0, clock=clock, sysid=1, compid=1, start=0.3, end=0.9)
    # Then exactly those frames go out
    rel = _rel(jittery)
    want = np.flatnonzero((jittery.sysid == 1) & (jittery.compid == 1) & (rel >= 0.3 - 1e-9) & (rel <= 0.9 + 1e-9))
    assert 5 < len(want) < len(jittery) // 2
    assert [f for _, f in rec.sent] == [jittery.frame(i) for i in want.tolist()]
    # and the first one at once, the others relative to it
    np.testing.assert_allclose(rec.times - clock.t_start, rel[want] - rel[want[0]], atol=1e-9)
    assert stats.frames_total == len(want) and stats.completed


def test_type_filter_and_empty_selection(jittery: TlogContents) -> None:
    clock = FakeClock()
    rec = Recorder(clock)
    stats = restream(jittery, rec, speed=None, clock=clock, types="HEARTBEAT")
    assert len(rec.sent) == len(jittery.select("HEARTBEAT")) > 0
    assert all(mavlink2.MAVLink(None).parse_char(f).get_type() == "HEARTBEAT" for _, f in rec.sent)
    assert stats.completed
    # nothing in the window: nothing sent, no error, progress still reaches 1
    seen: list[float] = []
    stats = restream(jittery, rec, speed=1.0, clock=clock, start=100.0, progress=seen.append)
    assert stats.frames_total == 0 and stats.frames_sent == 0 and seen == [1.0]


# ------------------------------------------------------------------------------------ control


def test_ctrl_c_in_send_returns_stats_of_what_was_sent(jittery: TlogContents) -> None:
    # Given a send that is interrupted (Ctrl-C) on the 6th frame
    clock = FakeClock()
    rec = Recorder(clock)

    def send(frame: bytes) -> None:
        if len(rec.sent) == 5:
            raise KeyboardInterrupt
        rec(frame)

    # When replayed, Then restream returns normally and says how far it got
    stats = restream(jittery, send, speed=1.0, clock=clock)
    assert stats.interrupted and not stats.completed
    assert stats.frames_sent == 5 and stats.bytes_sent == sum(len(f) for _, f in rec.sent)
    assert stats.log_time_sent == pytest.approx(_rel(jittery)[4])
    assert "interrupted" in stats.format()


def test_ctrl_c_while_sleeping_is_clean_too(jittery: TlogContents) -> None:
    class InterruptingClock(FakeClock):
        def sleep(self, s: float) -> None:
            if len(self.sleeps) == 3:
                raise KeyboardInterrupt
            super().sleep(s)

    clock = InterruptingClock()
    rec = Recorder(clock)
    stats = restream(jittery, rec, speed=1.0, clock=clock)
    assert stats.interrupted and 0 < stats.frames_sent == len(rec.sent) < len(jittery)


def test_should_stop_is_polled_during_long_gaps(tmp_path: Path) -> None:
    # Given a log with a 60 s silence, and a stop request once 2 s have passed
    contents = write_log(tmp_path / "gap.tlog", [0.0, 0.01, 60.0, 60.01])
    clock = FakeClock()
    rec = Recorder(clock)
    stats = restream(contents, rec, speed=1.0, clock=clock, should_stop=lambda: clock.t - clock.t_start >= 2.0,
                     max_sleep=0.25)
    # Then the replay stops within one sleep slice of the request, without sending the late frames
    assert stats.stopped and not stats.interrupted and not stats.completed
    assert stats.frames_sent == 2
    assert max(clock.sleeps) <= 0.25 + 1e-12
    assert 2.0 <= clock.t - clock.t_start <= 2.25 + 1e-9


def test_progress_is_monotonic_and_ends_at_one(jittery: TlogContents) -> None:
    seen: list[float] = []
    restream(jittery, Recorder(FakeClock()), speed=None, clock=FakeClock(), progress=seen.append)
    assert seen and seen[-1] == 1.0
    assert all(b > a for a, b in itertools.pairwise(seen))
    assert len(seen) <= 101


@pytest.mark.parametrize("speed", [0, -1.0, math.nan, math.inf, "fast"])
def test_invalid_speed_is_refused(jittery: TlogContents, speed) -> None:
    with pytest.raises(ValueError, match="speed"):
        restream(jittery, lambda f: None, speed=speed, clock=FakeClock())


def test_restream_reads_a_path_and_rejects_an_empty_window(jittery: TlogContents) -> None:
    rec = Recorder(FakeClock())
    stats = restream(jittery.path, rec, speed=None)
    assert stats.frames_sent == len(jittery)
    with pytest.raises(ValueError, match="window"):
        restream(jittery, rec, start=2.0, end=1.0)


def test_restream_to_url_closes_its_socket(jittery: TlogContents, monkeypatch: pytest.MonkeyPatch) -> None:
    # Given an endpoint whose send fails hard on the third frame
    class Ep:
        remote = ("127.0.0.1", 9)
        peer = None
        closed = False
        n = 0

        def send(self, frame: bytes) -> None:
            Ep.n += 1
            if Ep.n == 3:
                raise RuntimeError("boom")

        def close(self) -> None:
            Ep.closed = True

    urls: list[str] = []
    monkeypatch.setattr(restream_mod, "endpoint_from_url", lambda url: urls.append(url) or Ep())
    # When restreaming to it, Then the error propagates and the socket is closed all the same
    with pytest.raises(RuntimeError, match="boom"):
        restream_to_url(jittery, "udpout:127.0.0.1:9", speed=None)
    assert urls == ["udpout:127.0.0.1:9"] and Ep.closed
