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

import json
import math
import os
import statistics
from dataclasses import dataclass

import torch

from .files import atomic_write_text
from .grids import Cell, shard_first_seed
from .runner import RunConfig, load_summary, read_curves, summarize_curves
from .stats import CellStats

__all__ = [
    "ComparisonRow",
    "comparison_row",
    "comparison_table",
    "finished_shards",
    "load_results",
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
        if fa.ci_low is None:  # one learner converged: no interval
            return f"{fa.mean * EPISODE_STEPS:.0f}"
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


def finished_shards(cell_dir: str) -> list[str]:
    """A sharded sweep cell's finished shard directories (``cells/<cell>/shards/seeds_a-b``
    with a checked ``summary.json``), in seed order; empty for an unsharded directory."""
    root = os.path.join(cell_dir, "shards")
    if not os.path.isdir(root):
        return []
    done = [os.path.join(root, sub) for sub in os.listdir(root)]
    done = [d for d in done if load_summary(d, warn=False) is not None]
    return sorted(done, key=lambda d: shard_first_seed(os.path.basename(d)))


def _cell_learners(cell_dir: str) -> int | None:
    """The learner count of the sweep cell ``<out>/cells/<cell>`` from ``<out>/sweep.json``
    (None for a directory that is not a sweep's cell)."""
    cells_dir = os.path.dirname(os.path.normpath(cell_dir))
    meta_path = os.path.join(os.path.dirname(cells_dir), "sweep.json")
    if os.path.basename(cells_dir) != "cells" or not os.path.exists(meta_path):
        return None
    with open(meta_path) as f:
        meta = json.load(f)
    name = os.path.basename(os.path.normpath(cell_dir))
    for cell in (Cell.from_dict(c) for c in meta["cells"]):
        if cell.name == name:
            return len(cell.seeds(meta["seeds"]))
    return None


def load_results(run_dir: str, *, partial: bool = False) -> tuple[dict, torch.Tensor, str]:
    """A finished run's ``summary.json`` and greedy-return curves [B, E], with a note for its
    label ("" for a finished run).

    With ``partial``, a sharded sweep cell that is not finished yet gives its finished shards
    so far, in seed order: their curves, the rise times and statistics of those learners
    (:func:`~dynamlac_torch.experiments.runner.summarize_curves`, as the merged cell computes
    them), their summed wall time, and the note ``"(B of N learners)"``. Shards finish in seed
    order of their own accord, not by their outcome, so the learners so far are a smaller
    sample of the cell, not a selected one.

    Raises:
        FileNotFoundError: nothing finished there (naming ``partial`` when it would help).
    """
    summary = load_summary(run_dir)
    if summary is not None:
        return summary, read_curves(run_dir), ""
    shards = finished_shards(run_dir) if partial else []
    if not shards:
        hint = ""
        if not partial and os.path.isdir(os.path.join(run_dir, "shards")):
            hint = (
                "; its finished shards so far can be compared with partial=True "
                "(dynamlac compare --partial)"
            )
        raise FileNotFoundError(f"{run_dir!r} holds no finished run (summary.json){hint}")
    summaries = [load_summary(d, warn=False) for d in shards]
    curves = torch.cat([read_curves(d) for d in shards], dim=0)
    config = RunConfig.from_dict(
        dict(summaries[0]["config"], seeds=[x for s in summaries for x in s["config"]["seeds"]])
    )
    summary = summarize_curves(curves, config) | {
        "config": config.to_dict(),
        "wall_time_s": sum(float(s["wall_time_s"]) for s in summaries),
    }
    total = _cell_learners(run_dir)
    note = f"({curves.shape[0]} of {total} learners)" if total else f"({curves.shape[0]} learners)"
    return summary, curves, note


def load_row(run_dir: str, label: str | None = None, *, partial: bool = False) -> ComparisonRow:
    """The row of a finished run directory (a sweep cell or a ``dynamlac train`` output); with
    ``partial``, also of a sharded cell's finished shards so far, its label ending in
    ``(B of N learners)`` (:func:`load_results`)."""
    summary, curves, note = load_results(run_dir, partial=partial)
    label = label or os.path.basename(os.path.normpath(run_dir))
    return comparison_row(_with_note(label, note), summary, curves)


def _with_note(label: str, note: str) -> str:
    return f"{label} {note}" if note else label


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
    run_dirs: dict[str, str], out: str, *, title: str | None = None, partial: bool = False
) -> tuple[str, str | None]:
    """``comparison.md``, ``comparison.rst`` (the same table for Sphinx) and, with matplotlib,
    ``comparison.png`` in ``out`` for the labelled run directories (all of one setting);
    returns the Markdown's and the figure's paths. ``partial``: sharded cells not finished
    yet enter with their finished shards so far (:func:`load_results`), labelled so."""
    results = {label: load_results(d, partial=partial) for label, d in run_dirs.items()}
    labels = {label: _with_note(label, note) for label, (_, _, note) in results.items()}
    rows = [comparison_row(labels[k], s, c) for k, (s, c, _) in results.items()]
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
        png = plot_comparison(
            {labels[k]: c for k, (_, c, _) in results.items()},
            next(iter(results.values()))[0]["threshold"],
            os.path.join(out, "comparison.png"),
            title,
        )
    except ImportError:  # matplotlib is an optional extra
        pass
    return md, png
