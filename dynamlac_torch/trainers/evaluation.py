"""Greedy evaluation after every learning episode: the learning curves (spec §13.1)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.trainers import Trainer, TrainerHookBase

from ..learner import ActorCriticLearner

__all__ = ["GreedyEvaluationHook", "converged_rule", "greedy_returns"]


def converged_rule(threshold: float, k: int = 3) -> Callable[[torch.Tensor], bool]:
    """``stop_when_converged`` (spec §13.5): every learner met both ``first_above`` and
    ``k_in_a_row`` — rise times are then final; later curve values are simply absent."""

    def rule(curves: torch.Tensor) -> bool:
        above = curves >= threshold
        if not bool(above.any(dim=1).all()) or curves.shape[1] < k:
            return False
        windows = above.unfold(1, k, 1).all(dim=-1)  # [B, E − k + 1]
        return bool(windows.any(dim=1).all())

    return rule


@torch.no_grad()
def greedy_returns(learner: ActorCriticLearner, env: EnvBase, max_steps: int) -> torch.Tensor:
    """One noise-free episode per learner on ``env`` (batch B): undiscounted returns [B].

    a = π(s) (the clamped actor mean); nothing in the learner changes (no writes, no noise draws):
    the learner's torchrl policy under ``ExplorationType.DETERMINISTIC``, as any torchrl
    evaluation loop runs it.
    """
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(max_steps, policy=learner.policy_module(), break_when_any_done=False)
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
        stop_rule: optional ``rule(curves [B, E]) -> bool``; when it returns True the trainer is
            asked to stop after this episode (e.g. :func:`converged_rule`).
        evaluate: optional ``evaluate(learner) -> [B]`` used instead of one rollout on ``env``
            (e.g. :class:`~dynamlac_torch.envs.gym_pendulum.FixedStartEvaluator`).
    """

    def __init__(
        self,
        learner: ActorCriticLearner,
        env: EnvBase | None,
        max_steps: int,
        stop_rule: Callable[[torch.Tensor], bool] | None = None,
        evaluate: Callable[[ActorCriticLearner], torch.Tensor] | None = None,
    ) -> None:
        if env is None and evaluate is None:
            raise ValueError("GreedyEvaluationHook needs an eval env or an evaluate function")
        self.learner = learner
        self.env = env
        self.evaluate = evaluate
        self.max_steps = max_steps
        self.stop_rule = stop_rule
        self.trainer: Trainer | None = None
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
        if self.evaluate is not None:
            returns = self.evaluate(self.learner)
        else:
            returns = greedy_returns(self.learner, self.env, self.max_steps)
        self._returns.append(returns.to(torch.float64).cpu())
        if self.stop_rule is not None and self.trainer is not None and self.stop_rule(self.curves):
            self.trainer.request_stop("stop rule met")
        return {"greedy_return": returns.mean().item(), "episode": len(self._returns)}

    def state_dict(self) -> dict[str, Any]:
        return {"curves": self.curves}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        curves = state_dict["curves"]
        self._returns = [curves[:, e].clone() for e in range(curves.shape[1])]

    def register(self, trainer: Trainer, name: str = "greedy_evaluation") -> None:
        self.trainer = trainer
        trainer.register_op("post_steps_log", self)
        trainer.register_module(name, self)
