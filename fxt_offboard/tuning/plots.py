"""Optuna's own figures of a study as PNG: the optimization history and the parameter importances.

Optuna draws them through pyplot, in whatever backend the process has (matplotlib picks Agg where
there is no display); each is saved and closed, never shown, and the backend is left as it was."""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, cast

import optuna
from optuna.trial import TrialState

if TYPE_CHECKING:  # (matplotlib is imported when the plots are drawn, not with the module)
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["export_plots"]

log = logging.getLogger(__name__)


def export_plots(study: optuna.Study, out: Path) -> list[Path]:
    """``history.png`` and (with at least two complete trials) ``importances.png`` into ``out``."""
    import matplotlib
    from optuna.visualization import matplotlib as ovm

    out = Path(out)
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    figures: list[tuple[str, Callable[[optuna.Study], Axes]]] = [("history.png", ovm.plot_optimization_history)]
    if len(complete) >= 2:
        figures.append(("importances.png", ovm.plot_param_importances))
    else:
        log.warning("fewer than two complete trials: no parameter importances")
    # Optuna's figures set their own style (plt.style.use): kept inside this call, so the figures a
    # process draws afterwards (a campaign's, in the same worker or notebook) stay as they were
    with matplotlib.rc_context():
        return _draw(study, figures, complete, out)


def _draw(study: optuna.Study, figures, complete, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    written = []
    for name, plot in figures:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)  # (checked first)
            ax = plot(study)
        for w in caught:  # (Optuna's own remarks, e.g. that every importance is equal: one log line each)
            log.warning("%s: %s", name, str(w.message).splitlines()[0])
        if name == "history.png" and complete and all((t.value or 0.0) > 0.0 for t in complete):
            ax.set_yscale("log")  # failed runs cost far more than flown ones (a log needs values > 0)
        fig = cast("Figure", ax.figure)  # (optuna draws on a figure of its own: never a subfigure)
        fig.set_size_inches(9, 5.5)
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(out / name)
    return written
