"""Cost of sweep cells — B learners of one algorithm trained together, greedy evaluations
included — and what it implies for the full Fig. 2a grid.

Each cell is a real run (``make_trainer(...).train()``, as ``dynamlac sweep`` runs it) of
``--episodes`` learning episodes from empty memories in the hard setting, timed per learner and
learning episode. Baselines measured in the same run: B one-learner runs one after the other
("loop of B=1", two of them timed) and other checkouts given with ``--versions NAME=DIR``
(timed in a subprocess that imports the package from DIR).

The grid estimate fits cost = a + b·P per Dyna algorithm through the two measured P and sums
episodes × seeds × cost over every cell of ``dynamlac sweep fig2a --full --seeds 32``, divided
by the 2 cores the grid runs on (two cells at a time). Early episodes from empty memories run
the masked search paths, so the estimate is rough (see docs/benchmarks.md for the measured
cells).

    python benchmarks/sweep_cell.py [--batch 32] [--episodes 2] [--plan 4 32] \
        [--versions v0=/tmp/v0] [--out benchmarks/results/sweep_cell.md]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from functools import partial

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import (  # noqa: E402
    fastest_interleaved,
    machine,
    parse_versions,
    print_table,
    time_in_version,
)


def cell_s(algo: str, P: int | None, B: int, episodes: int, first_seed: int = 0) -> float:
    """Wall seconds per learner and learning episode of one cell of B learners."""
    from dynamlac_torch.trainers import make_trainer

    seeds = list(range(first_seed, first_seed + B))
    tr = make_trainer(algo, B, seeds, setting="hard", episodes=episodes, planning_steps=P)
    t0 = time.perf_counter()
    tr.train()
    return (time.perf_counter() - t0) / (B * episodes)


def loop_s(algo: str, P: int | None, episodes: int, runs: int = 2) -> float:
    # One-learner runs cost the same per learner whatever their number: time ``runs`` of them.
    return sum(cell_s(algo, P, 1, episodes, first_seed=b) for b in range(runs)) / runs


def grid_estimate_h(costs: dict, seeds: int = 32, cores: int = 2) -> float:
    """Hours for the full Fig. 2a grid from costs[(algo, P)] = s per learner-episode."""
    from dynamlac_torch.experiments.grids import figure_cells

    total = 0.0
    for cell in figure_cells("fig2a", "full"):
        P = cell.planning_steps
        if P is None:
            c = costs[(cell.algorithm, None)]
        else:  # linear in P through the two measured points
            (p0, c0), (p1, c1) = sorted(
                (p, c) for (a, p), c in costs.items() if a == cell.algorithm and p is not None
            )
            c = c0 + (c1 - c0) * (P - p0) / (p1 - p0)
        total += cell.episodes * seeds * c
    return total / cores / 3600


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--batch", type=int, default=32, help="learners per cell (B)")
    ap.add_argument("--episodes", type=int, default=2, help="learning episodes per cell")
    ap.add_argument(
        "--plan", type=int, nargs=2, default=[4, 32], help="the two P timed per Dyna algorithm"
    )
    ap.add_argument(
        "--versions", nargs="*", default=[], help="NAME=DIR checkouts to time in the same run"
    )
    ap.add_argument("--repeat", type=int, default=1, help="interleaved repeats (fastest kept)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--worker", nargs=4, metavar=("ALGO", "P", "B", "E"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.worker:  # time this checkout's cell only (for --versions)
        algo, P, B, E = args.worker
        print(cell_s(algo, None if P == "-" else int(P), int(B), int(E)))
        return
    p_lo, p_hi = args.plan
    if not 1 <= p_lo < p_hi:
        raise SystemExit(f"--plan: expected two planning step counts 1 <= P1 < P2, got {args.plan}")
    if args.batch < 1 or args.episodes < 1:
        raise SystemExit("--batch and --episodes must be >= 1")
    versions = parse_versions(args.versions)
    cells = [("sac", None), ("mlac", None)] + [
        (algo, P) for algo in ("dyna_sac", "dyna_mlac") for P in (p_lo, p_hi)
    ]
    rows, costs = [], [{} for _ in range(2 + len(versions))]
    for algo, P in cells:
        w = [algo, "-" if P is None else str(P), str(args.batch), str(args.episodes)]
        times = fastest_interleaved(
            args.repeat,
            [partial(cell_s, algo, P, args.batch, args.episodes)]
            + [partial(time_in_version, __file__, src, w) for _, src in versions]
            + [partial(loop_s, algo, P, args.episodes)],
        )
        for c, t in zip(costs, times, strict=True):
            c[(algo, P)] = t
        tb = times[0]
        rows.append(
            [algo, "–" if P is None else P, f"{tb * 1e3:.0f}"]
            + [f"{t * 1e3:.0f} ({t / tb:.2f}x)" for t in times[1:]]
        )
    names = ["this version"] + [name for name, _ in versions] + ["loop of B=1"]
    grid = [grid_estimate_h(c) for c in costs]
    rows.append(
        ["full Fig. 2a grid [h, 2 cores]", "", f"{grid[0]:.1f}"]
        + [f"{g:.1f} ({g / grid[0]:.2f}x)" for g in grid[1:]]
    )
    print_table(
        f"Sweep cell, ms per learner and learning episode (B = {args.batch}, "
        f"{args.episodes} episodes from empty memories, evaluations included; {machine()})",
        ["algorithm", "P", names[0]] + [f"{n} (÷ this)" for n in names[1:]],
        rows,
        out=args.out,
    )


if __name__ == "__main__":
    main()
