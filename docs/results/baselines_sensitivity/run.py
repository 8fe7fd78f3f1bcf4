"""The torchrl baselines' sensitivity check (issue 17, docs/comparison.rst).

    python docs/results/baselines_sensitivity/run.py [--episodes 100] [--seeds 8] [--jobs 2] \
        [--only PATTERN ...]
    python docs/results/baselines_sensitivity/run.py --pick [--out DIR]

Every combination of γ ∈ {0.97, 0.99}, updates per env step ∈ {1, 4} and random warm-up frames
∈ {0, 1000}, for both torchrl algorithms, hard setting, seeds 2000… (none of the cells' seeds),
the rest at torchrl's published settings. Cells are named by their setting (``g97_u4_w1000``);
the sweep's report.md holds one row per cell. Resumable like any sweep.

``--pick`` runs nothing: it applies the check's rule
(:func:`dynamlac_torch.experiments.comparison.pick_setting`) to each algorithm's finished cells
and prints the winner and its ``BASELINE_OVERRIDES`` entry, marked provisional while cells of
that algorithm are still unfinished, and decided once none of those can still reach the
winner's converged count (their learners less those that used up their episodes below the
threshold, read from their checkpoints).
"""

import argparse
import itertools
import json
import os

from dynamlac_torch.experiments import run_sweep
from dynamlac_torch.experiments.comparison import load_row, pick_setting
from dynamlac_torch.experiments.grids import BASELINE_ALGORITHMS, Cell
from dynamlac_torch.experiments.status import converged_at_most

GAMMAS = (0.97, 0.99)
UPDATES = (1, 4)
WARMUP = (0, 1000)
SEED0 = 2000


def cells(episodes: int) -> list[Cell]:
    out = []
    for algo, g, u, w in itertools.product(BASELINE_ALGORITHMS, GAMMAS, UPDATES, WARMUP):
        over = (("gamma", g), ("updates_per_step", u), ("warmup_frames", w))
        tag = f"g{round(g * 100)}_u{u}_w{w}"
        out.append(Cell("baselines", algo, "hard", episodes, None, over, tag=tag))
    return out


def pick(out: str, episodes: int) -> dict[str, str]:
    """Per algorithm, a line naming the rule's winner among its finished cells in ``out``."""
    if not os.path.isfile(os.path.join(out, "sweep.json")):
        raise SystemExit(f"--out: {out!r} holds no sensitivity sweep (no sweep.json)")
    with open(os.path.join(out, "sweep.json")) as f:
        seeds = json.load(f)["seeds"]
    lines = {}
    for algo in BASELINE_ALGORITHMS:
        mine = {c.name: c for c in cells(episodes) if c.algorithm == algo}
        done = [os.path.join(out, "cells", name) for name in mine]
        rows = [load_row(d) for d in done if os.path.exists(os.path.join(d, "summary.json"))]
        if not rows:
            lines[algo] = f"{algo}: no finished cell yet (0/{len(mine)})"
            continue
        best = pick_setting(rows)
        # The winner is settled before its last cells finish once none of them can still
        # reach its converged count: its learners less those already out of episodes without
        # reaching the threshold (a tie could still win on rise time, so ties stay open).
        rest = [d for d in done if not os.path.exists(os.path.join(d, "summary.json"))]
        most = max((converged_at_most(d, len(seeds)) for d in rest), default=0)
        if not rest:
            state = "final"
        elif most < best.first_above.n_converged:
            state = (
                f"decided at {len(rows)}/{len(mine)}: the unfinished cells can reach at most "
                f"{most}/{len(seeds)} converged"
            )
        else:
            state = f"provisional, {len(rows)}/{len(mine)}"
        lines[algo] = (
            f"{algo}: {best.label} ({state}; {best.first_above.n_converged}/"
            f"{best.first_above.n_runs} converged, last-10 {best.last10_mean:.0f}) -> "
            f"BASELINE_OVERRIDES[{algo!r}] = {mine[best.label].overrides!r}"
        )
    return lines


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default=os.path.dirname(os.path.abspath(__file__)))
    parser.add_argument("--only", nargs="+", default=None, help="cells to run (shell patterns)")
    parser.add_argument(
        "--pick", action="store_true", help="print each algorithm's winner; run nothing"
    )
    args = parser.parse_args()
    if args.pick:
        for line in pick(args.out, args.episodes).values():
            print(line)
        raise SystemExit(0)
    run_sweep(
        "baselines",
        args.out,
        preset="sensitivity",
        seeds=args.seeds,
        seed0=SEED0,
        jobs=args.jobs,
        cells=cells(args.episodes),
        only=args.only,
    )
