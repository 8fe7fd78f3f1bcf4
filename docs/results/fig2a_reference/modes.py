"""Fig. 2a's Dyna cells in both modes: ``python docs/results/fig2a_reference/modes.py``.

Reads the reference-mode cells of this folder — finished ones from ``cells/<cell>/`` (the sweep
directory of ``dynamlac sweep fig2a --full --reference-mode dyna-sac dyna-mlac --set
smoothing_solver=triangular --only ...``), sharded ones still running from their finished
shards (``cells/<cell>/shards/``) or, while none has finished, from the shards' checkpoints
over the episodes all of them have run, others still running from ``partial/<cell>.csv``
(learner, seed, episode, return) — and the default cells of ``docs/results/fig2a``, and writes
``modes.rst``: per cell the learners that reach −1700 (``first_above``) within the episodes run
in reference mode, their mean rise time [95% CI], the default cell's count on the same seeds
within the same episodes, the two-sided Fisher exact p of the two, and (for finished cells)
the paper's count and p. The pooled rows add the finished cells at P ≥ 64 of each algorithm
(issue 21's rule: per cell p ≥ 0.0025, pooled p ≥ 0.05 against the paper).
"""

import csv
import os

import torch

from dynamlac_torch.experiments.files import atomic_write_text
from dynamlac_torch.experiments.grids import JAVA_AGENT_HARD as JAVA
from dynamlac_torch.experiments.grids import PAPER_FIG2
from dynamlac_torch.experiments.report import pool_counts, rst_table
from dynamlac_torch.experiments.runner import load_summary, read_curves
from dynamlac_torch.experiments.stats import cell_stats, first_above, fisher_exact_p
from dynamlac_torch.experiments.status import curves_so_far

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT = os.path.join(HERE, "..", "fig2a", "cells")
THRESHOLD = -1700.0
ALGOS = ("dyna_sac", "dyna_mlac")
PS = (64, 128, 256, 512)
BUDGET = {64: 50, 128: 50, 256: 40, 512: 30}


def _partial(path: str) -> tuple[torch.Tensor, list[int]]:
    """[B, E] greedy returns of a running cell's ``partial/<cell>.csv``, and its B seeds."""
    rows: dict[int, dict[int, float]] = {}
    seeds: dict[int, int] = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            rows.setdefault(int(r["learner"]), {})[int(r["episode"])] = float(r["return"])
            seeds[int(r["learner"])] = int(r["seed"])
    E = min(len(v) for v in rows.values())
    order = sorted(rows)
    return torch.tensor([[rows[b][e + 1] for e in range(E)] for b in order]), [
        seeds[b] for b in order
    ]


def _finished_shards(d: str) -> tuple[torch.Tensor, list[int]] | None:
    """The curves and seeds of a sharded cell's finished shards (``cells/<cell>/shards/``), in
    seed order, or None if none has finished."""
    root = os.path.join(d, "shards")
    done = []
    for name in sorted(os.listdir(root)) if os.path.isdir(root) else []:
        sd = os.path.join(root, name)
        summary = load_summary(sd, warn=False)
        if summary is not None:
            done.append((summary["config"]["seeds"], read_curves(sd)))
    if not done:
        return None
    done.sort(key=lambda t: t[0][0])
    return torch.cat([c for _, c in done]), [s for seeds, _ in done for s in seeds]


def _running_shards(d: str) -> tuple[torch.Tensor, list[int]] | None:
    """The curves so far and seeds of a sharded cell none of whose shards has finished, from
    the shards' checkpoints (parked in the repository between sessions, PLAN.md session 12),
    cut to the episodes every shard has run; None if there are none."""
    root = os.path.join(d, "shards")
    got = []
    for name in sorted(os.listdir(root)) if os.path.isdir(root) else []:
        sd = os.path.join(root, name)
        if os.path.exists(os.path.join(sd, "config.json")):
            curves, seeds = curves_so_far(sd)
            if curves:
                got.append((seeds, curves))
    if not got:
        return None
    got.sort(key=lambda t: t[0][0])
    E = min(len(c) for _, curves in got for c in curves)
    rows = [c[:E] for _, curves in got for c in curves]
    return torch.tensor(rows, dtype=torch.float64), [s for seeds, _ in got for s in seeds]


def _curves(cell: str) -> tuple[torch.Tensor, list[int], bool] | None:
    """A reference-mode cell's curves [B, E], their seeds and whether the cell finished, or
    None if it has none: a finished cell, else its finished shards, else its curves so far."""
    d = os.path.join(HERE, "cells", cell)
    summary = load_summary(d, warn=False)
    if summary is not None:
        return read_curves(d), list(summary["config"]["seeds"]), True
    shards = _finished_shards(d)
    if shards is not None:
        return (*shards, False)
    running = _running_shards(d)
    if running is not None:
        return (*running, False)
    p = os.path.join(HERE, "partial", f"{cell}.csv")
    return (*_partial(p), False) if os.path.exists(p) else None


def _conv(c: torch.Tensor) -> int:
    return int((c >= THRESHOLD).any(1).sum())


def _mean(c: torch.Tensor) -> str:
    st = cell_stats([first_above(r.tolist(), THRESHOLD) for r in c])
    if st.mean is None:
        return "–"
    ci = "" if st.ci_low is None else f" [{st.ci_low:.1f}, {st.ci_high:.1f}]"
    return f"{st.mean:.1f}{ci}"


def main() -> str:
    rows, pooled = [], {}
    for algo in ALGOS:
        for P in PS:
            cell = f"{algo}_hard_P{P}"
            got = _curves(cell)
            if got is None:
                continue
            ref, seeds, finished = got
            B, E = ref.shape
            # The default cell over the same seeds (its rows are seeds 0-31 in order) and episodes.
            base = read_curves(os.path.join(DEFAULT, cell))[seeds, :E]
            r, d = _conv(ref), _conv(base)
            pc, pn, pm, plo, phi = PAPER_FIG2["hard"][algo][P]
            java = JAVA.get((algo, P))
            paper = f"{pc}/{pn}, {pm:.1f} [{plo:.1f}, {phi:.1f}]"
            if finished:
                paper += f", p = {fisher_exact_p(r, B, pc, pn):.2g}"
                pool_counts(pooled, algo, P, (r, B, pc, pn))
            rows.append(
                (
                    f"{algo} P = {P}",
                    f"{E} of {BUDGET[P]}" + ("" if finished else f" (running; {B} of 32 seeds)"),
                    f"{r}/{B}",
                    _mean(ref),
                    f"{d}/{base.shape[0]}, p = {fisher_exact_p(r, B, d, base.shape[0]):.2g}",
                    "–"
                    if java is None
                    else f"{java[0]}/{java[1]}, p = {fisher_exact_p(r, B, *java):.2g}",
                    paper,
                )
            )
    header = (
        "cell",
        "episodes run",
        "reference: converged",
        "rise time",
        "default, same episodes",
        "Java agent, our plant",
        "paper (full budget)",
    )
    text = rst_table(header, rows)
    lines = []
    for algo, (c, n, pc, pn, ps) in pooled.items():
        p = fisher_exact_p(c, n, pc, pn)
        lines.append(
            f"* pooled {algo}, reference mode, finished cells P ∈ "
            f"{{{', '.join(map(str, ps))}}}: {c}/{n} against the paper's {pc}/{pn}, "
            f"p = {p:.2g}"
        )
    if lines:
        text += "\n" + "\n".join(lines) + "\n"
    atomic_write_text(os.path.join(HERE, "modes.rst"), text)
    return text


if __name__ == "__main__":
    print(main())
