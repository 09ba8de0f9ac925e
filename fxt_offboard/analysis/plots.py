"""PNG figures of one or more flights, in the spirit of the paper's Figures 2-8 (the mission of
docs/design.md §12), drawn to show the comparison the tables make (docs/design.md §13).

Every time plot shades the disturbance window and marks the disturbance onsets. Errors, attitudes,
rotor speeds and disturbance estimates are drawn as small multiples (one panel per controller, the
same axes for all) next to a zoomed panel of a few seconds inside the window, where the 2 Hz force,
its estimate and the controllers' answers are readable; error axes are scaled to the window, so
centimetres show (the metre-sized reference steps run off scale). Frames are the paper's (ENU
inertial z up, FLU body, ZYX Euler angles), named in the titles and in the file names that depend
on them.

Uses :class:`matplotlib.figure.Figure` with the Agg canvas directly, never pyplot, so nothing global
(backend, open figures) is touched and it is safe in threads and headless runs. Units are SI as in
the log (m, rad, rad/s, m/s^2, rad/s^2); no rescaling.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes

from fxt_offboard.analysis.figure import agg_figure
from fxt_offboard.analysis.metrics import MetricWindows
from fxt_offboard.analysis.plots_common import MAX_BUCKETS, envelope, slug
from fxt_offboard.base.rotations import wrap_pi
from fxt_offboard.sim.flightlog import FlightLog

__all__ = ["write_plots", "slug", "envelope", "zoom_interval", "window_limits", "PLOT_FILES", "MAX_BUCKETS"]

log = logging.getLogger(__name__)

DPI = 110
"""Resolution of the PNG files [dots per inch]."""
REF_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.1}
"""Line style of the mission reference."""
DESIRED_STYLE = {"color": "black", "linestyle": "--", "linewidth": 0.9, "zorder": 5}
"""Line style of the desired attitude, drawn over the measured one."""
LINE_WIDTH = 0.9
ZOOM_S = 3.0
"""Width of the zoomed panels [s]: six periods of the paper's 2 Hz force."""
WINDOW_COLOR = "#f3dfb3"
ZOOM_COLOR = "0.55"
PLOT_FILES = ("positions_enu.png", "attitude_enu.png", "rotors.png", "errors_translational.png",
              "errors_rotational.png")
"""The comparison figures, in the order written (then ``disturbance_<controller>.png`` per observer)."""


# ------------------------------------------------------------------------------------------ helpers


def _colors(names: Sequence[str]) -> dict[str, str]:
    return {n: f"C{i % 10}" for i, n in enumerate(names)}


def zoom_interval(t: np.ndarray, window: tuple[float, float] | None, width: float = ZOOM_S) -> tuple[float, float]:
    """``width`` seconds centred in the disturbance window (inside the log), or in the log's middle."""
    t0, t1 = (float(t[0]), float(t[-1])) if len(t) else (0.0, 1.0)
    if window is not None and window[0] < t1 and window[1] > t0:
        lo, hi = max(window[0], t0), min(window[1], t1)
    else:
        lo, hi = t0, t1
    mid = 0.5 * (lo + hi)
    half = 0.5 * min(width, hi - lo if hi > lo else width)
    return mid - half, mid + half


class _Canvas:
    """A figure, its window, onsets and zoom interval, and the drawing every panel shares."""

    def __init__(self, title: str, rows: int, cols: int, windows: MetricWindows | None, first: FlightLog,
                 width_ratios: Sequence[float] | None = None, height: float = 1.9, col_w: float = 3.3):
        self.fig = agg_figure((max(9.0, 1.2 + col_w * sum(width_ratios or [1.0] * cols)), 1.1 + height * rows),
                              layout="constrained")
        self.fig.suptitle(title)
        self.axs = self.fig.subplots(rows, cols, squeeze=False, sharex="col",
                                     gridspec_kw={"width_ratios": width_ratios} if width_ratios else None)
        self.window = None if windows is None else (float(windows.window[0]), float(windows.window[1]))
        self.onsets = [(float(first.meta.extra[k]), label, style) for k, label, style in
                       (("onset_rot", "moment on", "-."), ("onset_trans", "force on", ":"))
                       if first.meta.extra.get(k) is not None]
        self.zoom = zoom_interval(first.t, self.window)

    def full(self, ax: Axes, zoom_box: bool = True) -> None:
        """Whole-run panel: window shaded, onsets, where the zoom is."""
        if self.window is not None:
            ax.axvspan(*self.window, color=WINDOW_COLOR, alpha=0.6, zorder=0, linewidth=0,
                       label=f"disturbance window {self.window[0]:g}-{self.window[1]:g} s")
        for t_on, label, style in self.onsets:
            ax.axvline(t_on, color="tab:purple", linestyle=style, linewidth=1.0, label=label, zorder=1)
        if zoom_box:
            ax.axvspan(*self.zoom, facecolor="none", edgecolor=ZOOM_COLOR, hatch="////", linewidth=0.0,
                       zorder=0, label="zoomed")

    def zoomed(self, ax: Axes) -> None:
        ax.set_xlim(*self.zoom)
        for t_on, _, style in self.onsets:
            if self.zoom[0] <= t_on <= self.zoom[1]:
                ax.axvline(t_on, color="tab:purple", linestyle=style, linewidth=1.0, zorder=1)
        if self.window is not None and self.window[0] <= self.zoom[0] and self.zoom[1] <= self.window[1]:
            ax.set_facecolor("#fbf3e1")  # inside the window: its colour, lighter

    def legend(self, ax: Axes | None = None, ncol: int = 6) -> None:
        """One figure legend below the panels, with every distinct label of the figure."""
        seen: dict[str, Artist] = {}
        for a in ([ax] if ax is not None else self.axs.flat):
            for h, lab in zip(*a.get_legend_handles_labels()):
                seen.setdefault(lab, h)
        if seen:
            self.fig.legend(list(seen.values()), list(seen), loc="outside lower center",
                            ncol=max(1, min(ncol, len(seen))), fontsize="small")

    def save(self, path: Path) -> Path:
        for ax in self.axs.flat:
            ax.grid(True, alpha=0.3)
        for ax in self.axs[-1, :]:
            ax.set_xlabel("time t [s]")
        self.fig.savefig(path, dpi=DPI)
        log.debug("wrote %s", path)
        return path


def _line(ax: Axes, t: np.ndarray, y: np.ndarray, **kw) -> None:
    ax.plot(*envelope(t, np.asarray(y, dtype=float)), **kw)


def _zline(ax: Axes, t: np.ndarray, y: np.ndarray, zoom: tuple[float, float], **kw) -> None:
    m = (t >= zoom[0] - 0.05) & (t <= zoom[1] + 0.05)
    ax.plot(t[m], np.asarray(y, dtype=float)[m], **kw)


def window_limits(logs: Mapping[str, FlightLog], get: Callable[[FlightLog], np.ndarray],
                   window: tuple[float, float] | None) -> tuple[float, float] | None:
    """Symmetric y limits holding every controller's signal in the window (1.3 x the largest |value|)."""
    if window is None:
        return None
    peak = 0.0
    for flog in logs.values():
        m = (flog.t >= window[0]) & (flog.t < window[1])
        y = np.asarray(get(flog), dtype=float)[m]
        y = y[np.isfinite(y)]
        if y.size:
            peak = max(peak, float(np.max(np.abs(y))))
    return (-1.3 * peak, 1.3 * peak) if peak > 0.0 else None


# ------------------------------------------------------------------------------------------ figures


def _positions(logs: Mapping[str, FlightLog], out: Path, windows: MetricWindows | None) -> Path:
    """Paper Fig. 2 / 5: x, y, z and yaw (unwrapped) against the mission reference, all controllers."""
    first = next(iter(logs.values()))
    colors = _colors(list(logs))
    c = _Canvas("Position and yaw tracking (ENU, z up)", 4, 1, windows, first, height=2.0, col_w=9.0)
    rows = [("x east [m]", lambda f: f.pos[:, 0], lambda f: f.pos_ref[:, 0]),
            ("y north [m]", lambda f: f.pos[:, 1], lambda f: f.pos_ref[:, 1]),
            ("z up [m]", lambda f: f.pos[:, 2], lambda f: f.pos_ref[:, 2]),
            ("yaw psi [rad]", lambda f: np.unwrap(f.euler[:, 2]), lambda f: np.unwrap(f.yaw_ref))]
    for (ylabel, get, ref), ax in zip(rows, c.axs[:, 0]):
        c.full(ax, zoom_box=False)
        for name, flog in logs.items():
            _line(ax, flog.t, get(flog), color=colors[name], linewidth=LINE_WIDTH, label=name)
        _line(ax, first.t, ref(first), label="reference", **REF_STYLE)
        ax.set_ylabel(ylabel)
    c.legend()
    return c.save(out / "positions_enu.png")


def _multiples(logs: Mapping[str, FlightLog], rows: Sequence[tuple[str, Callable[[FlightLog], np.ndarray]]],
               title: str, path: Path, windows: MetricWindows | None, scale_to_window: bool,
               desired: Sequence[Callable[[FlightLog], np.ndarray]] | None = None) -> Path:
    """One row per signal; one column per controller (whole run, same y axes) and a last column
    zoomed into the window with every controller overlaid; optional desired signal drawn on top."""
    names = list(logs)
    colors = _colors(names)
    first = next(iter(logs.values()))
    n = len(names)
    c = _Canvas(title, len(rows), n + 1, windows, first, width_ratios=[1.0] * n + [1.2])
    for r, (ylabel, get) in enumerate(rows):
        lim = window_limits(logs, get, c.window) if scale_to_window else None
        zax = c.axs[r, n]
        c.zoomed(zax)
        for k, (name, flog) in enumerate(logs.items()):
            ax = c.axs[r, k]
            c.full(ax)
            _line(ax, flog.t, get(flog), color=colors[name], linewidth=LINE_WIDTH, label=name)
            _zline(zax, flog.t, get(flog), c.zoom, color=colors[name], linewidth=LINE_WIDTH + 0.3, label=name)
            if desired is not None:
                _line(ax, flog.t, desired[r](flog), label="desired eta_d", **DESIRED_STYLE)
                _zline(zax, flog.t, desired[r](flog), c.zoom, color=colors[name], linestyle="--",
                       linewidth=LINE_WIDTH, zorder=5)
            if r == 0:
                ax.set_title(name, fontsize="medium")
            if lim is not None:
                ax.set_ylim(*lim)
        for ax in c.axs[r, 1:n]:  # the same y axis for every controller
            ax.sharey(c.axs[r, 0])
        c.axs[r, 0].set_ylabel(ylabel)
        if r == 0:
            zax.set_title(f"zoom {c.zoom[0]:.1f}-{c.zoom[1]:.1f} s", fontsize="medium")
    c.legend()
    return c.save(path)


def _errors_translational(logs: Mapping[str, FlightLog], out: Path, windows: MetricWindows | None) -> Path:
    """Paper Fig. 7: translational (and yaw) tracking errors measured - reference."""
    rows = [("e_x [m]", lambda f: f.pos_error()[:, 0]), ("e_y [m]", lambda f: f.pos_error()[:, 1]),
            ("e_z [m]", lambda f: f.pos_error()[:, 2]), ("e_psi [rad]", lambda f: f.pos_error()[:, 3])]
    return _multiples(logs, rows, "Tracking errors, measured - reference (ENU; yaw wrapped); y axes scaled to the "
                      "disturbance window, the reference steps run off scale", out / "errors_translational.png",
                      windows, scale_to_window=True)


def _att_error(flog: FlightLog) -> np.ndarray:
    d = flog.euler - flog.euler_des
    d[:, 2] = wrap_pi(d[:, 2])
    return d


def _errors_rotational(logs: Mapping[str, FlightLog], out: Path, windows: MetricWindows | None) -> Path:
    """Paper Fig. 8: attitude errors eta - eta_d."""
    rows = [("e_phi [rad]", lambda f: _att_error(f)[:, 0]), ("e_theta [rad]", lambda f: _att_error(f)[:, 1]),
            ("e_psi [rad]", lambda f: _att_error(f)[:, 2])]
    return _multiples(logs, rows, "Attitude errors eta - eta_d (ZYX Euler, yaw wrapped); y axes scaled to the "
                      "disturbance window", out / "errors_rotational.png", windows, scale_to_window=True)


def _attitude(logs: Mapping[str, FlightLog], out: Path, windows: MetricWindows | None) -> Path:
    """Paper Fig. 3 / 6: roll, pitch, yaw (unwrapped) of each controller, its desired attitude on top."""
    rows = [("roll phi [rad]", lambda f: f.euler[:, 0]), ("pitch theta [rad]", lambda f: f.euler[:, 1]),
            ("yaw psi [rad]", lambda f: np.unwrap(f.euler[:, 2]))]
    desired = [lambda f: f.euler_des[:, 0], lambda f: f.euler_des[:, 1], lambda f: np.unwrap(f.euler_des[:, 2])]
    return _multiples(logs, rows, "Euler angles of the FLU body in ENU (solid) and the prefiltered desired attitude "
                      "eta_d (dashed, on top)", out / "attitude_enu.png", windows, scale_to_window=False,
                      desired=desired)


def _rotors(logs: Mapping[str, FlightLog], out: Path, windows: MetricWindows | None) -> Path:
    """Paper Fig. 4: rotor speed commands, one row per controller (whole run | zoom), hover speed dotted."""
    first = next(iter(logs.values()))
    c = _Canvas("Rotor speed commands (after allocation and saturation)", len(logs), 2, windows, first,
                width_ratios=[2.2, 1.0], height=1.8, col_w=4.0)
    for r, (name, flog) in enumerate(logs.items()):
        ax, zax = c.axs[r, 0], c.axs[r, 1]
        c.full(ax)
        c.zoomed(zax)
        for i in range(4):
            _line(ax, flog.t, flog.rotor_cmd[:, i], color=f"C{i}", linewidth=0.7, label=f"rotor {i + 1}")
            _zline(zax, flog.t, flog.rotor_cmd[:, i], c.zoom, color=f"C{i}", linewidth=LINE_WIDTH)
        for a in (ax, zax):
            a.axhline(flog.meta.hover_omega, color="black", linestyle=":", linewidth=1.0, label="hover Omega_h")
        ax.set_ylabel(f"{name}\nOmega [rad/s]")
        zax.sharey(ax)
    c.axs[0, 1].set_title(f"zoom {c.zoom[0]:.1f}-{c.zoom[1]:.1f} s", fontsize="medium")
    c.legend()
    return c.save(out / "rotors.png")


def _has_observer(flog: FlightLog) -> bool:
    return not (np.all(np.isnan(flog.d_hat_trans)) and np.all(np.isnan(flog.d_hat_rot)))


def _disturbance(name: str, flog: FlightLog, path: Path, windows: MetricWindows | None) -> Path:
    """Disturbance estimates vs the true lumped disturbance, translational and rotational, each over
    the whole run and zoomed into the window."""
    c = _Canvas(f"{name}: disturbance estimate vs truth", 3, 4, windows, flog, width_ratios=[1.6, 1.0, 1.6, 1.0])
    cols = (("trans", ("x", "y", "z"), "m/s^2", "translational (ENU)"),
            ("rot", ("phi", "theta", "psi"), "rad/s^2", "rotational (Euler accelerations)"))
    for j, (kind, axes, unit, what) in enumerate(cols):
        d_hat = getattr(flog, f"d_hat_{kind}")
        d_true = getattr(flog, f"d_true_{kind}")
        none = np.all(np.isnan(d_hat))
        for k in range(3):
            ax, zax = c.axs[k, 2 * j], c.axs[k, 2 * j + 1]
            c.full(ax)
            c.zoomed(zax)
            _line(ax, flog.t, d_true[:, k], color="black", linewidth=LINE_WIDTH, label="true (lumped)")
            _line(ax, flog.t, d_hat[:, k], color="C3", linewidth=LINE_WIDTH, alpha=0.85, label="estimate")
            _zline(zax, flog.t, d_true[:, k], c.zoom, color="black", linewidth=LINE_WIDTH + 0.2)
            _zline(zax, flog.t, d_hat[:, k], c.zoom, color="C3", linewidth=LINE_WIDTH + 0.2)
            ax.set_ylabel(f"d_{axes[k]} [{unit}]")
        title = f"{what} observer" + (" (none: no estimate logged)" if none else "")
        c.axs[0, 2 * j].set_title(title, fontsize="medium")
        c.axs[0, 2 * j + 1].set_title(f"zoom {c.zoom[0]:.1f}-{c.zoom[1]:.1f} s", fontsize="medium")
    c.legend()
    return c.save(path)


def write_plots(logs: Mapping[str, FlightLog], out_dir: str | Path,
                windows: MetricWindows | None = None) -> list[Path]:
    """Write the comparison figures of ``logs`` (``{controller name: log}``) into ``out_dir``.

    The mission of docs/design.md §12 as the paper shows it (Figures 2-8); the quantities are those of the
    metrics of docs/design.md §13 (tracking error measured - reference, attitude error eta - eta_d, rotor
    commands). ``windows`` (the mission's metric windows) gives the disturbance window that is shaded,
    zoomed into and used to scale the error axes.

    Files (:data:`PLOT_FILES`): ``positions_enu.png`` (x, y, z, yaw with reference, paper Fig. 2/5),
    ``attitude_enu.png`` (Euler angles with desired, Fig. 3/6), ``rotors.png`` (Fig. 4),
    ``errors_translational.png`` and ``errors_rotational.png`` (Fig. 7/8) and, per controller with
    an observer, ``disturbance_<slug>.png`` (estimates vs truth). Returns the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not logs:
        return []
    paths = [
        _positions(logs, out, windows),
        _attitude(logs, out, windows),
        _rotors(logs, out, windows),
        _errors_translational(logs, out, windows),
        _errors_rotational(logs, out, windows),
    ]
    used: set[str] = set()
    for name, flog in logs.items():
        if not _has_observer(flog):
            continue
        stem, k = f"disturbance_{slug(name)}", 1
        while stem in used:  # two names with the same slug must not overwrite each other
            k += 1
            stem = f"disturbance_{slug(name)}_{k}"
        used.add(stem)
        paths.append(_disturbance(name, flog, out / f"{stem}.png", windows))
    log.info("wrote %d figure(s) to %s", len(paths), out)
    return paths
