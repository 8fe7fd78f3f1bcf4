"""Cost of one Dyna planning update per learner, for Dyna-SAC and Dyna-MLAC.

Learners with full actor/critic memories (2000 samples) and a model trained on one real
episode run planning iterations for all B learners at once ("batched") and, as the baseline
measured in the same run, as B one-learner planners called one after the other ("loop").

    python benchmarks/planning.py [--batch 1 32 256] [--out benchmarks/results/planning.md]
"""

from __future__ import annotations

import argparse
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine, print_table, time_per_call  # noqa: E402

from dynamlac_torch.trainers import make_trainer  # noqa: E402


def planner_for(algo: str, seeds: list[int]):
    B = len(seeds)
    tr = make_trainer(algo, B, seeds, setting="hard", episodes=1, planning_steps=1)
    tr.train()
    learner = tr.learner
    g = torch.Generator().manual_seed(seeds[0])
    for mem in (learner.actor.llr, learner.critic.llr):  # steady state: full memories
        N = mem.capacity
        c = int(mem.count.min())
        extra = N - c
        scale = torch.tensor([10.0, 6.0], dtype=torch.float64)
        mem.inputs[:, c:] = (
            torch.rand(B, extra, 2, generator=g, dtype=torch.float64) * 2 - 1
        ) * scale
        lo, hi = (-1.5, 1.5) if mem is learner.actor.llr else (-3000.0, 0.0)
        mem.outputs[:, c:] = lo + (hi - lo) * torch.rand(
            B, extra, 1, generator=g, dtype=torch.float64
        )
        mem.relevance[:, c:] = torch.rand(B, extra, generator=g, dtype=torch.float64)
        mem.count.fill_(N)
    return tr.planner_hook.planner


def bench(algo: str, B: int, loop_size: int = 4) -> tuple[float, float]:
    batched = planner_for(algo, list(range(B)))
    # A loop of one-learner planners costs the same per learner whatever its length, so the
    # baseline loops over min(B, loop_size) of them.
    loop = [planner_for(algo, [b]) for b in range(min(B, loop_size))]
    t_b = time_per_call(lambda: batched.step())
    t_l = time_per_call(lambda: [p.step() for p in loop])
    return t_b / B * 1e6, t_l / len(loop) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 32, 256])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    for algo in ("dyna_sac", "dyna_mlac"):
        for B in args.batch:
            tb, tl = bench(algo, B)
            rows.append([algo, B, f"{tb:.1f}", f"{tl:.1f}", f"{tl / tb:.1f}x"])
    print_table(
        f"Planning update, µs per learner ({machine()})",
        ["algorithm", "B", "batched", "loop of B=1", "speed-up"],
        rows,
        out=args.out,
    )


if __name__ == "__main__":
    main()
