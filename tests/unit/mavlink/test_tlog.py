"""tlog writer and reader: round trips, flush policy, corrupted files, pymavlink agreement, large
logs. (Speed is measured in benchmarks/bench_replay.py, not asserted here: a loaded machine is slow.)"""

from __future__ import annotations

import collections
import random
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fxt_offboard.mavlink.tlog import TlogClosedError, TlogReader, TlogWriter, read_tlog
from fxt_offboard.mavlink.tlog import format as tlog_format
from fxt_offboard.mavlink.tlog import reader as tlog_reader
from fxt_offboard.mavlink.tlog import writer as tlog_writer

REFERENCE_LOG = (Path(__file__).resolve().parents[3].parent / "shared" / "reference-logs"
                 / "arducopter-2013-10-13-165851.tlog")
T0_US = 1_700_000_000_000_000  # 2023-11-14


class FakeClock:
    """A settable wall clock [s since the epoch]."""

    def __init__(self, t: float = 1_700_000_000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def make_frames(n: int = 90) -> list[tuple[bytes, dict]]:
    """Mixed MAVLink 2 (common) and MAVLink 1 frames from two sources, with what they should decode to."""
    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    out = []
    for i in range(n):
        k = i % 3
        if k == 0:
            m = mavlink2.MAVLink_heartbeat_message(2, 12, 129, 0x00060000, 4, 3)
            buf = m.pack(gcs, force_mavlink1=True)  # MAVLink 1 frame
            want = {"type": "HEARTBEAT", "sys": 255, "comp": 190, "v": 1, "fields": {"custom_mode": 0x00060000}}
        elif k == 1:
            m = mavlink2.MAVLink_debug_vect_message(b"REF_POS", 1000 * i, 0.5 * i, -1.0, 0.0)
            buf = m.pack(ap)  # trailing zero (z = 0) is truncated on the wire
            want = {"type": "DEBUG_VECT", "sys": 1, "comp": 1, "v": 2,
                    "fields": {"name": "REF_POS", "time_usec": 1000 * i, "x": 0.5 * i, "y": -1.0, "z": 0.0}}
        else:
            m = mavlink2.MAVLink_odometry_message(1000 * i, 1, 12, 1.0, 2.0, -3.0, [1.0, 0.0, 0.0, 0.0],
                                                 0.1, 0.2, 0.3, 0.01, 0.02, 0.03, [float("nan")] * 21,
                                                 [float("nan")] * 21, 0, 0, 0)
            buf = m.pack(ap)
            want = {"type": "ODOMETRY", "sys": 1, "comp": 1, "v": 2,
                    "fields": {"time_usec": 1000 * i, "x": 1.0, "y": 2.0, "z": -3.0}}
        out.append((bytes(buf), want))
    return out


def entries(frames: list[tuple[bytes, dict]], t0: int = T0_US, step: int = 10_000) -> list[bytes]:
    return [struct.pack(">Q", t0 + i * step) + f for i, (f, _) in enumerate(frames)]


def assert_accounting(c) -> None:
    kept = int(c.length.sum()) + 8 * len(c)
    assert kept + c.stats.bytes_skipped + c.stats.truncated_tail == c.stats.bytes_total


# ------------------------------------------------------------------------------------ writer


def test_round_trip_mixed_versions(tmp_path: Path) -> None:
    frames = make_frames()
    path = tmp_path / "mixed.tlog"
    with TlogWriter(path, background=False) as w:
        for i, (f, _) in enumerate(frames):
            w.write(f, T0_US + i * 10_000)
    c = read_tlog(path)
    assert len(c) == len(frames)
    assert c.stats.clean and c.stats.frames_ok == len(frames)
    assert c.stats.frames_v1 == 30 and c.stats.frames_v2 == 60
    assert c.counts() == {"HEARTBEAT": 30, "DEBUG_VECT": 30, "ODOMETRY": 30}
    np.testing.assert_array_equal(c.time_us, T0_US + 10_000 * np.arange(len(frames), dtype=np.uint64))
    msgs = c.messages
    assert len(msgs) == len(frames)
    for i, (msg, (raw, want)) in enumerate(zip(msgs, frames)):
        assert msg.get_type() == want["type"]
        assert msg.get_srcSystem() == want["sys"] and msg.get_srcComponent() == want["comp"]
        assert c.version[i] == want["v"]
        assert msg._timestamp == pytest.approx((T0_US + i * 10_000) * 1e-6, abs=1e-6)
        assert bytes(msg.get_msgbuf()) == raw
        for k, v in want["fields"].items():
            assert getattr(msg, k) == v


def test_write_msg_and_clock_timestamps(tmp_path: Path) -> None:
    clock = FakeClock(1_700_000_123.25)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    path = tmp_path / "msg.tlog"
    with TlogWriter(path, clock=clock, background=False) as w:
        for i in range(5):
            m = mavlink2.MAVLink_statustext_message(6, f"fxt meta k{i}=v".encode())
            m.pack(mav)
            w.write_msg(m)
            clock.t += 0.001
        with pytest.raises(ValueError, match="pack it"):
            w.write_msg(mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3))  # never packed
        with pytest.raises(ValueError, match="not a MAVLink frame"):
            w.write(b"\x00\x01\x02")
    c = read_tlog(path, types={"STATUSTEXT"})
    assert [m.text for m in c.messages] == [f"fxt meta k{i}=v" for i in range(5)]
    for i, m in enumerate(c.messages):
        assert m._timestamp == pytest.approx(1_700_000_123.25 + 0.001 * i, abs=2e-6)


def test_flush_policy_fake_clock(tmp_path: Path) -> None:
    clock = FakeClock()
    frame = make_frames(2)[1][0]
    path = tmp_path / "flush.tlog"
    w = TlogWriter(path, flush_interval_s=0.5, clock=clock, background=False)
    w.write(frame)
    clock.t += 0.3
    w.write(frame)
    assert path.stat().st_size == 0 and w.pending == 2  # buffered in memory, not yet due
    clock.t += 0.25  # 0.55 s since the writer started: due
    w.write(frame)
    assert w.pending == 0
    assert len(read_tlog(path)) == 3
    clock.t += 0.1
    w.write(frame)
    assert len(read_tlog(path)) == 3  # next flush not due yet
    w.close()
    assert len(read_tlog(path)) == 4  # close flushes
    assert w.closed


def test_flush_policy_explicit_timestamps_checks_clock_every_n(tmp_path: Path) -> None:
    clock = FakeClock()
    frame = make_frames(2)[1][0]
    path = tmp_path / "flush_n.tlog"
    w = TlogWriter(path, flush_interval_s=0.5, clock=clock, background=False, check_every=8)
    clock.t += 10.0  # long overdue, but the clock is only looked at every 8th write
    for i in range(7):
        w.write(frame, T0_US + i)
    assert path.stat().st_size == 0
    w.write(frame, T0_US + 7)
    assert w.pending == 0 and len(read_tlog(path)) == 8
    w.flush()
    w.close()


def test_idle_flusher_logic_without_sleeping(tmp_path: Path) -> None:
    """The background loop flushes pending entries on each wake-up and ends when asked to."""
    import weakref

    class TwoTicks:
        def __init__(self) -> None:
            self.calls = 0

        def wait(self, _timeout: float) -> bool:
            self.calls += 1
            return self.calls > 2  # two wake-ups, then stop

    frame = make_frames(2)[1][0]
    path = tmp_path / "idle.tlog"
    w = TlogWriter(path, clock=FakeClock(), background=False)
    w.write(frame)
    assert path.stat().st_size == 0
    tlog_writer._idle_flusher(weakref.ref(w), TwoTicks(), 0.5)  # type: ignore[arg-type]  # a stand-in event
    assert len(read_tlog(path)) == 1
    w.close()


def test_closed_writer_raises(tmp_path: Path) -> None:
    frame = make_frames(2)[1][0]
    w = TlogWriter(tmp_path / "c.tlog")
    w.write(frame)
    w.close()
    w.close()  # idempotent
    with pytest.raises(TlogClosedError, match="closed"):
        w.write(frame)
    with TlogWriter(tmp_path / "d.tlog") as w2:
        w2.write(frame, T0_US)
    with pytest.raises(TlogClosedError):
        w2.write(frame, T0_US)
    assert len(read_tlog(tmp_path / "c.tlog")) == 1
    with pytest.raises(ValueError):
        TlogWriter(tmp_path / "e.tlog", flush_interval_s=0)


def test_append_mode(tmp_path: Path) -> None:
    frame = make_frames(2)[1][0]
    path = tmp_path / "a.tlog"
    with TlogWriter(path, background=False) as w:
        w.write(frame, T0_US)
    with TlogWriter(path, background=False, append=True) as w:
        w.write(frame, T0_US + 1)
    assert read_tlog(path).time_us.tolist() == [T0_US, T0_US + 1]


def test_many_writes_are_all_kept(tmp_path: Path) -> None:
    # (write()'s cost, ~1.5 us, is for benchmarks/bench_replay.py --tlog-only)
    frame = make_frames(2)[1][0]
    n = 50_000
    with TlogWriter(tmp_path / "many.tlog") as w:
        for _ in range(n):
            w.write(frame)
    c = read_tlog(tmp_path / "many.tlog")
    assert len(c) == n and c.stats.clean
    assert np.all(np.diff(c.time_us.astype(np.int64)) >= 0)


# ------------------------------------------------------------------------------- corruption


def test_truncated_mid_frame_every_cut() -> None:
    ents = entries(make_frames(12))
    data = b"".join(ents)
    last = len(ents[-1])
    for cut in range(1, last):
        c = read_tlog(data[:-cut])
        assert len(c) == len(ents) - 1
        assert c.stats.truncated_tail == last - cut
        assert c.stats.bytes_skipped == 0
        assert_accounting(c)


def test_random_bytes_between_entries() -> None:
    frames = make_frames(150)
    ents = entries(frames)
    rnd = random.Random(7)
    for _trial in range(40):
        parts, inserted = [], 0
        for j, e in enumerate(ents):
            parts.append(e)
            if j < len(ents) - 1 and rnd.random() < 0.15:
                g = bytearray(rnd.randrange(256) for _ in range(rnd.randrange(1, 200)))
                if len(g) > 9 and rnd.random() < 0.5:
                    g[8] = rnd.choice((0xFD, 0xFE))  # looks like an entry at first sight
                parts.append(bytes(g))
                inserted += len(g)
        c = read_tlog(b"".join(parts))
        assert len(c) == len(frames)
        assert c.stats.frames_ok == len(frames)
        assert c.stats.bytes_skipped == inserted
        assert c.counts() == {"HEARTBEAT": 50, "DEBUG_VECT": 50, "ODOMETRY": 50}
        np.testing.assert_array_equal(c.time_us, T0_US + 10_000 * np.arange(len(frames), dtype=np.uint64))
        assert_accounting(c)


def test_corrupt_payload_counts_bad_crc() -> None:
    ents = entries(make_frames(30))
    bad = bytearray(ents[10])
    bad[8 + 10 + 2] ^= 0xFF  # a payload byte of a MAVLink 2 frame (entry 10 is DEBUG_VECT)
    data = b"".join(ents[:10]) + bytes(bad) + b"".join(ents[11:])
    c = read_tlog(data)
    assert len(c) == 29 and c.stats.bad_crc == 1 and c.stats.bytes_skipped == len(bad)
    assert_accounting(c)


def test_zero_length_file(tmp_path: Path) -> None:
    p = tmp_path / "empty.tlog"
    p.write_bytes(b"")
    c = read_tlog(p)
    assert len(c) == 0 and c.stats.bytes_total == 0 and c.messages == []
    assert c.counts() == {}
    assert len(c.arrays("ODOMETRY")["x"]) == 0


def _png_bytes() -> bytes:
    import zlib

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    raw = bytes(random.Random(3).randrange(256) for _ in range(64 * 3 * 64 + 64))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 64, 64, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


@pytest.mark.parametrize("kind", ["png", "text", "random"])
def test_wrong_file_type(tmp_path: Path, kind: str) -> None:
    if kind == "png":
        data = _png_bytes()
    elif kind == "text":
        data = ("Not a tlog at all.\n" * 500).encode()
    else:
        data = np.random.default_rng(5).integers(0, 256, 200_000, dtype=np.uint8).tobytes()
    p = tmp_path / f"x.{kind}"
    p.write_bytes(data)
    c = read_tlog(p)
    assert len(c) == 0
    assert c.stats.bytes_skipped + c.stats.truncated_tail == len(data)


def test_tlog_after_garbage_prefix() -> None:
    ents = entries(make_frames(30))
    junk = _png_bytes()[:700]
    c = read_tlog(junk + b"".join(ents))
    assert len(c) == 30 and c.stats.bytes_skipped == len(junk)


def test_unknown_ids_and_signed_frames_kept() -> None:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    mav.signing.secret_key = b"\x42" * 32
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = 1
    signed = bytes(mavlink2.MAVLink_debug_vect_message(b"THRUST", 5, 1.0, 2.0, 1.0).pack(mav))
    assert signed[2] & 0x01 and len(signed) == 12 + signed[1] + 13
    payload = b"\x07\x08\x09"
    unknown = bytes([0xFD, len(payload), 0, 0, 0, 1, 1]) + (60123).to_bytes(3, "little") + payload + b"\x00\x00"
    plain = make_frames(3)
    frames = [plain[0][0], signed, unknown, plain[1][0], unknown, plain[2][0], unknown]
    data = b"".join(struct.pack(">Q", T0_US + i) + f for i, f in enumerate(frames))
    c = read_tlog(data)
    assert len(c) == 7
    assert c.stats.unknown_ids == 3 and c.stats.frames_ok == 4 and c.stats.signed == 1
    assert c.counts()["UNKNOWN_60123"] == 3
    dv = c.arrays("DEBUG_VECT")
    assert dv["name"].tolist() == [b"THRUST", b"REF_POS"]
    msgs = c.messages
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "DEBUG_VECT", "UNKNOWN_60123", "DEBUG_VECT",
                                            "UNKNOWN_60123", "ODOMETRY", "UNKNOWN_60123"]


def test_never_raises_on_fuzz() -> None:
    ents = entries(make_frames(40))
    data = bytearray(b"".join(ents))
    rnd = random.Random(11)
    for _ in range(60):
        d = bytearray(data)
        for _ in range(rnd.randrange(1, 20)):
            d[rnd.randrange(len(d))] = rnd.randrange(256)
        cut = rnd.randrange(len(d) // 2, len(d) + 1)
        c = read_tlog(bytes(d[:cut]))
        assert_accounting(c)
        _ = c.messages  # decoding what was kept never raises either


# ----------------------------------------------------------------------------- decoding paths


def test_arrays_match_pymavlink_decode() -> None:
    c = read_tlog(b"".join(entries(make_frames(60))))
    for typ in ("DEBUG_VECT", "ODOMETRY", "HEARTBEAT"):
        arr = c.arrays(typ)
        msgs = list(c.iter_messages(typ))
        assert len(arr["_index"]) == len(msgs) == 20
        for name in msgs[0].get_fieldnames():
            got = arr[name]
            for j, m in enumerate(msgs):
                want = getattr(m, name)
                if isinstance(want, str):
                    assert got[j].decode() == want
                else:
                    np.testing.assert_array_equal(np.asarray(got[j], dtype=float), np.asarray(want, dtype=float))
        np.testing.assert_array_equal(arr["_time_us"], c.time_us[arr["_index"]])
    od = c.arrays("ODOMETRY", sysid=1, compid=1)
    assert od["q"].shape == (20, 4) and od["pose_covariance"].shape == (20, 21)
    assert len(c.arrays("ODOMETRY", sysid=9)["x"]) == 0
    with pytest.raises(ValueError):
        c.arrays("NOT_A_MESSAGE")


def test_numpy_crc_fallback_matches_fastcrc() -> None:
    data = b"".join(entries(make_frames(30)))
    buf = np.frombuffer(data, dtype=np.uint8)
    c = read_tlog(data)
    start = c.offset + 1
    end = c.offset + c.header_len + c.payload_len
    a = tlog_reader._crc_batch(data, buf, start, end, use_fastcrc=False)
    if tlog_format._CRC_FN is not None:
        b = tlog_reader._crc_batch(data, buf, start, end, use_fastcrc=True)
        np.testing.assert_array_equal(a, b)
    # with CRC_EXTRA appended the result is the frame's checksum
    extra = np.array([mavlink2.mavlink_map[int(i)].crc_extra for i in c.msgid])
    crc = (a >> 8) ^ tlog_format._CRC_T[(a ^ extra) & 0xFF].astype(np.int64)
    rx = buf[end].astype(np.int64) | (buf[end + 1].astype(np.int64) << 8)
    np.testing.assert_array_equal(crc, rx)


def test_reader_types_filter_and_iteration() -> None:
    data = b"".join(entries(make_frames(30)))
    c = read_tlog(data, types={"ODOMETRY"})
    assert len(c) == 30  # everything is indexed
    assert {m.get_type() for m in c.messages} == {"ODOMETRY"} and len(c.messages) == 10
    assert [m.get_type() for m in TlogReader(data, types="HEARTBEAT")] == ["HEARTBEAT"] * 10
    with pytest.raises(ValueError, match="unknown MAVLink message type"):
        read_tlog(data, types={"ODOMETRYY"})
    assert len(c.select("ODOMETRY", sysid=1, compid=1)) == 10
    assert len(c.select(["HEARTBEAT", "DEBUG_VECT"], compid=190)) == 10


# ------------------------------------------------------------------------ pymavlink agreement


@pytest.mark.skipif(not REFERENCE_LOG.exists(), reason="shared reference logs not available")
def test_reference_arducopter_log_agrees_with_pymavlink() -> None:
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(REFERENCE_LOG))
    want: collections.Counter[str] = collections.Counter()
    stamps = []
    while True:
        m = conn.recv_match()
        if m is None:
            break
        if m.get_type() == "BAD_DATA":
            continue
        want[m.get_type()] += 1
        if len(stamps) < 500:
            stamps.append((m.get_type(), m._timestamp, m.get_srcSystem(), m.get_srcComponent()))
    conn.close()

    c = read_tlog(REFERENCE_LOG)
    assert c.counts() == dict(want)
    assert c.stats.frames_v1 == sum(want.values()) and c.stats.clean
    got = [(m.get_type(), m._timestamp, m.get_srcSystem(), m.get_srcComponent()) for m in c.messages[:500]]
    assert got == stamps
    att = c.arrays("ATTITUDE")
    msgs = list(c.iter_messages("ATTITUDE"))
    np.testing.assert_array_equal(att["roll"], np.array([m.roll for m in msgs], dtype=np.float32))


# ----------------------------------------------------------------------------------- large logs


def test_large_log_indexes_every_frame() -> None:
    """300 k frames of a realistic mix are all indexed, and a column of one type has every row.
    (Indexing speed, ~1 M frames well under 5 s, is for benchmarks/bench_replay.py --tlog-only.)"""
    frames = [f for f, _ in make_frames(30)]
    n = 300_000
    reps = n // len(frames)
    ts = struct.Struct(">Q").pack
    data = b"".join(ts(T0_US + i * 100) + frames[i % len(frames)] for i in range(reps * len(frames)))
    c = read_tlog(data)
    assert len(c) == reps * len(frames) and c.stats.clean
    assert c.time_us[0] == T0_US and c.time_us[-1] == T0_US + (len(c) - 1) * 100
    dv = c.arrays("DEBUG_VECT")
    assert len(dv["x"]) == n // 3
