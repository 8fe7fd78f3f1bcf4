"""Rise times and their statistics (spec §13.2, §13.3).

A learning curve is the greedy return after each learning episode, cr_1..cr_E (episodes are
1-based). Rules, per run:

* ``first_above``: the first e with cr_e ≥ threshold (the published figures use it);
* ``k_in_a_row``: the first window of k consecutive episodes all ≥ threshold; the rise time is the
  window's **first** episode, ``window_end`` = first + k − 1 (the authors' MATLAB convention).

A run that never meets a rule within its budget is "never" for it: excluded from mean, sd, CI and
median, and counted apart. Runs meeting a rule in the last episode count as converged.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import asdict, dataclass

__all__ = ["CellStats", "cell_stats", "first_above", "k_in_a_row"]


def first_above(curve, threshold: float) -> int | None:
    """First 1-based episode with return ≥ ``threshold``, or None."""
    for e, r in enumerate(curve, start=1):
        if r >= threshold:
            return e
    return None


def k_in_a_row(curve, threshold: float, k: int = 3) -> int | None:
    """First episode of the first window of ``k`` consecutive returns ≥ ``threshold``, or None."""
    if k < 1:
        raise ValueError(f"k must be an integer >= 1, got {k}")
    run = 0
    for e, r in enumerate(curve, start=1):
        run = run + 1 if r >= threshold else 0
        if run == k:
            return e - k + 1
    return None


@dataclass(frozen=True)
class CellStats:
    """Statistics of one cell (one algorithm, setting and P) under one rule (spec §13.3)."""

    n_runs: int
    n_converged: int
    n_never: int
    converged_fraction: float
    mean: float | None
    sd: float | None
    ci_low: float | None
    ci_high: float | None
    median: float | None

    def as_dict(self) -> dict:
        return asdict(self)

    def format(self) -> str:
        """``mean [low, high] (conv/n)`` as in the paper's tables."""
        if self.mean is None:
            return f"never ({self.n_converged}/{self.n_runs})"
        if self.ci_low is None:
            return f"{self.mean:.1f} ({self.n_converged}/{self.n_runs})"
        ci = f"[{self.ci_low:.1f}, {self.ci_high:.1f}]"
        return f"{self.mean:.1f} {ci} ({self.n_converged}/{self.n_runs})"


def cell_stats(rise_times) -> CellStats:
    """n, converged, never, mean, sample sd (ddof = 1), 95% CI = mean ± 1.96·sd/√n_conv, median.

    Args:
        rise_times: one entry per run, None for runs that never met the rule.
    """
    rise_times = list(rise_times)
    conv = [float(r) for r in rise_times if r is not None]
    n, c = len(rise_times), len(conv)
    frac = c / n if n else math.nan
    if c == 0:
        return CellStats(n, 0, n, frac, None, None, None, None, None)
    mean = statistics.fmean(conv)
    median = statistics.median(conv)
    if c == 1:
        return CellStats(n, 1, n - 1, frac, mean, None, None, None, median)
    sd = statistics.stdev(conv)
    half = 1.96 * sd / math.sqrt(c)
    return CellStats(n, c, n - c, frac, mean, sd, mean - half, mean + half, median)


def fisher_exact_p(conv_a: int, runs_a: int, conv_b: int, runs_b: int) -> float:
    """Two-sided Fisher exact p of converged counts conv_a/runs_a against conv_b/runs_b
    (``scipy.stats.fisher_exact`` on the 2×2 table converged / never)."""
    from scipy.stats import fisher_exact

    table = [[conv_a, runs_a - conv_a], [conv_b, runs_b - conv_b]]
    return float(fisher_exact(table, alternative="two-sided").pvalue)
