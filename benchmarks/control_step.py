"""Cost of one real control step (Collector + real update + bookkeeping) per batch of B learners.

"trainer" runs torchrl's Trainer for one episode (the greedy evaluation excluded); the baseline
"plain loop" steps the env and calls the learner's update in a Python loop, measured in the same
run (it shows what the torchrl edges cost).

    python benchmarks/control_step.py [--batch 1 32] [--out benchmarks/results/control_step.md]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine, print_table  # noqa: E402

from dynamlac_torch.envs import PendulumSwingUpEnv  # noqa: E402
from dynamlac_torch.learner import ActorCriticLearner  # noqa: E402
from dynamlac_torch.params import get_preset  # noqa: E402
from dynamlac_torch.trainers import make_trainer  # noqa: E402


def trainer_ms(algo: str, B: int, episodes: int) -> float:
    tr = make_trainer(algo, B, list(range(B)), setting="hard", episodes=episodes)
    tr._post_steps_log_ops.clear()  # time the control steps, not the greedy evaluation
    t0 = time.perf_counter()
    tr.train()
    return (time.perf_counter() - t0) / (100 * episodes) * 1e3


def loop_ms(algo: str, B: int, episodes: int) -> float:
    preset = get_preset(algo)
    env = PendulumSwingUpEnv(B, 1.5)
    learner = ActorCriticLearner(B, preset.rule, preset.learner, range(B), u_max=1.5)
    t0 = time.perf_counter()
    for _ in range(episodes):
        td = env.reset()
        for _ in range(100):
            a, _, eps = learner.act(td["observation"])
            td["action"] = a
            nxt = env.step(td)["next"]
            learner.update(
                td["observation"], a, eps, nxt["reward"], nxt["observation"], nxt["done"]
            )
            td = nxt.clone()
    return (time.perf_counter() - t0) / (100 * episodes) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 32])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    for algo in ("sac", "mlac"):
        for B in args.batch:
            t = trainer_ms(algo, B, args.episodes)
            b = loop_ms(algo, B, args.episodes)
            rows.append([algo, B, f"{t:.2f}", f"{b:.2f}", f"{t / b:.2f}"])
    print_table(
        f"Real control step, ms per batch ({machine()})",
        ["algorithm", "B", "torchrl Trainer", "plain loop", "ratio"],
        rows,
        out=args.out,
    )


if __name__ == "__main__":
    main()
