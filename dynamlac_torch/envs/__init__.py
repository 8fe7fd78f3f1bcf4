"""TorchRL environments: the batched DC-motor pendulum and the learned-model env."""

from .pendulum import (
    PendulumConstants,
    PendulumSwingUpEnv,
    pendulum_derivative,
    rk4_step,
    swingup_reward,
    wrap_angle,
)

__all__ = [
    "PendulumConstants",
    "PendulumSwingUpEnv",
    "pendulum_derivative",
    "rk4_step",
    "swingup_reward",
    "wrap_angle",
]
