"""Generic tlog inspection (fxt_offboard.analysis.replay): summary, text report, CSV export, plots.

Checked against pymavlink itself on a real ArduCopter tlog (MAVLink 1), on a synthetic PX4-style
tlog (MAVLink 2) with known modes, arming and a link gap, and on damaged files.
"""

from __future__ import annotations

import collections
import csv
import json
import math
import random
import re
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pymavlink
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fxt_offboard.analysis import replay, replay_csv, replay_plots
from fxt_offboard.mavlink.layouts import META_PREFIX
from fxt_offboard.mavlink.tlog import read_tlog

REFERENCE_LOG = (Path(__file__).resolve().parents[3].parent / "shared" / "reference-logs"
                 / "arducopter-2013-10-13-165851.tlog")
needs_reference = pytest.mark.skipif(not REFERENCE_LOG.is_file(), reason="shared reference logs not available")

T0_US = 1_700_000_000_000_000  # 2023-11-14T22:13:20Z
PX4_OFFBOARD = 0x00060000
PX4_AUTO_LAND = 0x06040000
ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------------------ helpers


def pymavlink_counts(path: Path) -> collections.Counter:
    """Message counts the way pymavlink's own tools see them (BAD_DATA excluded)."""
    conn = mavutil.mavlink_connection(str(path))
    counts: collections.Counter = collections.Counter()
    try:
        while True:
            msg = conn.recv_match()
            if msg is None:
                break
            if msg.get_type() != "BAD_DATA":
                counts[msg.get_type()] += 1
    finally:
        conn.close()
    return counts


def mavlogdump_command() -> list[str] | None:
    script = Path(pymavlink.__file__).resolve().parent / "tools" / "mavlogdump.py"
    if script.is_file():
        return [sys.executable, str(script)]
    exe = shutil.which("mavlogdump.py")
    return [exe] if exe else None


def png_ok(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG_MAGIC


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def px4_log(path: Path) -> dict:
    """A PX4-style flight, MAVLink 2, 12 s, written entry by entry with pymavlink.

    Autopilot 1/1 (QUADROTOR, PX4): HEARTBEAT 1 Hz, ATTITUDE + LOCAL_POSITION_NED 20 Hz,
    ACTUATOR_OUTPUT_STATUS 10 Hz. Modes: OFFBOARD disarmed at 0 s, armed at 2 s, AUTO.LAND at 8 s,
    disarmed at 10 s. The autopilot is silent from 5.0 s to 8.0 s (a 3 s link gap). A GCS 255/190
    sends HEARTBEATs throughout; the offboard 1/191 sends SET_ATTITUDE_TARGET and the fxt meta texts.
    """
    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    ob = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    entries: list[tuple[int, bytes]] = []

    def add(t_s: float, mav, msg) -> None:
        entries.append((T0_US + int(round(t_s * 1e6)), bytes(msg.pack(mav))))

    for text in (f"{META_PREFIX}controller=afxtdobc", f"{META_PREFIX}mission=hover, quoted \"x\""):
        add(0.0, ob, mavlink2.MAVLink_statustext_message(6, text.encode()[:50]))
    for k in range(241):  # 20 Hz grid, 0 .. 12 s
        t = k / 20
        silent = 5.0 < t < 8.0
        if k % 20 == 0:
            add(t, gcs, mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                                          0, 0, 0, 3))
            if not silent:
                sec = k // 20
                custom = PX4_OFFBOARD if sec < 8 else PX4_AUTO_LAND
                armed = 2 <= sec < 10
                base = CUSTOM | (ARMED if armed else 0) | (0x1C if custom == PX4_AUTO_LAND else 0)
                add(t, ap, mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4,
                                                             base, custom, 4 if armed else 3, 3))
        if silent:
            continue
        add(t, ap, mavlink2.MAVLink_attitude_message(int(t * 1000), 0.1 * math.sin(t), -0.05, 1.0 + 0.01 * k,
                                                    0.0, 0.0, 0.0))
        add(t, ap, mavlink2.MAVLink_local_position_ned_message(int(t * 1000), 0.1 * t, -0.2 * t, -1.0 - 0.01 * k,
                                                              0.0, 0.0, 0.0))
        add(t, ob, mavlink2.MAVLink_set_attitude_target_message(int(t * 1000), 1, 1, 0, [1.0, 0.0, 0.0, 0.0],
                                                               0.1, -0.2, 0.3, 0.6))
        if k % 2 == 0:
            act = [600.0 + k, 610.0, 620.0, 630.0] + [0.0] * 28
            add(t, ap, mavlink2.MAVLink_actuator_output_status_message(int(t * 1e6), 4, act))
    entries.sort(key=lambda e: e[0])
    path.write_bytes(b"".join(struct.pack(">Q", t) + f for t, f in entries))
    return {"frames": len(entries)}


def check_robust(c, tmp_path: Path, plots: bool = True) -> dict:
    """Every entry point works on ``c``; returns the summary."""
    s = replay.summarize(c)
    json.dumps(s, allow_nan=False)
    text = replay.format_summary(s)
    assert "Messages (by count)" in text and "Link gaps" in text
    for p in replay_csv.export_csv(c, tmp_path / "csv"):
        assert p.read_text(encoding="utf-8").startswith("timestamp,sysid,compid")
    if plots:
        assert all(png_ok(p) for p in replay_plots.write_generic_plots(c, tmp_path / "png"))
    return s


# ------------------------------------------------------------------------------ reference log


@pytest.fixture(scope="module")
def reference():
    if not REFERENCE_LOG.is_file():
        pytest.skip("shared reference logs not available")
    t = time.perf_counter()
    c = read_tlog(REFERENCE_LOG)
    t_read = time.perf_counter() - t
    t = time.perf_counter()
    s = replay.summarize(c)
    t_sum = time.perf_counter() - t
    print(f"reference log: read {t_read * 1e3:.1f} ms, summarize {t_sum * 1e3:.1f} ms")
    return c, s


@needs_reference
def test_reference_counts_match_pymavlink(reference) -> None:
    # Given the real ArduCopter tlog and pymavlink's own receive loop over it
    _c, s = reference
    want = pymavlink_counts(REFERENCE_LOG)
    # When the summary counts messages
    got = {m["type"]: m["count"] for m in s["messages"]}
    # Then every type has exactly pymavlink's count, the file is clean and MAVLink 1 only
    assert got == dict(want)
    assert sum(got.values()) == s["frames"] == 16187
    assert s["reader"]["clean"] and s["reader"]["bytes_skipped"] == 0
    assert s["mavlink_versions"] == [1]
    assert [m["type"] for m in s["messages"]][:2] == ["ATTITUDE", "VFR_HUD"]  # sorted by count
    att = next(m for m in s["messages"] if m["type"] == "ATTITUDE")
    assert att["rate_hz"] == pytest.approx(att["count"] / s["duration_s"])
    assert not s["is_fxt"]


@pytest.mark.third_party
@pytest.mark.slow
@needs_reference
def test_reference_counts_match_mavlogdump(reference) -> None:
    # Given mavlogdump.py (pymavlink's dump tool), when it dumps every message of the log
    cmd = mavlogdump_command()
    if cmd is None:
        pytest.skip("mavlogdump.py not found")
    out = subprocess.run([*cmd, str(REFERENCE_LOG)], capture_output=True, text=True, timeout=120, check=True).stdout
    dumped = collections.Counter(m.group(1) for m in re.finditer(r"^\S+ \S+: (\w+) ", out, flags=re.M))
    dumped.pop("BAD_DATA", None)
    # Then its per-type line counts equal the summary's counts
    _, s = reference
    assert dumped == {m["type"]: m["count"] for m in s["messages"]}


@needs_reference
def test_reference_summary_time_sources_modes(reference) -> None:
    # Given the reference log summary
    c, s = reference
    conn = mavutil.mavlink_connection(str(REFERENCE_LOG))
    stamps = []
    while (m := conn.recv_match()) is not None:
        stamps.append(m._timestamp)
    conn.close()
    # Then the duration spans pymavlink's first..last timestamps
    assert s["duration_s"] == pytest.approx(max(stamps) - min(stamps), abs=1e-6)
    assert s["start_time_utc"].startswith("2013-10-13T21:58:53")
    # and the vehicle is an ArduPilot quadrotor, the GCS is recognised, the radio has no heartbeat
    src = {(x["sysid"], x["compid"]): x for x in s["sources"]}
    assert src[(1, 1)]["role"] == "autopilot"
    assert src[(1, 1)]["type"] == "MAV_TYPE_QUADROTOR"
    assert src[(1, 1)]["autopilot"] == "MAV_AUTOPILOT_ARDUPILOTMEGA"
    assert src[(255, 190)]["role"] == "gcs" and src[(255, 190)]["type"] == "MAV_TYPE_GCS"
    assert src[(51, 68)]["role"] == "no heartbeat"
    assert sum(x["messages"] for x in s["sources"]) == s["frames"]
    assert s["autopilots"] == ["1/1"]
    # and the mode timeline holds ArduCopter mode names, as pymavlink decodes them, from the autopilot only
    modes = [m["mode"] for m in s["modes"]]
    assert modes and {"STABILIZE", "LOITER", "AUTO"} <= set(modes)
    assert set(modes) <= set(mavutil.mode_mapping_acm.values())
    assert all((m["sysid"], m["compid"]) == (1, 1) for m in s["modes"])
    hb = list(c.iter_messages("HEARTBEAT", sysid=1, compid=1))
    first_auto = next(m._timestamp for m in hb if mavutil.mode_string_v10(m) == "AUTO")
    t0 = c.timestamps.min()
    assert next(m["t"] for m in s["modes"] if m["mode"] == "AUTO") == pytest.approx(first_auto - t0, abs=1e-6)
    # and it was armed once and disarmed once, armed in between
    assert [e["event"] for e in s["arming"]] == ["arm", "disarm"]
    arm, disarm = (e["t"] for e in s["arming"])
    assert 0 < arm < disarm < s["duration_s"]
    assert s["armed_s"]["1/1"] == pytest.approx(disarm - arm)
    assert all(m["armed"] for m in s["modes"] if arm <= m["t"] < disarm)
    # and the text report shows it all
    text = replay.format_summary(s)
    for needle in ("QUADROTOR", "ARDUPILOTMEGA", "ATTITUDE", "STABILIZE", "LOITER", "clean", "570.8 s"):
        assert needle in text


@needs_reference
def test_reference_csv_export(reference, tmp_path: Path) -> None:
    # Given the reference log, when every type is exported to CSV
    c, s = reference
    t = time.perf_counter()
    paths = replay_csv.export_csv(c, tmp_path)
    print(f"reference log: CSV export {time.perf_counter() - t:.3f} s")
    counts = {m["type"]: m["count"] for m in s["messages"]}
    # Then there is one file per type, each with one row per message
    assert sorted(p.stem for p in paths) == sorted(counts)
    header, rows = read_csv(tmp_path / "ATTITUDE.csv")
    assert len(rows) == counts["ATTITUDE"] == 2743
    assert header == ["timestamp", "sysid", "compid", "time_boot_ms", "roll", "pitch", "yaw", "rollspeed",
                      "pitchspeed", "yawspeed"]
    # and the values are pymavlink's, exactly (float32 fields round-trip)
    msgs = list(c.iter_messages("ATTITUDE"))
    for i in (0, 1000, len(msgs) - 1):
        row, msg = dict(zip(header, rows[i])), msgs[i]
        assert float(row["timestamp"]) == pytest.approx(msg._timestamp, abs=1e-6)
        assert (int(row["sysid"]), int(row["compid"])) == (msg.get_srcSystem(), msg.get_srcComponent())
        assert int(row["time_boot_ms"]) == msg.time_boot_ms
        for f in ("roll", "pitch", "yaw", "yawspeed"):
            assert np.float32(float(row[f])) == np.float32(getattr(msg, f))
    for p in paths:
        _, r = read_csv(p)
        assert len(r) == counts[p.stem]
    # and strings are decoded as pymavlink decodes them
    header, rows = read_csv(tmp_path / "PARAM_VALUE.csv")
    ids = [m.param_id for m in c.iter_messages("PARAM_VALUE")]
    assert [dict(zip(header, r))["param_id"] for r in rows] == ids
    header, rows = read_csv(tmp_path / "STATUSTEXT.csv")
    assert [dict(zip(header, r))["text"] for r in rows] == [m.text for m in c.iter_messages("STATUSTEXT")]


@needs_reference
def test_reference_plots(reference, tmp_path: Path) -> None:
    # Given the ArduCopter log (GLOBAL_POSITION_INT, SERVO_OUTPUT_RAW, NAV_CONTROLLER_OUTPUT; no local position)
    c, s = reference
    t = time.perf_counter()
    # When the generic plots are written
    paths = replay_plots.write_generic_plots(c, tmp_path, summary=s)
    print(f"reference log: plots {time.perf_counter() - t:.3f} s")
    # Then all four figures exist as non-empty PNGs, the position one named after its source (no local NED)
    assert [p.name for p in paths] == ["position_global.png", "attitude_ned.png", "outputs.png", "setpoints.png"]
    assert all(png_ok(p) for p in paths)


# ------------------------------------------------------------------------------ synthetic PX4 log


@pytest.fixture()
def px4(tmp_path: Path):
    path = tmp_path / "px4.tlog"
    info = px4_log(path)
    return path, info


def test_px4_modes_arming_gap(px4) -> None:
    # Given a PX4-style log: OFFBOARD (disarmed, then armed at 2 s), a 3 s silence, AUTO.LAND, disarm at 10 s
    path, info = px4
    c = read_tlog(path)
    # When it is summarized
    s = replay.summarize(c)
    json.dumps(s, allow_nan=False)
    # Then the timeline shows OFFBOARD then LAND with the arming state, from the autopilot only
    assert [(m["mode"], m["armed"], round(m["t"], 3)) for m in s["modes"]] == [
        ("OFFBOARD", False, 0.0), ("OFFBOARD", True, 2.0), ("LAND", True, 8.0), ("LAND", False, 10.0)]
    assert s["modes"][2]["custom_mode"] == PX4_AUTO_LAND
    assert s["autopilots"] == ["1/1"]
    # and arm / disarm times
    assert [(e["event"], round(e["t"], 3), e["initial"]) for e in s["arming"]] == [
        ("arm", 2.0, False), ("disarm", 10.0, False)]
    assert s["armed_s"]["1/1"] == pytest.approx(8.0)
    # and exactly one link gap of ~3 s starting at 5 s
    assert len(s["gaps"]) == 1
    gap = s["gaps"][0]
    assert (gap["sysid"], gap["compid"]) == (1, 1)
    assert gap["t"] == pytest.approx(5.0, abs=1e-6) and gap["length_s"] == pytest.approx(3.0, abs=1e-6)
    assert gap["threshold_s"] == pytest.approx(1.0)
    # and the rest of the summary
    assert s["frames"] == info["frames"] and s["reader"]["clean"]
    assert s["mavlink_versions"] == [2]
    assert s["duration_s"] == pytest.approx(12.0)
    assert s["start_time_utc"] == "2023-11-14T22:13:20Z"
    src = {(x["sysid"], x["compid"]): x for x in s["sources"]}
    assert src[(1, 1)]["autopilot"] == "MAV_AUTOPILOT_PX4" and src[(1, 1)]["role"] == "autopilot"
    assert src[(255, 190)]["role"] == "gcs"
    assert src[(1, 191)]["role"] == "no heartbeat"
    per = {x["type"]: x["count"] for x in src[(1, 1)]["types"]}
    assert per["HEARTBEAT"] == 13 - 2 and per["ATTITUDE"] == 241 - 59  # 6 s and 7 s, 5.05 .. 7.95 s silent
    hb = next(m for m in s["messages"] if m["type"] == "HEARTBEAT")
    assert hb["count"] == 11 + 13 and hb["sources"] == ["1/1", "255/190"]
    assert s["is_fxt"] and s["fxt_meta"]["controller"] == "afxtdobc"
    # and the text report has every section with the events
    text = replay.format_summary(s)
    assert text.index("OFFBOARD") < text.index("LAND")
    for needle in ("Vehicles and components", "PX4", "armed at t = 2.000 s", "disarmed at t = 10.000 s",
                   "Link gaps", "3.000", "fxt flight log: controller=afxtdobc", "clean"):
        assert needle in text


def test_px4_armed_at_start(tmp_path: Path) -> None:
    # Given a log that starts with the vehicle already armed in OFFBOARD
    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = [mavlink2.MAVLink_heartbeat_message(2, 12, CUSTOM | ARMED, PX4_OFFBOARD, 4, 3),
          mavlink2.MAVLink_heartbeat_message(2, 12, CUSTOM, PX4_OFFBOARD, 3, 3)]
    data = b"".join(struct.pack(">Q", T0_US + i * 1_000_000) + bytes(m.pack(ap)) for i, m in enumerate(hb))
    # When summarized
    s = replay.summarize(read_tlog(data))
    # Then the arming at the start is flagged as initial and the disarm follows
    assert [(e["event"], e["initial"]) for e in s["arming"]] == [("arm", True), ("disarm", False)]
    assert s["file"] is None
    assert "armed at log start" in replay.format_summary(s)


def test_px4_csv_export(px4, tmp_path: Path) -> None:
    # Given the synthetic PX4 log, when exported to CSV
    path, _ = px4
    c = read_tlog(path)
    paths = replay_csv.export_csv(c, tmp_path / "csv")
    counts = c.counts()
    assert {p.stem for p in paths} == set(counts)
    # Then array fields are flattened into field_0..field_n
    header, rows = read_csv(tmp_path / "csv" / "ACTUATOR_OUTPUT_STATUS.csv")
    assert header[:5] == ["timestamp", "sysid", "compid", "time_usec", "active"]
    assert header[5:] == [f"actuator_{j}" for j in range(32)]
    assert len(rows) == counts["ACTUATOR_OUTPUT_STATUS"]
    assert float(rows[0][5]) == 600.0 and float(rows[0][8]) == 630.0
    # and timestamps are exact seconds since the epoch
    assert float(rows[0][0]) == pytest.approx(T0_US * 1e-6) and rows[0][0] == "1700000000.000000"
    header, rows = read_csv(tmp_path / "csv" / "SET_ATTITUDE_TARGET.csv")
    assert header[4:] == ["target_system", "target_component", "type_mask", "q_0", "q_1", "q_2", "q_3",
                          "body_roll_rate", "body_pitch_rate", "body_yaw_rate", "thrust"]
    assert (rows[0][1], rows[0][2]) == ("1", "191")
    # and text with a comma and quotes survives CSV quoting
    header, rows = read_csv(tmp_path / "csv" / "STATUSTEXT.csv")
    texts = [dict(zip(header, r))["text"] for r in rows]
    assert texts == [m.text for m in c.iter_messages("STATUSTEXT")]
    assert any('"x"' in t and "," in t for t in texts)
    # and a restricted export writes only the asked types, and refuses names MAVLink does not know
    only = replay_csv.export_csv(c, tmp_path / "only", types=["ATTITUDE"])
    assert [p.name for p in only] == ["ATTITUDE.csv"]
    with pytest.raises(ValueError, match="NOT_A_MESSAGE"):
        replay_csv.export_csv(c, tmp_path / "bad", types=["NOT_A_MESSAGE"])


def test_px4_time_going_backwards(px4, tmp_path: Path) -> None:
    # Given the PX4 log recorded twice into one file (time jumps back 12 s in the middle)
    path, info = px4
    c = read_tlog(path.read_bytes() * 2)
    # When summarized
    s = replay.summarize(c)
    # Then the duration spans the earliest..latest timestamps, the step back is reported, and
    # the modes and gaps of both copies are found
    assert s["frames"] == 2 * info["frames"] and s["duration_s"] == pytest.approx(12.0)
    assert s["time_backsteps"] == 1
    assert "1 timestamp(s) earlier than the previous entry" in replay.format_summary(s)
    assert [m["mode"] for m in s["modes"]].count("LAND") >= 1
    assert len(s["gaps"]) == 1  # both copies' silences coincide in time


def test_px4_plots(px4, tmp_path: Path) -> None:
    # Given the synthetic PX4 log (LOCAL_POSITION_NED, ATTITUDE, ACTUATOR_OUTPUT_STATUS, SET_ATTITUDE_TARGET)
    path, _ = px4
    c = read_tlog(path)
    # When plotted
    paths = replay_plots.write_generic_plots(c, tmp_path)
    # Then all four figures are written, the frame-dependent ones named after their frame
    assert [p.name for p in paths] == ["position_ned.png", "attitude_ned.png", "outputs.png", "setpoints.png"]
    assert all(png_ok(p) for p in paths)
    # and a log without any plottable message yields no figure
    only_hb = c.data[: int(c.offset[c.select("HEARTBEAT")[0]]) + int(c.length[c.select("HEARTBEAT")[0]])]
    assert replay_plots.write_generic_plots(read_tlog(only_hb), tmp_path / "none") == []


def test_local_from_global() -> None:
    # Given fixes 1e-4 deg north and east of a first fix at 47.4 N
    lat = np.array([474_000_000, 474_001_000, 474_000_000])
    lon = np.array([85_000_000, 85_000_000, 85_001_000])
    # When converted to local metres
    north, east = replay_plots.local_from_global(lat, lon)
    # Then they are ~11.12 m north and ~7.53 m east of the first fix, on PX4's sphere of 6371 km
    # (WGS-84's equatorial radius would give 11.13 m)
    assert north[0] == east[0] == 0.0
    assert north[1] == pytest.approx(11.1195, abs=1e-4) and east[1] == pytest.approx(0.0)
    assert east[2] == pytest.approx(11.1195 * math.cos(math.radians(47.4)), abs=1e-4)
    # and no fix gives no track
    assert [len(a) for a in replay_plots.local_from_global(np.array([]), np.array([]))] == [0, 0]


# ------------------------------------------------------------------------------ damaged files


def test_truncated_mid_frame(px4, tmp_path: Path) -> None:
    # Given the PX4 log cut in the middle of its last frame
    path, info = px4
    data = path.read_bytes()
    c = read_tlog(data[:-7])
    # When summarized (and exported and plotted)
    s = check_robust(c, tmp_path)
    # Then all but the last frame are kept and the truncated tail is reported
    assert s["frames"] == info["frames"] - 1
    assert s["reader"]["truncated_tail"] > 0 and s["reader"]["damaged"]
    assert "truncated tail" in replay.format_summary(s)
    assert [m["mode"] for m in s["modes"]] == ["OFFBOARD", "OFFBOARD", "LAND", "LAND"]


def test_random_bytes_inserted(px4, tmp_path: Path) -> None:
    # Given the PX4 log with random garbage inserted at three places
    path, info = px4
    data = bytearray(path.read_bytes())
    rng = random.Random(7)
    inserted = 0
    for pos in sorted(rng.sample(range(100, len(data) - 100), 3), reverse=True):
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(20, 200)))
        inserted += len(junk)
        data[pos:pos] = junk
    c = read_tlog(bytes(data))
    # When summarized
    s = check_robust(c, tmp_path)
    # Then the skipped bytes are reported (garbage plus the frames it split) and most frames survive
    assert s["reader"]["bytes_skipped"] >= inserted
    assert s["frames"] >= info["frames"] - 3
    text = replay.format_summary(s)
    assert "DAMAGED" in text and f"{s['reader']['bytes_skipped']:,} bytes skipped" in text
    assert next(m["mode"] for m in s["modes"]) == "OFFBOARD"


def test_zero_length_file(tmp_path: Path) -> None:
    # Given an empty file
    path = tmp_path / "empty.tlog"
    path.write_bytes(b"")
    c = read_tlog(path)
    # When summarized, exported and plotted
    s = check_robust(c, tmp_path)
    # Then everything is empty and nothing fails
    assert s["frames"] == 0 and s["duration_s"] == 0.0 and s["size_bytes"] == 0
    assert s["messages"] == [] and s["sources"] == [] and s["modes"] == [] and s["gaps"] == []
    assert s["start_time_utc"] is None and s["mavlink_versions"] == [] and not s["is_fxt"]
    assert replay_csv.export_csv(c, tmp_path / "csv0") == []
    assert replay_plots.write_generic_plots(c, tmp_path / "png0") == []
    assert "duration 0.00 s" in replay.format_summary(s)


def test_text_file(tmp_path: Path) -> None:
    # Given a text file passed as a tlog
    path = tmp_path / "notes.tlog"
    path.write_text("This is not a telemetry log.\n" * 200, encoding="utf-8")
    c = read_tlog(path)
    # When summarized
    s = check_robust(c, tmp_path)
    # Then no frame is found and every byte is reported skipped
    assert s["frames"] == 0
    assert s["reader"]["bytes_skipped"] + s["reader"]["truncated_tail"] == path.stat().st_size
    text = replay.format_summary(s)
    assert "DAMAGED" in text and "not a tlog" in text


@needs_reference
def test_reference_damaged(tmp_path: Path) -> None:
    # Given the reference log truncated mid-frame and with garbage in its middle
    data = REFERENCE_LOG.read_bytes()
    mid = len(data) // 2
    damaged = data[:mid] + bytes(range(256)) * 2 + data[mid:-5]
    c = read_tlog(damaged)
    # When summarized
    s = check_robust(c, tmp_path, plots=False)
    # Then nearly every frame is kept, damage is reported, modes are still decoded
    assert 16187 - 3 <= s["frames"] < 16187
    assert s["reader"]["bytes_skipped"] >= 512 and s["reader"]["truncated_tail"] > 0
    assert {"STABILIZE", "LOITER", "AUTO"} <= {m["mode"] for m in s["modes"]}
