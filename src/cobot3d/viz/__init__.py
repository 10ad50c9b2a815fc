"""Figures of runs (matplotlib, imported lazily inside each function)."""

from cobot3d.viz.figures import drift_figure, run_figures

__all__ = ["drift_figure", "run_figures"]
