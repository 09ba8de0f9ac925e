"""The verdict tables of docs/tuning.md, from the rows of an evaluation (``fxt evaluate``'s cells,
each run's campaign row tagged with its ``campaign`` and ``profile``): every tuned profile against
its law's profile R and the tuned profiles against each other, scenario by scenario with the run
cost of the tuning objective as the score (a run not flown loses to any flown one), with
bootstrap intervals and per tertile of the force's frequency (:mod:`fxt_offboard.campaign.paired`).
Plain functions returning Markdown; docs/regen.py writes them into the page.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pyarrow as pa

from fxt_offboard.campaign.paired import paired
from fxt_offboard.campaign.verdicts import LAW
from fxt_offboard.tuning.objective import objective, run_cost, run_failed

__all__ = ["objective_table", "vs_recommended_table", "ranking_table", "losses_list", "tail_table"]

_PROFILE = {"recommended": "R"}


_FREQ = "mission.scenario.disturbances[1].freq_scale"  # (x 2 Hz: the (4.1) force's frequency)


def _eval_rows(rows_all: list[dict], campaign_name: str, pairs: list[tuple[str, str]]) -> pa.Table:
    """The evaluation's runs of ``campaign_name`` by these (controller, profile), in this order."""
    rows = [r for r in rows_all if r["campaign"] == campaign_name]
    out = [r for c, p in pairs for r in rows if r["controller"] == c and r["profile"] == p]
    return pa.Table.from_pylist(out)


def _paired_score(row: dict) -> float:
    """A run's cost as fxt tune scores it, +inf for a run not flown (it loses to any flown one)."""
    return math.inf if run_failed(row) else run_cost(row)


def _run_costs(t: pa.Table) -> np.ndarray:
    return np.array([_paired_score(r) for r in t.to_pylist()])


def _paired_cost(t: pa.Table) -> dict:
    return paired(t, [_FREQ], score=_run_costs, score_name="run cost (the tuning objective's)")


def _pct(v: float | None, ci: list) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.0f} %" + (f" [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]" if None not in ci else "")


def _diff(v: float | None, ci: list) -> str:
    if v is None:
        return "-"
    return f"{v:+.3g}" + (f" [{ci[0]:+.3g}, {ci[1]:+.3g}]" if None not in ci else "")


def objective_table(rows: list[dict], campaigns: Sequence[str], paper: Mapping[str, Mapping[str, float]]) -> str:
    """docs/tuning.md: per law, profile R and its tuned profile on each test campaign (the mean run
    cost, the mean of the worst 10 %, the runs not flown) and on the paper mission (``paper[law]``:
    the run costs of :func:`fxt_offboard.tuning.tune.paper_mission`, "base" and "tuned")."""
    heads = [f"J {n}" for n in campaigns] + [f"cvar10 {n}" for n in campaigns]
    heads += [f"not flown {n}" for n in campaigns] + ["paper mission"]
    lines = ["| law | profile | " + " | ".join(heads) + " |", "|---|---|" + "---|" * len(heads)]
    for c in LAW:
        for prof, key in (("recommended", "base"), (f"tuned-{c}", "tuned")):
            objs = [objective(_eval_rows(rows, n, [(c, prof)]).to_pylist()) for n in campaigns]
            cells = [f"{o.value:.4g}" for o in objs] + [f"{o.cvar10:.4g}" for o in objs]
            cells += [f"{o.failures} / {o.runs}" for o in objs] + [f"{paper[c][key]:.4g}"]
            lines.append(f"| {LAW[c]} | {_PROFILE.get(prof, 'tuned')} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def vs_recommended_table(rows: list[dict], campaigns: Sequence[str]) -> str:
    """docs/tuning.md: each tuned profile against its law's profile R, scenario by scenario on each
    test campaign (the share of scenarios it wins, the paired mean difference of the run cost), and
    on the first test campaign per tertile of the force's frequency."""
    first = campaigns[0]
    strata_heads: list[str] = []
    lines: list[str] = []
    for c in LAW:
        cells: list[str] = []
        strata: list[str] = []
        for n in campaigns:
            q = _paired_cost(_eval_rows(rows, n, [(c, f"tuned-{c}"), (c, "recommended")]))["pairs"][0]
            cells += [_pct(q["win_rate"], q["win_ci"]), _diff(q["mean_diff"], q["diff_ci"])]
            if n == first:
                bins = q["strata"][_FREQ]
                strata_heads = [f"{first}, force {2 * b['low']:.2g}-{2 * b['high']:.2g} Hz" for b in bins]
                strata = [_pct(b["win_rate"], b["win_ci"]) for b in bins]
        lines.append(f"| {LAW[c]} | " + " | ".join(cells + strata) + " |")
    heads = [h for n in campaigns for h in (f"{n}: tuned wins", f"{n}: cost tuned - R")] + strata_heads
    return "\n".join(["| law | " + " | ".join(heads) + " |", "|---|" + "---|" * len(heads), *lines]) + "\n"


def ranking_table(rows: list[dict], campaigns: Sequence[str]) -> str:
    """docs/tuning.md: the tuned profiles against each other on each test campaign: the ranking (a
    ``<`` only where both intervals agree) and every pair's win rate and paired cost difference."""
    def named(label: str) -> str:  # "afxtdobc/tuned-afxtdobc" -> "tuned AFxTDOBC"
        for c, law in LAW.items():
            label = label.replace(f"{c}/tuned-{c}", f"tuned {law}")
        return label

    out = []
    for n in campaigns:
        p = _paired_cost(_eval_rows(rows, n, [(c, f"tuned-{c}") for c in LAW]))
        out += [f"On {n}: {named(p['ranking'])}", "", "| first | second | first wins | cost first - second |",
                "|---|---|---|---|"]
        out += [f"| {named(q['a'])} | {named(q['b'])} | {_pct(q['win_rate'], q['win_ci'])} "
                f"| {_diff(q['mean_diff'], q['diff_ci'])} |" for q in p["pairs"]]
        out.append("")
    return "\n".join(out)


def losses_list(rows: list[dict], campaigns: Sequence[str], factors: Sequence[str]) -> str:
    """docs/tuning.md: where each tuned profile loses to its law's profile R, or wins against it
    where it loses overall: on each test campaign, every tertile of a sampled factor (``factors``:
    the campaign's varied keys) whose win-rate interval lies on the other side of 50 %
    (:func:`fxt_offboard.campaign.paired.losses`)."""
    from fxt_offboard.campaign.paired import losses

    out = []
    for n in campaigns:
        for c in LAW:
            t = _eval_rows(rows, n, [(c, f"tuned-{c}"), (c, "recommended")])
            present = [f for f in factors if f in t.column_names]
            p = paired(t, present, score=_run_costs, score_name="run cost")
            found = [x.replace(f"{c}/tuned-{c}", "tuned").replace(f"{c}/recommended", "R") for x in losses(p)]
            out.append(f"- {n}, {LAW[c]}: " + ("; ".join(found) if found else "no stratum against the overall result"))
    return "\n".join(out) + "\n"


def tail_table(rows: list[dict], campaign_name: str) -> str:
    """docs/tuning.md: where the worst tenth of each profile's runs lies on ``campaign_name`` (the
    runs the cvar10 objective scores): how many of them have the force in each band of
    :data:`fxt_offboard.campaign.verdicts.FORCE_BANDS`, and their median force amplitude (times the
    (4.1) force's)."""
    from fxt_offboard.campaign.verdicts import FORCE_BANDS

    heads = " / ".join(f"{lo:g}-{hi:g}" for lo, hi in FORCE_BANDS)
    lines = [f"| law | profile | worst tenth on {campaign_name}: force {heads} Hz | its median force amplitude |",
             "|---|---|---|---|"]
    for c in LAW:
        for prof in ("recommended", f"tuned-{c}"):
            t = _eval_rows(rows, campaign_name, [(c, prof)]).to_pylist()
            n_tail = max(1, math.ceil(len(t) / 10))
            worst = sorted(t, key=_paired_score, reverse=True)[:n_tail]
            f = [2.0 * r[_FREQ] for r in worst]
            last = FORCE_BANDS[-1][1]
            counts = [sum(1 for x in f if lo <= x < hi or (hi == last and x == hi)) for lo, hi in FORCE_BANDS]
            amp = float(np.median([r["mission.scenario.disturbances[1].scale"] for r in worst]))
            lines.append(f"| {LAW[c]} | {_PROFILE.get(prof, 'tuned')} | {' / '.join(map(str, counts))} of {len(worst)} "
                         f"| {amp:.2f} |")
    return "\n".join(lines) + "\n"
