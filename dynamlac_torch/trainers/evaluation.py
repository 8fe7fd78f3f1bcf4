"""Greedy evaluation after every learning episode: the learning curves (SPEC.md §13.1)."""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.trainers import Trainer, TrainerHookBase

from ..learner import ActorCriticLearner

__all__ = ["GreedyEvaluationHook", "greedy_returns"]


@torch.no_grad()
def greedy_returns(learner: ActorCriticLearner, env: EnvBase, max_steps: int) -> torch.Tensor:
    """One noise-free episode per learner on ``env`` (batch B): undiscounted returns [B].

    a = π(s) (the clamped actor mean); nothing in the learner changes (no writes, no noise draws).
    """
    td = env.rollout(max_steps, policy=learner.greedy_module(), break_when_any_done=False)
    return td["next", "reward"].sum(dim=(1, 2))


class GreedyEvaluationHook(TrainerHookBase):
    """Runs :func:`greedy_returns` when a collected batch closes the learners' episodes.

    Registered at ``post_steps_log``, i.e. after the real update and after the episode's last
    Dyna planning (``post_steps``). Keeps the learning curves: ``curves`` [B, E] (episode e is
    column e − 1).

    Args:
        learner: the learners.
        env: a separate evaluation env with the same action bound (batch B).
        max_steps: evaluation episode length.
    """

    def __init__(self, learner: ActorCriticLearner, env: EnvBase, max_steps: int) -> None:
        self.learner = learner
        self.env = env
        self.max_steps = max_steps
        self._returns: list[torch.Tensor] = []

    @property
    def curves(self) -> torch.Tensor:
        """Greedy returns [B, E] of the E episodes learnt so far."""
        if not self._returns:
            return torch.zeros(self.learner.num_learners, 0, dtype=torch.float64)
        return torch.stack(self._returns, dim=1)

    @property
    def episodes(self) -> int:
        return len(self._returns)

    def __call__(self, batch: TensorDictBase | None) -> dict[str, Any] | None:
        if batch is None or not bool(batch["next", "done"].all()):
            return None
        returns = greedy_returns(self.learner, self.env, self.max_steps)
        self._returns.append(returns.to(torch.float64).cpu())
        return {"greedy_return": returns.mean().item(), "episode": len(self._returns)}

    def state_dict(self) -> dict[str, Any]:
        return {"curves": self.curves}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        curves = state_dict["curves"]
        self._returns = [curves[:, e].clone() for e in range(curves.shape[1])]

    def register(self, trainer: Trainer, name: str = "greedy_evaluation") -> None:
        trainer.register_op("post_steps_log", self)
        trainer.register_module(name, self)
