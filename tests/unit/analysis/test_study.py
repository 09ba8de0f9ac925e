"""The Python API (fxt_offboard.simulate / compare, Results) and the per-tick flight tables."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import fxt_offboard
from fxt_offboard.analysis.flight_table import FLIGHT_COLUMNS, flight_columns, write_flight_tables
from fxt_offboard.analysis.results import Results, run_block
from fxt_offboard.sim.flightlog import LOG_FIELDS


@pytest.fixture(scope="module")
def hover():
    """bc and esobc on the 10 s hover mission (about 0.2 s each)."""
    return fxt_offboard.simulate("hover", "bc,esobc")


def test_importing_the_package_loads_nothing_heavy():
    # When a fresh interpreter imports the package and looks the API up
    code = ("import sys, fxt_offboard; heavy = [m for m in ('numpy', 'matplotlib', 'pymavlink') if m in sys.modules]; "
            "from fxt_offboard import load_mission, simulate, compare, Results; "
            "print(heavy, 'matplotlib' in sys.modules, sorted(set(fxt_offboard.__all__) - set(dir(fxt_offboard))))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    # Then the import itself loads neither numpy nor matplotlib nor pymavlink, the API does not load
    # matplotlib, and every exported name is there
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["[]", "False", "[]"]


def test_simulate_returns_the_results_the_cli_prints(hover):
    # Given two controllers flown through the API
    res = hover
    # Then the results map the names to the metrics dicts of docs/json-schema.md, with their logs
    assert isinstance(res, Results) and list(res) == ["bc", "esobc"] and len(res) == 2
    assert set(res["bc"]) >= {"rmse", "rmse_window", "steps", "effort", "timing", "run"}
    assert res["bc"]["run"] == {"completed": True, "t_end_s": pytest.approx(10.0), "duration_planned_s": 10.0,
                                "reason": None, "outcome": {"kind": "flown", "t_s": None, "reason": None}}
    assert len(res.logs["esobc"]) == 2500 and res.interrupted is None
    # and the table is the one the commands print (header, sections, legend)
    text = str(res)
    assert text.splitlines()[0].startswith("mission hover") and "RMSE t>=0s" in text
    assert max(len(ln) for ln in text.splitlines()) <= 100
    assert "<table" in res._repr_html_()


def test_an_interrupt_keeps_the_controllers_that_finished():
    # Given a progress callback that behaves like Ctrl-C halfway through the second controller
    def progress(name):
        def tick(frac):
            if name == "esobc" and frac > 0.5:
                raise KeyboardInterrupt
        return tick

    # When the API flies three controllers
    res = fxt_offboard.simulate("hover", ["bc", "esobc", "ftbc"], progress=progress)
    # Then the first one is kept, the second named as interrupted, the third not flown
    assert list(res) == ["bc"] and res.interrupted == "esobc"
    assert res.json_meta()["interrupted"] == "esobc"


def test_compare_writes_the_report_of_given_results(hover, tmp_path):
    # When the report of the flights is written (no figures: quick)
    res = fxt_offboard.compare(hover, tmp_path / "R", plots=False, command="fxt compare hover")
    # Then the folder holds the tables, the JSON, command.txt and index.html, and says so
    names = sorted(p.name for p in res.report_files)
    assert names == ["command.txt", "index.html", "metrics.json", "metrics.md"]
    assert sorted(p.name for p in (tmp_path / "R").iterdir()) == names
    doc = json.loads((tmp_path / "R" / "metrics.json").read_text())
    assert list(doc["controllers"]) == ["bc", "esobc"] and doc["extra"]["command"] == "fxt compare hover"
    page = (tmp_path / "R" / "index.html").read_text()
    assert "<table" in page and "fxt compare hover" in page and "numpy" in page


def test_flight_columns_name_every_field_with_frame_and_unit(hover):
    # Given a flight log
    flog = hover.logs["bc"]
    cols = flight_columns(flog)
    # Then every field becomes one column per axis, named prefix_axis_unit, in LOG_FIELDS order
    assert set(FLIGHT_COLUMNS) == set(LOG_FIELDS)
    want = sum(max(1, c) for c, _ in LOG_FIELDS.values())
    assert len(cols) == want and list(cols)[:4] == ["t_s", "pos_enu_x_m", "pos_enu_y_m", "pos_enu_z_m"]
    assert {"euler_roll_rad", "omega_flu_p_rad_s", "rotor_cmd_4_rad_s", "d_hat_trans_enu_z_m_s2",
            "moment_ext_flu_x_n_m", "thrust_cmd_n", "saturated"} <= set(cols)
    assert np.array_equal(cols["pos_enu_z_m"], flog.pos[:, 2])


def test_csv_export_round_trips_exactly(hover, tmp_path):
    # When both logs are exported as CSV
    paths = write_flight_tables(hover.logs, tmp_path, "csv")
    # Then there is one file per controller whose values read back bit for bit (NaN as nan)
    assert [p.name for p in paths] == ["bc.csv", "esobc.csv"]
    with paths[1].open(newline="") as fh:
        rows = list(csv.reader(fh))
    head, data = rows[0], rows[1:]
    cols = flight_columns(hover.logs["esobc"])
    assert head == list(cols) and len(data) == len(hover.logs["esobc"])
    for j, name in enumerate(head):
        got = np.array([float(r[j]) for r in data])
        assert np.array_equal(got, cols[name], equal_nan=True), name


def test_parquet_export(hover, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    (path,) = write_flight_tables({"bc": hover.logs["bc"]}, tmp_path, "parquet")
    table = pq.read_table(path)
    assert table.column_names == list(flight_columns(hover.logs["bc"]))
    assert np.array_equal(table.column("t_s").to_numpy(), hover.logs["bc"].t)


def test_run_block_tells_a_short_record_from_a_whole_one(hover):
    flog = hover.logs["bc"]
    assert run_block(flog, 10.0)["completed"] is True
    short = run_block(flog, 12.0, "interrupted")
    assert short["completed"] is False and short["reason"] == "interrupted"
    assert math.isclose(short["t_end_s"], 10.0)
    assert run_block(flog, None)["completed"] is None
