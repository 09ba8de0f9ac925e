"""What a tlog of one of our flights says the offboard saw and did, tick by tick, for a rerun
(:mod:`fxt_offboard.analysis.rerun`): the distinct ODOMETRY ticks, the setpoints that answered them,
the logged internals and the references flown."""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from fxt_offboard.analysis.flight_from_tlog import parse_meta_texts
from fxt_offboard.mavlink.layouts import FXT_ARRAY_NAME, FXT_OFFSETS, FXT_SIZE, META_PREFIX
from fxt_offboard.mavlink.tlog import TlogContents
from fxt_offboard.mission import Mission, bundled_missions, load_mission

__all__ = ["Warnings", "LoggedTicks", "LoggedSetpoints", "References", "last_by_time", "flight_pairs",
           "odometry_ticks", "logged_setpoints", "logged_internals", "references", "mission_refs"]

log = logging.getLogger("fxt_offboard.analysis.rerun")


class Warnings(list):
    """Warnings of one rerun (also logged)."""

    def add(self, msg: str) -> None:
        self.append(msg)
        log.warning("rerun: %s", msg)


@dataclass
class LoggedTicks:
    """The distinct consecutive ODOMETRY ticks (the offboard's 'new time_usec' rule)."""

    od: dict[str, np.ndarray]
    keep: np.ndarray  # indices into od of the distinct ticks
    tick_us: np.ndarray


@dataclass
class LoggedSetpoints:
    """What the offboard sent, per tick key (motors: time_usec; rates: time_boot_ms)."""

    tick_key: np.ndarray  # the key of each ODOMETRY tick
    sp_t: np.ndarray  # distinct setpoint keys
    sp_last: np.ndarray  # the last setpoint per key
    reps: np.ndarray  # steps per ODOMETRY tick (answers to it)
    resent: int
    skipped: int
    repeated: int


@dataclass
class References:
    refs: np.ndarray  # (ticks, 8): ref_pos, ref_vel, ref_yaw, ref_yaw_rate
    mission: Mission | None
    source: str


def last_by_time(times: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(unique times, values of the last entry per time in file order, entries per time)."""
    times = np.asarray(times, dtype=np.int64)
    order = np.argsort(times, kind="stable")
    ts = times[order]
    last = np.ones(len(ts), dtype=bool)
    last[:-1] = ts[1:] != ts[:-1]
    _, cnt = np.unique(ts, return_counts=True)
    return ts[last], np.asarray(values)[order][last], cnt


def flight_pairs(contents: TlogContents, offboard: tuple[int, int]) -> dict[str, Any]:
    src = str(contents.path) if contents.path is not None else "the tlog"
    texts = [t.decode("utf-8", errors="replace")
             for t in contents.arrays("STATUSTEXT", offboard[0], offboard[1])["text"].tolist()]
    if not any(t.startswith(META_PREFIX) for t in texts):
        raise ValueError(f"{src} is not a tlog of one of our flights: it has no {META_PREFIX.strip()!r} STATUSTEXTs "
                         f"from system {offboard[0]} component {offboard[1]} (written by 'fxt fly --tlog'), so the "
                         f"controller, profile and control period to rerun are unknown")
    try:
        _, pairs = parse_meta_texts(texts)
    except ValueError as exc:
        raise ValueError(f"{src}: incomplete flight metadata: {exc}") from None
    return pairs


def odometry_ticks(contents: TlogContents, autopilot: tuple[int, int], path: str | None,
                    warn: Warnings) -> LoggedTicks:
    od = contents.arrays("ODOMETRY", autopilot[0], autopilot[1])
    od_t = od["time_usec"].astype(np.int64)
    if len(od_t) == 0:
        raise ValueError(f"{path or 'the tlog'}: no ODOMETRY from system {autopilot[0]} component {autopilot[1]}: "
                         f"nothing to feed the controller")
    new = np.ones(len(od_t), dtype=bool)
    new[1:] = od_t[1:] != od_t[:-1]
    keep = np.flatnonzero(new)
    if np.any(np.diff(od_t[keep]) < 0):
        warn.add(f"ODOMETRY time_usec steps backwards {int(np.count_nonzero(np.diff(od_t[keep]) < 0))} times "
                 f"(autopilot restarted?); fed in file order")
    return LoggedTicks(od, keep, od_t[keep])


def logged_setpoints(contents: TlogContents, offboard: tuple[int, int], output: str, ticks: LoggedTicks,
                      warn: Warnings) -> LoggedSetpoints:
    tick_us = ticks.tick_us
    ntick = len(tick_us)
    if output == "motors":
        sp = contents.arrays("SET_ACTUATOR_CONTROL_TARGET", offboard[0], offboard[1])
        g0 = sp["group_mlx"] == 0
        sp_key = sp["time_usec"][g0].astype(np.int64)
        sp_val = sp["controls"][g0][:, :4]
        sp_idx = sp["_index"][g0]
        tick_key = tick_us
    else:
        sp = contents.arrays("SET_ATTITUDE_TARGET", offboard[0], offboard[1])
        sp_key = sp["time_boot_ms"].astype(np.int64)
        sp_val = np.column_stack([sp["body_roll_rate"], sp["body_pitch_rate"], sp["body_yaw_rate"], sp["thrust"]])
        sp_idx = sp["_index"]
        tick_key = tick_us // 1000
        if len(np.unique(tick_key)) != ntick:
            warn.add("ticks closer than 1 ms share a SET_ATTITUDE_TARGET time_boot_ms: setpoints matched to the last")
    # a setpoint resent byte for byte (the autopilot repeated the tick: the answer was lost) is no new step
    seen: set[tuple[int, bytes]] = set()
    fresh = np.ones(len(sp_key), dtype=bool)
    for j, (key, i) in enumerate(zip(sp_key.tolist(), sp_idx.tolist())):
        item = (key, contents.frame(i))
        if item in seen:
            fresh[j] = False
        else:
            seen.add(item)
    resent = int(np.count_nonzero(~fresh))
    sp_t, sp_last, sp_cnt = last_by_time(sp_key[fresh], sp_val[fresh])
    # how often each tick was stepped: once per answering setpoint
    if not len(sp_t):
        warn.add(f"no {output} setpoints from the offboard in the log: every ODOMETRY tick fed once, internals only")
        return LoggedSetpoints(tick_key, sp_t, sp_last, np.ones(ntick, dtype=np.int64), resent, 0, 0)
    pos = np.searchsorted(sp_t, tick_key)
    posc = np.minimum(pos, len(sp_t) - 1)
    answered = (pos < len(sp_t)) & (sp_t[posc] == tick_key)
    reps = np.where(answered, sp_cnt[posc], 0)
    reps[tick_key > sp_t[-1]] = 1  # after the last logged answer: fed, nothing to compare
    skipped = int(np.count_nonzero(reps == 0))
    repeated = int(np.count_nonzero(reps > 1))
    if skipped:
        warn.add(f"{skipped} ODOMETRY ticks were never answered by the offboard (several states in one read); "
                 f"not fed, as the offboard did not see them")
    if repeated:
        warn.add(f"{repeated} ticks were answered more than once (real-time mode): fed as often; the comparison "
                 f"uses the last answer of each")
    return LoggedSetpoints(tick_key, sp_t, sp_last, reps, resent, skipped, repeated)


def logged_internals(contents: TlogContents, offboard: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The FXT arrays (with the references) per tick: (tick times, values)."""
    da = contents.arrays("DEBUG_FLOAT_ARRAY", offboard[0], offboard[1])
    m = da["name"] == FXT_ARRAY_NAME.encode()
    fx_t, fx_v, _ = last_by_time(da["time_usec"][m].astype(np.int64), da["data"][m][:, :FXT_SIZE])
    return fx_t, fx_v


def _bundled_match(mname: str, tick_us: np.ndarray, logged: np.ndarray) -> Mission | None:
    """The bundled mission ``mname`` if its float64 references round to the logged float32 ones."""
    if mname not in bundled_missions() or not len(logged):
        return None
    try:
        cand = load_mission(mname)
    except Exception as exc:  # noqa: BLE001 -- a broken mission file only costs the precision
        log.debug("bundled mission %s not loadable: %s", mname, exc)
        return None
    if np.array_equal(mission_refs(cand, tick_us).astype(np.float32), logged, equal_nan=True):
        return cand
    log.info("bundled mission %s does not match the logged references: using the logged ones", mname)
    return None


def references(mission: Mission | str | os.PathLike[str] | bool | None, pairs: dict[str, Any], control_dt: float,
                tick_us: np.ndarray, fx_t: np.ndarray, fx_v: np.ndarray, path: str | None,
                warn: Warnings) -> References:
    """The references per tick: a mission's float64 ones when they are the ones flown, else the log's."""
    ntick = len(tick_us)
    fpos = np.searchsorted(fx_t, tick_us)
    fposc = np.minimum(fpos, max(len(fx_t) - 1, 0))
    has_fx = (fpos < len(fx_t)) & (fx_t[fposc] == tick_us) if len(fx_t) else np.zeros(ntick, dtype=bool)
    ref_cols = np.r_[0:FXT_OFFSETS["ref_yaw_rate"][0] + 1]
    mis: Mission | None = None
    src = ""
    if mission is None or mission is True:
        mname = str(pairs.get("mission", ""))
        mis = _bundled_match(mname, tick_us[has_fx], fx_v[fposc[has_fx]][:, ref_cols])
        if mis is not None:
            src = (f"mission {mname!r} (bundled; its float64 references round to the logged ones "
                   f"at all {int(has_fx.sum())} logged ticks)")
    elif mission is not False:
        mis = mission if isinstance(mission, Mission) else load_mission(mission)
        src = f"mission {mis.name!r} ({mis.source}), as given"
        if mis.name != pairs.get("mission"):
            warn.add(f"mission {mis.name!r} given, the flight flew {pairs.get('mission')!r}")
    if mis is not None:
        if abs(mis.control_dt - control_dt) > 1e-12:
            warn.add(f"mission control_dt {mis.control_dt} differs from the logged {control_dt}; using the logged one")
        return References(mission_refs(mis, tick_us), mis, src)
    if len(fx_t) == 0:
        raise ValueError(f"{path or 'the tlog'}: no FXT arrays, so the references are unknown: pass mission=")
    refs = np.full((ntick, len(ref_cols)), np.nan)
    refs[has_fx] = fx_v[fposc[has_fx]][:, ref_cols].astype(np.float64)
    # hold the last logged reference (after the mission) / the first one (before any array)
    idx = np.where(has_fx, np.arange(ntick), -1)
    np.maximum.accumulate(idx, out=idx)
    idx[idx < 0] = int(np.flatnonzero(has_fx)[0])
    held = int(np.count_nonzero(~has_fx))
    src = "logged FXT arrays (float32)" + (f"; held for the {held} ticks without one (after the mission)"
                                           if held else "")
    return References(refs[idx], None, src)


def mission_refs(mission: Mission, tick_us: np.ndarray) -> np.ndarray:
    """(N, 8) references ref_pos, ref_vel, ref_yaw, ref_yaw_rate at the ticks, as the offboard computed them."""
    out = np.empty((len(tick_us), 8), dtype=np.float64)
    for i, t_us in enumerate(np.asarray(tick_us).tolist()):
        p, v, yaw, yr = mission.reference(int(t_us) * 1e-6)
        out[i] = (*p, *v, yaw, yr)
    return out
