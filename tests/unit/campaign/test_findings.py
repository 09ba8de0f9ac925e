"""The documentation's tables from a campaign table: values per level, worst cases, missing runs,
paired comparisons."""

from __future__ import annotations

import math

import pyarrow as pa

from fxt_offboard.campaign.findings import by_value, markdown, paired, position_rmse, select


def _table():
    rows = []
    for scenario, size in enumerate((1.0, 1.0, 10.0, 10.0)):
        for ctrl, t in (("afxtdobc", size ** 0.5), ("bc", 2.0 * size ** 0.5)):
            settle = None if (ctrl == "bc" and scenario == 3) else t + 0.1 * scenario
            rows.append({"settled_pos": not (ctrl == "afxtdobc" and scenario == 1), "scenario": scenario,
                         "controller": ctrl, "profile": "recommended", "step_size_pos": size,
                         "settling_s_pos": settle, "rmse_window_x": 3.0 * t, "rmse_window_y": 4.0 * t,
                         "rmse_window_z": 0.0})
    return pa.Table.from_pylist(rows)


def test_by_value_reduces_per_level_and_names_runs_that_never_settled():
    header, rows = by_value(_table(), "step_size_pos", "settling_s_pos", reduce="max")
    assert header == ["step_size_pos", "afxtdobc (recommended)", "bc (recommended)"]
    assert rows[0] == ["1", "1.1", "2.1"]  # the worst of scenarios 0 and 1
    assert rows[1] == ["10", f"{math.sqrt(10) + 0.3:.3g}", "not settled (1/2)"]
    # and a run flagged as not settled is one too, whatever its number says
    _, rows = by_value(_table(), "step_size_pos", "settling_s_pos", reduce="max", ok="settled_pos")
    assert rows[0] == ["1", "not settled (1/2)", "2.1"]


def test_a_quantity_no_run_has_is_a_dash_and_a_level_can_be_computed():
    t = _table()
    header, rows = by_value(t, ("size [cm]", lambda tb: 100 * tb.column("step_size_pos").to_numpy()),
                            "observer_trans_rel_rms_error_window_all")
    assert header[0] == "size [cm]" and [r[0] for r in rows] == ["100", "1000"]
    assert all(c == "-" for r in rows for c in r[1:])


def test_paired_counts_wins_over_the_same_scenarios():
    t = _table()
    header, rows = paired(t, position_rmse, "afxtdobc")
    assert rows == [["recommended", "bc", "4", "100 %", "2.00 [2.00, 2.00]"]]
    assert position_rmse(select(t, {"controller": "afxtdobc", "scenario": 0}))[0] == 5.0
    assert markdown(header, rows).splitlines()[1] == "|---|---|---|---|---|"
