"""The table the commands print (fxt_offboard.analysis.tables): compact sections that fit 100 columns,
aligned, with every cell of the wide row; the wide row on request; legend and notes."""

from __future__ import annotations

import copy
import re

import pytest
from test_report import results  # the synthetic three-controller results of the report tests

from fxt_offboard.analysis.report import metrics_rows, metrics_table
from fxt_offboard.analysis.tables import (
    DEFAULT_WIDTH,
    RESULTS_DOC,
    compact_table,
    format_table,
    periodic_disturbance,
    table_notes,
)
from fxt_offboard.mission import load_mission


def _lines(text: str) -> list[str]:
    return text.splitlines()


def _widest(text: str) -> int:
    return max(len(ln) for ln in _lines(text))


def test_compact_table_fits_100_columns_and_holds_every_cell_of_the_wide_row():
    # Given three controllers whose wide row is far wider than 100 columns
    res = results()
    _header, rows = metrics_rows(res, "mean")
    assert len(metrics_table(res, step_stat="mean").splitlines()[2]) > 120
    # When the default table is rendered
    text = format_table(res)
    # Then no line is wider than 100 columns
    assert _widest(text) <= DEFAULT_WIDTH, text
    # and every value of every wide cell is in the compact one, on its controller's line
    body = compact_table(res)
    for name, row in zip(res, rows):
        mine = " ".join(ln for ln in _lines(body) if ln.startswith(name + " ") or ln == name)
        for cell in row[1:]:
            for value in re.split(r"\s*/\s*|\s+\(T_ob\s+|\)", cell):
                if value:
                    assert value in mine.split(), (name, cell, value, mine)


def test_compact_columns_line_up_with_their_headers():
    # Given the compact table of three controllers
    blocks = compact_table(results()).strip("\n").split("\n\n")
    for block in blocks:
        title, sub, rule, *rows = block.splitlines()
        # Then the rule's dashes span exactly the columns: every value ends where a subtitle ends
        first = len(rule.split(" ", 1)[0])  # the name column (left-aligned, names may have spaces)
        ends = {m.end() for m in re.finditer(r"\S+", sub) if m.start() > first}
        for row in rows:
            cells = [m for m in re.finditer(r"\S+", row) if m.start() > first]
            assert cells and {m.end() for m in cells} <= ends, (sub, row)
        # and every group title starts over the first column of its group (the rule's segments)
        starts = [m.start() for m in re.finditer(r"-+", rule)]
        for m in re.finditer(r"\S+(?: \S+)*", title):
            assert m.start() in starts, (title, rule)


def test_long_controller_names_still_fit():
    # Given controllers of one's own with long names
    res = {f"my_package.controllers:{k}": m for k, m in zip(("SlidingModeA", "SlidingModeB"), results().values())}
    # Then the table still fits 100 columns (the sections repack) and names every controller
    text = format_table(res)
    assert _widest(text) <= DEFAULT_WIDTH
    assert all(name in text for name in res)


def test_wide_table_is_the_full_row_with_legend_and_notes():
    # Given the results
    res = results()
    # When the wide table is asked for
    text = format_table(res, wide=True)
    # Then it starts with the one full row per controller of metrics_table, unchanged
    wide = metrics_table(res, step_stat="mean")
    assert text.startswith(wide)
    assert _widest(wide) > DEFAULT_WIDTH
    # and the notes follow
    assert "note: *" in text


def test_notes_explain_stars_and_never_and_point_to_the_results():
    # Given one controller that never settles and one whose observer never converges
    res = results()
    never = copy.deepcopy(res["AFxTDOBC"])
    never["observer"]["trans"]["convergence_s"]["x"] = None
    res["AFxTDOBC"] = never
    # When the notes are made, for a mission with the paper's 2 Hz force
    notes = table_notes(res, "2 Hz force")
    # Then there is one line for '*' naming BC's axis, one for 'never' naming AFxTDOBC's observer, each
    # pointing to docs/results.md and no wider than 100 columns
    star = [n for n in notes if n.startswith("note: *")]
    nev = [n for n in notes if n.startswith("note: never")]
    assert len(star) == 1 and "x: BC" in star[0] and "2 Hz force" in star[0]
    assert len(nev) == 1 and "trans: AFxTDOBC" in nev[0] and "bandwidth" in nev[0]
    assert all(RESULTS_DOC in n and len(n) <= DEFAULT_WIDTH for n in notes)
    # and without such values there is no note
    assert table_notes({"AFxTDOBC": res["ESOBC + Q 0.5 s"]}) == []


def test_an_incomplete_flight_is_marked_in_the_table_and_in_a_note():
    # Given a controller whose flight stopped at 42 of 100 s
    res = results()
    res["BC"]["run"] = {"completed": False, "t_end_s": 42.0, "duration_planned_s": 100.0, "reason": "interrupted"}
    # Then its name carries "(incomplete)" in both tables and a note says how much was flown
    for wide in (False, True):
        text = format_table(res, wide=wide)
        assert "BC (incomplete)" in text
        assert "note: incomplete: BC flew 42.0 of 100 s (interrupted)" in text


def test_periodic_disturbance_of_the_bundled_missions():
    assert periodic_disturbance(load_mission("paper_steps")) == "2 Hz force"
    assert periodic_disturbance(load_mission("hover")) is None


def test_unknown_step_statistic_is_refused():
    with pytest.raises(ValueError, match="step_stat"):
        compact_table(results(), step_stat="median")
