"""Run Dyna-MLAC on another env: Gymnasium's Pendulum-v1 through torchrl's GymEnv.

The learner only needs a low-dimensional Box observation and action, the observation's declared
range (for the Dyna trust test) and the task's reward as a function r(s, u) for planning.
Pendulum-v1 observes (cos θ, sin θ, θ̇) in float32, acts with a torque in [−2, 2] and truncates
after 200 steps; its reward is −(θ² + 0.1·θ̇² + 0.001·u²).

    python examples/gym_pendulum.py --learners 4 --episodes 10 --updates 8
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import torch
from torchrl.envs import GymEnv, SerialEnv

from dynamlac_torch.learner import ActorCriticLearner
from dynamlac_torch.params import DYNA_MLAC
from dynamlac_torch.planning import DynaPlanner
from dynamlac_torch.trainers import DynaPlanningHook, LLRActorCriticTrainer


def pendulum_v1_reward(obs: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Gymnasium's Pendulum-v1 reward from an observation [B, 3] and torque [B, 1]."""
    theta = torch.atan2(obs[:, 1:2], obs[:, 0:1])
    return -(theta**2 + 0.1 * obs[:, 2:3] ** 2 + 0.001 * u**2)


def make_env(B: int, seed: int):
    env = SerialEnv(B, lambda: GymEnv("Pendulum-v1"))
    env.set_seed(seed)
    return env


def main(argv: list[str] | None = None) -> torch.Tensor:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--learners", type=int, default=4)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--updates", type=int, default=8)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    B = args.learners
    env, eval_env = make_env(B, 0), make_env(B, 1)
    # Normalise each observation dimension to about ±10 (cos, sin ∈ [−1, 1], θ̇ ∈ [−8, 8]);
    # no periodic angle component (the angle enters through cos and sin). Returns per step are
    # ≥ −16.3, so V ∈ [−16.3/(1 − γ), 0] ≈ [−543, 0].
    params = replace(DYNA_MLAC.learner, state_scale=(0.1, 0.1, 0.8), critic_bounds=(-600.0, 0.0),
                     sigma=1.0)
    learner = ActorCriticLearner(B, "mlac", params, seeds=range(B), u_max=2.0, use_model=True,
                                 state_dim=3, angle_index=None, dtype=torch.float32)
    planner = DynaPlanner(learner, replace(DYNA_MLAC.planner, planning_steps=args.updates),
                          pendulum_v1_reward, (-1.0, -1.0, -8.0), (1.0, 1.0, 8.0))
    trainer = LLRActorCriticTrainer(learner, env, args.episodes, eval_env=eval_env, max_steps=200,
                                    planner_hook=DynaPlanningHook(planner, args.updates))
    trainer.train()
    curves = trainer.learning_curves
    for e in range(curves.shape[1]):
        print(f"episode {e + 1}: mean greedy return {curves[:, e].mean():.0f}")
    return curves


if __name__ == "__main__":
    main()
