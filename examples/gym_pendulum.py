"""Learn on another env: Gymnasium's Pendulum-v1 through torchrl's GymEnv (issue 18).

Pendulum-v1 observes (cos θ, sin θ, θ̇), acts with a torque in [−2, 2], starts every episode at a
random state and truncates after 200 steps; its reward is −(θ² + 0.1·θ̇² + 0.001·u²). The
``gym:Pendulum-v1`` env preset wraps it for the learners:

* :class:`~dynamlac_torch.envs.gym_pendulum.AngleObservation` (a torchrl ``Transform``) turns
  the observation into (θ, θ̇) with the angle's period declared, so the process model handles the
  seam at hanging as on the paper's plant;
* the state scale (π/10, 0.8) makes both axes span ±10 normalised units;
* the critic's bounds follow the reward scale (V ≥ −16.3 / (1 − γ));
* the greedy evaluation runs from 10 fixed start states, the same for every learner and episode.

The same run from the command line (8 learners, 100 episodes)::

    dynamlac train --env gym:Pendulum-v1 --algo dyna-mlac --updates 16 --seeds 8 \
        --episodes 100 --out runs/pv1

    python examples/gym_pendulum.py --learners 4 --episodes 20 --updates 16
"""

from __future__ import annotations

import argparse

import torch

from dynamlac_torch.envs.presets import get_env_preset
from dynamlac_torch.params import get_preset
from dynamlac_torch.trainers.trainer import make_env_trainer


def main(argv: list[str] | None = None) -> torch.Tensor:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--algo", default="dyna_mlac", help="sac, mlac, dyna_sac or dyna_mlac")
    ap.add_argument("--learners", type=int, default=4)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--updates", type=int, default=16, help="planning updates per step (Dyna)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    preset = get_env_preset("gym:Pendulum-v1").apply(get_preset(args.algo))
    if preset.planner is not None:
        preset = preset.with_planning_steps(args.updates)
    trainer = make_env_trainer(preset, "gym:Pendulum-v1", range(args.learners), args.episodes)
    trainer.train()
    curves = trainer.learning_curves  # [B, E]: mean greedy return over the 10 fixed starts
    for e in range(curves.shape[1]):
        print(f"episode {e + 1}: mean greedy return {curves[:, e].mean():.0f}")
    return curves


if __name__ == "__main__":
    main()
