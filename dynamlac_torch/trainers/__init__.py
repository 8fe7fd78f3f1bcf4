"""torchrl Trainer integration: the trainer factory, the Dyna planning hook, greedy evaluation."""

from .dyna import DynaPlanningHook
from .evaluation import GreedyEvaluationHook, converged_rule, greedy_returns
from .trainer import (
    SETTINGS,
    LearnerStepper,
    LearnerUpdate,
    LLRActorCriticTrainer,
    env_reward_fn,
    make_trainer,
)

__all__ = [
    "SETTINGS",
    "DynaPlanningHook",
    "GreedyEvaluationHook",
    "LLRActorCriticTrainer",
    "LearnerStepper",
    "LearnerUpdate",
    "converged_rule",
    "env_reward_fn",
    "greedy_returns",
    "make_trainer",
]
