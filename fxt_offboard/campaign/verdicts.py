"""The verdict tables of docs/campaigns.md, from the rows of the bundled claim campaigns
(``fxt_settling``, ``disturbance_frequency``, ``bounded_time``): settling on the raw 3-D error
(docs/design.md §13.7) against the step size and against the airframe's minimum time, and the
rejection against the disturbance's frequency. Plain functions of a campaign's ``runs.parquet``
table returning Markdown, so a notebook prints what the documentation prints
(``print(bounded_time(read_runs("campaigns/bounded_time")))``); docs/regen.py writes them into
the pages.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pyarrow as pa

from fxt_offboard.campaign.rows import column, flown_mask, window_pos_rmse
from fxt_offboard.mission.loss import loss_rule

__all__ = ["settling_worst", "settling_summary", "frequency", "bounded_time", "robustness_table", "robustness_paired",
           "robustness_by_frequency", "robustness_lost", "robustness_factors", "robustness_losses", "FORCE_BANDS",
           "LAG_BANDS", "MASS_TOLS", "BOUND_C_S", "LAW"]

#: the constant the bounded-settling law is held to: settling <= 1.5 t_min + BOUND_C_S on every
#: run of the bounded-time campaign (docs/design.md §4.2)
BOUND_C_S = 2.75



def _col(t: pa.Table, key: str) -> np.ndarray:
    return np.asarray(t.column(key).to_numpy(zero_copy_only=False))


LAW = {"afxtdobc": "AFxTDOBC", "esobc": "ESOBC", "ftbc": "FTBC", "bc": "BC"}
_PROFILE = {"recommended": "R", "paper": "P", "saturation_aware": "saturation_aware"}


def _raw_settling(t: pa.Table) -> tuple[np.ndarray, np.ndarray]:
    """Each run's raw 3-D settling time [s] (NaN when it did not settle or was not flown) and
    whether it was flown."""
    flown = _col(t, "outcome") == "flown"
    settled = flown & (_col(t, "settled_raw_pos") == True)  # noqa: E712 (an object column: None where unscored)
    return np.where(settled, _col(t, "settling_raw_s_pos").astype(float), np.nan), flown


def _worst(ts: np.ndarray, flown: np.ndarray, m: np.ndarray) -> str:
    """The worst settling time of the runs in ``m``; "lost" or "not settled" when one of them was,
    "-" when there are none."""
    if not np.any(m):
        return "-"
    if not np.all(flown[m]):
        return "lost"
    if np.any(np.isnan(ts[m])):
        return "not settled"
    return f"{np.max(ts[m]):.2f}"


def settling_worst(t: pa.Table) -> str:
    """docs/campaigns.md "Settling": the worst raw settling time over the 8 diagonals, without
    disturbance, per step size, for each law with profile R and AFxTDOBC with P and saturation_aware."""
    ts, flown = _raw_settling(t)
    ctrl, prof = _col(t, "controller"), _col(t, "profile")
    calm = _col(t, "mission.scenario.disturbances[1].scale") == 0
    size = np.round(_col(t, "step_size_pos").astype(float), 3)
    cols = [(c, "recommended") for c in LAW] + [("afxtdobc", "paper"), ("afxtdobc", "saturation_aware")]
    lines = ["| step [m] | " + " | ".join(f"{LAW[c]} ({_PROFILE[p]})" for c, p in cols) + " |",
             "|---|" + "---|" * len(cols)]
    for d in sorted(set(size)):
        cells = [_worst(ts, flown, calm & (size == d) & (ctrl == c) & (prof == p)) for c, p in cols]
        lines.append(f"| {d:.3g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def settling_summary(t: pa.Table) -> str:
    """docs/campaigns.md "Settling": per law, profile and disturbance, the worst raw settling time
    from 0.1, 1 and 10 m, its growth from 1 to 10 m, the worst raw overshoot of the 1-10 m steps
    and the runs lost."""
    ts, flown = _raw_settling(t)
    ctrl, prof = _col(t, "controller"), _col(t, "profile")
    gust = _col(t, "mission.scenario.disturbances[1].scale") > 0
    size = np.round(_col(t, "step_size_pos").astype(float), 3)
    over = _col(t, "overshoot_raw_pct_pos").astype(float)
    lines = ["| controller | profile | disturbance | t(0.1 m) | t(1 m) | t(10 m) | t(10)/t(1) "
             "| overshoot, 1-10 m | lost |", "|---|---|---|---|---|---|---|---|---|"]
    for dist in (False, True):
        for p in ("recommended", "paper", "saturation_aware"):
            for c in LAW:
                m = (ctrl == c) & (prof == p) & (gust == dist)
                t01, t1, t10 = (_worst(ts, flown, m & (size == d)) for d in (0.1, 1.0, 10.0))
                ratio = f"{float(t10) / float(t1):.2f}" if "." in t10 and "." in t1 else "-"
                big = m & flown & (size >= 1.0)
                os_ = f"{np.nanmax(over[big]):.1f} %" if np.any(np.isfinite(over[big])) else "-"
                lines.append(f"| {LAW[c]} | {_PROFILE[p]} | {'(4.1)' if dist else 'none'} | {t01} | {t1} | {t10} "
                             f"| {ratio} | {os_} | {np.sum(m & ~flown)} |")
    return "\n".join(lines) + "\n"


def frequency(t: pa.Table, kind: str) -> str:
    """docs/campaigns.md "Disturbance frequency": per frequency f (the force's freq_scale x 2 Hz,
    the moment's x 1/6 Hz: the same f), each law's error and the two observers' relative errors,
    with the force alone (window position RMSE, the translational observer) or the moment alone
    (attitude RMSE over t >= t_from, the rotational observer)."""
    ctrl = _col(t, "controller")
    on = _col(t, f"mission.scenario.disturbances[{1 if kind == 'force' else 0}].scale") > 0
    f = np.round(2.0 * _col(t, "mission.scenario.disturbances[1].freq_scale").astype(float), 12)
    if kind == "force":
        err = np.sqrt(sum(_col(t, f"rmse_window_{a}").astype(float) ** 2 for a in "xyz"))
        obs = _col(t, "observer_trans_rel_rms_error_window_all")
    else:
        err = np.sqrt(sum(_col(t, f"attitude_rmse_{a}").astype(float) ** 2 for a in ("roll", "pitch", "yaw")))
        obs = _col(t, "observer_rot_rel_rms_error_window_all")
    lines = ["| f [Hz] | AFxTDOBC | ESOBC | FTBC | BC | AFxTDO error | ESO error |", "|---|---|---|---|---|---|---|"]
    flown = _col(t, "outcome") == "flown"
    for fi in sorted(set(f[on])):
        cell = {}
        for c in LAW:
            idx = np.flatnonzero(on & (f == fi) & (ctrl == c))
            if idx.size != 1:
                raise ValueError(f"{idx.size} runs of {c} at {fi:g} Hz: one expected (one profile, one draw)")
            cell[c] = int(idx[0])

        def num(v: float, i: int) -> str:
            return f"{float(v):.3g}" if flown[i] else "lost"

        cells = [num(err[cell[c]], cell[c]) for c in LAW] + [num(obs[cell[c]], cell[c]) for c in ("afxtdobc", "esobc")]
        lines.append(f"| {fi:.3g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def bounded_time(t: pa.Table, band_m: float, c_s: float = BOUND_C_S) -> str:
    """docs/campaigns.md "Bounded time": per law and profile, without and with (4.1): the runs
    settled, never settled and lost; those within 1.5 t_min + ``c_s``; the smallest c that holds
    for every settled run; the flown runs whose raw overshoot passes 5 % of the step, and those
    among them whose excursion also leaves the settling band ``band_m`` [m] (the mission's
    ``settle_band_abs``); settling / t_min on steps of 5 m or more."""
    ctrl, prof = _col(t, "controller"), _col(t, "profile")
    gust = _col(t, "mission.scenario.disturbances[1].scale") > 0
    ts, flown = _raw_settling(t)
    settled = ~np.isnan(ts)
    tmin = _col(t, "t_min_s_pos").astype(float)
    size = _col(t, "step_size_pos").astype(float)
    over_pct = _col(t, "overshoot_raw_pct_pos").astype(float)
    if np.any(flown & ~np.isfinite(over_pct)):
        raise ValueError("a flown run without a raw overshoot: the table would count it as none")
    over = flown & (over_pct > 5.0)
    over_band = over & (over_pct / 100.0 * size > band_m)
    within = settled & (ts <= 1.5 * tmin + c_s)
    big = size >= 5.0
    lines = [f"| law, profile | case | settled / never / lost | within 1.5 `t_min` + {c_s:g} s | `c` [s] "
             "| raw overshoot > 5 % (of them, past the band) | settling / `t_min`, steps of 5 m or more |",
             "|---|---|---|---|---|---|---|"]
    for p in ("saturation_aware", "recommended"):
        for c in LAW:
            for dist in (False, True):
                m = (ctrl == c) & (prof == p) & (gust == dist)
                ok = m & settled
                cs = f"{np.max(ts[ok] - 1.5 * tmin[ok]):.2f}" if ok.any() else "-"
                ratio = ts[ok & big] / tmin[ok & big]
                span = f"{np.min(ratio):.2f}-{np.max(ratio):.2f}" if ratio.size else "-"
                lines.append(
                    f"| {LAW[c]}, {'R' if p == 'recommended' else p} | {'(4.1)' if dist else 'none'} "
                    f"| {np.sum(ok)} / {np.sum(m & flown & ~settled)} / {np.sum(m & ~flown)} "
                    f"| {np.sum(m & within)} of {np.sum(m)} | {cs} | {np.sum(m & over)} ({np.sum(m & over_band)}) "
                    f"| {span} |")
    return "\n".join(lines) + "\n"


def _robust_cells(t: pa.Table, c: str) -> tuple[np.ndarray, np.ndarray]:
    m = _col(t, "controller") == c
    return m, m & flown_mask(t)


def robustness_table(tables: Mapping[str, pa.Table]) -> str:
    """docs/campaigns.md "Robustness": per law, its runs and the runs it lost with each seed's
    table (``{label: table}``, the first the reference), and over the first table's flown runs the
    window position RMSE (median [p5, p95]), the window yaw RMSE (median) and the share of rotor
    samples at a limit."""
    first = next(iter(tables.values()))
    pos, yaw, sat = window_pos_rmse(first), column(first, "rmse_window_yaw"), column(first, "effort_saturation_frac")
    lines = [f"| controller | runs | lost ({' / '.join(tables)}) | window position RMSE [m], median [p5, p95] "
             "| window yaw RMSE [rad], median | rotor samples at a limit |", "|---|---|---|---|---|---|"]
    for c in LAW:
        m, ok = _robust_cells(first, c)
        lost = " / ".join(str(int(np.sum(_robust_cells(t, c)[0] & ~flown_mask(t)))) for t in tables.values())
        p5, med, p95 = np.percentile(pos[ok], [5, 50, 95])
        lines.append(f"| {LAW[c]} | {int(np.sum(m))} | {lost} | {med:.3f} [{p5:.3f}, {p95:.3f}] "
                     f"| {np.median(yaw[ok]):.4f} | {100 * np.mean(sat[ok]):.2f} % |")
    return "\n".join(lines) + "\n"


def robustness_paired(tables: Mapping[str, pa.Table]) -> str:
    """docs/campaigns.md "Robustness": every pair of laws scenario by scenario in each table
    (:func:`fxt_offboard.campaign.paired.paired`: the first's win rate and the paired mean
    difference of the window position RMSE, with 95 % bootstrap intervals), the tables side by
    side, and each table's ranking."""
    from fxt_offboard.campaign.paired import paired

    results = {label: paired(t) for label, t in tables.items()}
    pairs = [(q["a"], q["b"]) for q in next(iter(results.values()))["pairs"]]
    lines = ["| first | second | first wins | paired mean difference of the window position RMSE [m] |",
             "|---|---|---|---|"]
    for a, b in pairs:
        qs = [next(q for q in r["pairs"] if (q["a"], q["b"]) == (a, b)) for r in results.values()]
        wins = " / ".join(f"{100 * q['win_rate']:.0f} % [{100 * q['win_ci'][0]:.0f}, {100 * q['win_ci'][1]:.0f}]"
                          for q in qs)
        diffs = " / ".join(f"{q['mean_diff']:+.3f} [{q['diff_ci'][0]:+.3f}, {q['diff_ci'][1]:+.3f}]" for q in qs)
        lines.append(f"| {LAW.get(a, a)} | {LAW.get(b, b)} | {wins} | {diffs} |")
    lines.append("")
    lines += [f"Ranking, {label}: {r['ranking']}" for label, r in results.items()]
    return "\n".join(lines) + "\n"


#: the force's frequency bands of the robustness verdict [Hz]
FORCE_BANDS = ((0.1, 0.5), (0.5, 1.0), (1.0, 3.0))


def robustness_by_frequency(t: pa.Table, ref: str = "afxtdobc") -> str:
    """docs/campaigns.md "Robustness": ``ref`` against each other law over the same draws: the share
    in which its window position RMSE is the lower and the ratio other / ``ref`` (median [p5, p95]
    over all draws, median per band of the force's frequency, :data:`FORCE_BANDS`), over the draws
    both flew."""
    f = 2.0 * column(t, "mission.scenario.disturbances[1].freq_scale")
    scen, ctrl, ok = _col(t, "scenario"), _col(t, "controller"), flown_mask(t)
    pos = window_pos_rmse(t)
    by = {(c, int(s)): (p, f_) for c, s, p, f_, k in zip(ctrl, scen, pos, f, ok) if k}
    n_band = [int(np.sum((ctrl == ref) & (f >= lo) & (f < hi if hi < FORCE_BANDS[-1][1] else f <= hi)))
              for lo, hi in FORCE_BANDS]
    heads = [f"force {lo:g}-{hi:g} Hz ({n})" for (lo, hi), n in zip(FORCE_BANDS, n_band)]
    lines = [f"| {LAW[ref]} against | all draws | " + " | ".join(heads) + " |", "|---|---|" + "---|" * len(heads)]
    for c in LAW:
        if c == ref:
            continue
        pairs = [(by[(ref, s)][0], p, fr) for (cc, s), (p, fr) in by.items() if cc == c and (ref, s) in by]
        a, b, fr = (np.array(x) for x in zip(*pairs))
        r = b / a
        p5, med, p95 = np.percentile(r, [5, 50, 95])
        cells = [f"{100 * np.mean(a < b):.0f} %, ratio {med:.2f} [{p5:.2f}, {p95:.2f}]"]
        for lo, hi in FORCE_BANDS:
            m = (fr >= lo) & ((fr < hi) if hi < FORCE_BANDS[-1][1] else (fr <= hi))
            cells.append(f"{100 * np.mean(a[m] < b[m]):.0f} %, {np.median(r[m]):.2f}" if m.any() else "-")
        lines.append(f"| {LAW[c]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: how the rule that lost a run reads in the robustness verdict (fxt_offboard.mission.loss.loss_rule)
_LOSS_KINDS = {"ground": "ground contact", "path": "off the path", "tilt": "tilt"}


def _loss_kind(outcome: str, reason: str | None) -> str:
    rule = loss_rule(reason)
    return _LOSS_KINDS[rule] if rule else outcome


def robustness_lost(tables: Mapping[str, pa.Table]) -> str:
    """docs/campaigns.md "Robustness": per law and seed (``{label: table}``), the runs not flown and
    what ended them (the first rule that fired: ground contact at speed, off the reference path,
    tilt past the failure detector's limit; or the outcome when it is not ``lost_control``)."""
    lines = ["| controller | " + " | ".join(f"lost, {label}" for label in tables) + " |",
             "|---|" + "---|" * len(tables)]
    for c in LAW:
        cells = []
        for t in tables.values():
            m = (_col(t, "controller") == c) & ~flown_mask(t)
            kinds = [_loss_kind(o, r) for o, r in zip(_col(t, "outcome")[m], _col(t, "outcome_reason")[m])]
            what = ", ".join(f"{kinds.count(k)} {k}" for k in sorted(set(kinds), key=kinds.index))
            cells.append(f"{len(kinds)}" + (f" ({what})" if kinds else ""))
        lines.append(f"| {LAW[c]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: the motor-lag bands of the robustness verdict [s]
LAG_BANDS = ((0.0005, 0.01), (0.01, 0.02), (0.02, 0.03))
#: how near the nominal mass a draw is "the mass right" in the robustness verdict (scale - 1)
MASS_TOLS = (0.02, 0.05)


def _per_draw(t: pa.Table, key: str, law: str) -> dict[int, float]:
    """A sampled value of each draw (scenario), read from ``law``'s rows."""
    return {int(s): float(v) for s, v, c in zip(_col(t, "scenario"), column(t, key), _col(t, "controller"))
            if c == law}


def robustness_factors(tables: Mapping[str, pa.Table], ref: str = "afxtdobc", weakest: str = "bc") -> str:
    """docs/campaigns.md "Robustness", the verdict's figures per seed (``{label: table}``): in how
    many draws each law has the lowest window position RMSE of the four (a draw counts where all
    four flew), how often ``ref`` beats ``weakest`` per band of motor lag (:data:`LAG_BANDS`), how
    often ``weakest`` beats ``ref`` in the top force band with the mass near nominal (:data:`MASS_TOLS`), and
    the mass mismatch's mark on ``weakest`` (the median window mean z error of its flown runs and
    the correlation of its window z RMSE with the mass mismatch, the distance of the mass scale from 1)."""
    lines = ["| | " + " | ".join(tables) + " |", "|---|" + "---|" * len(tables)]
    rows: dict[str, list[str]] = {}
    for t in tables.values():
        ctrl, scen, ok, pos = _col(t, "controller"), _col(t, "scenario"), flown_mask(t), window_pos_rmse(t)
        by = {(str(c), int(s)): p for c, s, p, k in zip(ctrl, scen, pos, ok) if k}
        draws = sorted({s for _, s in by if all((c, s) in by for c in LAW)})
        best = [min((float(by[(c, s)]), c) for c in LAW)[1] for s in draws]
        rows.setdefault("lowest error of the four (draws all four flew)", []).append(
            ", ".join(f"{LAW[c]} {best.count(c)}" for c in LAW)
            + f" of {len(draws)} ({LAW[ref]} {100 * best.count(ref) / max(len(draws), 1):.0f} %)")
        lag = _per_draw(t, "mission.scenario.motor_lag", ref)
        wins = []
        for lo, hi in LAG_BANDS:
            sel = [s for s in draws if lo <= lag[s] <= hi]
            wins.append(f"{100 * np.mean([by[(ref, s)] < by[(weakest, s)] for s in sel]):.0f}" if sel else "-")
        bands = " / ".join(f"{lo * 1e3:g}-{hi * 1e3:g}" for lo, hi in LAG_BANDS)
        rows.setdefault(f"{LAW[ref]} below {LAW[weakest]}, motor lag {bands} ms", []).append(
            " / ".join(wins) + " % of the draws")
        freq_scale = _per_draw(t, "mission.scenario.disturbances[1].freq_scale", ref)
        mass_of = _per_draw(t, "mission.scenario.mass_scale", ref)
        cells = []
        for tol in MASS_TOLS:
            sel = [s for s in draws if 2.0 * freq_scale[s] >= FORCE_BANDS[-1][0] and abs(mass_of[s] - 1.0) <= tol]
            cells.append(f"{100 * np.mean([by[(weakest, s)] < by[(ref, s)] for s in sel]):.0f} % of {len(sel)}"
                         if sel else "-")
        lo, hi = FORCE_BANDS[-1]
        tols = " / ".join(f"{100 * x:g}" for x in MASS_TOLS)
        rows.setdefault(f"{LAW[weakest]} below {LAW[ref]}, force {lo:g}-{hi:g} Hz, mass within {tols} %", []).append(
            " / ".join(cells))
        w = (ctrl == weakest) & ok
        mz, z = column(t, "mean_error_window_z")[w], column(t, "rmse_window_z")[w]
        mass = np.abs(column(t, "mission.scenario.mass_scale")[w] - 1.0)
        rows.setdefault(f"{LAW[weakest]}: median window mean z error; r(window z RMSE, mass mismatch)", []).append(
            f"{np.median(np.abs(mz)):.2f} m; r = {np.corrcoef(z, mass)[0, 1]:.2f}")
    lines += [f"| {k} | " + " | ".join(v) + " |" for k, v in rows.items()]
    return "\n".join(lines) + "\n"


def robustness_losses(tables: Mapping[str, pa.Table], factors: Sequence[str]) -> str:
    """docs/campaigns.md "Robustness": per seed, where a law loses although it wins overall (the
    strata of the sampled ``factors`` whose win-rate interval lies on the other side of 50 %;
    :func:`fxt_offboard.campaign.paired.losses`, as the campaign summary prints them)."""
    from fxt_offboard.campaign.paired import losses, paired

    lines = []
    for label, t in tables.items():
        found = losses(paired(t, factors))
        lines += [f"- {label}: " + ("none" if not found else found[0])] + [f"  - {x}" for x in found[1:]]
    return "\n".join(lines) + "\n"
