"""Table of the issue-21 ablation arms: ``python docs/results/ablation/summarize.py RUNS``.

RUNS holds one ``arms.py`` output folder per arm (finished: ``summary.json`` and
``curves.csv``; stopped early: ``checkpoint.pt``); an arm missing there is read from its
committed ``docs/results/ablation/<arm>/curves.csv``. For every arm it writes
``docs/results/ablation/<arm>/curves.csv`` (per-learner greedy returns of the episodes run)
and then ``table.rst``: learners that reach −1700 (``first_above``) within the episodes run,
their mean rise time [95% CI], Fisher exact p against the default cell's count over the same
episodes (seeds 0–31, ``docs/results/fig2a``), against the authors' Java agent on our plant
(issue 21's measurement, where there is one) and against the paper's count (full budget).

An arm's second half (seeds 1016–1031) runs as ``<arm>_b`` (``arms.py <arm> OUT 1016-1031``);
when both halves have run the full budget, the table adds a row of all 32 learners.
"""

import os
import sys

import torch

from dynamlac_torch.experiments.files import atomic_write_text
from dynamlac_torch.experiments.grids import JAVA_AGENT_HARD as JAVA
from dynamlac_torch.experiments.grids import PAPER_FIG2
from dynamlac_torch.experiments.report import rst_table
from dynamlac_torch.experiments.runner import curves_csv, read_curves
from dynamlac_torch.experiments.stats import cell_stats, first_above, fisher_exact_p

HERE = os.path.dirname(os.path.abspath(__file__))
FIG2A = os.path.join(HERE, "..", "fig2a", "cells")
SEEDS = tuple(range(1000, 1016))
SEEDS_B = tuple(range(1016, 1032))
ORDER = (
    "dyna_sac_P128_reference",
    "dyna_sac_P128_stale_tree",
    "dyna_sac_P128_default",
    "dyna_sac_P512_stale_tree",
    "dyna_sac_P512_reference",
    "dyna_mlac_P128_before_planning",
    "dyna_mlac_P128_reference",
    "dyna_mlac_P128_reference_triangular",
    "dyna_mlac_P128_default",
    "dyna_sac_P512_halved",
    "dyna_sac_P512_halved_b",
)
BUDGET = {128: 50, 512: 30}


def _row(label: str, what: str, algo: str, P: int, c: torch.Tensor) -> tuple[str, ...]:
    B, E = c.shape
    st = cell_stats([first_above(r.tolist(), -1700.0) for r in c])
    base = read_curves(os.path.join(FIG2A, f"{algo}_hard_P{P}"))[:, :E]
    base_conv = int((base >= -1700).any(1).sum())
    paper = PAPER_FIG2["hard"][algo][P]
    n = st.n_converged
    mean = "–" if st.mean is None else f"{st.mean:.1f}"
    if st.ci_low is not None:
        mean += f" [{st.ci_low:.1f}, {st.ci_high:.1f}]"
    java = JAVA.get((algo, P))
    return (
        label,
        what,
        f"{E} of {BUDGET[P]}",
        f"{n}/{B}",
        mean,
        f"{base_conv}/32, p = {fisher_exact_p(n, B, base_conv, 32):.2g}",
        "–" if java is None else f"{java[0]}/{java[1]}, p = {fisher_exact_p(n, B, *java):.2g}",
        f"{paper[0]}/{paper[1]}, p = {fisher_exact_p(n, B, paper[0], paper[1]):.2g}",
    )


def arm_curves(d: str, arm: str) -> torch.Tensor | None:
    """The arm's curves from its run folder ``d``, else the committed ones (an arm of an
    earlier session)."""
    if os.path.exists(os.path.join(d, "curves.csv")) and os.path.exists(
        os.path.join(d, "summary.json")
    ):
        return read_curves(d)
    ckpt = os.path.join(d, "checkpoint.pt")
    if os.path.exists(ckpt):
        return torch.load(ckpt, weights_only=True)["curves"]
    if os.path.exists(os.path.join(HERE, arm, "curves.csv")):
        return read_curves(os.path.join(HERE, arm))
    return None


def main(runs: str) -> None:
    rows = []
    halves: dict[str, torch.Tensor] = {}
    for arm in ORDER:
        c = arm_curves(os.path.join(runs, arm), arm)
        if c is None or c.shape[1] == 0:
            continue
        second = arm.endswith("_b")
        name = arm[:-2] if second else arm
        algo, p_txt = name.split("_P")
        P, what = int(p_txt.split("_", 1)[0]), p_txt.split("_", 1)[1].replace("_", " ")
        out = os.path.join(HERE, arm)
        os.makedirs(out, exist_ok=True)
        atomic_write_text(
            os.path.join(out, "curves.csv"), curves_csv(c, SEEDS_B if second else SEEDS)
        )
        label = f"{algo} P = {P}"
        rows.append(_row(label, what + (", seeds 1016–1031" if second else ""), algo, P, c))
        if second and name in halves and c.shape[1] == halves[name].shape[1] == BUDGET[P]:
            both = torch.cat([halves[name], c])
            rows.append(_row(label, what + ", all 32", algo, P, both))
        halves[arm] = c
    head = (
        "cell",
        "arm",
        "episodes run",
        "converged",
        "rise time",
        "default, same episodes",
        "Java agent, our plant",
        "paper (full budget)",
    )
    text = rst_table(head, rows)
    atomic_write_text(os.path.join(HERE, "table.rst"), text)
    print(text)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/ablation")
