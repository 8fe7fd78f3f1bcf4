"""Cost of one real control step (Collector + real update + bookkeeping) per batch of B learners.

"trainer" runs torchrl's Trainer for a few episodes from empty memories (the greedy evaluation
excluded); baselines measured in the same run: "plain loop" steps the env and calls the
learner's update in a Python loop (it shows what the torchrl edges cost), and other checkouts of
the package given with ``--versions NAME=DIR``, whose Trainer is timed in a subprocess.

    python benchmarks/control_step.py [--batch 1 32] [--versions v0=/tmp/v0] \
        [--out benchmarks/results/control_step.md]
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


def trainer_ms(algo: str, B: int, episodes: int) -> float:
    from dynamlac_torch.trainers import make_trainer

    def no_evaluation(learner):  # time the control steps, not the greedy evaluation
        return torch.zeros(B, dtype=torch.float64)

    try:
        tr = make_trainer(
            algo, B, list(range(B)), setting="hard", episodes=episodes, evaluate=no_evaluation
        )
    except TypeError:  # an older checkout (--versions) without the evaluate hook argument
        tr = make_trainer(algo, B, list(range(B)), setting="hard", episodes=episodes)
        tr._post_steps_log_ops.clear()
    t0 = time.perf_counter()
    tr.train()
    return (time.perf_counter() - t0) / (100 * episodes) * 1e3


def loop_ms(algo: str, B: int, episodes: int) -> float:
    from dynamlac_torch.envs import PendulumSwingUpEnv
    from dynamlac_torch.learner import ActorCriticLearner
    from dynamlac_torch.params import get_preset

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
    ap.add_argument(
        "--versions", nargs="*", default=[], help="NAME=DIR checkouts to time in the same run"
    )
    ap.add_argument("--repeat", type=int, default=2, help="interleaved repeats (fastest kept)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--worker", nargs=3, metavar=("ALGO", "B", "EPISODES"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.worker:  # time this checkout's Trainer only (for --versions)
        print(trainer_ms(args.worker[0], int(args.worker[1]), int(args.worker[2])))
        return
    versions = parse_versions(args.versions)
    rows = []
    for algo in ("sac", "mlac"):
        for B in args.batch:
            w = [algo, str(B), str(args.episodes)]
            t, b, *others = fastest_interleaved(
                args.repeat,
                [
                    partial(trainer_ms, algo, B, args.episodes),
                    partial(loop_ms, algo, B, args.episodes),
                ]
                + [partial(time_in_version, __file__, src, w) for _, src in versions],
            )
            rows.append(
                [algo, B, f"{t:.2f}", f"{b:.2f} ({b / t:.2f}x)"]
                + [f"{o:.2f} ({o / t:.2f}x)" for o in others]
            )
    print_table(
        f"Real control step, ms per batch ({machine()})",
        ["algorithm", "B", "torchrl Trainer", "plain loop (÷ Trainer)"]
        + [f"{name} Trainer (÷ this)" for name, _ in versions],
        rows,
        out=args.out,
    )


if __name__ == "__main__":
    main()
