"""Wall time per learner-episode of every algorithm of the head-to-head, in one run.

The comparison page (docs/comparison.rst) divides each cell's recorded wall time by its
learner-episodes, but the cells ran in different sessions and machines. This benchmark times
them side by side: each algorithm trains ``--episodes`` learning episodes from scratch through
``experiments.run`` (greedy evaluation and checkpoints included, as in the cells), the LLR
learners as one batch of ``--batch`` (their cells' layout; per-learner cost = wall / B) and
torchrl's deep baselines one learner (their cells run learners one after another). Early
episodes are cheaper for the LLR learners (their memories are still filling), so this is a
lower bound for them; the deep baselines' cost per episode is constant once the replay buffer
holds a batch. The ratio column is against torchrl's TD3 of the same run.

    python benchmarks/head_to_head.py [--episodes 3] [--batch 32] \
        [--out benchmarks/results/head_to_head.md]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine, print_table  # noqa: E402

#: (label, algorithm, P) — the comparison page's rows.
ROWS = (
    ("SAC (LLR)", "sac", None),
    ("MLAC (LLR)", "mlac", None),
    ("Dyna-SAC P=8", "dyna_sac", 8),
    ("Dyna-MLAC P=8", "dyna_mlac", 8),
    ("Dyna-SAC P=64", "dyna_sac", 64),
    ("Dyna-MLAC P=64", "dyna_mlac", 64),
    ("torchrl soft-AC", "torchrl_soft_ac", None),
    ("torchrl TD3", "torchrl_td3", None),
)


def seconds_per_learner_episode(algorithm: str, P: int | None, B: int, episodes: int) -> float:
    from dynamlac_torch.experiments import RunConfig, run

    config = RunConfig(algorithm, "hard", episodes, tuple(range(B)), P)
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        run(config, d)
        return (time.perf_counter() - t0) / (B * episodes)


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--batch", type=int, default=32, help="LLR learners per batch")
    parser.add_argument("--only", nargs="*", default=None, help="labels' algorithms to run")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rows, times = [], {}
    for label, algo, P in ROWS:
        if args.only is not None and algo not in args.only:
            continue
        deep = algo.startswith("torchrl")
        B = 1 if deep else args.batch
        times[label] = seconds_per_learner_episode(algo, P, B, args.episodes)
        rows.append([label, B, args.episodes, f"{times[label]:.3f}"])
    base = times.get("torchrl TD3")
    for r in rows:
        r.append("–" if base is None else f"{times[r[0]] / base:.3g}")
    title = (
        f"Wall time per learner-episode, first {args.episodes} episodes, hard setting ({machine()})"
    )
    header = ["algorithm", "learners per process", "episodes", "s / learner-episode", "÷ TD3"]
    return print_table(title, header, rows, args.out)


if __name__ == "__main__":
    main()
