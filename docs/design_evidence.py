"""The measured evidence of docs/design.md (§7, §10.2, §11, §14 and the deviations of §15): the
paper mission flown in process with one key changed at a time, each row beside the flight it is
compared with. ``docs/regen.py`` writes :func:`evidence` into the block ``design.evidence``; the
prose of design.md quotes its rows by their id.

A variant is data: the profile, the laws, the changed keys (the dotted keys of a campaign:
``profile.common.coriolis``, ``mission.scenario.motor_lag``) and the extra figures its claim needs
beyond the standard columns.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fxt_offboard.campaign.verdicts import LAW
from fxt_offboard.mission.loss import loss_rule

LAWS = tuple(LAW)
_PROFILE = {"paper": "P", "recommended": "R"}
NO_DIST = {"mission.scenario.disturbances[0].scale": 0.0, "mission.scenario.disturbances[1].scale": 0.0}
NO_FORCE = {"mission.scenario.disturbances[1].scale": 0.0}


@dataclass(frozen=True)
class Variant:
    """One row group of the evidence table: ``keys`` changed on ``profile`` for each of ``laws``."""

    id: str
    what: str
    profile: str
    laws: tuple[str, ...] = LAWS
    keys: Mapping[str, Any] = field(default_factory=dict)
    extras: tuple[str, ...] = ()


def _seg(flog, t0: float, t1: float) -> np.ndarray:
    return (flog.t >= t0) & (flog.t <= t1)


def _tilt_rms(r) -> str:
    """RMS tilt over 8-15 s (after the first step, before any disturbance) [rad]."""
    flog = r.log
    m = _seg(flog, 8.0, 15.0)
    roll, pitch = flog.euler[m, 0], flog.euler[m, 1]
    return f"tilt RMS 8-15 s {np.sqrt(np.mean(roll ** 2 + pitch ** 2)):.2g} rad"


def _lumped_rot(r) -> str:
    """RMS of the true rotational lumped disturbance in roll and pitch over the window [rad/s²]."""
    flog = r.log
    m = _seg(flog, *r.metrics["params"]["window"])
    rms = np.sqrt(np.mean(flog.d_true_rot[m, :2] ** 2, axis=0))
    return f"lumped rot. RMS roll/pitch {rms[0]:.1f}/{rms[1]:.1f} rad/s²"


def _rmse_xy(r) -> str:
    e = r.metrics["rmse"]
    return f"RMSE t ≥ 2 s x/y {e['x']:.3f}/{e['y']:.3f} m"


def _overshoot_y_80(r) -> str:
    step = next(s for s in r.metrics["steps"] if s["t"] == 80.0)
    return f"y overshoot at 80 s {step['axes']['y']['overshoot_pct']:.0f} %"


def _mean_error(r) -> str:
    e = r.metrics["mean_error_window"]
    return "window mean error x/y/z " + "/".join(f"{100 * e[a]:+.1f}" for a in "xyz") + " cm"


def _obs_trans(r) -> str:
    if not (r.metrics["observer"] or {}).get("trans"):
        return ""
    return f"trans. observer error {r.metrics['observer']['trans']['rel_rms_error_window']['all']:.2f}"


def _max_xy(r) -> str:
    e = r.metrics["max_abs_window"]
    return f"window max x/y {e['x']:.2f}/{e['y']:.2f} m"


def _iae(r) -> str:
    e = r.metrics["iae"]
    return "IAE x/y/z/yaw " + "/".join(f"{e[a]:.2f}" for a in ("x", "y", "z", "yaw"))


EXTRAS: Mapping[str, Callable[[Any], str]] = {
    "tilt_rms": _tilt_rms, "lumped_rot": _lumped_rot, "rmse_xy": _rmse_xy, "overshoot_y_80": _overshoot_y_80,
    "mean_error": _mean_error, "obs_trans": _obs_trans, "max_xy": _max_xy, "iae": _iae}
NEEDS_LOG = {"tilt_rms", "lumped_rot"}

PRINTED = {f"profile.afxtdobc.observer_{o}.formula": "paper" for o in ("trans", "rot")}
_KHZ = {"mission.control_rate_hz": 1000.0}

#: every variant the prose of docs/design.md quotes, by id
VARIANTS: tuple[Variant, ...] = (
    Variant("P", "profile P as shipped", "paper", extras=("rmse_xy", "overshoot_y_80", "obs_trans")),
    Variant("R", "profile R as shipped", "recommended", extras=("mean_error", "obs_trans", "lumped_rot", "iae")),
    Variant("P-1k", "profile P, 1 kHz control", "paper", keys=_KHZ),
    Variant("R-1k", "profile R, 1 kHz control", "recommended", keys=_KHZ),
    Variant("D2", "the printed L2 and r1 (`formula = \"paper\"`, both observers)", "recommended", ("afxtdobc",),
            PRINTED, ("obs_trans",)),
    Variant("D8-P", "`coriolis = false`", "paper", keys={"profile.common.coriolis": False}),
    Variant("D8-R", "`coriolis = false`", "recommended", keys={"profile.common.coriolis": False}),
    Variant("D14-P", "ESO `mode = \"literal\"`", "paper", ("esobc",), {"profile.esobc.mode": "literal"}),
    Variant("D14-P-1k", "ESO `mode = \"literal\"`, 1 kHz control", "paper", ("esobc",),
            {"profile.esobc.mode": "literal", **_KHZ}),
    Variant("D14-R", "ESO `mode = \"literal\"`", "recommended", ("esobc",), {"profile.esobc.mode": "literal"}),
    Variant("D14-poles-P", "ESO `mode = \"poles\"`", "paper", ("esobc",), {"profile.esobc.mode": "poles"}),
    Variant("D14-poles-R", "ESO `mode = \"poles\"`", "recommended", ("esobc",), {"profile.esobc.mode": "poles"}),
    Variant("D16", "the (4.1) moments in N m (`moment_mode = \"literal\"`)", "recommended",
            keys={"mission.scenario.disturbances[0].moment_mode": "literal"}),
    Variant("D17", "`time_base = \"onset\"` on both disturbances", "recommended",
            keys={"mission.scenario.disturbances[0].time_base": "onset",
                  "mission.scenario.disturbances[1].time_base": "onset"}),
    Variant("D18-P", "`use_psi_meas = false` (the desired yaw in (3.41))", "paper",
            keys={"profile.common.use_psi_meas": False}, extras=("rmse_xy", "overshoot_y_80")),
    Variant("D18-R", "`use_psi_meas = false`", "recommended", keys={"profile.common.use_psi_meas": False}),
    Variant("D19-P", "no prefilter (`prefilter_wf = 0`)", "paper", keys={"profile.common.prefilter_wf": 0.0},
            extras=("max_xy",)),
    Variant("D19-R", "no prefilter (`prefilter_wf = 0`)", "recommended", ("afxtdobc",),
            {"profile.common.prefilter_wf": 0.0}),
    Variant("D20-P", "no disturbance", "paper", keys=NO_DIST, extras=("tilt_rms",)),
    Variant("D20-R0", "no disturbance, linear zones off (`delta = 0`)", "recommended", ("afxtdobc", "ftbc"),
            {**NO_DIST, "profile.afxtdobc.position.delta": 0.0, "profile.afxtdobc.attitude.delta": 0.0,
             "profile.ftbc.delta_pos": 0.0, "profile.ftbc.delta_att": 0.0}, ("tilt_rms",)),
    Variant("D20-R", "no disturbance", "recommended", keys=NO_DIST, extras=("tilt_rms", "iae")),
    Variant("NF-P", "no (4.1) force", "paper", keys=NO_FORCE),
    Variant("NF-R", "no (4.1) force", "recommended", keys=NO_FORCE, extras=("iae",)),
    Variant("Q", "the Q-filter on (`q_tau = 0.5`, §7.5)", "recommended", keys={"profile.common.q_tau": 0.5}),
    Variant("EPS", "no smoothing (`eps = 0`, §7.4)", "recommended", ("afxtdobc",),
            {"profile.afxtdobc.observer_trans.eps": 0.0, "profile.afxtdobc.observer_rot.eps": 0.0}),
    Variant("EUL-P", "plain Euler command filters (`filt_disc = \"euler\"`, §11)", "paper", ("afxtdobc",),
            {"profile.common.filt_disc": "euler"}),
    Variant("EUL-R", "plain Euler command filters (`filt_disc = \"euler\"`, §11)", "recommended",
            keys={"profile.common.filt_disc": "euler"}),
    Variant("J07", "plant J = 0.7 J0", "recommended", keys={"mission.scenario.inertia_scale": 0.7}),
    Variant("LAG", "20 ms motor lag", "recommended", keys={"mission.scenario.motor_lag": 0.02}),
)


def _outcome(o) -> str:
    """*flown*, or *lost* with the rule that fired (design §13.6) and its time."""
    return "flown" if o.flown else f"lost ({loss_rule(o.reason) or o.kind}) at {o.t_s:.1f} s"


def fly_variants(variants: tuple[Variant, ...] = VARIANTS) -> list[tuple[Variant, str, Any]]:
    """Every (variant, law) flight, in the order of ``variants``."""
    from fxt_offboard.analysis.batch import Run, fly_batch
    from fxt_offboard.control.gains import load_profile
    from fxt_offboard.mission import load_mission

    base = load_mission("paper_steps")
    plan = [(v, c) for v in variants for c in v.laws]
    out: list[tuple[Variant, str, Any]] = []
    for logs in (False, True):
        part = [(v, c) for v, c in plan if bool(NEEDS_LOG & set(v.extras)) == logs]
        runs = [Run(base, c, load_profile(v.profile), profile_name=v.profile).varied(dict(v.keys)) for v, c in part]
        out += [(v, c, r) for (v, c), r in zip(part, fly_batch(runs, logs=logs))] if runs else []
    order = {(v.id, c): i for i, (v, c) in enumerate(plan)}
    return sorted(out, key=lambda x: order[(x[0].id, x[1])])


def evidence(variants: tuple[Variant, ...] = VARIANTS) -> str:
    """The evidence table: per variant and law the outcome (design §13.6), the disturbance-window
    RMSE x / y / z [m] / yaw [rad], the share of rotor samples at a limit and the variant's extras."""
    lines = ["| id | what changes | profile | law | outcome | window RMSE x / y / z / yaw | rotors at a limit "
             "| more |", "|---|---|---|---|---|---|---|---|"]
    last = None
    for v, c, r in fly_variants(variants):
        w = r.metrics["rmse_window"]
        rmse = " / ".join(f"{w[a]:.4f}" for a in ("x", "y", "z", "yaw")) if r.outcome.flown else "-"
        sat = f"{100 * r.metrics['effort']['saturation_frac']:.1f} %"
        more = "; ".join(x for e in v.extras if (x := EXTRAS[e](r))) if r.outcome.flown else ""
        head = (v.id, v.what, _PROFILE[v.profile]) if v.id != last else ("", "", "")
        last = v.id
        lines.append(f"| {' | '.join(head)} | {LAW[c]} | {_outcome(r.outcome)} | {rmse} | {sat} | {more} |")
    return "\n".join(lines) + "\n"


#: the isolated observer's step (1 N on the 0.468 kg airframe) and the (4.1) force's amplitude [m/s²]
D_STEP = 1.0 / 0.468


def _isolated_rows() -> list[str]:
    import dataclasses
    import math

    from fxt_offboard.analysis.isolated import isolated_afxtdo, last_exit
    from fxt_offboard.control.observers import afxtdo_gains

    fixed = afxtdo_gains(1.5, 1.2, 10.0, 3, 5)
    cases = (("Table 1, fixed L2 and r1 (§7.2)", fixed),
             ("Table 1, the printed L2 and r1 (D2, D4)", afxtdo_gains(1.5, 1.2, 10.0, 3, 5, formula="paper")),
             ("fixed, `h_hat^5` in the adaptation (D3)", dataclasses.replace(fixed, adapt_exp=5.0)))
    rows = []
    for label, g in cases:
        step = isolated_afxtdo(g, lambda _t: D_STEP, 8.0)
        t10 = last_exit(step.t_s, step.d_hat - step.d, 0.1 * D_STEP)
        sine = isolated_afxtdo(g, lambda t: D_STEP * math.sin(4 * math.pi * t), 12.0)
        w = sine.t_s >= 6.0
        ratio = np.sqrt(np.mean((sine.d_hat[w] - sine.d[w]) ** 2)) / np.sqrt(np.mean(sine.d[w] ** 2))
        rows.append(f"| isolated, {label} | {t10:.2f} s | h_hat peak {step.h_hat.max():.2f}, at 8 s "
                    f"{step.h_hat[-1]:.3g}; error at 8 s {abs(step.d_hat[-1] - D_STEP):.1e} m/s² "
                    f"| {ratio:.3f} |")
    return rows


def _band_cell(bands: Mapping[str, Mapping[str, float | None]] | None) -> str:
    if not bands:
        return "-"
    cells = []
    for b in ("10", "5", "2"):
        vals = list(bands[b].values())
        cells.append("never" if any(v is None for v in vals) else f"{max(vals):.2f} s")
    return " / ".join(cells)


def observer_evidence() -> str:
    """design §7.3 and deviations D2, D3, D5, D21, D24: the isolated translational AFxTDO on a step
    of 2.14 m/s² (the last exit from the 10 % band on the raw error) and on the (4.1) force's 2 Hz
    sinusoid of the same amplitude (RMS error / RMS signal after 6 s); and the closed loop of
    ``missions/constant_disturbance.toml`` (J = J0, step disturbances): each observer's last exit
    from the 10 / 5 / 2 % bands of its 0.5 s moving RMS error, the slowest axis."""
    from fxt_offboard.analysis.study import simulate

    lines = ["| observer | 10 % band, step | more | 2 Hz: RMS error / RMS signal |", "|---|---|---|---|",
             *_isolated_rows()]
    lines += ["", "| closed loop, `constant_disturbance` | translational, 10 / 5 / 2 % | rotational, 10 / 5 / 2 % |",
              "|---|---|---|"]
    for profile in ("recommended", "paper"):
        metrics = simulate("constant_disturbance", "all", profile).metrics
        for c in ("afxtdobc", "esobc"):
            ob = metrics[c]["observer"]
            trans, rot = (_band_cell(ob[k].get("convergence_s_bands")) for k in ("trans", "rot"))
            lines.append(f"| {LAW[c]}, profile {_PROFILE[profile]} | {trans} | {rot} |")
    return "\n".join(lines) + "\n"
