"""The ``dynamlac`` command."""

from __future__ import annotations

import argparse
import sys

import torch


def _demo(args: argparse.Namespace) -> int:
    from .envs import PendulumSwingUpEnv

    env = PendulumSwingUpEnv(args.num_envs, args.u_max)
    volts = torch.linspace(-args.u_max, args.u_max, args.num_envs, dtype=torch.float64)[:, None]
    td = env.rollout(env.max_steps, policy=lambda td: td.set("action", volts.clone()))
    returns = td["next", "reward"].sum(dim=(1, 2))
    print(f"{'constant voltage [V]':>22} | {'return over 100 steps':>22}")
    for u, r in zip(volts[:, 0].tolist(), returns.tolist()):
        print(f"{u:22.2f} | {r:22.1f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dynamlac", description="Dyna-MLAC actor-critic learners on the pendulum swing-up."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="roll out the batched pendulum under constant voltages")
    demo.add_argument("--num-envs", type=int, default=5, help="pendulums in the batch (>= 1)")
    demo.add_argument("--u-max", type=float, default=3.0, help="voltage bound in V (> 0)")
    demo.set_defaults(func=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    torch.set_num_threads(1)
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
