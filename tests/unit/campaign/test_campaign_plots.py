"""The campaign's settling figure: drawn from the raw 3-D settling when the rows have it, and a
panel in which no step size settled for every run is drawn empty, not a crash of the report (the
bundled fxt_settling campaign has such panels: profile P under (4.1))."""

from __future__ import annotations

import pyarrow as pa

from fxt_offboard.campaign import plots


def _table(settled: bool) -> pa.Table:
    sizes = [0.1, 1.0, 10.0]
    n = len(sizes)
    return pa.table({
        "controller": ["bc"] * n, "profile": ["recommended"] * n, "outcome": ["flown"] * n, "error": [None] * n,
        "step_size_pos": sizes, "settling_raw_s_pos": [0.5, 1.5, 3.0], "settled_raw_pos": [settled] * n,
        "settling_s_pos": [0.4, 1.2, 2.5], "settled_pos": [True] * n,
    })


def test_the_settling_figure_uses_the_raw_error_and_draws_a_panel_where_nothing_settled(tmp_path):
    t = _table(settled=True)
    assert plots._settling_columns(t) == ("settling_raw_s_pos", "settled_raw_pos")
    assert plots._settling_columns(t.drop(["settling_raw_s_pos", "settled_raw_pos"])) == (
        "settling_s_pos", "settled_pos")
    assert plots._settling(t, [], tmp_path, {}) == tmp_path / "settling_vs_step.png"
    # no run settled at any size (the smoothed per-axis metric would say they all did), with the
    # fixed-time bound drawn across the panel (nothing else then gives its x axis a range)
    path = plots._settling(_table(settled=False), [], tmp_path, {"recommended": 4.7})
    assert path is not None and path.stat().st_size > 0


def test_keys_that_one_grid_axis_moves_together_are_one_factor_of_the_paired_strata():
    from fxt_offboard.campaign.report import varied_columns
    from fxt_offboard.campaign.spec import campaigns_dir, load_campaign

    # Given the frequency campaign: one axis moves both frequencies, another both amplitudes
    camp = load_campaign(campaigns_dir() / "disturbance_frequency.toml")
    keys = ["mission.scenario.disturbances[1].freq_scale", "mission.scenario.disturbances[0].freq_scale",
            "mission.scenario.disturbances[0].scale", "mission.scenario.disturbances[1].scale"]
    t = pa.table({k: [1.0] for k in keys})
    # Then the figures see every key, the strata one per axis
    assert varied_columns(camp, t) == keys
    assert varied_columns(camp, t, first_key_only=True) == [keys[0], keys[2]]
