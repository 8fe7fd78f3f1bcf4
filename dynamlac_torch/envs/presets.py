"""Env presets: the envs the learners are set up for, with their parameter presets (issue 18).

An :class:`EnvPreset` names an env, how to build B copies of it for training, how the greedy
evaluation runs, the planning reward and declared observation range, the rise-time threshold,
and the changes to the algorithm's Table I parameters that the env needs (units, scales). The
paper's plant is not a preset here (``setting`` ``hard``/``normal`` chooses it); this registry
holds the other envs:

* ``gym:Pendulum-v1`` — Gymnasium's Pendulum-v1 observed as (θ, θ̇) through
  :class:`~dynamlac_torch.envs.gym_pendulum.AngleObservation`, evaluated on 10 fixed start
  states (see ``docs/other_env.rst`` for the parameters next to Table I and their reasons).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import torch

__all__ = ["ENV_PRESETS", "EnvPreset", "get_env_preset"]


@dataclass(frozen=True)
class EnvPreset:
    """An env the learners are set up for.

    Attributes:
        name: the ``--env`` name.
        u_max: action bound.
        max_steps: steps per episode.
        threshold: rise-time threshold on the greedy return.
        make_env: ``make_env(B, seed, dtype)`` → a torchrl env with batch [B].
        make_evaluate: ``make_evaluate(B)`` → ``evaluate(learner) -> [B]`` greedy returns.
        reward_fn: r(s, u) on physical states for planning.
        observation_low, observation_high: declared observation range (the trust test).
        learner: LearnerParams changes for this env (applied over the algorithm's Table I).
        angle_index: the periodic angle's component (None: none).
    """

    name: str
    u_max: float
    max_steps: int
    threshold: float
    make_env: Callable[..., Any]
    make_evaluate: Callable[[int], Callable]
    reward_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
    observation_low: tuple[float, ...]
    observation_high: tuple[float, ...]
    learner: dict[str, Any] = field(default_factory=dict)
    angle_index: int | None = 0

    def apply(self, preset):
        """An :class:`~dynamlac_torch.params.AlgorithmPreset` with this env's parameter changes."""
        return replace(preset, learner=replace(preset.learner, **self.learner))


def _pendulum_v1() -> EnvPreset:
    from .gym_pendulum import (
        PENDULUM_V1_HIGH,
        PENDULUM_V1_LOW,
        FixedStartEvaluator,
        make_pendulum_v1,
        pendulum_v1_reward,
    )

    gamma = 0.97
    return EnvPreset(
        name="gym:Pendulum-v1",
        u_max=2.0,
        max_steps=200,
        threshold=-400.0,
        make_env=lambda B, seed, dtype: make_pendulum_v1(B, seed, dtype=dtype),
        make_evaluate=lambda B: FixedStartEvaluator(B, starts=10, seed=12345, max_steps=200),
        reward_fn=pendulum_v1_reward,
        observation_low=PENDULUM_V1_LOW,
        observation_high=PENDULUM_V1_HIGH,
        learner={
            # angle ±10 and θ̇ ∈ [−8, 8] → ±10 normalised units: both axes weigh alike
            "state_scale": (math.pi / 10, 0.8),
            # rewards ≥ −16.3 per step, so V ≥ −16.3 / (1 − γ)
            "critic_bounds": (-16.3 / (1 - gamma), 0.0),
            "gamma": gamma,
        },
    )


ENV_PRESETS: dict[str, Callable[[], EnvPreset]] = {"gym:Pendulum-v1": _pendulum_v1}


def get_env_preset(name: str) -> EnvPreset:
    """The preset of ``name`` (see :data:`ENV_PRESETS`)."""
    if name not in ENV_PRESETS:
        raise ValueError(f"env must be one of {sorted(ENV_PRESETS)}, got {name!r}")
    return ENV_PRESETS[name]()
