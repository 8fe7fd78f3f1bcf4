"""The head-to-head table and figure: the paper's LLR learners next to torchrl's deep baselines
(docs/comparison.rst, ``dynamlac compare``).

Every row is one finished cell (a sweep's ``cells/<name>`` or a ``dynamlac train`` directory):

* rise time in learning episodes under ``first_above`` and ``k_in_a_row`` (mean [95% CI],
  converged/runs);
* real environment steps to the threshold: the rise episode × the episode length (100 control
  steps); the Dyna learners' simulated steps are not counted, they cost computation, not samples;
* the mean greedy return of the last 10 episodes (mean ± 95% CI half-width over learners);
* wall time per learner-episode (the cell's wall time / (learners × episodes): the LLR cells
  run their learners as one batch, so this is their amortised cost) and per learner to the
  threshold (that times the mean rise time of the converged learners).
"""

from __future__ import annotations

import math
import os
import statistics
from dataclasses import dataclass

import torch

from .files import atomic_write_text
from .runner import load_summary, read_curves
from .stats import CellStats

__all__ = [
    "ComparisonRow",
    "comparison_row",
    "comparison_table",
    "load_row",
    "pick_setting",
    "plot_comparison",
    "write_comparison",
]

#: Control steps per learning episode (spec §3).
EPISODE_STEPS = 100
#: Episodes averaged for the end-performance column.
LAST_EPISODES = 10


@dataclass(frozen=True)
class ComparisonRow:
    """One algorithm's numbers; see the module docstring for each column."""

    label: str
    setting: str
    episodes: int
    first_above: CellStats
    k_in_a_row: CellStats
    last10_mean: float
    last10_half: float | None
    wall_per_learner_episode_s: float

    @property
    def steps_to_threshold(self) -> str:
        fa = self.first_above
        if fa.mean is None:
            return f"– ({fa.n_converged}/{fa.n_runs})"
        return (
            f"{fa.mean * EPISODE_STEPS:.0f} [{fa.ci_low * EPISODE_STEPS:.0f}, "
            f"{fa.ci_high * EPISODE_STEPS:.0f}]"
        )

    @property
    def wall_to_threshold_s(self) -> float | None:
        m = self.first_above.mean
        return None if m is None else m * self.wall_per_learner_episode_s

    def cells(self) -> list[str]:
        last = f"{self.last10_mean:.0f}"
        if self.last10_half is not None:
            last += f" ± {self.last10_half:.0f}"
        to_thr = self.wall_to_threshold_s
        return [
            self.label,
            str(self.episodes),
            self.first_above.format(),
            self.k_in_a_row.format(),
            self.steps_to_threshold,
            last,
            f"{self.wall_per_learner_episode_s:.3g}",
            "–" if to_thr is None else f"{to_thr:.0f}",
        ]


HEADER = [
    "algorithm",
    "episodes",
    "rise first_above",
    "rise k_in_a_row (3)",
    "env steps to threshold",
    "last-10 greedy return",
    "wall s / learner-episode",
    "wall s / learner to threshold",
]


def comparison_row(label: str, summary: dict, curves: torch.Tensor) -> ComparisonRow:
    """The row of one finished run: its ``summary.json`` and curves [B, E]."""
    B, E = curves.shape
    last = curves[:, -min(LAST_EPISODES, E) :].mean(dim=1).tolist()
    mean = statistics.fmean(last)
    half = 1.96 * statistics.stdev(last) / math.sqrt(B) if B > 1 else None
    return ComparisonRow(
        label=label,
        setting=summary["config"]["setting"],
        episodes=E,
        first_above=CellStats(**summary["stats"]["first_above"]),
        k_in_a_row=CellStats(**summary["stats"]["k_in_a_row"]),
        last10_mean=mean,
        last10_half=half,
        wall_per_learner_episode_s=float(summary["wall_time_s"]) / (B * E),
    )


def load_row(run_dir: str, label: str | None = None) -> ComparisonRow:
    """The row of a finished run directory (a sweep cell or a ``dynamlac train`` output)."""
    summary = load_summary(run_dir)
    if summary is None:
        raise FileNotFoundError(f"{run_dir!r} holds no finished run (summary.json)")
    return comparison_row(
        label or os.path.basename(os.path.normpath(run_dir)), summary, read_curves(run_dir)
    )


def comparison_table(rows: list[ComparisonRow], fmt: str = "md") -> str:
    """The rows as a Markdown (``md``) or reStructuredText (``rst``) table."""
    body = [r.cells() for r in rows]
    if fmt == "rst":
        from .report import rst_table

        return rst_table(HEADER, body)
    if fmt != "md":
        raise ValueError(f"fmt must be 'md' or 'rst', got {fmt!r}")
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines) + "\n"


def pick_setting(rows: list[ComparisonRow]) -> ComparisonRow:
    """The sensitivity check's winner (docs/comparison.rst): the most learners converged under
    ``first_above``; ties broken by the lower mean rise time (both keys fixed before its cells
    ran); ties left (every row 0 converged, say) broken by the higher mean last-10 greedy return
    (added while only 0/8 cells had finished). Rows with equal keys keep their order (the first
    wins)."""
    if not rows:
        raise ValueError("rows: need at least one finished cell to pick from")

    def key(r: ComparisonRow) -> tuple[int, float, float]:
        fa = r.first_above
        rise = math.inf if fa.mean is None else fa.mean
        return (-fa.n_converged, rise, -r.last10_mean)

    return min(rows, key=key)


def plot_comparison(
    curves: dict[str, torch.Tensor], threshold: float, path: str, title: str
) -> str:
    """Mean greedy return [E] against learning episodes for every labelled curve set [B, E]."""
    from .plots import plt, save_figure

    fig, ax = plt.subplots(figsize=(7.2, 4.4))
    for label, c in curves.items():
        ax.plot(
            range(1, c.shape[1] + 1), c.mean(0).tolist(), lw=1.2, label=f"{label} (n={c.shape[0]})"
        )
    ax.axhline(threshold, color="k", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("learning episode (log scale)")
    ax.set_ylabel("mean greedy return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def write_comparison(
    run_dirs: dict[str, str], out: str, *, title: str | None = None
) -> tuple[str, str | None]:
    """``comparison.md``, ``comparison.rst`` (the same table for Sphinx) and, with matplotlib,
    ``comparison.png`` in ``out`` for the labelled run directories (all of one setting);
    returns the Markdown's and the figure's paths."""
    rows = [load_row(d, label) for label, d in run_dirs.items()]
    settings = {r.setting for r in rows}
    if len(settings) != 1:
        raise ValueError(f"the runs must share one setting, got {sorted(settings)}")
    if title is None:
        title = f"head to head, {rows[0].setting} setting"
    os.makedirs(out, exist_ok=True)
    md = os.path.join(out, "comparison.md")
    atomic_write_text(md, comparison_table(rows))
    atomic_write_text(os.path.join(out, "comparison.rst"), comparison_table(rows, "rst"))
    png = None
    try:
        summary = load_summary(next(iter(run_dirs.values())))
        png = plot_comparison(
            {label: read_curves(d) for label, d in run_dirs.items()},
            summary["threshold"],
            os.path.join(out, "comparison.png"),
            title,
        )
    except ImportError:  # matplotlib is an optional extra
        pass
    return md, png
