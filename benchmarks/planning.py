"""Cost of one Dyna planning update per learner, for Dyna-SAC and Dyna-MLAC.

Learners with full actor/critic memories (2000 samples) and a model trained on one real
episode run planning iterations for all B learners at once ("batched"). Baselines measured in
the same run: B one-learner planners called one after the other ("loop of B=1"); other
checkouts of the package given with ``--versions NAME=DIR`` (e.g. a ``git worktree`` of the first
working version), timed in a subprocess that imports the package from DIR; and the "kernel
floor": only the neighbour searches (cdist + topk) and the ``lstsq`` fits one planning update
needs, on the same shapes, without anything around them.

    git worktree add /tmp/v0 86313c3   # the first working version
    python benchmarks/planning.py [--batch 1 32 256] [--versions v0=/tmp/v0] \
        [--out benchmarks/results/planning.md]
"""

from __future__ import annotations

import argparse
import os
import sys
from functools import partial

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import (  # noqa: E402
    fastest_interleaved,
    machine,
    parse_versions,
    print_table,
    time_in_version,
    time_per_call,
)


def planner_for(algo: str, seeds: list[int], preset=None):
    """A planner of B = len(seeds) learners with full memories (``preset``: an
    ``AlgorithmPreset`` instead of ``algo``'s own, e.g. in reference mode)."""
    from dynamlac_torch.trainers import make_trainer

    B = len(seeds)
    tr = make_trainer(
        algo if preset is None else preset, B, seeds, setting="hard", episodes=1, planning_steps=1
    )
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


def batched_us(algo: str, B: int) -> float:
    batched = planner_for(algo, list(range(B)))
    return time_per_call(lambda: batched.step()) / B * 1e6


def loop_us(algo: str, B: int, loop_size: int = 4) -> float:
    # A loop of one-learner planners costs the same per learner whatever its length, so the
    # baseline loops over min(B, loop_size) of them.
    loop = [planner_for(algo, [b]) for b in range(min(B, loop_size))]
    return time_per_call(lambda: [p.step() for p in loop]) / len(loop) * 1e6


def floor_us(algo: str, B: int) -> float:
    """cdist + topk of the actor (1 point), critic (2 points) and model (1 point) searches and
    the lstsq fits of one planning update (spec §5.2 shapes, Table I k), nothing else."""
    from dynamlac_torch.params import get_preset

    lp = get_preset(algo).learner
    g = torch.Generator().manual_seed(0)
    f64 = torch.float64
    searches = [  # (points per learner, memory rows, input dim, k)
        (1, lp.actor_memory, 2, lp.actor_k),
        (2, lp.critic_memory, 2, lp.critic_k),
        (1, lp.model_memory, 3, lp.model_k),
    ]
    mem = [torch.rand(B, N, n, generator=g, dtype=f64) for _, N, n, _ in searches]
    pts = [torch.rand(B, M, n, generator=g, dtype=f64) for M, _, n, _ in searches]
    fits = [  # [B, M, k + n + 1, n + 1] ridge-augmented systems, ℓ outputs
        (
            torch.rand(B, M, k + n + 1, n + 1, generator=g, dtype=f64),
            torch.rand(B, M, k + n + 1, l, dtype=f64),
        )
        for (M, _, n, k), l in zip(searches, (1, 1, 2), strict=True)
    ]

    def kernels():
        for (_, _, _, k), q, X in zip(searches, pts, mem, strict=True):
            d = torch.cdist(q, X, compute_mode="donot_use_mm_for_euclid_dist")
            d.topk(k, dim=-1, largest=False, sorted=True)
        for a, b in fits:
            torch.linalg.lstsq(a, b, driver="gels")

    return time_per_call(kernels) / B * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 32, 256])
    ap.add_argument(
        "--versions", nargs="*", default=[], help="NAME=DIR checkouts to time in the same run"
    )
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repeats (fastest kept)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--worker", nargs=2, metavar=("ALGO", "B"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.worker:  # time this checkout's batched planner only (for --versions)
        print(batched_us(args.worker[0], int(args.worker[1])))
        return
    versions = parse_versions(args.versions)
    rows = []
    for algo in ("dyna_sac", "dyna_mlac"):
        for B in args.batch:
            w = [algo, str(B)]
            tb, *others = fastest_interleaved(
                args.repeat,
                [partial(batched_us, algo, B)]
                + [partial(time_in_version, __file__, src, w) for _, src in versions],
            )
            tl = loop_us(algo, B)
            tf = floor_us(algo, B)
            rows.append(
                [algo, B, f"{tb:.1f}"]
                + [f"{t:.1f} ({t / tb:.2f}x)" for t in others]
                + [f"{tl:.1f} ({tl / tb:.1f}x)", f"{tf:.1f} ({tf / tb:.0%})"]
            )
    print_table(
        f"Planning update, µs per learner ({machine()})",
        ["algorithm", "B", "this version"]
        + [f"{name} (÷ this)" for name, _ in versions]
        + ["loop of B=1 (÷ this)", "kernel floor (share)"],
        rows,
        out=args.out,
    )


if __name__ == "__main__":
    main()
