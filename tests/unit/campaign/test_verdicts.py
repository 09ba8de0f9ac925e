"""The verdict tables of docs/campaigns.md on hand-made rows: settled, never settled and lost
counted apart, the constant c the smallest that holds, the time bound and the band applied as
stated, the worst case per size reading "lost" or "not settled" when any run of it was."""

from __future__ import annotations

import pyarrow as pa

from fxt_offboard.campaign.verdicts import bounded_time, settling_worst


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
    row = next(ln for ln in bounded_time(t).splitlines() if ln.startswith("| AFxTDOBC, saturation_aware | none"))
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
