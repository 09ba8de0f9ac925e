"""The study's figures (fxt_offboard/tuning/plots.py): written for any study, a log axis only where
every value can be drawn on one."""

from __future__ import annotations

import warnings

import optuna
import pytest

from fxt_offboard.tuning.plots import export_plots

pytestmark = pytest.mark.timeout(120)


@pytest.mark.parametrize("values", [[0.0, 0.0], [0.5, 0.01]])
def test_the_history_is_drawn_without_a_warning_whatever_the_values(tmp_path, values):
    # Given a study of two complete trials (all at zero: a mission flown without error)
    study = optuna.create_study()
    for v in values:
        study.add_trial(optuna.trial.create_trial(params={"x": v}, distributions={
            "x": optuna.distributions.FloatDistribution(0.0, 1.0)}, value=v))
    # When its figures are written, Then no Python warning reaches the user (Optuna's remarks
    # become log lines) and matplotlib has nothing to warn about the axes
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        written = export_plots(study, tmp_path)
    # and both figures are there
    assert sorted(p.name for p in written) == ["history.png", "importances.png"]
    assert all(p.stat().st_size > 1000 for p in written)


def test_drawing_a_studys_figures_leaves_the_processs_matplotlib_style_as_it_was(tmp_path):
    # Given a process with matplotlib's default style, and a study of two trials
    import matplotlib

    study = optuna.create_study()
    for v in (0.5, 0.01):
        study.add_trial(optuna.trial.create_trial(params={"x": v}, distributions={
            "x": optuna.distributions.FloatDistribution(0.0, 1.0)}, value=v))
    with matplotlib.rc_context():  # (whatever the test does to the style stays in the test)
        matplotlib.rcdefaults()
        before = dict(matplotlib.rcParams)
        # When its figures are written (Optuna's plots switch to its ggplot style)
        export_plots(study, tmp_path)
        # Then every setting is back: a campaign figure drawn next is drawn as without the study
        after = dict(matplotlib.rcParams)
    assert sorted(k for k in before if before[k] != after[k]) == []
