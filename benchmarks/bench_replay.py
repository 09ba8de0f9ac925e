"""Replay speed (run on demand: ``python3 benchmarks/bench_replay.py [FILE.tlog]``).

Without a file, flies the 100 s paper mission once in lockstep (``fxt run``) to get a log. Then
times, on that log: reading it (``read_tlog``), rebuilding the flight record (``flight_from_tlog``)
and computing the metrics, against the baseline of pymavlink's own reading loop over the same file
(``mavutil.mavlink_connection`` + ``recv_match``) measured in this run.

``--tlog-only``: the tlog writer and reader alone, on synthetic frames (no flight): the cost of one
``TlogWriter.write`` (target: a few us; it runs on the offboard's tick), and indexing 300 k frames
of a mix of HEARTBEAT (MAVLink 1), DEBUG_VECT and ODOMETRY plus one column (target: ~1 M frames
well under 5 s). These were once asserted in tests/unit/mavlink/test_tlog.py; a loaded machine made
them flaky, so they are measured here.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from pymavlink import mavutil

from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog
from fxt_offboard.analysis.metrics import compute_metrics
from fxt_offboard.cli.run import run_both
from fxt_offboard.mavlink.tlog import TlogWriter, read_tlog
from fxt_offboard.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]


def pymavlink_loop(path: Path) -> tuple[float, int]:
    t0 = time.perf_counter()
    conn = mavutil.mavlink_connection(str(path))
    n = 0
    while conn.recv_match() is not None:
        n += 1
    return time.perf_counter() - t0, n


def _synthetic_frames(n: int = 30) -> list[bytes]:
    from pymavlink.dialects.v20 import common as mavlink2

    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    out = []
    for i in range(n):
        if i % 3 == 0:
            out.append(mavlink2.MAVLink_heartbeat_message(2, 12, 129, 0x00060000, 4, 3).pack(gcs, force_mavlink1=True))
        elif i % 3 == 1:
            out.append(mavlink2.MAVLink_debug_vect_message(b"REF_POS", 1000 * i, 0.5 * i, -1.0, 0.0).pack(ap))
        else:
            out.append(mavlink2.MAVLink_odometry_message(
                1000 * i, 1, 12, 1.0, 2.0, -3.0, [1.0, 0.0, 0.0, 0.0], 0.1, 0.2, 0.3, 0.01, 0.02, 0.03,
                [float("nan")] * 21, [float("nan")] * 21, 0, 0, 0).pack(ap))
    return [bytes(f) for f in out]


def tlog_only() -> None:
    import struct

    frames = _synthetic_frames()
    with tempfile.TemporaryDirectory() as d:
        n = 50_000
        with TlogWriter(Path(d) / "w.tlog") as w:
            t0 = time.perf_counter()
            for i in range(n):
                w.write(frames[i % len(frames)])
            per = (time.perf_counter() - t0) / n
    print(f"TlogWriter.write: {per * 1e6:.2f} us per frame ({n} frames)")
    n = 300_000
    ts = struct.Struct(">Q").pack
    t0_us = 1_700_000_000_000_000
    data = b"".join(ts(t0_us + i * 100) + frames[i % len(frames)] for i in range(n))
    t0 = time.perf_counter()
    c = read_tlog(data)
    t1 = time.perf_counter()
    c.arrays("DEBUG_VECT")
    t2 = time.perf_counter()
    print(f"read_tlog: {len(c)} frames indexed in {t1 - t0:.3f} s ({(t1 - t0) / len(c) * 1e6:.2f} us per frame); "
          f"DEBUG_VECT columns in {t2 - t1:.3f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("tlog", nargs="?", type=Path)
    ap.add_argument("--tlog-only", action="store_true", help="only the tlog writer and reader, on synthetic frames")
    args = ap.parse_args()
    if args.tlog_only:
        tlog_only()
        return
    mission = load_mission(ROOT / "missions" / "paper_steps.toml")
    with tempfile.TemporaryDirectory() as d:
        path = args.tlog
        if path is None:
            path = Path(d) / "paper.tlog"
            r = run_both(ROOT / "missions" / "paper_steps.toml", "afxtdobc", "recommended", "motors", path, quiet=True)
            if r.returncode != 0:
                raise SystemExit("the flight failed")
        t0 = time.perf_counter()
        contents = read_tlog(path)
        t1 = time.perf_counter()
        flog = flight_from_tlog(contents)
        t2 = time.perf_counter()
        compute_metrics(flog, mission.metrics)
        t3 = time.perf_counter()
        base, n = pymavlink_loop(path)
        size = path.stat().st_size  # (the flown log lives in the temporary folder: measure it inside)
    total = t3 - t0
    print(f"{path.name}: {size / 1e6:.1f} MB, {contents.stats.frames} frames, {len(flog)} ticks "
          f"({flog.duration:.1f} s of flight)")
    print(f"replay for metrics: read {t1 - t0:.2f} s + flight record {t2 - t1:.2f} s + metrics {t3 - t2:.3f} s "
          f"= {total:.2f} s")
    print(f"baseline pymavlink read loop: {base:.2f} s for {n} messages; replay for metrics is {base / total:.1f}x "
          f"faster than just reading the file with pymavlink")


if __name__ == "__main__":
    main()
