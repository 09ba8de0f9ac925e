"""The one way the package makes a figure: a :class:`matplotlib.figure.Figure` on its own Agg
canvas, never through pyplot, so drawing changes nothing global (the user's backend, pyplot's
figure list) and needs no display."""

from __future__ import annotations

from typing import Literal

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["agg_figure"]


def agg_figure(figsize: tuple[float, float],
               layout: Literal["constrained", "compressed", "tight"] | None = None) -> Figure:
    """A figure of ``figsize`` inches with its Agg canvas attached (``savefig`` writes PNG)."""
    fig = Figure(figsize=figsize, layout=layout)
    FigureCanvasAgg(fig)
    return fig
