"""Experiments: rise-time statistics, the Fig. 2a/2b/3 sweeps, result files, reports, figures,
and the progress of running sweeps."""

from .grids import FIGURES, PAPER_FIG2, PAPER_FIG3, Cell, figure_cells
from .runner import RunConfig, load_summary, read_curves, run, summarize_curves
from .stats import CellStats, cell_stats, first_above, k_in_a_row
from .status import RunProgress, status_table, sweep_status
from .sweep import aggregate, run_sweep

__all__ = [
    "FIGURES",
    "PAPER_FIG2",
    "PAPER_FIG3",
    "Cell",
    "CellStats",
    "RunConfig",
    "RunProgress",
    "aggregate",
    "cell_stats",
    "figure_cells",
    "first_above",
    "k_in_a_row",
    "load_summary",
    "read_curves",
    "run",
    "run_sweep",
    "status_table",
    "summarize_curves",
    "sweep_status",
]
