"""Figures of runs, drawn from their logs (matplotlib, imported lazily inside each function)."""

from cobot3d.viz.figures import drift_figure, log_figures, run_figures

__all__ = ["drift_figure", "log_figures", "run_figures"]
