"""The verdict tables of docs/campaigns.md on hand-made rows: settled, never settled and lost
counted apart, the constant c the smallest that holds, the time bound and the band applied as
stated, the worst case per size reading "lost" or "not settled" when any run of it was; the robustness
verdict's lost runs by what ended them and its per-draw counts over the draws all four flew."""

from __future__ import annotations

import pyarrow as pa

from fxt_offboard.campaign.verdicts import bounded_time, robustness_factors, robustness_lost, settling_worst


def _rows(kind: list[str], settled: list[bool], ts: list[float], size: list[float], over: list[float],
          dist: list[float], ctrl: str = "afxtdobc", prof: str = "saturation_aware") -> pa.Table:
    n = len(kind)
    return pa.table({
        "controller": [ctrl] * n, "profile": [prof] * n, "outcome": kind, "settled_raw_pos": settled,
        "settling_raw_s_pos": ts, "t_min_s_pos": [1.0] * n, "step_size_pos": size,
        "overshoot_raw_pct_pos": over, "mission.scenario.disturbances[1].scale": dist,
    })


def test_the_bounded_time_row_counts_what_it_says():
    # Given four calm runs of t_min 1 s: two within 1.5 + 2.75 s, one past it, one lost; and one
    # overshooting 6 % of 0.5 m (inside a 5 cm band) and one 6 % of 10 m (outside)
    t = _rows(["flown", "flown", "flown", "lost_control"], [True, True, True, None], [2.0, 4.2, 4.5, None],
              [0.5, 10.0, 10.0, 10.0], [6.0, 6.0, 0.0, None], [0.0] * 4)
    row = next(ln for ln in bounded_time(t, 0.05).splitlines() if ln.startswith("| AFxTDOBC, saturation_aware | none"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    # Then: 3 settled / 0 never / 1 lost, 2 of 4 within the bound, c = 4.5 - 1.5, two overshoots
    # past 5 % of which one leaves the band, and settling / t_min over the steps of 5 m or more
    assert cells[2:] == ["3 / 0 / 1", "2 of 4", "3.00", "2 (1)", "4.20-4.50"]


def test_the_worst_case_per_size_names_a_lost_or_unsettled_run():
    t = pa.concat_tables([
        _rows(["flown", "flown"], [True, True], [1.0, 1.5], [1.0, 1.0], [0.0, 0.0], [0.0, 0.0], prof="recommended"),
        _rows(["flown", "lost_control"], [True, None], [1.0, None], [10.0, 10.0], [0.0, None], [0.0, 0.0],
              prof="recommended"),
        _rows(["flown"], [False], [15.0], [1.0], [0.0], [0.0], prof="paper"),
    ])
    lines = settling_worst(t).splitlines()
    assert lines[2].startswith("| 1 | 1.50 |") and "not settled" in lines[2]
    assert lines[3].startswith("| 10 | lost |")


LAWS = ("afxtdobc", "esobc", "ftbc", "bc")


def _draws(pos: dict[str, list[float]], lag: list[float], mass: list[float], lost: dict[tuple[str, int], str]):
    rows: dict[str, list] = {k: [] for k in ("scenario", "controller", "outcome", "outcome_reason", "rmse_window_x",
                                              "rmse_window_y", "rmse_window_z", "mean_error_window_z",
                                              "mission.scenario.motor_lag", "mission.scenario.mass_scale")}
    for c in LAWS:
        for s, p in enumerate(pos[c]):
            reason = lost.get((c, s))
            for k, v in (("scenario", s), ("controller", c), ("outcome", "lost_control" if reason else "flown"),
                         ("outcome_reason", reason), ("rmse_window_x", p), ("rmse_window_y", 0.0),
                         ("rmse_window_z", p), ("mean_error_window_z", -p), ("mission.scenario.motor_lag", lag[s]),
                         ("mission.scenario.mass_scale", mass[s])):
                rows[k].append(v)
    return pa.table(rows)


def test_lost_runs_are_counted_per_law_and_seed_by_what_ended_them():
    pos = {c: [0.1, 0.2, 0.3] for c in LAWS}
    a = _draws(pos, [0.001] * 3, [1.0] * 3, {("ftbc", 0): "hit the ground at 3.1 m/s",
                                             ("ftbc", 2): "6.2 m from the reference path for 1 s (limit 5.5 m)"})
    b = _draws(pos, [0.001] * 3, [1.0] * 3, {("afxtdobc", 1): "roll 120 deg beyond 60 deg for 0.3 s"})
    lines = robustness_lost({"seed 2": a, "seed 777": b}).splitlines()
    assert lines[0] == "| controller | lost, seed 2 | lost, seed 777 |"
    assert lines[2] == "| AFxTDOBC | 0 | 1 (1 tilt) |"
    assert lines[4] == "| FTBC | 2 (1 ground contact, 1 off the path) | 0 |"


def test_the_lowest_of_four_counts_only_draws_all_four_flew_and_lag_bands_split_the_wins():
    # Given three draws: AFxTDOBC lowest in draw 0 and 2, BC lowest in draw 1; ESOBC lost draw 2
    pos = {"afxtdobc": [0.1, 0.5, 0.1], "esobc": [0.2, 0.6, 0.2], "ftbc": [0.3, 0.7, 0.3], "bc": [0.4, 0.05, 0.4]}
    t = _draws(pos, [0.005, 0.015, 0.025], [0.9, 1.0, 1.2], {("esobc", 2): "hit the ground at 2.0 m/s"})
    rows = {ln.split("|")[1].strip(): ln.split("|")[2].strip() for ln in robustness_factors({"s": t}).splitlines()[2:]}
    # Then draw 2 is not counted, AFxTDOBC has 1 of 2 (50 %), and it beats BC in the 0.5-10 ms band
    # (draw 0) but not in 10-20 ms (draw 1); the 20-30 ms band has no draw all four flew
    assert rows["lowest error of the four (draws all four flew)"] == (
        "AFxTDOBC 1, ESOBC 0, FTBC 0, BC 1 of 2 (AFxTDOBC 50 %)")
    assert rows["AFxTDOBC below BC, motor lag 0.5-10 / 10-20 / 20-30 ms"] == "100 / 0 / - % of the draws"
    # and BC's z error (0.4, 0.05, 0.4) correlates with the mass mismatch (0.1, 0, 0.2)
    assert rows["BC: median window mean z error; r(window z RMSE, mass mismatch)"] == "0.40 m; r = 0.87"
