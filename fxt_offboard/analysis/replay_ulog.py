"""``fxt replay FILE.ulg``: PX4 flight logs (ULog, ours or a real PX4's) read with pyulog: a summary
(system, topics and their rates, flight modes and arming from ``vehicle_status``, log messages,
parameters changed in flight, dropouts), one CSV table per topic, and the data the figures need
(:mod:`fxt_offboard.analysis.replay_ulog_plots`).

A file pyulog cannot read (no ULog header, broken definitions) or in which it finds corrupt data is
refused with one :class:`UlogError` naming the problem: a damaged log is never summarized as if it
were whole. A log cut short at its end (a process killed while writing) is read up to the cut.
"""

from __future__ import annotations

import contextlib
import csv
import io
import logging
import os
from pathlib import Path

import numpy as np
from pyulog import ULog
from pyulog.core import ULogException

from fxt_offboard.analysis.replay import fmt_duration, fmt_rate, text_table
from fxt_offboard.base.text import fit_lines

__all__ = ["UlogError", "ULOG_MAGIC", "is_ulog", "read_ulog", "summarize_ulog", "format_ulog_summary",
           "export_ulog_csv", "NAV_STATE_NAMES"]

log = logging.getLogger(__name__)

ULOG_MAGIC = b"ULog\x01\x12\x35"
ULOG_SUFFIXES = (".ulg", ".ulog")

# vehicle_status.nav_state (PX4 vehicle_status.msg)
NAV_STATE_NAMES = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO.MISSION", 4: "AUTO.LOITER", 5: "AUTO.RTL",
                   6: "POSITION_SLOW", 10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD",
                   15: "STABILIZED", 17: "AUTO.TAKEOFF", 18: "AUTO.LAND", 19: "AUTO.FOLLOW_TARGET",
                   20: "AUTO.PRECLAND", 21: "ORBIT", 22: "AUTO.VTOL_TAKEOFF"}
ARMING_STATE_ARMED = 2


class UlogError(ValueError):
    """A file that is not a readable, undamaged ULog."""


def is_ulog(path: str | os.PathLike[str]) -> bool:
    """By its first bytes, else by its name (a ``.ulg`` that does not start like one is a damaged ULog)."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            head = f.read(len(ULOG_MAGIC))
    except OSError:
        head = b""
    return head == ULOG_MAGIC or p.suffix.lower() in ULOG_SUFFIXES


def read_ulog(path: str | os.PathLike[str]) -> ULog:
    """The parsed log; :class:`UlogError` when pyulog cannot read it or finds corrupt data. pyulog's
    own prints go to the debug log, not to the terminal."""
    noise = io.StringIO()
    try:
        with contextlib.redirect_stdout(noise):
            ulog = ULog(str(path))
    except ULogException as exc:
        raise UlogError(f"{path}: not a readable ULog ({exc})") from None
    except (OSError, ValueError, IndexError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise UlogError(f"{path}: not a readable ULog ({type(exc).__name__}: {exc})") from None
    finally:
        if noise.getvalue():
            log.debug("pyulog: %s", noise.getvalue().strip())
    if ulog.file_corruption:
        raise UlogError(f"{path}: damaged ULog: pyulog found corrupt data inside it (ulog_info shows what it "
                        "could read); refusing to summarize it as a whole log")
    if not ulog.data_list:
        raise UlogError(f"{path}: a ULog without any logged data (cut short before its first sample?)")
    return ulog


def _t0(ulog: ULog) -> int:
    return int(ulog.start_timestamp)


def mode_events(ulog: ULog) -> tuple[list[dict], list[dict]]:
    """Flight modes and arming from ``vehicle_status`` in the shape of
    :func:`~fxt_offboard.analysis.replay.mode_timeline` (``t`` in s since the log start)."""
    modes: list[dict] = []
    arming: list[dict] = []
    try:
        st = ulog.get_dataset("vehicle_status").data
    except (KeyError, IndexError, ValueError):
        return modes, arming
    t0 = _t0(ulog)
    prev: tuple[str, bool] | None = None
    for ts, nav, arm in zip(st["timestamp"].tolist(), st["nav_state"].tolist(), st["arming_state"].tolist()):
        name = NAV_STATE_NAMES.get(int(nav), f"NAV_STATE_{int(nav)}")
        armed = int(arm) == ARMING_STATE_ARMED
        t = (int(ts) - t0) * 1e-6
        if prev is None or (name, armed) != prev:
            modes.append({"t": t, "sysid": 1, "compid": 1, "mode": name, "armed": armed})
            if (prev is None and armed) or (prev is not None and armed != prev[1]):
                arming.append({"t": t, "sysid": 1, "compid": 1, "event": "arm" if armed else "disarm",
                               "initial": prev is None})
            prev = (name, armed)
    return modes, arming


def summarize_ulog(ulog: ULog, path: str | os.PathLike[str] | None = None) -> dict:
    """The summary as plain data (JSON-able)."""
    t0, t1 = _t0(ulog), int(ulog.last_timestamp)
    duration = max(t1 - t0, 0) * 1e-6
    topics = []
    for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        ts = d.data["timestamp"]
        n = len(ts)
        span = (int(ts[-1]) - int(ts[0])) * 1e-6 if n > 1 else 0.0
        topics.append({"name": d.name, "multi_id": int(d.multi_id), "samples": n,
                       "rate_hz": (n - 1) / span if span > 0 else None, "fields": len(d.field_data)})
    modes, arming = mode_events(ulog)
    info = ulog.msg_info_dict
    return {
        "file": str(path) if path is not None else None,
        "size_bytes": Path(path).stat().st_size if path is not None else None,
        "start_us": t0, "duration_s": duration,
        "system": {k: info[k] for k in ("sys_name", "ver_hw", "ver_sw", "ver_sw_release", "sys_os_name",
                                        "fxt_airframe", "fxt_mission") if k in info},
        "sw_version": ulog.get_version_info_str(),
        "topics": topics,
        "modes": modes, "arming": arming,
        "messages": [{"t": (int(m.timestamp) - t0) * 1e-6, "level": m.log_level_str(), "text": m.message}
                     for m in ulog.logged_messages],
        "parameters": len(ulog.initial_parameters),
        "changed_parameters": [{"t": (int(ts) - t0) * 1e-6, "name": name, "value": value}
                               for ts, name, value in ulog.changed_parameters],
        "dropouts": [{"t": (int(d.timestamp) - t0) * 1e-6, "duration_ms": int(d.duration)} for d in ulog.dropouts],
    }


def format_ulog_summary(s: dict) -> str:
    """A readable multi-section text of :func:`summarize_ulog`'s result."""
    out: list[str] = []
    size = f"{s['size_bytes']:,} bytes, " if s.get("size_bytes") is not None else ""
    out.append(f"ULog {s.get('file') or '<file>'}: {size}{len(s['topics'])} topics")
    out.append(f"  duration {fmt_duration(float(s['duration_s']))} (timestamps since boot: "
               f"{s['start_us'] * 1e-6:.3f} s to {s['start_us'] * 1e-6 + s['duration_s']:.3f} s)")
    sysd = s.get("system", {})
    out.append("  system   " + ", ".join(f"{k}={v}" for k, v in sysd.items() if k != "ver_sw_release")
               + (f"; software {s['sw_version']}" if s.get("sw_version") else ""))
    out.append("")
    out.append("Topics")
    out += text_table(["topic", "instance", "samples", "rate [Hz]", "fields"],
                      [[t["name"], str(t["multi_id"]), str(t["samples"]), fmt_rate(t["rate_hz"]), str(t["fields"])]
                       for t in s["topics"]], right={1, 2, 3, 4})
    out.append("")
    out.append("Flight modes and arming (vehicle_status)")
    if s["modes"]:
        out += text_table(["t [s]", "mode", "state"],
                          [[f"{m['t']:.3f}", m["mode"], "armed" if m["armed"] else "disarmed"] for m in s["modes"]],
                          right={0})
    else:
        out.append("  no vehicle_status")
    out.append("")
    out.append(f"Log messages ({len(s['messages'])})")
    for m in s["messages"][:40]:
        out.append(f"  {m['t']:9.3f} {m['level']:<9} {m['text']}")
    if len(s["messages"]) > 40:
        out.append(f"  ... {len(s['messages']) - 40} more")
    out.append("")
    out.append(f"Parameters: {s['parameters']} at the start, {len(s['changed_parameters'])} changed in flight")
    for c in s["changed_parameters"][:20]:
        out.append(f"  {c['t']:9.3f} {c['name']} = {c['value']:g}")
    drop = s["dropouts"]
    out.append(f"Dropouts: {len(drop)}" + (f", {sum(d['duration_ms'] for d in drop)} ms in total" if drop else ""))
    return fit_lines("\n".join(out)) + "\n"


def export_ulog_csv(ulog: ULog, out_dir: str | os.PathLike[str]) -> list[Path]:
    """One CSV per topic instance (``TOPIC_INSTANCE.csv``, columns as pyulog names the fields:
    ``q[0]``, ...; ``timestamp`` in us since boot), as pyulog's ulog2csv writes them."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        names = [f.field_name for f in d.field_data]
        cols = [np.asarray(d.data[n]) for n in names]
        p = out / f"{d.name}_{d.multi_id}.csv"
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(names)
            w.writerows(zip(*(c.tolist() for c in cols)))
        paths.append(p)
    return paths
