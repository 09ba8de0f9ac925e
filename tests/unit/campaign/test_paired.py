"""Paired comparisons (fxt_offboard/campaign/paired.py) on campaign tables with known answers."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from fxt_offboard.campaign.paired import losses, paired, ranking_line
from fxt_offboard.campaign.summary import summarize, terminal_text

F = "mission.scenario.mass_scale"


def _table(score_a, score_b, factor=None, lost_a=()) -> pa.Table:
    n = len(score_a)
    rows = []
    for i in range(n):
        for ctrl, s in (("a", score_a[i]), ("b", score_b[i])):
            lost = ctrl == "a" and i in lost_a
            rows.append({"run": len(rows), "scenario": i, "controller": ctrl, "profile": "p",
                         "outcome": "lost_control" if lost else "flown",
                         "rmse_window_x": float(s), "rmse_window_y": 0.0, "rmse_window_z": 0.0,
                         F: float(factor[i]) if factor is not None else 1.0})
    return pa.Table.from_pylist(rows)


def test_a_law_better_in_every_scenario_wins_all_and_ranks_first():
    b = np.linspace(0.05, 0.2, 100)
    p = paired(_table(b - 0.01, b))
    (q,) = p["pairs"]
    assert (q["a"], q["b"], q["n"], q["n_both_flown"]) == ("a", "b", 100, 100)
    assert q["win_rate"] == 1.0 and q["mean_diff"] == pytest.approx(-0.01)
    assert q["diff_ci"] == pytest.approx([-0.01, -0.01]) and p["ranking"] == "a < b"


def test_two_laws_alike_are_not_ranked():
    rng = np.random.default_rng(3)
    base = rng.uniform(0.05, 0.2, 200)
    p = paired(_table(base + rng.normal(0, 0.01, 200), base + rng.normal(0, 0.01, 200)))
    lo, hi = p["pairs"][0]["diff_ci"]
    assert lo < 0.0 < hi and "~" in p["ranking"] and "<" not in p["ranking"]


def test_a_lost_run_loses_its_scenario_and_leaves_the_mean_difference():
    b = np.full(10, 0.1)
    q = paired(_table(b - 0.05, b, lost_a=(0, 1, 2)))["pairs"][0]
    assert q["win_rate"] == pytest.approx(0.7) and q["n_both_flown"] == 7 and q["mean_diff"] == pytest.approx(-0.05)


def test_the_strata_show_where_the_overall_winner_loses():
    n = 300
    f = np.linspace(0.8, 1.2, n)
    b = np.full(n, 0.1)
    a = np.where(f < np.quantile(f, 2 / 3), 0.05, 0.2)  # a wins in the two lower tertiles, loses above
    s = summarize(_table(a, b, f), factors=(F,))
    q = s["paired"]["pairs"][0]
    rates = [r["win_rate"] for r in q["strata"][F]]
    assert rates[0] == 1.0 and rates[-1] == 0.0 and len(rates) == 3
    (line,) = losses(s["paired"])
    assert line.startswith(f"a loses to b where {F} is 1.07-1.2: b wins 100 % of")
    text = terminal_text(s, "Campaign t")
    assert line[:60] in text and "Paired, scenario by scenario:" in text
    assert max(len(ln) for ln in text.splitlines()) <= 100


def test_the_ranking_line_states_only_what_the_intervals_support():
    pairs = [{"a": "x", "b": "y", "diff_ci": [-0.2, -0.1], "win_ci": [0.7, 0.8]},
             {"a": "x", "b": "z", "diff_ci": [-0.3, -0.2], "win_ci": [0.8, 0.9]},
             {"a": "y", "b": "z", "diff_ci": [-0.05, 0.02], "win_ci": [0.5, 0.6]}]
    assert ranking_line({"x": 0.1, "y": 0.2, "z": 0.3}, pairs) == "x < y ~ z"
    # neighbours the other way round in the table: read from the second's side
    assert ranking_line({"y": 0.1, "x": 0.2}, pairs[:1]) == "y ~ x"
    assert ranking_line({"y": 0.1, "x": 0.2}, [{"a": "x", "b": "y", "diff_ci": [0.1, 0.2], "win_ci": [0.2, 0.3]}]) \
        == "y < x"
    # a difference the intervals call sure but the win rate cannot tell from a coin: not ranked
    assert ranking_line({"x": 0.1, "y": 0.2}, [{"a": "x", "b": "y", "diff_ci": [-1e-6, -1e-7],
                                                "win_ci": [0.5, 0.5]}]) == "x ~ y"


def test_the_intervals_are_reproducible():
    rng = np.random.default_rng(1)
    a, b = rng.uniform(0, 1, 50), rng.uniform(0, 1, 50)
    assert paired(_table(a, b)) == paired(_table(a, b))


def test_scores_within_two_percent_tie():
    b = np.full(40, 0.1)
    q = paired(_table(b * 0.99, b))["pairs"][0]  # 1 % lower in every draw: a tie, not a sweep
    assert q["win_rate"] == 0.5 and q["mean_diff"] == pytest.approx(-0.001)
    q = paired(_table(b * 0.97, b))["pairs"][0]
    assert q["win_rate"] == 1.0
