"""Figures of a ULog against time (``fxt replay FILE.ulg --plot DIR``), in PX4's frames (NED / FRD),
with the flight modes and arming of ``vehicle_status`` marked as on the tlog figures
(:mod:`fxt_offboard.analysis.replay_plots`). A figure whose topics are absent is skipped."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
from pyulog import ULog

from fxt_offboard.analysis.replay_plots import ModeMarks, draw_line, new_figure, save_figure
from fxt_offboard.analysis.replay_ulog import mode_events
from fxt_offboard.base.rotations import euler_zyx_from_quat_array

__all__ = ["write_ulog_plots"]

log = logging.getLogger(__name__)


def _topic(ulog: ULog, name: str) -> dict[str, np.ndarray] | None:
    try:
        return ulog.get_dataset(name).data
    except (KeyError, IndexError, ValueError):
        return None


def _time(d: dict[str, np.ndarray], t0: int) -> np.ndarray:
    return (d["timestamp"].astype(np.int64) - t0) * 1e-6


def euler_deg_from_q(d: dict[str, np.ndarray], prefix: str) -> np.ndarray:
    """ZYX roll, pitch, yaw [deg] (3, N) of quaternions ``prefix[0..3]`` (w, x, y, z), yaw unwrapped."""
    q = np.stack([d[f"{prefix}[{i}]"].astype(np.float64) for i in range(4)], axis=1)
    roll, pitch, yaw = euler_zyx_from_quat_array(q).T
    ok = np.isfinite(yaw)
    if ok.any():
        yaw[ok] = np.unwrap(yaw[ok])
    return np.degrees(np.stack([roll, pitch, yaw]))


def _position(ulog: ULog, t0: int, marks: ModeMarks, path: Path) -> Path | None:
    lp = _topic(ulog, "vehicle_local_position")
    if lp is None:
        return None
    sp = _topic(ulog, "vehicle_local_position_setpoint")
    fig, axs = new_figure("vehicle_local_position (NED)", 3)
    for ax, k in zip(axs, "xyz"):
        draw_line(ax, _time(lp, t0), lp[k], label=k)
        if sp is not None and np.isfinite(sp[k]).any():
            draw_line(ax, _time(sp, t0), sp[k], label=f"{k} setpoint", linestyle="--")
        ax.set_ylabel(f"{k} [m]")
    return save_figure(fig, axs, marks, path)


def _attitude(ulog: ULog, t0: int, marks: ModeMarks, path: Path) -> Path | None:
    att = _topic(ulog, "vehicle_attitude")
    if att is None:
        return None
    sp = _topic(ulog, "vehicle_attitude_setpoint")
    e = euler_deg_from_q(att, "q")
    e_sp = euler_deg_from_q(sp, "q_d") if sp is not None else None
    fig, axs = new_figure("vehicle_attitude (FRD body in NED, ZYX Euler)", 3)
    for i, (ax, name) in enumerate(zip(axs, ("roll", "pitch", "yaw"))):
        draw_line(ax, _time(att, t0), e[i], label=name)
        if sp is not None and e_sp is not None and np.isfinite(e_sp[i]).any():
            draw_line(ax, _time(sp, t0), e_sp[i], label=f"{name} setpoint", linestyle="--")
        ax.set_ylabel(f"{name} [deg]")
    return save_figure(fig, axs, marks, path)


def _rates(ulog: ULog, t0: int, marks: ModeMarks, path: Path) -> Path | None:
    av = _topic(ulog, "vehicle_angular_velocity")
    if av is None:
        return None
    sp = _topic(ulog, "vehicle_rates_setpoint")
    fig, axs = new_figure("vehicle_angular_velocity and vehicle_rates_setpoint (FRD)", 3)
    for i, (ax, name) in enumerate(zip(axs, ("roll", "pitch", "yaw"))):
        draw_line(ax, _time(av, t0), np.degrees(av[f"xyz[{i}]"].astype(np.float64)), label=f"{name} rate")
        if sp is not None and np.isfinite(sp[name]).any():
            draw_line(ax, _time(sp, t0), np.degrees(sp[name].astype(np.float64)), label=f"{name} rate setpoint",
                      linestyle="--")
        ax.set_ylabel(f"{name} rate [deg/s]")
    return save_figure(fig, axs, marks, path)


def _actuators(ulog: ULog, t0: int, marks: ModeMarks, path: Path) -> Path | None:
    mot, out = _topic(ulog, "actuator_motors"), _topic(ulog, "actuator_outputs")
    panels = [(d, title) for d, title in ((mot, "actuator_motors control [0..1]"),
                                          (out, "actuator_outputs output")) if d is not None]
    if not panels:
        return None
    fig, axs = new_figure("actuators", len(panels))
    for ax, (d, title) in zip(axs, panels):
        prefix = "control" if d is mot else "output"
        n = int(np.max(d["noutputs"])) if "noutputs" in d and len(d["noutputs"]) else 4
        for i in range(min(n, 8)):
            y = d.get(f"{prefix}[{i}]")
            if y is not None and np.isfinite(y).any():
                draw_line(ax, _time(d, t0), y, label=f"{i + 1}")
        ax.set_ylabel(title, fontsize="small")
    return save_figure(fig, axs, marks, path)


def write_ulog_plots(ulog: ULog, out_dir: str | os.PathLike[str]) -> list[Path]:
    """``position_ned.png``, ``attitude_ned.png``, ``rates_frd.png``, ``actuators.png`` (those whose
    topics are in the log); time in seconds since the log start. Returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    modes, arming = mode_events(ulog)
    marks = ModeMarks(modes, arming)
    t0 = int(ulog.start_timestamp)
    paths = []
    for fn, name in ((_position, "position_ned.png"), (_attitude, "attitude_ned.png"), (_rates, "rates_frd.png"),
                     (_actuators, "actuators.png")):
        p = fn(ulog, t0, marks, out / name)
        if p is not None:
            paths.append(p)
    log.info("wrote %d ULog figure(s) to %s", len(paths), out)
    return paths
