"""Exploration as a torchrl module: the learners' Gaussian action noise (spec §6.4).

torchrl's convention is a greedy actor followed by an exploration module that adds noise only
under ``ExplorationType.RANDOM`` (or outside any exploration context), as
:class:`torchrl.modules.AdditiveGaussianModule` does. :class:`LLRGaussianExploration` follows it
with the learners' own seeded ``act`` streams instead of the global torch RNG: under RANDOM it
writes a = clamp(π(s) + σ·z, ±u_max) and the unclipped ε = σ·z (which the SAC update needs);
under DETERMINISTIC, MODE or MEAN it writes a = π(s), ε = 0 and draws nothing, so a torchrl
evaluation loop (``set_exploration_type(DETERMINISTIC)`` + ``env.rollout(policy=...)``) is greedy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, exploration_type

if TYPE_CHECKING:
    from .learner import ActorCriticLearner

__all__ = ["LLRGaussianExploration", "explores"]


def explores() -> bool:
    """Whether the current torchrl exploration type asks for noise (RANDOM or unset)."""
    kind = exploration_type()
    return kind is None or kind == ExplorationType.RANDOM


class LLRGaussianExploration(TensorDictModuleBase):
    """Adds the learners' exploration noise to ``action`` (the greedy π(s) written before it).

    Reads ``observation`` ``[*batch, n]`` and ``action`` ``[*batch, 1]``; writes ``action``,
    ``action_mean`` (π(s)) and ``exploration_noise`` (ε, unclipped; 0 when not exploring), all
    ``[*batch, 1]``. ``batch`` has B elements; element b (row-major order) is learner b.
    """

    def __init__(self, learner: ActorCriticLearner) -> None:
        super().__init__()
        # Not a submodule: the policy must neither copy nor re-parent the learner's memories.
        self.__dict__["learner"] = learner
        self.in_keys = ["observation", "action"]
        self.out_keys = ["action", "action_mean", "exploration_noise"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, mean = tensordict.get("observation"), tensordict.get("action")
        if explores():
            action, mean, eps = self.learner.explore(obs, mean)
        else:
            action, eps = mean, torch.zeros_like(mean)
        tensordict.set("action", action)
        tensordict.set("action_mean", mean)
        tensordict.set("exploration_noise", eps)
        return tensordict
