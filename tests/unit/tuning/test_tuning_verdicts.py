"""The verdict tables of docs/tuning.md on hand-made evaluation rows: the objective table counts
what it says (mean, worst tenth, runs not flown, the paper mission), a tuned profile is paired with
its own law's profile R scenario by scenario, a lost run loses to any flown one, and the strata
where a tuned profile loses are named."""

from __future__ import annotations

from fxt_offboard.tuning.verdicts import losses_list, objective_table, ranking_table, tail_table, vs_recommended_table

LAWS = ("afxtdobc", "esobc", "ftbc", "bc")
FREQ = "mission.scenario.disturbances[1].freq_scale"


def _row(campaign: str, c: str, profile: str, s: int, rmse: float, freq: float, lost: bool = False) -> dict:
    return {"campaign": campaign, "controller": c, "profile": profile, "scenario": s, FREQ: freq,
            "mission.scenario.disturbances[1].scale": 1.0 + s / 100,
            "outcome": "lost_control" if lost else "flown", "error": None, "effort_saturation_frac": 0.0,
            **{f"rmse_window_{a}": (None if lost else rmse) for a in ("x", "y", "z", "yaw")}}


def _rows(n: int = 30, campaign: str = "test") -> list[dict]:
    """n scenarios, the force's frequency rising with the index: each tuned profile is better than
    its R by half at low frequency and twice as bad at high frequency (the top third); tuned ESOBC
    loses scenario 0."""
    rows = []
    for c in LAWS:
        for s in range(n):
            freq = 0.05 + 1.45 * s / (n - 1)
            base = 0.01 * (1 + LAWS.index(c))
            high = s >= 2 * n // 3
            rows.append(_row(campaign, c, "recommended", s, base, freq))
            rows.append(_row(campaign, c, f"tuned-{c}", s, base * (2.0 if high else 0.5), freq,
                             lost=(c == "esobc" and s == 0)))
    return rows


def test_the_objective_table_gives_mean_tail_lost_runs_and_the_paper_mission():
    paper = {c: {"base": 0.01, "tuned": 0.02} for c in LAWS}
    lines = objective_table(_rows(), ["test"], paper).splitlines()
    assert lines[0] == "| law | profile | J test | cvar10 test | not flown test | paper mission |"
    row = {ln.split("|")[1].strip() + "/" + ln.split("|")[2].strip(): [c.strip() for c in ln.split("|")[3:-1]]
           for ln in lines[2:]}
    # profile R of AFxTDOBC: every run 0.04 (four axes of 0.01 averaged, no saturation)
    assert row["AFxTDOBC/R"] == ["0.01", "0.01", "0 / 30", "0.01"]
    # tuned ESOBC: one run lost (cost 10) of 30, so its worst tenth (3 runs) holds it
    tail = (10 + 0.04 + 0.04) / 3
    assert row["ESOBC/tuned"][1] == f"{tail:.4g}" and row["ESOBC/tuned"][2] == "1 / 30"
    assert row["ESOBC/tuned"][3] == "0.02"


def test_each_tuned_profile_is_paired_with_its_own_R_and_loses_in_the_top_tertile():
    table = vs_recommended_table(_rows(), ["test"]).splitlines()
    heads = [h.strip() for h in table[0].split("|")[1:-1]]
    assert heads[:3] == ["law", "test: tuned wins", "test: cost tuned - R"]
    bc = [c.strip() for c in table[2 + LAWS.index("bc")].split("|")[1:-1]]
    # 20 of 30 scenarios won; by tertile of the frequency: all, all, none
    assert bc[1].startswith("67 %")
    assert [x.split(" ")[0] for x in bc[3:]] == ["100", "100", "0"]


def test_the_ranking_and_the_loss_strata_name_only_what_the_intervals_support():
    rows = _rows()
    text = ranking_table(rows, ["test"])
    assert text.startswith("On test: ")
    lost = losses_list(rows, ["test"], [FREQ]).splitlines()
    assert len(lost) == len(LAWS)
    afx = next(ln for ln in lost if ln.startswith("- test, AFxTDOBC: "))
    # the tuned AFxTDOBC wins overall (20 of 30) and loses every scenario of the top tertile to R
    assert "tuned loses to R where " + FREQ in afx and "R wins 100 % of 10" in afx


def test_the_tail_table_says_where_the_worst_tenth_of_each_profile_lies():
    lines = tail_table(_rows(), "test").splitlines()
    row = {ln.split("|")[1].strip() + "/" + ln.split("|")[2].strip(): [c.strip() for c in ln.split("|")[3:-1]]
           for ln in lines[2:]}
    # tuned BC: its three worst runs (a tenth of 30) are in the top band (equal costs: the first three, 1.20-1.22)
    assert row["BC/tuned"] == ["0 / 0 / 3 of 3", "1.21"]
    # tuned ESOBC's lost run (scenario 0, the lowest frequency) is among its worst
    assert row["ESOBC/tuned"][0] == "1 / 0 / 2 of 3"
