"""Issue 18, the cause: MLAC on Pendulum-v1 observed as (cos θ, sin θ, θ̇) — the earlier
example's representation and scale — against the preset's (θ, θ̇); the same learners, seeds,
env seed, fixed-start evaluation and float64 otherwise.

    python docs/results/pendulum_v1/ablate_representation.py cos_sin   # or: angle
"""

import sys
import time
from dataclasses import replace

import torch

from dynamlac_torch import ActorCriticLearner, get_preset
from dynamlac_torch.envs.gym_pendulum import FixedStartEvaluator, make_pendulum_v1
from dynamlac_torch.envs.presets import get_env_preset
from dynamlac_torch.trainers import LLRActorCriticTrainer

if __name__ == "__main__":
    torch.set_num_threads(1)
    mode = sys.argv[1] if len(sys.argv) > 1 else "cos_sin"
    B, E = 4, 30
    angle = mode == "angle"
    if angle:
        lp = get_env_preset("gym:Pendulum-v1").apply(get_preset("mlac")).learner
    else:
        lp = replace(
            get_preset("mlac").learner, state_scale=(0.1, 0.1, 0.8), critic_bounds=(-543.3, 0.0)
        )
    learner = ActorCriticLearner(
        B,
        "mlac",
        lp,
        seeds=range(B),
        u_max=2.0,
        use_model=True,
        state_dim=2 if angle else 3,
        angle_index=0 if angle else None,
    )
    trainer = LLRActorCriticTrainer(
        learner,
        make_pendulum_v1(B, 0, angle=angle),
        E,
        evaluate=FixedStartEvaluator(B, angle=angle),
        max_steps=200,
    )
    t0 = time.time()
    trainer.train()
    c = trainer.learning_curves
    for e in (0, 4, 9, 14, 19, 24, 29):
        print(
            mode,
            "episode",
            e + 1,
            round(c[:, e].mean().item()),
            [round(v) for v in c[:, e].tolist()],
        )
    print(
        mode,
        "learners >= -400 at some episode:",
        int((c >= -400).any(1).sum()),
        "of",
        B,
        "time",
        round(time.time() - t0),
    )
