"""Use dynamlac-torch's pieces in a hand-written TorchRL loop (no Trainer).

The LLR learners are a TensorDictModule policy for torchrl's Collector; the real update and the
Dyna planner are called by hand after each collected batch (one transition per learner).

    python examples/own_pipeline.py --learners 4 --episodes 3 --updates 4
"""

from __future__ import annotations

import argparse

import torch
from torchrl.collectors import Collector

from dynamlac_torch import PendulumSwingUpEnv
from dynamlac_torch.envs import swingup_reward
from dynamlac_torch.learner import ActorCriticLearner
from dynamlac_torch.params import DYNA_MLAC
from dynamlac_torch.planning import DynaPlanner, EpisodeTracker
from dynamlac_torch.trainers import greedy_returns


def main(argv: list[str] | None = None) -> torch.Tensor:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--learners", type=int, default=4)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--updates", type=int, default=4, help="planning updates per control step")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    B = args.learners
    env = PendulumSwingUpEnv.hard(B)  # B pendulums, one per learner
    learner = ActorCriticLearner(
        B, "mlac", DYNA_MLAC.learner, seeds=range(B), u_max=env.u_max, use_model=True
    )
    planner = DynaPlanner(
        learner, DYNA_MLAC.planner, swingup_reward, env.observation_low, env.observation_high
    )
    collector = Collector(
        env,
        learner.policy_module(),
        frames_per_batch=B,
        total_frames=B * env.max_steps * args.episodes,
        auto_register_policy_transforms=False,
    )
    eval_env = PendulumSwingUpEnv.hard(B)
    episodes = EpisodeTracker(B)  # which transitions open an episode (planning restarts there)
    curves = []
    for batch in collector:  # batch: [B, 1] transitions
        step = batch[:, 0]
        learner.update(
            step["observation"],
            step["action"],
            step["exploration_noise"],
            step["next", "reward"],
            step["next", "observation"],
            step["next", "done"],
        )
        restart, _ = episodes.observe(step["next", "done"].reshape(B))
        # the next action comes after planning; rollouts restart at an episode's first state
        planner.plan(args.updates, restart=restart, start_state=step["observation"])
        if bool(step["next", "done"].all()):  # end of episode: greedy evaluation
            curves.append(greedy_returns(learner, eval_env, env.max_steps))
            print(f"episode {len(curves)}: mean greedy return {curves[-1].mean():.0f}")
    collector.shutdown()
    return torch.stack(curves, dim=1)


if __name__ == "__main__":
    main()
