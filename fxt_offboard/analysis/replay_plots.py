"""Generic plots of any tlog against time (``fxt replay --plot``), with mode changes and arming
marked."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from fxt_offboard.analysis.figure import agg_figure
from fxt_offboard.analysis.plots_common import envelope
from fxt_offboard.analysis.replay import log_start_us, mode_timeline, source_key, source_label
from fxt_offboard.base.earth import MapProjection
from fxt_offboard.mavlink.tlog import TlogContents

__all__ = ["write_generic_plots", "local_from_global", "ModeMarks", "new_figure", "save_figure",
           "draw_line"]

log = logging.getLogger(__name__)

DPI = 110
LINE_WIDTH = 0.9


def _by_source(contents: TlogContents, msg_type: str) -> list[tuple[str, dict[str, np.ndarray]]]:
    """``arrays`` of one type split by source (label ``"sys/comp"``), in time order; [] when absent."""
    if not len(contents.select(msg_type)):
        return []
    a = contents.arrays(msg_type)
    keys = source_key(a["_sysid"], a["_compid"])
    out = []
    for k in np.unique(keys).tolist():
        sel = np.flatnonzero(keys == k)
        sel = sel[np.argsort(a["_time_us"][sel], kind="stable")]
        out.append((source_label(k // 256, k % 256), {f: v[sel] for f, v in a.items()}))
    return out


def _t(a: dict[str, np.ndarray], t0_us: int) -> np.ndarray:
    return (a["_time_us"].astype(np.int64) - t0_us) * 1e-6


def draw_line(ax: Axes, t: np.ndarray, y: np.ndarray, **kw: Any) -> None:
    ax.plot(*envelope(t, np.asarray(y, dtype=np.float64)), linewidth=LINE_WIDTH, **kw)


class ModeMarks:
    """Mode changes (and arm/disarm) drawn as vertical lines on every axes, labelled on the top one."""

    def __init__(self, modes: list[dict], arming: list[dict]) -> None:
        self.modes = modes
        self.arming = [e for e in arming if not e.get("initial")]

    def draw(self, axs: list[Axes]) -> None:
        for i, ax in enumerate(axs):
            for m in self.modes:
                ax.axvline(m["t"], color="0.45", linestyle="--", linewidth=0.8, zorder=0)
            for e in self.arming:
                ax.axvline(e["t"], color="tab:red" if e["event"] == "arm" else "tab:green", linestyle=":",
                           linewidth=1.0, zorder=0)
            if i == 0:
                self._label(ax)

    def _label(self, ax: Axes) -> None:
        """The mode labels inside the top axes: horizontal, one text row per label in turn (so close
        transitions do not overlap), on the side of the line that has room."""
        lo, hi = ax.get_xlim()
        trans = ax.get_xaxis_transform()
        labels = self._labels(ax)
        rows = max(1, min(len(labels), 4))
        for k, (t, text) in enumerate(labels):
            right = (t - lo) > 0.6 * (hi - lo)  # near the right edge: text to the left of the line
            ax.text(t, 0.97 - 0.14 * (k % rows), (text + " ") if right else (" " + text), transform=trans,
                    va="top", ha="right" if right else "left", fontsize="x-small", color="0.2", clip_on=True,
                    bbox={"facecolor": "white", "alpha": 0.75, "edgecolor": "none", "pad": 0.5}, zorder=6)

    def _labels(self, ax: Axes) -> list[tuple[float, str]]:
        """One label per mode transition ("MODE", plus the arming state when it changed); transitions
        closer than 2 % of the time axis share one label."""
        lo, hi = ax.get_xlim() if ax.has_data() else (0.0, 1.0)
        close = 0.02 * max(hi - lo, 1e-9)
        out: list[tuple[float, list[str]]] = []
        prev: dict[tuple[int, int], bool] = {}
        for m in self.modes:
            src = (m["sysid"], m["compid"])
            text = m["mode"]
            if prev.get(src) != m["armed"]:
                text += " armed" if m["armed"] else " disarmed"
            prev[src] = m["armed"]
            if out and m["t"] - out[-1][0] < close:
                if out[-1][1][-1] != text:
                    out[-1][1].append(text)
            else:
                out.append((m["t"], [text]))
        return [(t, " > ".join(texts)) for t, texts in out]


def new_figure(title: str, rows: int, height: float = 2.0) -> tuple[Figure, list[Axes]]:
    fig = agg_figure((10.0, 0.9 + height * rows), layout="constrained")
    fig.suptitle(title)
    axs = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0].tolist()
    return fig, axs


def save_figure(fig: Figure, axs: list[Axes], marks: ModeMarks, path: Path) -> Path:
    marks.draw(axs)
    for ax in axs:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize="x-small", ncol=4)
    axs[-1].set_xlabel("time since log start [s] (dashed: mode change, dotted: arm red / disarm green)")
    fig.savefig(path, dpi=DPI)
    log.debug("wrote %s", path)
    return path


def _suffix(label: str, many: bool) -> str:
    return f" {label}" if many else ""


def local_from_global(lat_e7: np.ndarray, lon_e7: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """GLOBAL_POSITION_INT lat/lon [deg * 1e7] -> (north, east) [m] from the first fix, with PX4's
    projection (:class:`fxt_offboard.base.earth.MapProjection`), the one the SITL and PX4 stream
    their positions with."""
    lat = np.asarray(lat_e7, dtype=np.float64) * 1e-7
    lon = np.asarray(lon_e7, dtype=np.float64) * 1e-7
    if len(lat) == 0:
        return lat, lon
    north, east = MapProjection(float(lat[0]), float(lon[0])).project(lat, lon)
    return np.asarray(north, dtype=np.float64), np.asarray(east, dtype=np.float64)


def _plot_position(contents: TlogContents, t0: int, marks: ModeMarks, out: Path) -> Path | None:
    """``position_ned.png`` from LOCAL_POSITION_NED, else ``position_global.png`` from GLOBAL_POSITION_INT."""
    local = _by_source(contents, "LOCAL_POSITION_NED")
    if local:
        fig, axs = new_figure("Position in the local NED frame (LOCAL_POSITION_NED; z down, drawn as up = -z)", 3)
        many = len(local) > 1
        for label, a in local:
            t = _t(a, t0)
            draw_line(axs[0], t, a["x"], label="x" + _suffix(label, many))
            draw_line(axs[1], t, a["y"], label="y" + _suffix(label, many))
            draw_line(axs[2], t, -a["z"].astype(np.float64), label="-z" + _suffix(label, many))
        axs[0].set_ylabel("x north [m]")
        axs[1].set_ylabel("y east [m]")
        axs[2].set_ylabel("up (-z) [m]")
        return save_figure(fig, axs, marks, out / "position_ned.png")
    glob = _by_source(contents, "GLOBAL_POSITION_INT")
    fixes = []
    for label, a in glob:
        ok = (a["lat"] != 0) | (a["lon"] != 0)
        if ok.any():
            fixes.append((label, {k: v[ok] for k, v in a.items()}))
    if not fixes:
        return None
    fig, axs = new_figure("Position, north-east-up from the first fix (GLOBAL_POSITION_INT, PX4's projection)", 3)
    many = len(fixes) > 1
    for label, a in fixes:
        t = _t(a, t0)
        north, east = local_from_global(a["lat"], a["lon"])
        draw_line(axs[0], t, north, label="north" + _suffix(label, many))
        draw_line(axs[1], t, east, label="east" + _suffix(label, many))
        draw_line(axs[2], t, a["relative_alt"].astype(np.float64) * 1e-3, label="relative alt" + _suffix(label, many))
    axs[0].set_ylabel("north [m]")
    axs[1].set_ylabel("east [m]")
    axs[2].set_ylabel("relative alt (up) [m]")
    return save_figure(fig, axs, marks, out / "position_global.png")


def _plot_attitude(contents: TlogContents, t0: int, marks: ModeMarks, path: Path) -> Path | None:
    att = _by_source(contents, "ATTITUDE")
    if not att:
        return None
    fig, axs = new_figure("Attitude of the FRD body in NED (ATTITUDE, ZYX Euler; yaw unwrapped)", 3)
    many = len(att) > 1
    for label, a in att:
        t = _t(a, t0)
        for ax, f in zip(axs, ("roll", "pitch", "yaw")):
            y = a[f].astype(np.float64)
            if f == "yaw":
                y = np.unwrap(y)
            draw_line(ax, t, np.degrees(y), label=f + _suffix(label, many))
    for ax, f in zip(axs, ("roll", "pitch", "yaw (from north, clockwise)")):
        ax.set_ylabel(f"{f} [deg]", fontsize="small")
    return save_figure(fig, axs, marks, path)


def _plot_outputs(contents: TlogContents, t0: int, marks: ModeMarks, path: Path) -> Path | None:
    servo = _by_source(contents, "SERVO_OUTPUT_RAW")
    act = _by_source(contents, "ACTUATOR_OUTPUT_STATUS")
    if not servo and not act:
        return None
    fig, axs = new_figure("Rotor / servo outputs", int(bool(servo)) + int(bool(act)), height=2.6)
    i = 0
    if servo:
        ax = axs[i]
        i += 1
        many = len(servo) > 1
        for label, a in servo:
            t = _t(a, t0)
            for ch in range(1, 9):
                y = a[f"servo{ch}_raw"]
                if np.any(y != 0):
                    draw_line(ax, t, y, label=f"servo{ch}" + _suffix(label, many))
        ax.set_ylabel("SERVO_OUTPUT_RAW [us]")
    if act:
        ax = axs[i]
        many = len(act) > 1
        for label, a in act:
            t = _t(a, t0)
            vals = a["actuator"].astype(np.float64)
            for j in range(vals.shape[1]):  # the outputs in use: any non-zero value
                if not np.any(np.nan_to_num(vals[:, j]) != 0):
                    continue
                draw_line(ax, t, vals[:, j], label=f"actuator[{j}]" + _suffix(label, many))
        ax.set_ylabel("ACTUATOR_OUTPUT_STATUS\n(as sent; ours: rad/s)")
    return save_figure(fig, axs, marks, path)


def _plot_setpoints(contents: TlogContents, t0: int, marks: ModeMarks, path: Path) -> Path | None:
    panels: list[tuple[str, list[tuple[str, np.ndarray, np.ndarray]]]] = []
    for msg, _what in (("ATTITUDE_TARGET", "attitude target"), ("SET_ATTITUDE_TARGET", "SET_ATTITUDE_TARGET")):
        srcs = _by_source(contents, msg)
        if not srcs:
            continue
        many = len(srcs) > 1
        rates, thrust = [], []
        for label, a in srcs:
            t = _t(a, t0)
            for f, axis in (("body_roll_rate", "roll"), ("body_pitch_rate", "pitch"), ("body_yaw_rate", "yaw")):
                rates.append((axis + _suffix(label, many), t, a[f]))
            thrust.append(("thrust" + _suffix(label, many), t, a["thrust"]))
        panels.append((f"{msg}\nbody rates FRD [rad/s]", rates))
        panels.append((f"{msg}\nthrust [0..1]", thrust))
    srcs = _by_source(contents, "SET_ACTUATOR_CONTROL_TARGET")
    if srcs:
        many = len(srcs) > 1
        lines = []
        for label, a in srcs:
            t = _t(a, t0)
            ctl = a["controls"].astype(np.float64)
            for j in range(ctl.shape[1]):
                if np.any(np.nan_to_num(ctl[:, j]) != 0):
                    lines.append((f"controls[{j}]" + _suffix(label, many), t, ctl[:, j]))
        panels.append(("SET_ACTUATOR_CONTROL_TARGET\ncontrols (normalized)", lines))
    srcs = _by_source(contents, "NAV_CONTROLLER_OUTPUT")
    if srcs:
        many = len(srcs) > 1
        ang, err = [], []
        for label, a in srcs:
            t = _t(a, t0)
            ang += [("nav_roll" + _suffix(label, many), t, a["nav_roll"]),
                    ("nav_pitch" + _suffix(label, many), t, a["nav_pitch"])]
            err += [("alt_error [m]" + _suffix(label, many), t, a["alt_error"]),
                    ("xtrack_error [m]" + _suffix(label, many), t, a["xtrack_error"]),
                    ("wp_dist [m]" + _suffix(label, many), t, a["wp_dist"])]
        panels.append(("NAV_CONTROLLER_OUTPUT\nroll/pitch [deg]", ang))
        panels.append(("NAV_CONTROLLER_OUTPUT\nerrors [m]", err))
    if not panels:
        return None
    fig, axs = new_figure("Setpoints (as sent: body rates in FRD, normalized thrust and controls)", len(panels))
    for ax, (ylabel, lines) in zip(axs, panels):
        for label, t, y in lines:
            draw_line(ax, t, y, label=label)
        ax.set_ylabel(ylabel, fontsize="small")
    return save_figure(fig, axs, marks, path)


def write_generic_plots(contents: TlogContents, out_dir: str | os.PathLike[str],
                        summary: dict | None = None, on_figure: Callable[[Path], None] | None = None) -> list[Path]:
    """PNG figures vs time of any tlog; a figure is skipped when its messages are absent.

    ``position_ned.png`` (LOCAL_POSITION_NED), else ``position_global.png`` (GLOBAL_POSITION_INT in
    local metres north, east and up around the first fix), ``attitude_ned.png`` (ATTITUDE roll/pitch/yaw
    of the FRD body in NED, in deg, yaw unwrapped), ``outputs.png`` (SERVO_OUTPUT_RAW
    servo1..8 and/or ACTUATOR_OUTPUT_STATUS), ``setpoints.png`` (ATTITUDE_TARGET, SET_ATTITUDE_TARGET,
    SET_ACTUATOR_CONTROL_TARGET, NAV_CONTROLLER_OUTPUT, whichever are present). Autopilot mode
    changes are dashed vertical lines (labelled), arm/disarm dotted. Time is seconds since the log
    start. ``summary`` (from :func:`summarize` of the same contents) saves recomputing the modes;
    ``on_figure(path)`` after each figure is written (progress). Returns the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not len(contents):
        return []
    if summary is not None:
        modes, arming = summary.get("modes", []), summary.get("arming", [])
    else:
        modes, arming = mode_timeline(contents)
    marks = ModeMarks(modes, arming)
    t0 = log_start_us(contents)
    paths = []
    for fn, name in ((_plot_position, None), (_plot_attitude, "attitude_ned.png"),
                     (_plot_outputs, "outputs.png"), (_plot_setpoints, "setpoints.png")):
        p = fn(contents, t0, marks, out / name) if name else fn(contents, t0, marks, out)
        if p is not None:
            paths.append(p)
            if on_figure is not None:
                on_figure(p)
    log.info("wrote %d generic figure(s) to %s", len(paths), out)
    return paths
