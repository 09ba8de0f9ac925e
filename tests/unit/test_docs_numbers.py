"""The numbers of docs/*.md are the code's (docs/regen.py): every generated block is what its code
computes today, every stored campaign was flown from today's campaign file, and a sample of each
stored campaign's runs flown again gives the stored rows, so a change that moves a documented
number fails here until `python docs/regen.py` (or `--fly NAME`) has been run."""

from __future__ import annotations

import importlib.util
import math
import shutil
import sys
from pathlib import Path

import pytest

from fxt_offboard.campaign.runner import fly_specs

REPO = Path(__file__).resolve().parents[2]


def _regen():
    spec = importlib.util.spec_from_file_location("docs_regen", REPO / "docs" / "regen.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


regen = _regen()


@pytest.mark.slow
def test_every_generated_block_of_docs_is_current():
    stale, blocks = regen.stale_data() + regen.stale_figures(), regen.regenerate(write=False)
    assert (stale, blocks) == ([], [])


def test_the_bounded_time_verdict_of_the_docs_holds_on_the_stored_rows():
    # (docs/campaigns.md "Bounded time", design §4.2: the prose's claim, held to the rows)
    from fxt_offboard.campaign.verdicts import BOUND_C_S

    rows = [r for r in regen.stored("bounded_time").to_pylist()
            if r["controller"] == "afxtdobc" and r["profile"] == "saturation_aware"]
    assert len(rows) == 192 and all(r["outcome"] == "flown" and r["settled_raw_pos"] for r in rows)
    assert all(r["settling_raw_s_pos"] <= 1.5 * r["t_min_s_pos"] + BOUND_C_S for r in rows)
    band = regen._band("settling")
    assert all(r["overshoot_raw_pct_pos"] <= 5.0 or r["overshoot_raw_pct_pos"] / 100 * r["step_size_pos"] <= band
               for r in rows)


def test_a_number_quoted_in_the_prose_that_no_table_holds_is_named(tmp_path):
    # Given today's pages, whose checked prose quotes only generated numbers or listed constants
    assert regen.unquoted_numbers() == []
    check = regen._sibling("prose_numbers")
    for page in (REPO / "docs").glob("*.md"):
        shutil.copyfile(page, tmp_path / page.name)
    # When a sentence of the robustness verdict quotes a figure that is in no table
    page = tmp_path / "campaigns.md"
    text = page.read_text()
    verdict = text.index("**Verdict on (b).**")
    page.write_text(text[:verdict] + "AFxTDOBC's median is 0.0731 m. " + text[verdict:])
    # Then the check names the page and the number, and only it
    assert check.unquoted(tmp_path) == ["campaigns.md: 0.0731"]


def test_a_number_edited_by_hand_in_a_block_is_found_and_rewritten(tmp_path):
    # Given a page whose bounded-time table has one number changed by hand
    page = tmp_path / "campaigns.md"
    shutil.copyfile(REPO / "docs" / "campaigns.md", page)
    text = page.read_text()
    start = text.index("<!-- regen campaigns.bounded_time -->")
    row = text.index("| AFxTDOBC, saturation_aware | none | ", start)  # its first data row
    cell = text.index(" / ", row)  # the runs settled, "N / 0 / 0"
    page.write_text(text[:cell - 1] + str(int(text[cell - 1]) ^ 1) + text[cell:])
    # Then the check names that block, and a rewrite restores the page
    assert regen.regenerate(write=False, pages=[page]) == ["campaigns.md: campaigns.bounded_time"]
    assert regen.regenerate(write=True, pages=[page]) == ["campaigns.md: campaigns.bounded_time"]
    assert page.read_text() == text
    # and a block the script does not know is refused by name
    page.write_text("<!-- regen no.such -->\n| 1 |\n<!-- /regen -->\n")
    with pytest.raises(SystemExit, match=r"unknown block 'no\.such'"):
        regen.regenerate(write=False, pages=[page])


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a == b


@pytest.mark.slow
@pytest.mark.parametrize("name", regen.DATASETS)
def test_a_sample_of_a_stored_dataset_flown_again_gives_its_stored_rows(name):
    rows = regen.stored(name).to_pylist()
    # (the first and the last run of each campaign, law, profile and disturbance case, and the
    # first run of each outcome but flown)
    cells: dict = {}
    for i, r in enumerate(rows):
        force = r.get("mission.scenario.disturbances[1].scale")  # (the case: off, or on at any sampled scale)
        key = (r.get("campaign"), r["controller"], r["profile"], None if force is None else force > 0)
        cells.setdefault(key, []).append(i)
    picks = {i for idx in cells.values() for i in (idx[0], idx[-1])}
    for kind in sorted({r["outcome"] for r in rows} - {"flown"}):
        picks.add(next(i for i, r in enumerate(rows) if r["outcome"] == kind))
    for i in sorted(picks):
        old = rows[i]
        camp, spec = regen.respec(name, old)
        (new,) = fly_specs(camp, [spec])
        assert set(new) <= set(old), f"row {i}: columns the stored row lacks: {sorted(set(new) - set(old))}"
        # (a stored row carries every column of its table: those of other laws are empty)
        missing = {k for k, v in old.items() if v is not None} - set(new) - {"campaign", "profile"}
        assert not missing, f"row {i}: {sorted(missing)} no longer flown"
        differ = [k for k in new if not _same(old[k], new[k])]
        assert not differ, f"row {i}: {[(k, old[k], new[k]) for k in differ[:5]]}"
