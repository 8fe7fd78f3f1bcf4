"""TorchRL environments: the batched DC-motor pendulum and the learned-model env."""

from .model_env import LearnedModelEnv
from .pendulum import (
    PendulumConstants,
    PendulumSwingUpEnv,
    pendulum_derivative,
    rk4_step,
    swingup_reward,
    wrap_angle,
)

__all__ = [
    "LearnedModelEnv",
    "PendulumConstants",
    "PendulumSwingUpEnv",
    "pendulum_derivative",
    "rk4_step",
    "swingup_reward",
    "wrap_angle",
]
