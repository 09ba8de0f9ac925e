"""Look inside any tlog: its summary and a readable report (CSV export: :mod:`.replay_csv`;
generic plots: :mod:`.replay_plots`).

Works on every tlog :func:`fxt_offboard.mavlink.tlog.read_tlog` can index: ours, ArduPilot's, PX4's (MAVLink 1
and 2 mixed), and on damaged ones (truncated, garbage inserted, empty, not a tlog at all): the reader
keeps every valid frame and reports what it skipped; nothing here raises on odd content.

Conventions
    Times ``t`` are seconds since the log start (the smallest entry timestamp); absolute times are
    UTC ISO 8601. A *source* is one ``(sysid, compid)``. An *autopilot* is a source whose HEARTBEATs
    name an autopilot (``autopilot != MAV_AUTOPILOT_INVALID``) and a vehicle type (not a GCS,
    companion computer, gimbal, camera, ...). Flight modes are pymavlink's
    ``mavutil.mode_string_v10`` of each HEARTBEAT (PX4: ``OFFBOARD``, ``LAND`` for AUTO.LAND,
    ``LOITER`` for AUTO.LOITER / Hold, ...; ArduCopter: ``STABILIZE``, ``AUTO``, ``LOITER``, ...);
    armed is ``base_mode & MAV_MODE_FLAG_SAFETY_ARMED``. Mean rates are count / log duration.

Everything is vectorised over :meth:`TlogContents.arrays`; only one HEARTBEAT per distinct
(type, autopilot, base_mode, custom_mode) goes through pymavlink.
"""

from __future__ import annotations

import datetime as _dt
import logging
import math
from collections.abc import Iterable, Set
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from fxt_offboard.analysis.report import to_jsonable
from fxt_offboard.base.text import fit_lines
from fxt_offboard.mavlink.layouts import raw_meta_pairs
from fxt_offboard.mavlink.tlog import TlogContents

__all__ = [
    "summarize",
    "fxt_meta",
    "format_summary",
    "mode_timeline",
    "link_gaps",
    "autopilot_sources",
    "source_key",
    "source_label",
    "log_start_us",
    "text_table",
    "fmt_duration",
    "fmt_rate",
    "GAP_MIN_S",
    "GAP_FACTOR",
]

log = logging.getLogger(__name__)

GAP_MIN_S = 1.0
"""A link gap is silence longer than ``max(GAP_MIN_S, GAP_FACTOR x median message period)``."""
GAP_FACTOR = 5.0

_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
_AP_INVALID = mavlink.MAV_AUTOPILOT_INVALID
# HEARTBEAT types of components that are not vehicles, whatever their autopilot field says
_NOT_VEHICLE = frozenset(
    getattr(mavlink, n) for n in (
        "MAV_TYPE_GCS", "MAV_TYPE_ONBOARD_CONTROLLER", "MAV_TYPE_GIMBAL", "MAV_TYPE_ADSB", "MAV_TYPE_CAMERA",
        "MAV_TYPE_CHARGING_STATION", "MAV_TYPE_FLARM", "MAV_TYPE_SERVO", "MAV_TYPE_ODID", "MAV_TYPE_BATTERY",
        "MAV_TYPE_PARACHUTE", "MAV_TYPE_LOG", "MAV_TYPE_OSD", "MAV_TYPE_IMU", "MAV_TYPE_GPS", "MAV_TYPE_WINCH",
        "MAV_TYPE_ILLUMINATOR", "MAV_TYPE_GRIPPER")
    if hasattr(mavlink, n))


# ------------------------------------------------------------------------------------ helpers


def _enum_name(enum: str, value: int) -> str:
    entry = mavlink.enums.get(enum, {}).get(int(value))
    return entry.name if entry is not None else f"{enum}_{int(value)}"


def _short(name: str, enum: str) -> str:
    """``MAV_TYPE_QUADROTOR`` -> ``QUADROTOR``."""
    p = enum + "_"
    return name[len(p):] if name.startswith(p) else name


def _iso(t: float | None) -> str | None:
    if t is None or not math.isfinite(t):
        return None
    try:
        return _dt.datetime.fromtimestamp(t, tz=_dt.UTC).isoformat().replace("+00:00", "Z")
    except (OverflowError, OSError, ValueError):
        return None


def source_key(sysid: np.ndarray, compid: np.ndarray) -> np.ndarray:
    return sysid.astype(np.int64) * 256 + compid.astype(np.int64)


def source_label(sysid: int, compid: int) -> str:
    return f"{sysid}/{compid}"


def log_start_us(contents: TlogContents) -> int:
    return int(contents.time_us.min()) if len(contents) else 0


def _mode_strings(hb: dict[str, np.ndarray]) -> list[str]:
    """pymavlink's mode string of every HEARTBEAT row (one pymavlink call per distinct combination)."""
    n = len(hb["custom_mode"])
    if n == 0:
        return []
    combo = np.column_stack([hb["type"].astype(np.int64), hb["autopilot"].astype(np.int64),
                             hb["base_mode"].astype(np.int64), hb["custom_mode"].astype(np.int64)])
    uniq, inv = np.unique(combo, axis=0, return_inverse=True)
    names = []
    for typ, ap, base, custom in uniq.tolist():
        msg = mavlink.MAVLink_heartbeat_message(typ, ap, base, custom, 0, 3)
        try:
            names.append(str(mavutil.mode_string_v10(msg)))
        except Exception:  # pymavlink's mode tables are best effort
            log.debug("mode_string_v10 failed for %s", (typ, ap, base, custom), exc_info=True)
            names.append(f"Mode({custom})")
    inv = np.asarray(inv).reshape(-1)
    return [names[i] for i in inv.tolist()]


def _heartbeats(contents: TlogContents) -> dict[str, np.ndarray]:
    return contents.arrays("HEARTBEAT")


def autopilot_sources(contents: TlogContents, hb: dict[str, np.ndarray] | None = None) -> list[tuple[int, int]]:
    """``(sysid, compid)`` of the autopilots (see the module docstring), in order of first HEARTBEAT."""
    hb = _heartbeats(contents) if hb is None else hb
    is_ap = (hb["autopilot"] != _AP_INVALID) & ~np.isin(hb["type"], np.fromiter(_NOT_VEHICLE, dtype=np.int64))
    keys = source_key(hb["_sysid"][is_ap], hb["_compid"][is_ap])
    _, first = np.unique(keys, return_index=True)
    out = []
    for i in sorted(first.tolist()):
        k = int(keys[i])
        out.append((k // 256, k % 256))
    return out


def mode_timeline(contents: TlogContents, hb: dict[str, np.ndarray] | None = None,
                  autopilots: list[tuple[int, int]] | None = None) -> tuple[list[dict], list[dict]]:
    """Flight-mode / arming transitions of every autopilot from its HEARTBEATs.

    Returns ``(modes, arming)``: ``modes`` is a list of ``{t, time_utc, sysid, compid, mode, armed,
    custom_mode, base_mode}`` at the first HEARTBEAT and whenever mode or armed state changes;
    ``arming`` a list of ``{t, time_utc, sysid, compid, event ("arm"/"disarm"), initial}`` (``initial``:
    the log starts with the vehicle armed). Both sorted by time.
    """
    hb = _heartbeats(contents) if hb is None else hb
    autopilots = autopilot_sources(contents, hb) if autopilots is None else autopilots
    t0 = log_start_us(contents)
    modes: list[dict] = []
    arming: list[dict] = []
    if not autopilots:
        return modes, arming
    keys = source_key(hb["_sysid"], hb["_compid"])
    for sysid, compid in autopilots:
        sel = np.flatnonzero(keys == sysid * 256 + compid)
        order = sel[np.argsort(hb["_time_us"][sel], kind="stable")]
        rows = {k: v[order] for k, v in hb.items()}
        names = _mode_strings(rows)
        armed = (rows["base_mode"].astype(np.int64) & _ARMED) != 0
        prev_mode: str | None = None
        prev_armed: bool | None = None
        for i, (name, a) in enumerate(zip(names, armed.tolist())):
            t_us = int(rows["_time_us"][i])
            t = (t_us - t0) * 1e-6
            if name != prev_mode or a != prev_armed:
                modes.append({"t": t, "time_utc": _iso(t_us * 1e-6), "sysid": sysid, "compid": compid,
                              "mode": name, "armed": bool(a), "custom_mode": int(rows["custom_mode"][i]),
                              "base_mode": int(rows["base_mode"][i])})
            if (prev_armed is None and a) or (prev_armed is not None and a != prev_armed):
                arming.append({"t": t, "time_utc": _iso(t_us * 1e-6), "sysid": sysid, "compid": compid,
                               "event": "arm" if a else "disarm", "initial": prev_armed is None})
            prev_mode, prev_armed = name, a
    modes.sort(key=lambda r: r["t"])
    arming.sort(key=lambda r: r["t"])
    return modes, arming


def link_gaps(contents: TlogContents, sources: Iterable[tuple[int, int]],
              min_gap_s: float = GAP_MIN_S, factor: float = GAP_FACTOR) -> list[dict]:
    """Silences of each source: intervals without any message from it longer than
    ``max(min_gap_s, factor x median period)`` of its messages.

    Returns ``{sysid, compid, t, time_utc, length_s, threshold_s}`` (``t``: start of the silence, the
    last message before it) sorted by time.
    """
    t0 = log_start_us(contents)
    keys = source_key(contents.sysid, contents.compid)
    out: list[dict] = []
    for sysid, compid in sources:
        ts = np.sort(contents.time_us[keys == sysid * 256 + compid].astype(np.int64))
        if len(ts) < 2:
            continue
        d = np.diff(ts)
        pos = d[d > 0]
        median_s = float(np.median(pos)) * 1e-6 if len(pos) else 0.0
        thr = max(min_gap_s, factor * median_s)
        for i in np.flatnonzero(d > thr * 1e6).tolist():
            out.append({"sysid": sysid, "compid": compid, "t": (int(ts[i]) - t0) * 1e-6,
                        "time_utc": _iso(int(ts[i]) * 1e-6), "length_s": int(d[i]) * 1e-6, "threshold_s": thr})
    out.sort(key=lambda g: g["t"])
    return out


def fxt_meta(contents: TlogContents) -> dict[str, str]:
    """The ``"fxt meta key=value"`` STATUSTEXT pairs of the log, as text (later pairs win)."""
    if not len(contents.select("STATUSTEXT")):
        return {}
    texts = contents.arrays("STATUSTEXT")["text"].tolist()
    return raw_meta_pairs(t.split(b"\0", 1)[0].decode("utf-8", errors="replace") for t in texts)


# ------------------------------------------------------------------------------------ summary


@dataclass
class _Span:
    """The log's time span: first and last entry [us since the epoch], duration [s], backward steps."""

    t_min_us: int = 0
    t_max_us: int = 0
    duration_s: float = 0.0
    backsteps: int = 0

    def rate(self, count: int) -> float | None:
        return count / self.duration_s if self.duration_s > 0 else None


def _span(contents: TlogContents) -> _Span:
    if not len(contents):
        return _Span()
    tmin, tmax = int(contents.time_us.min()), int(contents.time_us.max())
    return _Span(tmin, tmax, (tmax - tmin) * 1e-6,
                 int(np.count_nonzero(np.diff(contents.time_us.astype(np.int64)) < 0)))


def _message_counts(contents: TlogContents, span: _Span) -> tuple[list[dict], dict[int, dict[str, int]]]:
    """Per type (count, rate, sources; most frequent first) and per source key the count per type."""
    keys = source_key(contents.sysid, contents.compid)
    combo = contents.msgid.astype(np.int64) * 65536 + keys
    uc, cc = np.unique(combo, return_counts=True)
    type_sources: dict[str, list[str]] = {}
    by_src_type: dict[int, dict[str, int]] = {}
    for k, c in zip(uc.tolist(), cc.tolist()):
        mid, src = k // 65536, k % 65536
        name = _type_name(mid)
        by_src_type.setdefault(src, {})[name] = int(c)
        type_sources.setdefault(name, []).append(source_label(src // 256, src % 256))
    counts = contents.counts()
    messages: list[dict[str, Any]] = [{"type": name, "count": int(counts[name]), "rate_hz": span.rate(counts[name]),
                                       "sources": type_sources[name]} for name in counts]
    messages.sort(key=lambda m: (-int(m["count"]), str(m["type"])))
    return messages, by_src_type


def _source_table(contents: TlogContents, hb: dict[str, np.ndarray], autopilots: list[tuple[int, int]],
                  by_src_type: dict[int, dict[str, int]], span: _Span) -> list[dict]:
    """One entry per (sysid, compid), in order of first appearance: counts, heartbeat, role."""
    keys = source_key(contents.sysid, contents.compid)
    hb_keys = source_key(hb["_sysid"], hb["_compid"])
    us, first_idx, src_counts = np.unique(keys, return_index=True, return_counts=True)
    sources = []
    for j in np.argsort(first_idx, kind="stable").tolist():
        k, c = int(us[j]), int(src_counts[j])
        sysid, compid = k // 256, k % 256
        sel = hb_keys == k
        entry: dict[str, Any] = {"sysid": sysid, "compid": compid, "messages": int(c), "rate_hz": span.rate(int(c)),
                                 "heartbeats": int(np.count_nonzero(sel)), "type": None, "autopilot": None,
                                 "role": "no heartbeat"}
        if sel.any():
            typ = int(np.bincount(hb["type"][sel].astype(np.int64)).argmax())
            ap = int(np.bincount(hb["autopilot"][sel].astype(np.int64)).argmax())
            entry["type"] = _enum_name("MAV_TYPE", typ)
            entry["autopilot"] = _enum_name("MAV_AUTOPILOT", ap)
            entry["role"] = ("autopilot" if (sysid, compid) in autopilots
                             else "gcs" if typ == mavlink.MAV_TYPE_GCS else "component")
        per = by_src_type.get(k, {})
        entry["types"] = [{"type": t, "count": cnt, "rate_hz": span.rate(cnt)}
                          for t, cnt in sorted(per.items(), key=lambda tc: (-tc[1], tc[0]))]
        sources.append(entry)
    return sources


def _armed_time(arming: list[dict], autopilots: list[tuple[int, int]], duration_s: float) -> dict[str, float]:
    """Seconds armed per autopilot (still armed at the end of the log counts to the end)."""
    armed_s: dict[str, float] = {}
    for sysid, compid in autopilots:
        total, since = 0.0, None
        for ev in (e for e in arming if (e["sysid"], e["compid"]) == (sysid, compid)):
            if ev["event"] == "arm" and since is None:
                since = ev["t"]
            elif ev["event"] == "disarm" and since is not None:
                total += ev["t"] - since
                since = None
        if since is not None:
            total += duration_s - since
        armed_s[source_label(sysid, compid)] = total
    return armed_s


def summarize(contents: TlogContents, *, min_gap_s: float = GAP_MIN_S, gap_factor: float = GAP_FACTOR) -> dict:
    """What a tlog holds, as a JSON-serializable dict (any tlog; empty or damaged ones included).

    Keys: ``file``, ``size_bytes``, ``frames``, ``start_time_utc``, ``end_time_utc``, ``duration_s``,
    ``mavlink_versions``, ``signed_frames``, ``time_backsteps`` (entries older than their
    predecessor); ``sources`` (per ``(sysid, compid)``: role, HEARTBEAT type/autopilot names and
    count, message count and rate, per-type ``messages``); ``messages`` (per type: count, rate_hz,
    sources; sorted by count); ``modes`` and ``arming`` (:func:`mode_timeline`); ``armed_s`` per
    autopilot; ``gaps`` (:func:`link_gaps` of the autopilots, of every source when there is none);
    ``reader`` (the reader's :class:`~fxt_offboard.mavlink.tlog.TlogStats` plus ``clean``, ``damaged``,
    ``decode_errors``); ``is_fxt`` and ``fxt_meta`` (our ``"fxt meta"`` STATUSTEXTs).
    """
    n = len(contents)
    st = contents.stats
    span = _span(contents)
    messages, by_src_type = _message_counts(contents, span)
    hb = _heartbeats(contents)
    autopilots = autopilot_sources(contents, hb)
    sources = _source_table(contents, hb, autopilots, by_src_type, span)
    modes, arming = mode_timeline(contents, hb, autopilots)
    gap_sources = autopilots or [(s["sysid"], s["compid"]) for s in sources]
    meta = fxt_meta(contents)
    reader = st.as_dict()
    reader.update({"clean": st.clean, "damaged": not st.clean, "decode_errors": contents.decode_errors})
    summary = {
        "file": str(contents.path) if contents.path is not None else None,
        "size_bytes": st.bytes_total,
        "frames": n,
        "start_time_utc": _iso(span.t_min_us * 1e-6) if n else None,
        "end_time_utc": _iso(span.t_max_us * 1e-6) if n else None,
        "duration_s": span.duration_s,
        "mavlink_versions": sorted({int(v) for v in np.unique(contents.version).tolist()}) if n else [],
        "signed_frames": st.signed,
        "time_backsteps": span.backsteps,
        "sources": sources,
        "autopilots": [source_label(s, c) for s, c in autopilots],
        "messages": messages,
        "modes": modes,
        "arming": arming,
        "armed_s": _armed_time(arming, autopilots, span.duration_s),
        "gaps": link_gaps(contents, gap_sources, min_gap_s, gap_factor),
        "gap_rule": {"min_s": min_gap_s, "factor": gap_factor},
        "reader": reader,
        "is_fxt": bool(meta),
        "fxt_meta": meta,
    }
    return to_jsonable(summary)


def _type_name(msgid: int) -> str:
    """Message name of an id, ``UNKNOWN_<id>`` when the dialect lacks it (as pymavlink and counts())."""
    cls = mavlink.mavlink_map.get(int(msgid))
    return cls.msgname if cls is not None else f"UNKNOWN_{int(msgid)}"


# ------------------------------------------------------------------------------------ text


def fmt_rate(r: float | None) -> str:
    return "-" if r is None else f"{r:.2f}"


def fmt_duration(s: float) -> str:
    if s < 60:
        return f"{s:.2f} s"
    m, sec = divmod(s, 60)
    if m < 60:
        return f"{s:.1f} s ({int(m)} min {sec:.0f} s)"
    h, m = divmod(m, 60)
    return f"{s:.0f} s ({int(h)} h {int(m)} min)"


def text_table(header: list[str], rows: list[list[str]], right: Set[int] = frozenset()) -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]

    def line(cells: list[str]) -> str:
        return "  " + "  ".join(c.rjust(w) if i in right else c.ljust(w)
                                for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return [line(header), line(["-" * w for w in widths])] + [line(r) for r in rows]


def format_summary(summary: dict) -> str:
    """A readable multi-section text of :func:`summarize`'s result."""
    s = summary
    out: list[str] = []
    rd = s.get("reader", {})
    out.append(f"tlog {s.get('file') or '<bytes>'}: {s.get('size_bytes', 0):,} bytes, {s.get('frames', 0):,} frames")
    if s.get("frames"):
        out.append(f"  start    {s['start_time_utc']}")
        out.append(f"  end      {s['end_time_utc']}")
    out.append(f"  duration {fmt_duration(float(s.get('duration_s') or 0.0))}")
    vers = ", ".join(f"MAVLink {v}" for v in s.get("mavlink_versions", [])) or "none"
    out.append(f"  frames   {vers}; v1 {rd.get('frames_v1', 0)}, v2 {rd.get('frames_v2', 0)}, "
               f"signed {s.get('signed_frames', 0)}, unknown ids {rd.get('unknown_ids', 0)}")
    if s.get("is_fxt"):
        meta = s.get("fxt_meta", {})
        keys = [k for k in ("controller", "profile", "mission", "output") if k in meta]
        out.append("  fxt flight log: " + (", ".join(f"{k}={meta[k]}" for k in keys) or "yes"))
    out.append("")

    # damage
    out.append("Reader")
    if rd.get("clean", True) and not s.get("time_backsteps"):
        out.append("  clean: every byte belongs to a valid frame")
    else:
        if not rd.get("clean", True):
            out.append(f"  DAMAGED: {rd.get('bytes_skipped', 0):,} bytes skipped in {rd.get('resyncs', 0)} resync(s), "
                       f"{rd.get('bad_crc', 0)} frame(s) with a bad CRC dropped, "
                       f"{rd.get('truncated_tail', 0)}-byte truncated tail")
            if not s.get("frames"):
                out.append("  no valid MAVLink frame found: empty file or not a tlog")
        if s.get("time_backsteps"):
            out.append(f"  {s['time_backsteps']} timestamp(s) earlier than the previous entry")
    out.append("")

    out.append("Vehicles and components")
    rows = [[f"{x['sysid']}/{x['compid']}", x["role"], _short(x["type"] or "-", "MAV_TYPE"),
             _short(x["autopilot"] or "-", "MAV_AUTOPILOT"), str(x["heartbeats"]), str(x["messages"]),
             fmt_rate(x["rate_hz"])] for x in s.get("sources", [])]
    if rows:
        out += text_table(["sys/comp", "role", "type", "autopilot", "heartbeats", "messages", "rate [Hz]"], rows,
                      right={4, 5, 6})
    else:
        out.append("  none")
    out.append("")

    out.append("Messages (by count)")
    rows = [[m["type"], str(m["count"]), fmt_rate(m["rate_hz"]), " ".join(m["sources"])]
            for m in s.get("messages", [])]
    if rows:
        out += text_table(["type", "count", "rate [Hz]", "sources"], rows, right={1, 2})
    else:
        out.append("  none")
    out.append("")

    out.append("Flight modes and arming")
    events = [(m["t"], f"{m['sysid']}/{m['compid']}", m["mode"], "armed" if m["armed"] else "disarmed")
              for m in s.get("modes", [])]
    if events:
        out += text_table(["t [s]", "autopilot", "mode", "state"],
                      [[f"{t:.3f}", src, mode, armed] for t, src, mode, armed in events], right={0})
    else:
        out.append("  no autopilot HEARTBEAT")
    for ev in s.get("arming", []):
        what = "armed at log start" if ev.get("initial") else ("armed" if ev["event"] == "arm" else "disarmed")
        out.append(f"  {ev['sysid']}/{ev['compid']} {what} at t = {ev['t']:.3f} s ({ev['time_utc']})")
    for src, secs in s.get("armed_s", {}).items():
        out.append(f"  {src} armed for {fmt_duration(float(secs))} in total")
    out.append("")

    rule = s.get("gap_rule", {"min_s": GAP_MIN_S, "factor": GAP_FACTOR})
    out.append(f"Link gaps (silence > max({rule['min_s']:g} s, {rule['factor']:g} x median period))")
    gaps = s.get("gaps", [])
    if gaps:
        out += text_table(["source", "from t [s]", "length [s]", "threshold [s]"],
                      [[f"{g['sysid']}/{g['compid']}", f"{g['t']:.3f}", f"{g['length_s']:.3f}",
                        f"{g['threshold_s']:.3f}"] for g in gaps], right={1, 2, 3})
    else:
        out.append("  none")
    return fit_lines("\n".join(out)) + "\n"
