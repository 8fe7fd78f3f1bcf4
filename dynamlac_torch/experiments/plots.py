"""Matplotlib figures drawn like the paper's (Fig. 2: rise time vs log2 P; Fig. 3: end
performance vs memory size), and learning curves."""

from __future__ import annotations

import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .files import atomic_path  # noqa: E402
from .grids import PAPER_FIG2, PAPER_FIG3, PAPER_NON_DYNA  # noqa: E402
from .report import cell_mode, end_performance, figure_stats  # noqa: E402
from .runner import read_curves  # noqa: E402

__all__ = ["ours_label", "plot_sweep", "save_figure"]

COLORS = {"dyna_sac": "tab:blue", "dyna_mlac": "tab:red", "sac": "tab:blue", "mlac": "tab:red"}


def save_figure(fig, path: str) -> str:
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def ours_label(algo: str, done: list) -> str:
    """Legend entry of our curve of ``algo``: ``dyna_sac (ours)``, with the cells' modes other
    than the default added (``dyna_sac (ours, reference)``)."""
    modes = sorted({cell_mode(s) for c, s in done if c.algorithm == algo} - {"default"})
    return f"{algo} (ours{''.join(', ' + m for m in modes)})"


def plot_fig2(out: str, meta: dict, done: list) -> str:
    by = figure_stats(done)  # without the arms beside the grid (Fig. 2b's Table I SAC, MLAC)
    setting = done[0][0].setting
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11.5, 4.2))
    for algo in ("dyna_sac", "dyna_mlac"):
        mine = ours_label(algo, done)
        # Second panel: the converged fraction per P, ours next to the paper's.
        ours = [
            (0 if P is None else math.log2(P), st.n_converged / st.n_runs)
            for (a, P), st in sorted(by.items(), key=lambda kv: kv[0][1] or 0)
            if (a == algo and P != 1) or (P is None and a == PAPER_NON_DYNA[algo])
        ]
        if ours:
            ax2.plot(*zip(*ours, strict=True), "-o", color=COLORS[algo], label=mine)
        one = by.get((algo, 1))  # P = 1 beside the paper's 2^0 point (SAC or MLAC), as on the left
        if one is not None:
            ax2.plot([0], [one.n_converged / one.n_runs], "s", mfc="none", color=COLORS[algo])
        paper2 = PAPER_FIG2[setting][algo]
        ax2.plot(
            [math.log2(q) for q in sorted(paper2)],
            [paper2[q][0] / paper2[q][1] for q in sorted(paper2)],
            "--",
            color=COLORS[algo],
            alpha=0.6,
            label=f"{algo} (paper)",
        )
        pts = []
        base = by.get((PAPER_NON_DYNA[algo], None))
        if base is not None and base.mean is not None:  # the paper's 2^0 point
            pts.append((0, base))
        for (a, P), st in sorted(by.items(), key=lambda kv: kv[0][1] or 0):
            if a == algo and P is not None and P > 1 and st.mean is not None:
                pts.append((math.log2(P), st))
        if pts:
            x = [p[0] for p in pts]
            ax.plot(x, [p[1].mean for p in pts], "-o", color=COLORS[algo], label=mine)
            lo = [p[1].ci_low if p[1].ci_low is not None else p[1].mean for p in pts]
            hi = [p[1].ci_high if p[1].ci_high is not None else p[1].mean for p in pts]
            ax.fill_between(x, lo, hi, color=COLORS[algo], alpha=0.2)
        if one is not None and one.mean is not None:
            ax.plot(
                [0], [one.mean], "s", mfc="none", color=COLORS[algo], label=f"{algo} P=1 (ours)"
            )
        paper = PAPER_FIG2[setting][algo]
        px = sorted(paper)
        ax.plot(
            [math.log2(p) for p in px],
            [paper[p][2] for p in px],
            "--",
            color=COLORS[algo],
            alpha=0.6,
            label=f"{algo} (paper)",
        )
    ax.set_xlabel("log2(updates per control step)")
    ax.set_ylabel("rise time [episodes]")
    ax.set_title(
        f"{meta['figure']}: {setting} setting, {len(meta['seeds'])} seeds ({meta['preset']})"
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax2.set_xlabel("log2(updates per control step)")
    ax2.set_ylabel("converged fraction (first_above within the budget)")
    ax2.set_ylim(0, 1.05)
    ax2.set_title("learners that reach the threshold")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    return save_figure(fig, os.path.join(out, f"{meta['figure']}.png"))


def plot_fig3(out: str, meta: dict, done: list) -> str:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    colors = {"actor": "tab:green", "critic": "tab:purple", "model": "tab:orange"}
    for comp in ("actor", "critic", "model"):
        pts = sorted(
            (c.memory, end_performance(read_curves(os.path.join(out, "cells", c.name))))
            for c, _ in done
            if c.component == comp
        )
        if pts:
            xs = [p[0] for p in pts]
            means = [p[1][0] for p in pts]
            halves = [p[1][1] or 0.0 for p in pts]
            ax.plot(xs, means, "-o", color=colors[comp], label=f"{comp} (ours)")
            ax.fill_between(
                xs,
                [m - h for m, h in zip(means, halves, strict=True)],
                [m + h for m, h in zip(means, halves, strict=True)],
                color=colors[comp],
                alpha=0.2,
            )
        paper = PAPER_FIG3[comp]
        ax.plot(
            list(paper),
            [v[0] for v in paper.values()],
            "--",
            color=colors[comp],
            alpha=0.6,
            label=f"{comp} (paper)",
        )
    ax.set_xscale("log")
    ax.set_xlabel("memory size N")
    ax.set_ylabel("greedy return, last episode")
    ax.set_title(f"fig3: Dyna-MLAC, ±3 V, {len(meta['seeds'])} seeds ({meta['preset']})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, os.path.join(out, "fig3.png"))


def plot_learning_curves(out: str, meta: dict, done: list) -> str:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for cell, _s in done:
        c = read_curves(os.path.join(out, "cells", cell.name))
        ax.plot(range(1, c.shape[1] + 1), c.mean(0).tolist(), label=cell.name, lw=1)
    if done and done[0][1].get("threshold") is not None:
        ax.axhline(done[0][1]["threshold"], color="k", lw=0.8, ls=":")
    ax.set_xlabel("learning episode")
    ax.set_ylabel("mean greedy return")
    ax.set_title(f"{meta['figure']}: learning curves")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    return save_figure(fig, os.path.join(out, "learning_curves.png"))


def plot_sweep(out: str, meta: dict, done: list) -> list[str]:
    if not done:
        return []
    if meta["figure"] == "baselines":  # no rise-time-vs-P figure: just the curves
        return [plot_learning_curves(out, meta, done)]
    main = plot_fig3(out, meta, done) if meta["figure"] == "fig3" else plot_fig2(out, meta, done)
    return [main, plot_learning_curves(out, meta, done)]
