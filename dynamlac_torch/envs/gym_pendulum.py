"""Gymnasium's Pendulum-v1 for the LLR learners (issue 18).

Pendulum-v1 observes (cos θ, sin θ, θ̇) in float32, acts with a torque in [−2, 2] N·m, starts
each episode at a random state (θ ~ U[−π, π], θ̇ ~ U[−1, 1]) and truncates after 200 steps of
0.05 s; its reward is −(θ² + 0.1·θ̇² + 0.001·u²) on the state *before* the step, with θ wrapped
to [−π, π) (0 upright, the seam at hanging, as the paper's plant).

* :class:`AngleObservation`, a torchrl ``Transform``: (cos θ, sin θ, θ̇) → (θ, θ̇) with the angle's
  period declared (``angle_index``, ``angle_period``), so the learners see the same kind of state
  as on the DC-motor pendulum and the process model's seam handling applies. Reusable for any
  env that observes an angle through its cosine and sine.
* :func:`make_pendulum_v1`: B Gymnasium envs in torchrl's ``SerialEnv`` of ``GymEnv``, with that
  transform and a float64 cast (the learners' dtype), seeded.
* :func:`pendulum_v1_reward`: the reward on (θ, θ̇), for planning.
* :class:`FixedStartEvaluator`: the greedy evaluation on a fixed set of start states, the same
  for every learner and every episode, run on Gymnasium's own Pendulum-v1 (its state set).
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded
from torchrl.envs import Compose, DTypeCastTransform, GymEnv, SerialEnv, Transform, TransformedEnv

__all__ = [
    "PENDULUM_V1_HIGH",
    "PENDULUM_V1_LOW",
    "AngleObservation",
    "FixedStartEvaluator",
    "make_pendulum_v1",
    "pendulum_v1_reward",
]

#: Declared range of the transformed observation (θ, θ̇): rad, rad/s (Pendulum-v1's max speed 8).
PENDULUM_V1_LOW = (-math.pi, -8.0)
PENDULUM_V1_HIGH = (math.pi, 8.0)


def _angle(obs: torch.Tensor) -> torch.Tensor:
    """(cos θ, sin θ, rest...) [..., 2 + r] → (θ, rest...) [..., 1 + r], θ ∈ [−π, π]."""
    return torch.cat([torch.atan2(obs[..., 1:2], obs[..., 0:1]), obs[..., 2:]], dim=-1)


class AngleObservation(Transform):
    """(cos θ, sin θ, r…) → (θ, r…): an angle observed through its cosine and sine, as the angle.

    The angle is component ``angle_index = 0`` of the new observation, periodic with
    ``angle_period = 2π`` and wrapped to [−π, π]. ``low``/``high`` declare the range of the
    remaining components (for Pendulum-v1: θ̇ ∈ [−8, 8]); the new spec is ``Bounded``.
    """

    angle_index = 0
    angle_period = 2 * math.pi

    def __init__(self, rest_low, rest_high, in_keys=("observation",)) -> None:
        super().__init__(in_keys=list(in_keys), out_keys=list(in_keys))
        self.rest_low = tuple(float(v) for v in rest_low)
        self.rest_high = tuple(float(v) for v in rest_high)

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        return _angle(obs)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec):
        for key in self.in_keys:
            spec = observation_spec[key]
            width = spec.shape[-1] - 1
            if width != 1 + len(self.rest_low):
                raise ValueError(
                    f"AngleObservation: {key} has {spec.shape[-1]} components, expected "
                    f"2 + {len(self.rest_low)} (cos, sin and the declared rest)"
                )
            low = torch.tensor((-math.pi, *self.rest_low), dtype=spec.dtype, device=spec.device)
            high = torch.tensor((math.pi, *self.rest_high), dtype=spec.dtype, device=spec.device)
            shape = (*spec.shape[:-1], width)
            observation_spec[key] = Bounded(
                low.expand(shape), high.expand(shape), shape, dtype=spec.dtype, device=spec.device
            )
        return observation_spec


def pendulum_v1_reward(state: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Pendulum-v1's reward on the physical state (θ, θ̇) [B, 2] and torque u [B, 1] → [B, 1].

    θ is wrapped to [−π, π) as Pendulum-v1 does (``angle_normalize``)."""
    th = torch.remainder(state[:, 0:1] + math.pi, 2 * math.pi) - math.pi
    return -(th**2 + 0.1 * state[:, 1:2] ** 2 + 0.001 * u.clamp(-2.0, 2.0) ** 2)


def make_pendulum_v1(
    num_envs: int, seed: int, *, dtype: torch.dtype = torch.float64, angle: bool = True
):
    """``num_envs`` Gymnasium Pendulum-v1 envs (``SerialEnv`` of ``GymEnv``) observing (θ, θ̇).

    Observations and rewards are cast to ``dtype``, actions back to float32; the batch is
    seeded with ``seed`` (torchrl gives the sub-envs seed, seed + 1, ...). ``angle=False``
    keeps Pendulum-v1's own (cos θ, sin θ, θ̇) observation (for comparison: the learners do not
    learn from it, see ``docs/other_env.rst``).
    """
    cast = DTypeCastTransform(
        torch.float32, dtype, in_keys=["observation", "reward"], in_keys_inv=["action"]
    )
    transforms = [AngleObservation(PENDULUM_V1_LOW[1:], PENDULUM_V1_HIGH[1:])] if angle else []
    env = TransformedEnv(
        SerialEnv(num_envs, partial(GymEnv, "Pendulum-v1")), Compose(*transforms, cast)
    )
    env.set_seed(seed)
    return env


class FixedStartEvaluator:
    """Greedy evaluation of B learners on Pendulum-v1 from M fixed start states.

    The M start states are drawn once from Pendulum-v1's own reset distribution
    (θ ~ U[−π, π], θ̇ ~ U[−1, 1]) with ``numpy.random.default_rng(seed)``; every learner starts
    from the same M states after every learning episode. Each of the B·M episodes runs on its own
    Gymnasium ``Pendulum-v1`` (its ``state`` set to the start) for ``max_steps`` steps with
    a = π(s); the learner's value is the mean undiscounted return over the M starts. Nothing in
    the learner changes (greedy queries only).

    Args:
        num_learners: B.
        starts: M (default 10).
        seed: seed of the start states (default 12345).
        max_steps: episode length (Pendulum-v1: 200).
        angle: the learners observe (θ, θ̇) (default) or Pendulum-v1's (cos θ, sin θ, θ̇).
    """

    def __init__(
        self,
        num_learners: int,
        starts: int = 10,
        seed: int = 12345,
        max_steps: int = 200,
        *,
        angle: bool = True,
    ) -> None:
        import gymnasium as gym

        self.num_learners, self.max_steps = int(num_learners), int(max_steps)
        self.angle = bool(angle)
        rng = np.random.default_rng(seed)
        self.start_states = np.stack(
            [rng.uniform(-np.pi, np.pi, starts), rng.uniform(-1.0, 1.0, starts)], axis=1
        )  # [M, 2]
        self._envs = [gym.make("Pendulum-v1").unwrapped for _ in range(num_learners * starts)]
        for env in self._envs:
            env.reset(seed=0)

    @torch.no_grad()
    def __call__(self, learner) -> torch.Tensor:
        """Mean greedy return over the M starts per learner: [B] float64."""
        B, M = self.num_learners, len(self.start_states)
        for i, env in enumerate(self._envs):
            env.state = self.start_states[i % M].astype(np.float64).copy()
        returns = np.zeros(B * M)
        obs = np.stack([env._get_obs() for env in self._envs])  # [B·M, 3] float32
        for _ in range(self.max_steps):
            s = torch.as_tensor(obs, dtype=learner.dtype)
            s = (_angle(s) if self.angle else s).reshape(B, M, -1)
            u = learner.actor.query_grid(learner.normalize(s)).reshape(B * M).double().numpy()
            for i, env in enumerate(self._envs):
                o, r, *_ = env.step(np.array([u[i]], dtype=np.float32))
                obs[i] = o
                returns[i] += r
        return torch.as_tensor(returns.reshape(B, M).mean(axis=1), dtype=torch.float64)
